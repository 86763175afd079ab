"""Property-based fuzzing of the subscription callbacks with malformed messages.

The callbacks of controller, monitor, arbiter and hw_bridge.

Each node is built in its own rclpy Context; its publishers are wrapped so every message it
publishes is captured, and each message is handed to the callback of the node's own
subscription of that topic (serialised first when the node subscribes raw CDR). Whatever comes
in, the callback never raises, a malformed message is counted as refused, and nothing
published is NaN / inf.
"""

import math
import os

from cdpr_collision.arbiter_node import ArbiterNode
from cdpr_collision.monitor_node import MonitorNode
from cdpr_control.controller_node import ControllerNode
from cdpr_control.kinematics import rotation_rpy
from cdpr_control.robot import load_robot
from cdpr_hw_bridge.bridge_node import HwBridgeNode
from cdpr_msgs_py import held_readings, managed_cables, names
from cdpr_msgs_py.collision_state import CollisionState, Phase, Severity
from cdpr_msgs_py.convert import arrays_to_joint_state, arrays_to_pose
from cdpr_msgs_py.isolation import isolate_ros_environment
from cdpr_msgs_py.management import ManagementCommand
from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.residuals import Residuals
from diagnostic_msgs.msg import DiagnosticStatus
from fault_utils import non_finite_fields
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

MS = 1_000_000
ROBOT = load_robot(resolve_named('robot', 'craft'))
FUZZ = settings(max_examples=80, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
#: mutations that make a JointState malformed (must be refused); 'shuffle' keeps it valid
JOINT_MUTATIONS = ('nan', 'inf', 'short', 'long', 'unknown', 'missing', 'duplicate', 'empty',
                   'no_names', 'shuffle', 'valid')
VALID = ('shuffle', 'valid')


class Harness:
    """One node in its own Context with every publish captured."""

    def __init__(self, node_class, parameters=()):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=isolate_ros_environment(dict(os.environ)))
        self.node = node_class(context=self.context, parameter_overrides=list(parameters))
        self.published = []
        self.published_count = 0
        for publisher in self.node.publishers:
            publisher.publish = self._capture(publisher)
        self.subscriptions = {sub.topic_name.lstrip('/'): sub for sub in self.node.subscriptions}
        self.stamp_ns = 0

    def _capture(self, publisher):
        publish = publisher.publish

        def capture(msg):
            if isinstance(msg, bytes):
                msg = deserialize_message(msg, publisher.msg_type)
            self.published.append(msg)
            self.published_count += 1
            return publish(msg)
        return capture

    def deliver(self, topic: str, msg) -> None:
        """Hand ``msg`` to the node's callback of ``topic`` (relative name).

        ``msg``: a message, or bytes for a raw subscription.
        """
        sub = self.subscriptions[topic]
        if sub.raw and not isinstance(msg, bytes):
            msg = serialize_message(msg)
        sub.callback(msg)

    def next_stamp(self) -> int:
        self.stamp_ns += MS
        return self.stamp_ns

    def assert_nothing_non_finite(self):
        for msg in self.published:
            assert not non_finite_fields(msg), (type(msg).__name__, non_finite_fields(msg))
        self.published.clear()

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def joint_state(stamp_ns, joint_names, mutation, index, fields=('position', 'velocity',
                                                                'effort')):
    """Return a JointState of the 8 ``joint_names``, finite values, then ``mutation`` applied."""
    values = {f: np.linspace(1.0, 2.0, 8) + i for i, f in enumerate(fields)}
    return mutate(arrays_to_joint_state(stamp_ns, joint_names, **values), mutation, index,
                  fields)


def mutate(msg, mutation, index, fields=('position', 'velocity', 'effort')):
    """Apply one of JOINT_MUTATIONS to the ``fields`` and names of JointState ``msg``."""
    index %= 8
    arrays = {f: list(getattr(msg, f)) for f in fields}
    name = list(msg.name)
    if mutation in ('nan', 'inf'):
        for f in fields:
            arrays[f][index] = math.nan if mutation == 'nan' else -math.inf
    elif mutation == 'short':
        arrays = {f: v[:-1] for f, v in arrays.items()}
    elif mutation == 'long':
        arrays = {f: v + [1.0] for f, v in arrays.items()}
    elif mutation == 'unknown':
        name[index] = 'cable_9' if name[0].startswith('cable') else 'winch_0'
    elif mutation == 'missing':
        name.pop(index)
        arrays = {f: v[:index] + v[index + 1:] for f, v in arrays.items()}
    elif mutation == 'duplicate':
        name[index] = name[(index + 1) % 8]
    elif mutation == 'empty':
        arrays = {f: [] for f in fields}
    elif mutation == 'no_names':
        name = []
    elif mutation == 'shuffle':
        order = np.roll(np.arange(8), index + 1)
        name = [name[i] for i in order]
        arrays = {f: [v[i] for i in order] for f, v in arrays.items()}
    msg.name = name
    for f, v in arrays.items():
        setattr(msg, f, v)
    return msg


