"""Node tests of the controller over real rclpy (own Context and domain)."""

import math

from cdpr_control.controller_node import ControllerNode
from cdpr_control.kinematics import cable_lengths_and_wrench
from cdpr_msgs_py import names, qos
from cdpr_msgs_py.convert import arrays_to_joint_state, ns_to_stamp, stamp_to_ns
from cdpr_msgs_py.management import ManagementCommand
from cdpr_msgs_py.node_runtime import make_executor
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

MS = 1_000_000


@pytest.fixture
def graph(ros_context, request, spin):
    overrides = getattr(request, 'param', [])
    controller = ControllerNode(context=ros_context, parameter_overrides=overrides)
    driver = rclpy.create_node('driver', context=ros_context)
    executor = make_executor(context=ros_context)   # what run_node spins
    executor.add_node(controller)
    executor.add_node(driver)
    received = {'torque': [], 'desired': [], 'diagnostics': []}
    driver.create_subscription(JointState, names.TORQUE_COMMAND,
                               lambda msg: received['torque'].append(msg), qos.STREAM)
    driver.create_subscription(JointState, names.CABLES_DESIRED,
                               lambda msg: received['desired'].append(msg), qos.STREAM)
    driver.create_subscription(DiagnosticArray, names.DIAGNOSTICS,
                               lambda msg: received['diagnostics'].append(msg), qos.DIAGNOSTICS)
    pubs = {'joints': driver.create_publisher(JointState, names.WINCH_JOINT_STATES, qos.STREAM),
            'mgmt': driver.create_publisher(JointState, names.MANAGEMENT_COMMAND, qos.COMMAND)}
    assert spin(executor, lambda: all(p.get_subscription_count() for p in pubs.values())
                and driver.count_publishers(names.TORQUE_COMMAND))
    yield controller, driver, executor, pubs, received, spin
    executor.shutdown()
    controller.destroy_node()
    driver.destroy_node()


def _joints(stamp_ns, q=None, names_=names.WINCH_NAMES):
    msg = arrays_to_joint_state(stamp_ns, names.WINCH_NAMES, position=np.zeros(8),
                                velocity=np.zeros(8))
    if q is not None:
        msg.position = [float(x) for x in q]    # may be non-finite: bypass the converter
    msg.name = list(names_)
    return msg


def test_torque_answers_each_joint_state_with_its_stamp(graph):
    controller, driver, executor, pubs, received, spin_until = graph
    for k in range(5):
        pubs['joints'].publish(_joints(k * MS))
        assert spin_until(executor, lambda: len(received['torque']) > k)
    assert spin_until(executor, lambda: len(received['desired']) == 5)
    assert [stamp_to_ns(m.header.stamp) for m in received['torque']] == [k * MS for k in range(5)]
    assert [stamp_to_ns(m.header.stamp) for m in received['desired']] == [
        k * MS for k in range(5)]
    torque = received['torque'][-1]
    assert list(torque.name) == list(names.WINCH_NAMES)
    assert len(torque.effort) == 8 and all(math.isfinite(x) for x in torque.effort)
    assert all(1.0 <= x <= 100.0 for x in received['desired'][-1].effort)


def test_bad_joint_states_are_counted_not_computed(graph):
    controller, driver, executor, pubs, received, spin_until = graph
    pubs['joints'].publish(_joints(5 * MS))
    assert spin_until(executor, lambda: len(received['torque']) == 1)
    bad = [
        _joints(6 * MS, q=np.r_[np.zeros(7), np.nan]),
        _joints(7 * MS, names_=names.CABLE_NAMES),
        _joints(4 * MS),                                    # out of order
        _joints(5 * MS),                                    # repeated stamp
    ]
    short = _joints(8 * MS)
    short.velocity = short.velocity[:7]
    bad.append(short)
    for msg in bad:
        pubs['joints'].publish(msg)
    assert spin_until(executor, lambda: controller.refused['joint_states'] == len(bad))
    pubs['joints'].publish(_joints(9 * MS))
    assert spin_until(executor, lambda: len(received['torque']) == 2)
    assert stamp_to_ns(received['torque'][1].header.stamp) == 9 * MS
    assert controller.counters['ticks'] == 2


