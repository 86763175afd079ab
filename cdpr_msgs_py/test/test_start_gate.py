"""The lockstep start gate: parameter parsing, a node's announcement, the bridge's listener."""

from cdpr_msgs_py import qos
from cdpr_msgs_py.node_runtime import make_executor
from cdpr_msgs_py.start_gate import (
    parse_expected_ready, parse_expected_subscribers, ReadyAnnouncer, ReadyListener, WriterGate
)
import pytest
from rclpy.node import Node
from std_msgs.msg import Int32


def test_expected_subscribers_are_parsed_and_bad_items_named():
    assert parse_expected_subscribers('a/b=2 c=0', ('a/b', 'c')) == {'a/b': 2, 'c': 0}
    assert parse_expected_subscribers('', ('a',)) == {}
    for text in ('a/b', 'a/b=x', 'd=1', 'a/b=-1'):
        with pytest.raises(ValueError, match=r"^expected_subscribers: '.*' is not <topic>="):
            parse_expected_subscribers(text, ('a/b', 'c'))


def test_expected_ready_names_are_node_names():
    assert parse_expected_ready(' controller  monitor ') == {'controller', 'monitor'}
    assert parse_expected_ready('') == frozenset()
    for text in ('2nd', 'a/b', 'mon-itor'):
        with pytest.raises(ValueError, match='^expected_ready: '):
            parse_expected_ready(text)


def test_a_node_announces_once_its_writers_are_matched(context, spin_until):
    executor = make_executor(context=context)
    writer = Node('gated_writer', context=context)
    bridge_side = Node('gate_listener', context=context)
    for node in (writer, bridge_side):
        executor.add_node(node)
    listener = ReadyListener(bridge_side)
    publisher = writer.create_publisher(Int32, 'stream', qos.STREAM)
    gate = WriterGate(writer, {'stream': publisher}, {'stream': 1})
    with pytest.raises(ValueError, match='^expected_subscribers: '):
        ReadyAnnouncer(writer, {'stream': publisher}, 'other=1')
    announcer = ReadyAnnouncer(writer, {'stream': publisher}, 'stream=1')
    for _ in range(30):
        executor.spin_once(timeout_sec=0.01)
    assert not announcer.announced and listener.missing(['gated_writer']) == ['gated_writer']
    assert gate.lacking() == {'stream': '0/1'}
    bridge_side.create_subscription(Int32, 'stream', lambda msg: None, qos.STREAM)
    spin_until(executor, lambda: not listener.missing(['gated_writer']), 'the announcement')
    assert announcer.announced and gate.open() and gate.lacking() == {}
    executor.shutdown()


def test_a_late_listener_still_hears_an_earlier_announcement(context, spin_until):
    executor = make_executor(context=context)
    writer = Node('early_writer', context=context)
    executor.add_node(writer)
    announcer = ReadyAnnouncer(writer, {}, '')
    assert announcer.announced                  # nothing to wait for
    late = Node('late_listener', context=context)
    executor.add_node(late)
    listener = ReadyListener(late)
    spin_until(executor, lambda: 'early_writer' in listener.heard, 'the latched announcement')
    executor.shutdown()


def test_every_discovered_subscription_must_be_matched(context, spin_until):
    """Every discovered subscription must be matched.

    An early observer cannot stand in for a reader that has not matched: here a reader whose QoS
    never matches holds the gate although the count is met.
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    executor = make_executor(context=context)
    writer = Node('gate_writer', context=context)
    readers = Node('gate_readers', context=context)
    for node in (writer, readers):
        executor.add_node(node)
    publisher = writer.create_publisher(Int32, 'stream', qos.STREAM)
    gate = WriterGate(writer, {'stream': publisher}, {'stream': 1})
    readers.create_subscription(Int32, 'stream', lambda msg: None, qos.STREAM)
    spin_until(executor, gate.open, 'the compatible reader matched')
    never = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)   # a volatile writer: never
    readers.create_subscription(Int32, 'stream', lambda msg: None, never)
    spin_until(executor, lambda: writer.count_subscribers('/stream') == 2, 'discovery')
    assert not gate.open() and gate.lacking() == {'stream': '1/2'}
    executor.shutdown()