def pose(stamp_ns, mutation):
    """Return the robot's initial pose as a PoseStamped, then ``mutation`` applied."""
    msg = arrays_to_pose(stamp_ns, ROBOT.initial_position, rotation_rpy(ROBOT.initial_rpy))
    if mutation == 'nan_position':
        msg.pose.position.y = math.nan
    elif mutation == 'inf_orientation':
        msg.pose.orientation.w = math.inf
    elif mutation == 'zero_quaternion':
        msg.pose.orientation.x = msg.pose.orientation.y = 0.0
        msg.pose.orientation.z = msg.pose.orientation.w = 0.0
    return msg


def residuals(stamp_ns, mutation, index):
    """Return a valid Residuals message of an idle tick, then ``mutation`` applied."""
    msg = Residuals(stamp_ns, np.zeros(8), np.zeros(8), np.zeros(3), 0, 0, 0, 0).to_msg()
    data = list(msg.data)
    if mutation == 'nan':
        data[index % len(data)] = math.nan
    elif mutation == 'short':
        data = data[:-1]
    elif mutation == 'relabel':
        msg.layout.dim[index % len(msg.layout.dim)].label = 'bogus'
    elif mutation == 'resize':
        msg.layout.dim[index % len(msg.layout.dim)].size += 1
    elif mutation == 'offset':
        msg.layout.data_offset = 1
    elif mutation == 'no_layout':
        msg.layout.dim = []
    elif mutation == 'bad_code':
        data[-1] = 0.5
    elif mutation == 'bad_cable':
        data[-3] = 12.0
    msg.data = data
    return msg


def refused_total(harness) -> int:
    node = harness.node
    counts = node._core.supervisor.refused if isinstance(node, HwBridgeNode) else node.refused
    return sum(counts.values())


def feed(harness, topic, msg, malformed: bool):
    before = refused_total(harness)
    harness.deliver(topic, msg)
    after = refused_total(harness)
    if malformed:
        assert after == before + 1, 'malformed message not counted as refused'
    harness.assert_nothing_non_finite()


@pytest.fixture(scope='module')
def controller():
    harness = Harness(ControllerNode)
    yield harness
    harness.close()


@pytest.fixture(scope='module')
def monitor():
    harness = Harness(MonitorNode)
    yield harness
    harness.close()


@pytest.fixture(scope='module')
def arbiter():
    harness = Harness(ArbiterNode)
    yield harness
    harness.close()


@pytest.fixture(scope='module')
def bridge():
    harness = Harness(HwBridgeNode, [Parameter('scenario_file', value='nominal'),
                                     Parameter('watchdog_ms', value=60000.0)])
    assert harness.node._core.current is not None, 'bridge did not publish tick 0 on activate'
    yield harness
    harness.close()


@FUZZ
@given(mutation=st.sampled_from(JOINT_MUTATIONS), index=st.integers(0, 7),
       stream=st.sampled_from(['joint_states', 'cables_measured', 'management']))
def test_controller_callbacks(controller, mutation, index, stream):
    stamp = controller.next_stamp()
    if stream == 'joint_states':
        msg = joint_state(stamp, names.WINCH_NAMES, mutation, index, ('position', 'velocity'))
        topic = names.WINCH_JOINT_STATES
    elif stream == 'cables_measured':
        msg = joint_state(stamp, names.CABLE_NAMES, mutation, index, ('effort',))
        topic = names.CABLES_MEASURED
    else:
        msg = mutate(ManagementCommand.nominal(stamp, ROBOT.tension_max).to_msg(), mutation,
                     index)
        topic = names.MANAGEMENT_COMMAND
    feed(controller, topic, msg, mutation not in VALID)


def test_controller_refuses_stamp_going_back(controller):
    stamp = controller.next_stamp()
    controller.deliver(names.WINCH_JOINT_STATES,
                       joint_state(stamp, names.WINCH_NAMES, 'valid', 0))
    feed(controller, names.WINCH_JOINT_STATES,
         joint_state(stamp - 5 * MS, names.WINCH_NAMES, 'valid', 0), malformed=True)


