"""Local links of the composed cell (composed_cell.make_nodes).

A node takes the streams of its process-mates from their publishers, through a queue its executor
drains, not over DDS.
"""

from cdpr_bringup import composed_cell
from cdpr_msgs_py.node_runtime import make_executor
import rclpy
from rclpy.lifecycle import LifecycleNode
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

TOPIC = '/cdpr/winch/torque_command'


def _linked(context, depth=1000, raw=True):
    """Link a lifecycle publisher node and a subscriber node locally on TOPIC.

    Return (publisher node, its publisher, subscriber node, what the subscriber's callback got, the
    executor spinning both).
    """
    source = LifecycleNode('source', context=context)
    publisher = source.create_lifecycle_publisher(JointState, TOPIC, QoSProfile(depth=1000))
    sink = rclpy.create_node('sink', context=context)
    got = []
    sink.create_subscription(JointState, TOPIC, got.append, QoSProfile(depth=depth), raw=raw)
    composed_cell.tap_publisher(publisher, composed_cell._local_subscription(sink, TOPIC))
    executor = make_executor(context=context)
    executor.add_node(source)
    executor.add_node(sink)
    source.trigger_configure()
    source.trigger_activate()
    return source, publisher, sink, got, executor


def test_messages_arrive_in_order_in_the_executor_not_in_publish(ros_context, spin):
    source, publisher, sink, got, executor = _linked(ros_context)
    raws = [serialize_message(JointState(effort=[float(k)] * 8)) for k in range(5)]
    for raw in raws:
        publisher.publish(raw)
    assert got == []                  # not called from inside publish
    assert sink.count_subscribers(TOPIC) == 0 and publisher.get_subscription_count() == 0
    assert spin(executor, lambda: len(got) == 5)
    assert got == raws                # raw bytes as published, in order
    publisher.publish(JointState(effort=[9.0] * 8))     # a message: serialised for a raw sink
    assert spin(executor, lambda: len(got) == 6)
    assert isinstance(got[-1], bytes)


def test_a_message_sink_gets_messages_and_a_lifecycle_publisher_delivers_only_when_active(
        ros_context, spin):
    source, publisher, sink, got, executor = _linked(ros_context, raw=False)
    publisher.publish(serialize_message(JointState(effort=[1.0] * 8)))
    assert spin(executor, lambda: len(got) == 1)
    assert list(got[0].effort) == [1.0] * 8
    source.trigger_deactivate()
    publisher.publish(JointState(effort=[2.0] * 8))       # refused while inactive
    executor.spin_once(timeout_sec=0.05)
    assert len(got) == 1


def test_the_queue_keeps_what_a_keep_last_history_would(ros_context, spin):
    source, publisher, sink, got, executor = _linked(ros_context, depth=2)
    raws = [serialize_message(JointState(effort=[float(k)] * 8)) for k in range(5)]
    for raw in raws:
        publisher.publish(raw)
    assert spin(executor, lambda: len(got) == 2)
    executor.spin_once(timeout_sec=0.05)
    assert got == raws[-2:]           # the newest two, as KEEP_LAST 2 would keep


def test_a_message_published_in_a_callback_arrives_in_the_same_spin(ros_context):
    """A message published in a callback arrives in the same spin.

    Published inside a callback of the executor, the message is handed over as soon as that
    callback has returned (LeanExecutor.call_soon), without another wait: one spin carries a whole
    chain of local hops.
    """
    source, publisher, sink, got, executor = _linked(ros_context)
    raw = serialize_message(JointState(effort=[3.0] * 8))
    published = []

    def publish_in_a_callback():
        publisher.publish(raw)
        published.append(got == [])       # not yet: after this callback returns
    source.create_guard_condition(publish_in_a_callback).trigger()
    executor.spin_once(timeout_sec=5.0)
    assert published == [True]
    assert got == [raw]