@pytest.mark.parametrize('graph', [[Parameter('management_timeout_ms', value=10000.0)]],
                         indirect=True)
def test_waits_for_the_management_command_two_ticks_back(graph):
    controller, driver, executor, pubs, received, spin_until = graph
    tau_max = np.full(8, 100.0)
    for k in range(2):                              # no arbiter yet: no waiting
        pubs['joints'].publish(_joints(k * MS))
        assert spin_until(executor, lambda: len(received['torque']) > k)
    pubs['mgmt'].publish(ManagementCommand(0, np.zeros(8), np.ones(8), tau_max).to_msg())
    assert spin_until(executor, lambda: controller._pairing.arbiter_heard)
    pubs['joints'].publish(_joints(2 * MS))         # needs the command of t = 0: present
    assert spin_until(executor, lambda: len(received['torque']) == 3)
    pubs['joints'].publish(_joints(3 * MS))         # needs t = 1 ms: parked
    assert spin_until(executor, lambda: controller._parked is not None)
    assert not spin_until(executor, lambda: len(received['torque']) > 3, timeout_s=0.3)
    pubs['mgmt'].publish(ManagementCommand(MS, np.zeros(8), np.ones(8), tau_max).to_msg())
    assert spin_until(executor, lambda: len(received['torque']) == 4)
    assert stamp_to_ns(received['torque'][3].header.stamp) == 3 * MS
    assert controller.counters['management_misses'] == 0


@pytest.mark.parametrize('graph', [[Parameter('wait_for_management', value=False),
                                    Parameter('latest_only', value=True)]], indirect=True)
def test_real_time_answers_at_once_with_the_latest_management_command(graph):
    controller, driver, executor, pubs, received, spin_until = graph
    tau_max = np.full(8, 100.0)
    pubs['mgmt'].publish(ManagementCommand(0, np.zeros(8), np.ones(8), tau_max).to_msg())
    assert spin_until(executor, lambda: controller._pairing.arbiter_heard)
    for k in range(4):                  # t = 3 ms needs the command of t = 1 ms: never sent
        pubs['joints'].publish(_joints(k * MS))
        assert spin_until(executor, lambda: len(received['torque']) > k)
    assert controller._parked is None
    assert stamp_to_ns(received['torque'][3].header.stamp) == 3 * MS
    assert controller.counters['management_held'] == 1    # t = 3 ms held the one of t = 0
    assert controller.counters['management_misses'] == 0


@pytest.mark.parametrize('graph', [[Parameter('input_timeout_ms', value=20.0),
                                    Parameter('safe_hold_after_ms', value=100.0)]],
                         indirect=True)
def test_lost_joint_states_call_safe_hold_and_report_error(graph):
    controller, driver, executor, pubs, received, spin_until = graph
    calls = []

    def on_safe_hold(request, response):
        calls.append(request)
        response.success = True
        return response

    driver.create_service(Trigger, 'hw_bridge/safe_hold', on_safe_hold)
    assert spin_until(executor, controller._safe_hold.service_is_ready)
    pubs['joints'].publish(_joints(0))
    assert spin_until(executor, lambda: len(received['torque']) == 1)
    assert spin_until(executor, lambda: calls, timeout_s=5.0)
    status = controller.diagnostic_status()
    assert status.level == DiagnosticStatus.ERROR
    assert spin_until(executor, lambda: any(
        s.level == DiagnosticStatus.ERROR for m in received['diagnostics'] for s in m.status),
        timeout_s=3.0)
    assert len(calls) == 1