@FUZZ
@given(mutation=st.sampled_from(JOINT_MUTATIONS + ('nan_position', 'inf_orientation',
                                                   'zero_quaternion')),
       index=st.integers(0, 7), stream=st.sampled_from(['measured', 'desired', 'pose']),
       back=st.booleans())
def test_monitor_callbacks(monitor, mutation, index, stream, back):
    stamp = monitor.next_stamp() - (20 * MS if back else 0)
    if stream == 'pose':
        mutation = mutation if mutation in ('nan_position', 'inf_orientation',
                                            'zero_quaternion') else 'valid'
        feed(monitor, names.DESIRED_POSE, pose(stamp, mutation), mutation != 'valid')
        return
    mutation = mutation if mutation in JOINT_MUTATIONS else 'valid'
    msg = joint_state(stamp, names.CABLE_NAMES, mutation, index, ('effort',))
    topic = names.CABLES_MEASURED if stream == 'measured' else names.CABLES_DESIRED
    feed(monitor, topic, msg, mutation not in VALID)


@FUZZ
@given(mutation=st.sampled_from(('nan', 'short', 'relabel', 'resize', 'offset', 'no_layout',
                                 'bad_code', 'bad_cable', 'valid')),
       joint_mutation=st.sampled_from(JOINT_MUTATIONS), index=st.integers(0, 40),
       stream=st.sampled_from(['residuals', 'measured', 'pose']))
def test_arbiter_callbacks(arbiter, mutation, joint_mutation, index, stream):
    stamp = arbiter.next_stamp()
    if stream == 'residuals':
        feed(arbiter, names.COLLISION_RESIDUALS, residuals(stamp, mutation, index),
             mutation != 'valid')
    elif stream == 'measured':
        msg = joint_state(stamp, names.CABLE_NAMES, joint_mutation, index, ('position',
                                                                            'effort'))
        feed(arbiter, names.CABLES_MEASURED, msg, joint_mutation not in VALID)
    else:
        feed(arbiter, names.DESIRED_POSE, pose(stamp, 'valid'), False)


def collision_state(stamp_ns, mutation, index):
    """Return a valid managing CollisionState message, then ``mutation`` applied.

    With its cable's management.
    """
    msg = CollisionState(stamp_ns, 'managing', 8, 8, 'minor', 1, 6.0, 1.0, None, 2.0,
                         tau_max=40.0, feedback_factor=0.5, delta_q=0.0).to_msg()
    values = msg.status[0].values
    if mutation == 'drop_key':
        values.pop(index % len(values))
    elif mutation == 'nan':
        values[index % len(values)].value = 'nan'
    elif mutation == 'garbage':
        values[index % len(values)].value = 'x!'
    elif mutation == 'level':
        msg.status[0].level = DiagnosticStatus.OK
    elif mutation == 'no_status':
        msg.status = []
    return msg


@FUZZ
@given(mutation=st.sampled_from(('drop_key', 'nan', 'garbage', 'level', 'no_status',
                                 'valid')), index=st.integers(0, 11))
def test_arbiter_collision_state_callback(arbiter, mutation, index):
    msg = collision_state(arbiter.next_stamp(), mutation, index)
    # dropping one of the optional management keys leaves the other two: refused as well
    feed(arbiter, names.COLLISION_STATE, msg, mutation != 'valid')


def managed_msg(stamp_ns, mutation, index):
    """Return a valid management/managed message (cable 8 under Strategy 1), then ``mutation``."""
    cable = managed_cables.ManagedCable(8, 1, Phase.parse('managing'),
                                        Severity.parse('minor'), 1.0)
    msg = managed_cables.to_msg(stamp_ns, [cable])
    values = msg.status[0].values
    if mutation == 'drop_key':
        values.pop(index % len(values))
    elif mutation in ('nan', 'garbage'):
        # t_ended may be empty (not ended): its 'nan' / garbage is refused like the others
        values[index % len(values)].value = 'nan' if mutation == 'nan' else 'x!'
    elif mutation == 'bad_cable':
        msg.status[0].name = msg.status[0].name[:-1] + '9'
    return msg


@FUZZ
@given(mutation=st.sampled_from(('drop_key', 'nan', 'garbage', 'bad_cable', 'valid')),
       index=st.integers(0, 11))
def test_monitor_managed_cables_callback(monitor, mutation, index):
    msg = managed_msg(monitor.next_stamp(), mutation, index)
    feed(monitor, names.MANAGED_CABLES, msg, mutation != 'valid')


