"""Recorder node (``cdpr record``, node ``recorder``): every cell topic into one rosbag2 bag.

Subscribes each topic of ``cdpr_msgs_py.names.TOPICS`` (relative names, resolved in the
node's namespace) with ``raw=True``: the serialised CDR bytes go straight into the bag through
``bag_io.BagWriter``, nothing is deserialised on the 1 kHz path. Bag stamps are the receive
time from the node clock [ns] (``use_sim_time`` honoured), read at most once per millisecond
of wall time (messages taken together share a reading). Subscriptions are RELIABLE with a
deep KEEP_LAST queue (``queue_depth``) so a short stall loses nothing; the latched collision
state is subscribed TRANSIENT_LOCAL. On SIGINT / SIGTERM the node drains what is still queued,
closes the bag cleanly and writes ``recording_summary.json`` (per topic: type, received,
written) into the bag directory; the same counts are logged. With ``writer_process`` (the
default) the storage work runs in a child process (``cdpr_bringup.bag_spool``): this node only
takes the messages and hands their bytes on in batches. If that process dies, the node logs
the error once, goes on counting what it receives, and the summary says what was lost.
Composed with the cell nodes (``cdpr_bringup.composed_cell --record``) the node does the same
when it is destroyed: it takes what its subscriptions still hold and closes the bag. There it
takes the streams the bridge and the controller publish from their publishers (``tapped``,
:meth:`RecorderNode.tap`, ``cell_graph.local_taps``) instead of subscribing: the same
bytes, without DDS delivering and the recorder taking a dozen messages per tick in the cell's
1 kHz thread.
"""

import argparse
from collections.abc import Callable, Iterable
from datetime import datetime, timezone
import json
import math
import os
from pathlib import Path
import signal
import sys
import time

from cdpr_bringup import bag_io
from cdpr_bringup.bag_spool import SpooledBagWriter
from cdpr_msgs_py import names
from cdpr_msgs_py.node_runtime import declare_parameters, make_executor, ParameterSpec
from cdpr_msgs_py.qos import qos_for
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions

SUMMARY_FILE = 'recording_summary.json'
QUEUE_DEPTH = 1000
DRAIN_QUIET_S = 0.2
#: period [s] at which the executor drains the recorder's subscriptions: the 1 kHz streams
#: queue meanwhile (writer history 1000, reader ``queue_depth``), so the recorder wakes ~200
#: times a second instead of ~13 000 (it competes with the lockstep chain for the cores), and
#: composed with the cell its 16 subscriptions stay out of the cell's 1 kHz wait set
BATCH_S = 0.005
#: wall time [ns] a reading of the node clock serves as the receive time of later messages
STAMP_REFRESH_NS = 1_000_000
DRAIN_LIMIT_S = 3.0
PARAMS = (
    ParameterSpec('queue_depth', QUEUE_DEPTH, 'KEEP_LAST depth of every subscription (at least '
                  "the stream's own)", 'messages', min=1, read_only=True),
    ParameterSpec('writer_process', True, 'write the bag from a child process '
                  "(cdpr_bringup.bag_spool); false = from the node's own thread",
                  read_only=True),
)


def default_output() -> str:
    """``recordings/cdpr_<UTC date-time>`` in the working directory."""
    return f"recordings/cdpr_{datetime.now(timezone.utc).strftime('%Y%m%d_%H%M%S')}"


def bag_qos(profile: QoSProfile) -> bag_io.Qos:
    """Return the offered QoS of a cell stream, as written in the bag metadata."""
    return bag_io.make_qos(
        reliable=profile.reliability == ReliabilityPolicy.RELIABLE,
        transient_local=profile.durability == DurabilityPolicy.TRANSIENT_LOCAL,
        depth=profile.depth, keep_all=profile.history == HistoryPolicy.KEEP_ALL)


