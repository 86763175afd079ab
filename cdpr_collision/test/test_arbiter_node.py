import json

from cdpr_collision.arbiter_node import ArbiterNode
from cdpr_control.kinematics import rotation_rpy
from cdpr_msgs_py import names, qos
from cdpr_msgs_py.collision_state import Phase, Severity
from cdpr_msgs_py.convert import arrays_to_joint_state, arrays_to_pose
from cdpr_msgs_py.management import ManagementCommand, ManagementCommandCdr
from cdpr_msgs_py.residuals import Residuals
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

MS = 1_000_000


@pytest.fixture
def graph(tmp_path, ros_context, spin):
    events_file = tmp_path / 'events.jsonl'
    arbiter = ArbiterNode(context=ros_context, parameter_overrides=[
        Parameter('events_file', value=str(events_file)),
        Parameter('management_time_s', value=0.02), Parameter('recovery_time_s', value=0.02),
        Parameter('escalation_excess_n', value=1000.0)])
    driver = rclpy.create_node('driver', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(arbiter)
    executor.add_node(driver)
    commands = []
    driver.create_subscription(JointState, names.MANAGEMENT_COMMAND,
                               lambda msg: commands.append(ManagementCommand.from_msg(msg)),
                               qos.COMMAND)
    pubs = {'residuals': driver.create_publisher(Float64MultiArray, names.COLLISION_RESIDUALS,
                                                 qos.STREAM),
            'measured': driver.create_publisher(JointState, names.CABLES_MEASURED, qos.STREAM),
            'pose': driver.create_publisher(PoseStamped, names.DESIRED_POSE, qos.STREAM)}
    assert spin(executor, lambda: all(p.get_subscription_count() for p in pubs.values())
                and driver.count_publishers(names.MANAGEMENT_COMMAND))
    yield arbiter, driver, executor, pubs, commands, events_file
    executor.shutdown()
    arbiter.destroy_node()
    driver.destroy_node()


def _tick(pubs, robot, k, phase=Phase.IDLE, cable=0, severity=Severity.NONE):
    """One tick; a managed cable reads 15 N above its desired tension (a hand on it)."""
    stamp = k * MS
    dtau = np.zeros(8)
    if phase == Phase.MANAGING:
        dtau[cable - 1] = 15.0
    pubs['pose'].publish(arrays_to_pose(stamp, robot.initial_position,
                                        rotation_rpy(robot.initial_rpy)))
    pubs['residuals'].publish(Residuals(stamp, dtau, np.zeros(8), np.zeros(3),
                                        int(phase), cable, int(severity)).to_msg())
    pubs['measured'].publish(arrays_to_joint_state(stamp, names.CABLE_NAMES,
                                                   position=np.full(8, 3.2),
                                                   effort=np.full(8, 20.0)))


def _call(executor, spin, client, request):
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(request)
    assert spin(executor, future.done)
    return future.result()


def test_one_command_per_tick_ramps_and_recovers(graph, robot, spin):
    arbiter, driver, executor, pubs, commands, events_file = graph
    schedule = ([(Phase.IDLE, 0, Severity.NONE)] * 5 + [(Phase.MANAGING, 8, Severity.SEVERE)] * 40
                + [(Phase.ENDED, 8, Severity.SEVERE)] + [(Phase.RECOVERING, 8, Severity.SEVERE)]
                * 40)
    for k, verdict in enumerate(schedule, start=1):     # lockstep: wait for each answer
        _tick(pubs, robot, k, *verdict)
        assert spin(executor, lambda: len(commands) >= k)
    assert arbiter._pairer.dropped == 0
    assert [c.stamp_ns for c in commands] == [k * MS for k in range(1, len(schedule) + 1)]
    assert commands[2].is_nominal(robot.tension_max)
    managed = commands[40]
    assert managed.tau_max[7] == pytest.approx(1.0) and managed.delta_q[7] < 0.0
    assert managed.feedback_factor[7] == 1.0
    assert commands[-1].is_nominal(robot.tension_max)
    kinds = [json.loads(line)['event'] for line in events_file.read_text().splitlines()]
    assert kinds == ['management_started', 'recovered']


def test_disable_and_reset_services(graph, robot, spin):
    arbiter, driver, executor, pubs, commands, _ = graph
    enable = driver.create_client(SetBool, '/arbiter/enable')
    reset = driver.create_client(Trigger, '/arbiter/reset')
    for k in range(1, 11):
        _tick(pubs, robot, k, Phase.MANAGING, 8, Severity.MINOR)
        assert spin(executor, lambda: len(commands) >= k)
    assert not commands[-1].is_nominal(robot.tension_max)
    assert _call(executor, spin, enable, SetBool.Request(data=False)).success
    _tick(pubs, robot, 11, Phase.MANAGING, 8, Severity.MINOR)
    assert spin(executor, lambda: len(commands) >= 11)
    assert commands[-1].is_nominal(robot.tension_max)
    assert _call(executor, spin, enable, SetBool.Request(data=True)).success
    for k in range(12, 16):     # managed afresh: the ceiling from v_col (20 - 15 N) down
        _tick(pubs, robot, k, Phase.MANAGING, 8, Severity.MINOR)
        assert spin(executor, lambda: len(commands) >= k)
    assert commands[11].tau_max[7] == pytest.approx(5.0)
    assert commands[-1].tau_max[7] < 5.0
    assert _call(executor, spin, reset, Trigger.Request()).success
    assert arbiter._core.managed == {}


def test_bad_residuals_are_refused(graph, spin):
    arbiter, driver, executor, pubs, commands, _ = graph
    msg = Residuals(MS, np.zeros(8), np.zeros(8), np.zeros(3)).to_msg()
    msg.data = msg.data[:-1]
    pubs['residuals'].publish(msg)
    assert spin(executor, lambda: arbiter.refused['residuals'] == 1)
    assert commands == []


def test_commands_are_encoded_as_the_codec_does_idle_or_not(graph, robot):
    """The idle fast path (the stamp rewritten in the last bytes) against a fresh codec."""
    arbiter = graph[0]
    idle = Residuals(0, np.zeros(8), np.zeros(8), np.zeros(3))
    managing = Residuals(0, np.zeros(8), np.zeros(8), np.zeros(3), int(Phase.MANAGING), 8,
                         int(Severity.SEVERE))
    pose = robot.initial_position, rotation_rpy(robot.initial_rpy)
    tension, length = np.full(8, 40.0), np.full(8, 2.0)
    seen = []
    for k, verdict in enumerate([idle] * 3 + [managing] * 3 + [idle] * 2, start=1):
        if k == 7:
            arbiter._core.reset()               # nominal again after managed commands
        command, _ = arbiter._core.step(k * 1e-3, verdict, tension, length, *pose,
                                        stamp_ns=k * MS + 999)
        seen.append(arbiter._command_cdr.encode(command))
        assert seen[-1] == ManagementCommandCdr().encode(command)
    assert len(set(seen)) == len(seen)          # every stamp its own bytes


def test_mode_changes_at_run_time(graph):
    arbiter = graph[0]
    assert arbiter.set_parameters([Parameter('mode', value='off')])[0].successful
    assert arbiter._core.params.mode == 'off'
    assert not arbiter.set_parameters([Parameter('mode', value='panic')])[0].successful
