"""Lockstep start gate: no tick is published before every stream of the cell is matched.

A 1 kHz stream is VOLATILE, so a sample written before its reader matched is never delivered
to it. The bridge publishes tick 0 only when (1) its own stream writers have the matched
subscriptions its ``expected_subscribers`` parameter names and (2) every node its
``expected_ready`` parameter names has said on :data:`names.LOCKSTEP_READY` that its own
writers have theirs (parameter ``expected_subscribers`` of the controller, monitor and
arbiter). The cell runner and the launch file fill both in from
``cdpr_bringup.cell_graph.STREAM_ENDPOINTS``. Without (2), on a loaded machine, the arbiter
lost the first 0.35 s of desired poses (and so answered nothing before 0.47 s) and the
recorder the first management commands: the controller's and the arbiter's writers matched
their readers after the bridge had started.

``expected_subscribers`` is ``'topic=count ...'`` (relative names); '' means no wait. A writer
is ready when it has matched that many subscriptions and every subscription its node sees on
the topic (an observer such as the runner, which subscribes to ``management/command`` before
the start, then cannot stand in for a cell node's subscription still matching).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from cdpr_msgs_py import names
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

#: steady-time period [s] at which a gate that is not open yet is checked again
GATE_POLL_S = 0.01
#: the announcements: latched per writer, so a bridge that subscribes later still hears them
READY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: the bridge's reader keeps one announcement per node of a cell
READY_READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=32,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)


def parse_expected_subscribers(text: str, topics: Iterable[str]) -> dict[str, int]:
    """Parse 'topic=count ...' into {topic: count}.

    Raise ValueError naming the parameter when malformed or when a topic is not one of ``topics``.
    """
    topics = set(topics)
    expected = {}
    for item in text.split():
        topic, sep, count = item.partition('=')
        if not sep or topic not in topics or not count.isdigit():
            raise ValueError(f'expected_subscribers: {item!r} is not <topic>=<count> with a '
                             f'topic of {sorted(topics)}')
        expected[topic] = int(count)
    return expected


def parse_expected_ready(text: str) -> frozenset[str]:
    """Parse 'name ...' (node names in the bridge's namespace) into the set.

    Raise ValueError on a name that is not a ROS node name.
    """
    ready = frozenset(text.split())
    for name in ready:
        if not name.replace('_', 'a').isalnum() or name[0].isdigit():
            raise ValueError(f'expected_ready: {name!r} is not a node name')
    return ready


class WriterGate:
    """Whether ``publishers`` of ``node`` have their expected matched subscriptions.

    ``publishers`` is {relative topic: Publisher}, ``expected`` {topic: count}.

    A topic is ready when its writer has matched at least ``count`` subscriptions and every
    subscription ``node`` sees on it in the graph: an observer that subscribed early (a test's
    watcher, ``ros2 topic echo``) cannot stand in for a cell node not matched yet, unless that
    node is not even discovered. A subscription whose QoS can never match holds the gate
    (the bridge then starts after ``subscriber_wait_s``, naming the topic).
    """

    def __init__(self, node: Node, publishers: Mapping[str, Publisher],
                 expected: Mapping[str, int]):
        self._node = node
        self._publishers = dict(publishers)
        self._expected = dict(expected)

    def _counts(self, topic: str) -> tuple[int, int]:
        """Return (matched, needed) subscriptions of ``topic``."""
        publisher = self._publishers[topic]
        discovered = self._node.count_subscribers(publisher.topic_name)
        return publisher.get_subscription_count(), max(self._expected[topic], discovered)

    def open(self) -> bool:  # noqa: A003 (public API name)
        """Return True when every expected topic has its matched subscriptions."""
        return all(matched >= needed
                   for matched, needed in map(self._counts, self._expected))

    def lacking(self) -> dict[str, str]:
        """{topic: 'matched/needed'} of the topics still short of subscriptions."""
        counts = {topic: self._counts(topic) for topic in self._expected}
        return {topic: f'{matched}/{needed}' for topic, (matched, needed) in counts.items()
                if matched < needed}


class ReadyAnnouncer:
    """A node's side of the gate: says its name on :data:`names.LOCKSTEP_READY` when ready.

    It is ready once its stream writers are matched (checked every :data:`GATE_POLL_S` of steady
    time).

    ``publishers`` {relative topic: Publisher}: the node's streams; ``expected_text`` its
    ``expected_subscribers`` parameter (parsed here: ValueError naming it when malformed).
    """

    def __init__(self, node: Node, publishers: Mapping[str, Publisher], expected_text: str):
        self._node = node
        self._gate = WriterGate(node, publishers,
                                parse_expected_subscribers(expected_text, publishers))
        self._publisher = node.create_publisher(String, names.LOCKSTEP_READY, READY_QOS)
        self.announced = False
        self._timer = None
        if not self._announce_if_open():
            self._timer = node.create_timer(GATE_POLL_S, self._on_timer,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _announce_if_open(self) -> bool:
        if not self._gate.open():
            return False
        self._publisher.publish(String(data=self._node.get_name()))
        self.announced = True
        return True

    def _on_timer(self) -> None:
        if self._announce_if_open():
            self._timer.cancel()
            self._node.destroy_timer(self._timer)
            self._timer = None


class ReadyListener:
    """The bridge's side: the node names heard on :data:`names.LOCKSTEP_READY`."""

    def __init__(self, node: Node):
        self.heard: set[str] = set()
        node.create_subscription(String, names.LOCKSTEP_READY,
                                 lambda msg: self.heard.add(msg.data), READY_READER_QOS)

    def missing(self, expected: Iterable[str]) -> list[str]:
        """Return the ``expected`` names not heard yet, sorted."""
        return sorted(set(expected) - self.heard)
