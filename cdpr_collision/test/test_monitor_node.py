import json
import struct

from cdpr_collision.monitor_core import PAPER_IDENTIFICATION
from cdpr_collision.monitor_node import MonitorNode
from cdpr_msgs_py import held_readings, names, qos
from cdpr_msgs_py.collision_state import CollisionState
from cdpr_msgs_py.convert import arrays_to_joint_state, arrays_to_pose
from cdpr_msgs_py.management import ManagementCommand, ManagementCommandCdr
from cdpr_msgs_py.residuals import Residuals
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

TAU_D = np.full(8, 15.0)
MS = 1_000_000
NOT_HELD = np.zeros(8, dtype=bool)


def _input_publishers(node, held=True):
    """Return the monitor's paired inputs, published by ``node``.

    cables/held too unless not ``held``.
    """
    pubs = {'measured': node.create_publisher(JointState, names.CABLES_MEASURED, qos.STREAM),
            'desired': node.create_publisher(JointState, names.CABLES_DESIRED, qos.STREAM),
            'pose': node.create_publisher(PoseStamped, names.DESIRED_POSE, qos.STREAM)}
    if held:
        pubs['held'] = node.create_publisher(JointState, names.CABLES_HELD, qos.STREAM)
    return pubs


def _monitor_graph(tmp_path, context, spin, *overrides, held=True):
    events_file = tmp_path / 'events.jsonl'
    # the paper's rule answers on the detection tick of these hand-made residuals
    monitor = MonitorNode(context=context, parameter_overrides=[
        Parameter('events_file', value=str(events_file)),
        Parameter('restore_wait_s', value=0.0), *overrides] + [
        Parameter(name, value=value) for name, value in PAPER_IDENTIFICATION.items()])
    driver = rclpy.create_node('driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(monitor)
    executor.add_node(driver)
    received = []
    driver.create_subscription(Float64MultiArray, names.COLLISION_RESIDUALS,
                               lambda msg: received.append(Residuals.from_msg(msg)), qos.STREAM)
    pubs = _input_publishers(driver, held)
    assert spin(executor, lambda: all(p.get_subscription_count() for p in pubs.values())
                and driver.count_publishers(names.COLLISION_RESIDUALS))
    return monitor, driver, executor, pubs, received, events_file


@pytest.fixture
def graph(tmp_path, ros_context, spin):
    made = _monitor_graph(tmp_path, ros_context, spin)
    yield made
    monitor, driver, executor = made[:3]
    executor.shutdown()
    monitor.destroy_node()
    driver.destroy_node()


def _publish_tick(pubs, robot, k, dtau, pose_first=False, held=NOT_HELD):
    """Tick k: the inputs in one order or the other (pose_first: pose and held mask first)."""
    stamp = k * MS
    pose = arrays_to_pose(stamp, robot.initial_position, _rotation(robot))
    measured = arrays_to_joint_state(stamp, names.CABLE_NAMES, effort=TAU_D + dtau)
    desired = arrays_to_joint_state(stamp, names.CABLE_NAMES, effort=TAU_D)
    mask = arrays_to_joint_state(stamp, names.CABLE_NAMES, effort=held_readings.to_flags(held))
    first = [('pose', pose), ('held', mask)] if pose_first else []
    last = [] if pose_first else [('pose', pose), ('held', mask)]
    for stream, msg in first + [('desired', desired), ('measured', measured)] + last:
        if stream in pubs:
            pubs[stream].publish(msg)


def _rotation(robot):
    from cdpr_control.kinematics import rotation_rpy
    return rotation_rpy(robot.initial_rpy)


def test_residuals_verdict_state_latching_and_events(graph, robot, spin):
    monitor, driver, executor, pubs, received, events_file = graph
    push = np.zeros(8)
    push[[7, 3]] = [9.0, 6.0]
    for k in range(1, 41):
        _publish_tick(pubs, robot, k, push if k >= 20 else np.zeros(8), pose_first=k % 2 == 0)
        assert spin(executor, lambda: len(received) >= k)
    stamps = [r.stamp_ns for r in received]
    assert stamps == sorted(stamps) and stamps[0] == MS
    np.testing.assert_allclose(received[25].dtau, push, atol=1e-9)
    assert received[10].phase.label == 'idle'
    assert received[19].phase.label == 'detected' and received[19].cable == 8
    late = []
    driver.create_subscription(DiagnosticArray, names.COLLISION_STATE,
                               lambda msg: late.append(CollisionState.from_msg(msg)), qos.STATE)
    assert spin(executor, lambda: late)
    assert late[-1].phase.label in ('detected', 'managing') and late[-1].cable > 0
    assert late[-1].t_detected == pytest.approx(0.020)
    lines = [json.loads(line) for line in events_file.read_text().splitlines()]
    assert [e['event'] for e in lines][:2] == ['collision_detected', 'cable_identified']


def test_bad_input_is_refused_and_counted(graph, robot, spin):
    monitor, driver, executor, pubs, received, _ = graph
    bad = arrays_to_joint_state(MS, names.CABLE_NAMES, effort=TAU_D)
    bad.effort[2] = float('nan')
    pubs['measured'].publish(bad)
    short = arrays_to_joint_state(MS, names.CABLE_NAMES[:7], effort=TAU_D[:7])
    pubs['desired'].publish(short)
    flags = np.zeros(8)
    flags[6] = 0.5
    pubs['held'].publish(arrays_to_joint_state(MS, names.CABLE_NAMES, effort=flags))
    assert spin(executor, lambda: monitor.refused['measured'] == 1
                and monitor.refused['desired'] == 1 and monitor.refused['held'] == 1)
    assert received == []


def test_a_held_reading_is_flagged_on_its_own_tick_only(graph, robot, spin):
    """A held reading is flagged on its own tick only.

    Cable 7 held on ticks 10..29: a nan fault on tick 10, whatever order the mask and the tensions
    of a tick arrive in; its delta tau is 0 from there, the other cables' are not.
    """
    monitor, driver, executor, pubs, received, events_file = graph
    push = np.full(8, 1.0)
    held = np.zeros(8, dtype=bool)
    held[6] = True
    for k in range(1, 41):
        _publish_tick(pubs, robot, k, push, pose_first=k % 2 == 0,
                      held=held if 10 <= k < 30 else NOT_HELD)
        assert spin(executor, lambda: len(received) >= k)
    assert [r.stamp_ns for r in received] == [k * MS for k in range(1, 41)]
    assert received[8].dtau[6] == pytest.approx(1.0)        # tick 9: not held yet
    assert received[9].dtau[6] == 0.0 and received[9].dtau[5] == pytest.approx(1.0)
    lines = [json.loads(line) for line in events_file.read_text().splitlines()]
    faults = [(e['t'], e['cable'], e['kind']) for e in lines if e['event'] == 'sensor_fault']
    assert faults == [(0.01, 7, 'nan')]
    assert monitor.refused['held'] == 0 and monitor._pairer.dropped == 0


def test_a_tick_waits_for_its_own_held_mask(graph, robot, spin):
    """A tick waits for its own held mask.

    The tensions of tick 2 are in, its mask is not: tick 2 waits (tick 1's mask is no stand-in),
    and is processed with its own mask once that comes.
    """
    monitor, driver, executor, pubs, received, events_file = graph
    _publish_tick(pubs, robot, 1, np.zeros(8))
    assert spin(executor, lambda: len(received) == 1)
    no_held = {stream: pub for stream, pub in pubs.items() if stream != 'held'}
    _publish_tick(no_held, robot, 2, np.zeros(8))
    for _ in range(20):
        executor.spin_once(timeout_sec=0.01)
    assert len(received) == 1
    held = np.zeros(8, dtype=bool)
    held[2] = True
    pubs['held'].publish(arrays_to_joint_state(2 * MS, names.CABLE_NAMES,
                                               effort=held_readings.to_flags(held)))
    assert spin(executor, lambda: len(received) == 2)
    lines = [json.loads(line) for line in events_file.read_text().splitlines()]
    assert [(e['t'], e['cable'], e['kind']) for e in lines if e['event'] == 'sensor_fault'] \
        == [(0.002, 3, 'nan')]


def test_without_held_mask_the_three_inputs_are_paired_alone(tmp_path, ros_context, robot,
                                                             spin):
    monitor, driver, executor, pubs, received, _ = _monitor_graph(
        tmp_path, ros_context, spin, Parameter('held_mask', value=False), held=False)
    try:
        assert driver.count_subscribers(names.CABLES_HELD) == 0
        for k in range(1, 11):
            _publish_tick(pubs, robot, k, np.zeros(8))
            assert spin(executor, lambda: len(received) >= k)
    finally:
        executor.shutdown()
        monitor.destroy_node()
        driver.destroy_node()


def test_thresholds_change_at_run_time_and_bad_values_are_refused(graph):
    monitor = graph[0]
    result = monitor.set_parameters([Parameter('detection_threshold_n', value=8.0)])[0]
    assert result.successful and monitor._core.params.detection_threshold_n == 8.0
    result = monitor.set_parameters([Parameter('end_hold_s', value=-1.0)])[0]
    assert not result.successful and monitor._core.params.end_hold_s == 0.5


def test_a_value_the_core_refuses_with_another_is_refused_not_applied(graph):
    """The spec admits it alone; the sensor check needs expected above threshold."""
    monitor = graph[0]
    expected = monitor.get_parameter('sensor_dropout_expected_n').value
    result = monitor.set_parameters(
        [Parameter('sensor_dropout_threshold_n', value=expected + 1.0)])[0]
    assert not result.successful and result.reason.startswith('sensor_dropout_expected_n:')
    threshold = monitor._core.sensor_health.params.sensor_dropout_threshold_n
    assert monitor.get_parameter('sensor_dropout_threshold_n').value == threshold < expected


def test_strategy_shown_from_the_management_command(graph, robot, spin):
    monitor, driver, executor, pubs, received, _ = graph
    management = driver.create_publisher(JointState, names.MANAGEMENT_COMMAND, qos.COMMAND)
    assert spin(executor, lambda: management.get_subscription_count() > 0)
    delta_q = np.zeros(8)
    delta_q[7] = -0.01
    tau_max = np.full(8, 100.0)
    tau_max[7] = 50.0
    management.publish(ManagementCommand(0, delta_q, np.ones(8), tau_max).to_msg())
    assert spin(executor, lambda: monitor._strategy == {8: 2})
    push = np.zeros(8)
    push[[7, 3]] = [9.0, 6.0]
    _publish_tick(pubs, robot, 1, push)
    assert spin(executor, lambda: received)
    assert received[0].cable == 8 and received[0].strategy == 2


def test_a_repeated_management_command_is_read_as_a_decoded_one(graph, robot):
    """A repeated management command is read as a decoded one.

    The callback's fast path (same bytes after the stamp): the same strategy, stamps still guarded,
    a bad stamp refused, a changed command decoded.
    """
    monitor = graph[0]
    cdr = ManagementCommandCdr()
    delta_q = np.zeros(8)
    delta_q[7] = -0.01
    tau_max = robot.tension_max.copy()
    tau_max[3] = 50.0

    def command(k, managed=True):
        if managed:
            return cdr.encode(ManagementCommand(k * MS, delta_q, np.ones(8), tau_max))
        return cdr.encode(ManagementCommand.nominal(k * MS, robot.tension_max))

    for k in range(1, 4):
        monitor._on_management(command(k))
        assert monitor._strategy == {4: 1, 8: 2}
    assert monitor._time_guard.check(3 * MS, 'management').name == 'OK'  # the stamps were guarded
    bad = bytearray(command(4))
    struct.pack_into('<I', bad, 8, 2_000_000_000)               # header.stamp.nanosec
    monitor._on_management(bytes(bad))
    assert monitor.refused['management'] == 1 and monitor._strategy == {4: 1, 8: 2}
    monitor._on_management(command(1000))
    monitor._on_management(command(5))       # a jump back: reset, the command still heard
    assert monitor._time_guard.jumps == 1 and monitor._strategy == {4: 1, 8: 2}
    assert monitor._command.tau_max[3] == 50.0
    monitor._on_management(command(6, managed=False))
    assert monitor._strategy == {}


def test_backward_time_jump_resets_to_idle_and_carries_on(graph, robot, spin):
    monitor, driver, executor, pubs, received, _ = graph
    push = np.zeros(8)
    push[[7, 3]] = [9.0, 6.0]
    for k in range(1, 401):       # 0.4 s, a push from 0.3 s: a collision on record
        _publish_tick(pubs, robot, k, push if k >= 300 else np.zeros(8))
        assert spin(executor, lambda: len(received) >= k)
    assert received[-1].phase.label != 'idle'
    for k in range(1, 51):        # the replay loops: the stamps restart at 1 ms, no push
        _publish_tick(pubs, robot, k, np.zeros(8), pose_first=k % 2 == 0)
        assert spin(executor, lambda: len(received) >= 400 + k)
    after = received[400:]
    assert [r.stamp_ns for r in after] == [k * MS for k in range(1, 51)]
    assert all(r.phase.label == 'idle' and r.cable == 0 for r in after)
    assert monitor._time_guard.jumps == 1 and monitor._pairer.dropped == 0
    assert monitor.collision_state().phase.label == 'idle'


def test_restarted_monitor_rebuilds_the_managed_cable_from_the_arbiter(tmp_path, ros_context,
                                                                       robot, spin):
    from cdpr_msgs_py import managed_cables
    from cdpr_msgs_py.managed_cables import ManagedCable
    context = ros_context
    arbiter = rclpy.create_node('arbiter_stand_in', context=context)
    latched = arbiter.create_publisher(DiagnosticArray, names.MANAGED_CABLES, qos.STATE)
    latched.publish(managed_cables.to_msg(0, [ManagedCable(8, 1, 'managing', 'minor', 0.5)]))
    events_file = tmp_path / 'events.jsonl'
    monitor = MonitorNode(context=context, parameter_overrides=[
        Parameter('events_file', value=str(events_file)), Parameter('restore_wait_s', value=30.0)])
    executor = SingleThreadedExecutor(context=context)
    for node in (monitor, arbiter):
        executor.add_node(node)
    received = []
    arbiter.create_subscription(Float64MultiArray, names.COLLISION_RESIDUALS,
                                lambda msg: received.append(Residuals.from_msg(msg)), qos.STREAM)
    pubs = _input_publishers(arbiter)
    try:
        assert spin(executor, lambda: all(p.get_subscription_count() for p in pubs.values())
                    and arbiter.count_publishers(names.COLLISION_RESIDUALS))
        push = np.zeros(8)
        push[7] = 9.0       # the managed cable's contact goes on: no new detection
        for k in range(1000, 3000):     # until 30 ticks are processed
            if len(received) >= 30:
                break
            _publish_tick(pubs, robot, k, push)
            # a tick paired before the latched sample arrived is dropped, not processed idle
            assert spin(executor, lambda: len(received) + monitor.restore_dropped >= k - 999)
    finally:
        executor.shutdown()
        monitor.destroy_node()
        arbiter.destroy_node()
    assert len(received) == 30
    assert {(r.phase.label, r.cable) for r in received} == {('managing', 8)}
    assert not events_file.exists() or events_file.read_text() == ''