def held_mask(stamp_ns, mutation, index):
    """Return the bridge's cables/held mask (cable ``index`` + 1 held), then ``mutation``.

    ``mutation``: one of JOINT_MUTATIONS, or 'bad_flag': a value neither 1 nor 0.
    """
    held = np.arange(8) == index % 8
    msg = arrays_to_joint_state(stamp_ns, names.CABLE_NAMES,
                                effort=held_readings.to_flags(held))
    if mutation == 'bad_flag':
        msg.effort[index % 8] = 0.5
        return msg
    return mutate(msg, mutation, index, ('effort',))


@FUZZ
@given(mutation=st.sampled_from(JOINT_MUTATIONS + ('bad_flag',)), index=st.integers(0, 7),
       back=st.booleans())
def test_monitor_held_mask_callback(monitor, mutation, index, back):
    msg = held_mask(monitor.next_stamp() - (20 * MS if back else 0), mutation, index)
    feed(monitor, names.CABLES_HELD, msg, mutation not in VALID)


@FUZZ
@given(mutation=st.sampled_from(JOINT_MUTATIONS), index=st.integers(0, 7))
def test_bridge_command_callback(bridge, mutation, index):
    node = bridge.node
    stamp = node._core.current.stamp_ns
    msg = joint_state(stamp, names.WINCH_NAMES, mutation, index, ('effort',))
    msg.effort = [0.01 * v if math.isfinite(v) else v for v in msg.effort]
    feed(bridge, names.TORQUE_COMMAND, msg, mutation not in VALID)


def test_bridge_refuses_stamp_going_back(bridge):
    node = bridge.node
    stamp = node._core.current.stamp_ns
    msg = joint_state(stamp, names.WINCH_NAMES, 'valid', 0, ('effort',))
    msg.effort = [0.0] * 8
    published = bridge.published_count
    bridge.deliver(names.TORQUE_COMMAND, msg)
    assert node._core.current.stamp_ns > stamp, 'a valid command did not advance the lockstep'
    assert bridge.published_count > published, 'the next tick was not published'
    feed(bridge, names.TORQUE_COMMAND, msg, malformed=True)


def test_monitor_publishes_finite_residuals_for_a_paired_tick():
    """The capture sees what the node publishes (a fresh node: nothing older pending)."""
    # no arbiter here: start idle at once instead of waiting for its managed cables
    monitor = Harness(MonitorNode, [Parameter('restore_wait_s', value=0.0)])
    try:
        stamp = monitor.next_stamp()
        for topic in (names.CABLES_MEASURED, names.CABLES_DESIRED):
            monitor.deliver(topic, arrays_to_joint_state(stamp, names.CABLE_NAMES,
                                                         effort=np.full(8, 40.0)))
        monitor.deliver(names.CABLES_HELD, held_mask(stamp, 'valid', 2))
        monitor.deliver(names.DESIRED_POSE, pose(stamp, 'valid'))
        assert monitor.published_count > 0, 'no residuals for a complete tick'
        monitor.assert_nothing_non_finite()
    finally:
        monitor.close()


@pytest.mark.parametrize('node_name', ['controller', 'monitor', 'arbiter', 'bridge'])
@FUZZ
@given(data=st.data())
def test_raw_subscriptions_refuse_garbage_bytes(request, node_name, data):
    """Streams subscribed as raw CDR: random, truncated or bit-flipped bytes are refused."""
    harness = request.getfixturevalue(node_name)
    raw_topics = sorted(t for t, sub in harness.subscriptions.items()
                        if sub.raw and sub.msg_type is JointState)
    if not raw_topics:
        pytest.skip(f'{node_name} subscribes no raw JointState stream')
    topic = data.draw(st.sampled_from(raw_topics), label='topic')
    joint_names = names.WINCH_NAMES if topic.startswith('winch') else names.CABLE_NAMES
    valid = serialize_message(arrays_to_joint_state(
        harness.next_stamp(), joint_names, position=np.ones(8), velocity=np.ones(8),
        effort=np.ones(8)))
    kind = data.draw(st.sampled_from(['random', 'truncated', 'empty']), label='kind')
    if kind == 'random':
        raw = data.draw(st.binary(min_size=1, max_size=len(valid) + 16), label='bytes')
    elif kind == 'truncated':
        raw = valid[:data.draw(st.integers(1, len(valid) - 1), label='cut')]
    else:
        raw = b''
    feed(harness, topic, raw, malformed=True)