def test_gain_parameters_are_validated_and_applied(graph):
    controller = graph[0]
    refused = controller.set_parameters([Parameter('gains.kp', value=-1.0)])[0]
    assert not refused.successful
    nan = controller.set_parameters([Parameter('gains.kd', value=float('nan'))])[0]
    assert not nan.successful and 'gains.kd' in nan.reason
    accepted = controller.set_parameters([Parameter('gains.kp', value=900.0)])[0]
    assert accepted.successful
    assert controller._core.gains.kp == 900.0
    negative_rate = controller.set_parameters([Parameter('gains.kr', value=-5.0)])[0]
    assert not negative_rate.successful
    assert controller.set_parameters([Parameter('gains.kr', value=0.0)])[0].successful
    assert controller._core.gains.kr == 0.0
    read_only = controller.set_parameters([Parameter('trajectory', value='other')])[0]
    assert not read_only.successful


def test_bad_management_commands_are_counted_not_applied(graph):
    controller, driver, executor, pubs, received, spin_until = graph
    tau_max = controller._robot.tension_max
    good = ManagementCommand(0, np.zeros(8), np.ones(8), tau_max).to_msg()
    nan_shift = ManagementCommand(0, np.zeros(8), np.ones(8), tau_max).to_msg()
    nan_shift.position = [math.nan] + [0.0] * 7
    factor = ManagementCommand(0, np.zeros(8), np.ones(8), tau_max).to_msg()
    factor.velocity = [2.0] + [1.0] * 7
    reordered = ManagementCommand(MS, np.zeros(8), np.ones(8), tau_max).to_msg()
    reordered.name = list(reversed(reordered.name))
    for msg in (nan_shift, factor, good, reordered):
        pubs['mgmt'].publish(msg)
    assert spin_until(executor, lambda: controller._pairing.arbiter_heard)
    assert spin_until(executor, lambda: controller.refused['management'] == 2)


def test_backward_time_jump_restarts_the_trajectory_and_the_pairing(graph):
    controller, driver, executor, pubs, received, spin_until = graph
    tau_max = np.full(8, 100.0)
    for k in range(300):                      # 0.3 s with an arbiter answering every tick
        pubs['mgmt'].publish(ManagementCommand(k * MS, np.zeros(8), np.ones(8),
                                               tau_max).to_msg())
        pubs['joints'].publish(_joints(k * MS))
        assert spin_until(executor, lambda: len(received['torque']) > k)
    for k in range(3):                        # the bag loops: stamps restart at 0
        pubs['joints'].publish(_joints(k * MS))   # first d ticks: nominal, no waiting
        assert spin_until(executor, lambda: len(received['torque']) > 300 + k)
    assert [stamp_to_ns(m.header.stamp) for m in received['torque'][300:]] == [0, MS, 2 * MS]
    assert controller._time_guard.jumps == 1
    assert controller.refused['joint_states'] == 0
    # the desired tensions restart from the trajectory's start, as on the first loop
    np.testing.assert_allclose(received['desired'][300].effort, received['desired'][0].effort)


@pytest.mark.parametrize('graph', [[Parameter('use_sim_time', value=True)]], indirect=True)
def test_runs_on_sim_time_from_the_first_stamp(graph):
    # a bridge whose clock starts at 1000 s: the trajectory starts at the first stamp, the
    # node clock (diagnostics) follows /clock, not the wall clock
    controller, driver, executor, pubs, received, spin_until = graph
    start = 1000_000 * MS
    clock = driver.create_publisher(Clock, names.CLOCK, qos.CLOCK)
    assert spin_until(executor, lambda: clock.get_subscription_count())
    clock.publish(Clock(clock=ns_to_stamp(start)))
    assert spin_until(executor, lambda: controller.get_clock().now().nanoseconds == start)
    stamps = [start, start + 1500 * MS]            # trajectory times 0 and 1.5 s
    for k, stamp in enumerate(stamps):
        pubs['joints'].publish(_joints(stamp))
        assert spin_until(executor, lambda: len(received['desired']) > k)
    assert [stamp_to_ns(m.header.stamp) for m in received['desired']] == stamps
    later = controller._core.trajectory.sample(1.5)    # the path is moving there
    np.testing.assert_allclose(received['desired'][1].position, cable_lengths_and_wrench(
        controller._core.robot, later.position, later.rotation)[0])
    assert spin_until(executor, lambda: received['diagnostics'])
    assert stamp_to_ns(received['diagnostics'][-1].header.stamp) == start