def subscription_qos(profile: QoSProfile, depth: int) -> QoSProfile:
    """Reader QoS compatible with ``profile`` but with a deeper queue (latched stays latched)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(depth, profile.depth),
                      reliability=profile.reliability, durability=profile.durability)


class RecorderNode(Node):
    """Record the cell topics; ``counts()`` gives received / written per topic."""

    #: a LeanExecutor drains the subscriptions every BATCH_S instead of waiting on them
    executor_poll_period_s = BATCH_S

    def __init__(self, output: str, storage: str = 'mcap', tapped: Iterable[str] = (),
                 **kwargs) -> None:
        """Record into the new bag directory ``output``.

        ``tapped``: relative names of topics published in this process that :meth:`tap` feeds
        instead of a subscription.
        """
        super().__init__('recorder', **kwargs)
        self.tapped = tuple(tapped)
        unknown = set(self.tapped) - {spec.name for spec in names.TOPICS}
        if unknown:
            raise ValueError(f'tapped: not cell topics: {sorted(unknown)}')
        values = declare_parameters(self, PARAMS)
        depth = values['queue_depth']
        writer_class = SpooledBagWriter if values['writer_process'] else bag_io.BagWriter
        self.writer = writer_class(output, storage=storage,
                                   custom_data={'recorder': 'cdpr_bringup.recorder_node'})
        self.writer.open()
        self._summary: dict | None = None
        self._writer_error: str | None = None
        self.received: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self._raw_subscriptions = []
        self._clock = self.get_clock()
        self._clock_read_at_ns = -STAMP_REFRESH_NS
        self._receive_stamp_ns = 0
        for spec in names.TOPICS:
            full = self.resolve_topic_name(spec.name)
            profile = qos_for(spec.name)
            self.writer.add_topic(full, spec.type, bag_qos(profile))
            self.received[full] = 0
            self.types[full] = spec.type
            if spec.name in self.tapped:
                continue
            self._raw_subscriptions.append(self.create_subscription(
                names.message_class(spec.type), spec.name, self._make_callback(full),
                subscription_qos(profile, depth), raw=True))
        self.get_logger().info(f'recording {len(self.received)} topics into {output} '
                               f'({storage})')

    def tap(self, topic: str) -> Callable[[object], None]:
        """Return the function that records what a publisher in this process publishes.

        On ``topic`` (relative, one of ``tapped``): raw CDR bytes as they are, a message
        serialised. It stamps like a subscription's receive time.
        """
        if topic not in self.tapped:
            raise ValueError(f'{topic}: not a tapped topic of the recorder {self.tapped}')
        on_message = self._make_callback(self.resolve_topic_name(topic))

        def record(message) -> None:
            on_message(message if isinstance(message, bytes) else serialize_message(message))
        return record

    def _make_callback(self, topic: str):
        write, received, receive_time_ns = self.writer.write, self.received, self._receive_time_ns

        def on_message(raw: bytes) -> None:
            received[topic] += 1
            if self._writer_error is None:
                try:
                    write(topic, receive_time_ns(), raw)
                except bag_io.BagError as error:
                    self._writer_failed(error)
        return on_message

    def _writer_failed(self, error: bag_io.BagError) -> None:
        """Log a writer failure once; later messages are counted, not written."""
        self._writer_error = str(error)
        self.get_logger().error(f'bag writer failed, recording stops: {error}')

    def _receive_time_ns(self) -> int:
        """Return the node clock [ns], read at most STAMP_REFRESH_NS of wall time ago.

        The messages taken in one drain share a reading (rclpy's ``Clock.now`` costs microseconds,
        and the recorder takes about a dozen messages per 1 ms tick; in sim time the node clock
        only moves with /clock anyway).
        """
        wall = time.monotonic_ns()
        if wall - self._clock_read_at_ns >= STAMP_REFRESH_NS:
            self._clock_read_at_ns = wall
            self._receive_stamp_ns = self._clock.now().nanoseconds
        return self._receive_stamp_ns

    def total_received(self) -> int:
        """Messages received on all topics so far."""
        return sum(self.received.values())

    def counts(self) -> dict[str, dict]:
        """Per topic: type, received, written."""
        return {topic: {'type': self.types[topic], 'received': self.received[topic],
                        'written': self.writer.counts[topic]} for topic in self.received}

    def take_queued(self) -> None:
        """Write what the subscriptions still hold (see :func:`take_queued`)."""
        take_queued(self._raw_subscriptions)

    def destroy_node(self) -> None:
        """Take what is still queued, destroy the node, then close the bag.

        The bag is closed if :meth:`finish` has not. The summary is logged once the node's /rosout
        publisher is gone: composed, a signal has shut the context down by now, and rcl would
        complain of every line it could not publish there.
        """
        if self._summary is not None:
            super().destroy_node()
            return
        try:
            self.take_queued()
        finally:
            super().destroy_node()
            self.finish()

    def finish(self) -> dict:
        """Close the bag, write and log the summary; return it.

        Once: later calls return the same summary.
        """
        if self._summary is not None:
            return self._summary
        try:
            self.writer.close()
        except bag_io.BagError as error:
            if self._writer_error is None:
                self._writer_failed(error)
        summary = {'bag': str(self.writer.path), 'storage': self.writer.storage,
                   'topics': self.counts(),
                   'lost': sum(c['received'] - c['written'] for c in self.counts().values())}
        if self._writer_error is not None:
            summary['error'] = self._writer_error
        tmp = self.writer.path / f'.{SUMMARY_FILE}.tmp'
        tmp.write_text(json.dumps(summary, indent=2) + '\n')
        os.replace(tmp, self.writer.path / SUMMARY_FILE)
        for topic, count in summary['topics'].items():
            if count['received']:
                self.get_logger().info(f"{topic}: received {count['received']}, "
                                       f"written {count['written']}")
        self.get_logger().info(f'bag closed: {self.writer.path} '
                               f'({sum(self.writer.counts.values())} messages)')
        self._summary = summary
        return summary


def take_queued(subscriptions) -> None:
    """Run the callback of every message the (raw) ``subscriptions`` still hold.

    Without an executor; this works after the context was shut down too, so a recorder composed
    with the cell loses nothing when it is destroyed.
    """
    for subscription in subscriptions:
        while (taken := subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)) is not None:
            subscription.callback(taken[0])


def drain(executor, node: RecorderNode) -> None:
    """Take what is still queued: spin until no message arrived for ``DRAIN_QUIET_S``."""
    deadline = time.monotonic() + DRAIN_LIMIT_S
    quiet_since, seen = time.monotonic(), node.total_received()
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET_S:
        executor.spin_once(timeout_sec=0.02)
        if node.total_received() != seen:
            quiet_since, seen = time.monotonic(), node.total_received()


def record(output: str, storage: str, namespace: str, duration_s: float | None,
           ros_args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT / SIGTERM (or ``duration_s`` of wall time); exit code."""
    stop = []
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, lambda *_: stop.append(True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = RecorderNode(output, storage, namespace=namespace)
        executor = make_executor()
        executor.add_node(node)
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop and (end is None or time.monotonic() < end):
            executor.spin_once(timeout_sec=0.1)
        drain(executor, node)
        summary = node.finish()
        return 0 if summary['lost'] == 0 else 1
    except (bag_io.BagError, ValueError, ParameterException) as err:
        print(f'cdpr record: {err}', file=sys.stderr)
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def register(subparsers) -> None:
    """Add the ``record`` subcommand."""
    parser = subparsers.add_parser('record', help='record every cell topic into a bag',
                                   description=__doc__.split('\n\n')[0])
    add_arguments(parser)
    parser.set_defaults(func=run)


def _positive_seconds(text: str) -> float:
    """Parse a finite number of seconds > 0 (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected seconds, got {text!r}') from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f'expected seconds > 0, got {text}')
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by ``cdpr record`` and the ``recorder`` console script."""
    parser.add_argument('--output', '-o', default=None,
                        help='bag directory to create (default: recordings/cdpr_<date-time>)')
    parser.add_argument('--storage', choices=sorted(bag_io.STORAGES), default='mcap')
    parser.add_argument('--namespace', default=names.DEFAULT_NAMESPACE,
                        help='namespace of the cell (default: %(default)s)')
    parser.add_argument('--duration', type=_positive_seconds, default=None,
                        help='stop after this many seconds of wall time (default: until '
                             'SIGINT / SIGTERM)')


def run(args) -> int:
    """Run ``cdpr record``; returns the exit code."""
    output = args.output or default_output()
    if Path(output).exists():
        print(f'cdpr record: {output} exists already, not overwriting', file=sys.stderr)
        return 1
    return record(output, args.storage, args.namespace, args.duration)


def main(args=None) -> int:
    """Console script ``recorder`` (ROS arguments after ``--ros-args`` are passed on)."""
    argv = sys.argv[1:] if args is None else list(args)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    own = argv[:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(prog='recorder', description=__doc__.split('\n\n')[0])
    add_arguments(parser)
    parsed = parser.parse_args(own)
    output = parsed.output or default_output()
    return record(output, parsed.storage, parsed.namespace, parsed.duration,
                  ['recorder', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
