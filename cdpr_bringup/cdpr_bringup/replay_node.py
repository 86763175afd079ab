"""Replay node (``cdpr replay BAG``, node ``replay``): republish a bag with its original timing.

Every recorded topic whose type can be imported is republished under its recorded (absolute)
name from the raw CDR bytes (no decoding), paced on the wall clock so that message k goes out
``(stamp_k - stamp_0) / rate`` seconds after the start. ``/clock`` is published from the bag
time (the recorded ``/clock`` topic itself is not republished), so nodes with
``use_sim_time`` (the live monitor and arbiter) run on the recorded data. Options: rate factor,
start offset [s of bag time], loop, topic filter. On a loop the clock jumps back: a
``clock reset`` line is logged. Types that cannot be imported are skipped with one clear line
each; a wrong serialisation format is refused; an empty bag says so (exit 1). Publishers
keep 1 s of history for a lagging reliable subscriber and, before the node exits, wait for
every subscriber to acknowledge the last messages.

The pacing plan (:class:`ReplayPlan`) has no rclpy import and is tested on its own.
"""

from collections.abc import Iterator, Sequence
import copy
from dataclasses import dataclass
import signal
import sys
import time

from cdpr_bringup import bag_io
from cdpr_msgs_py import names

EXIT_OK, EXIT_ERROR, EXIT_DAMAGED = 0, 1, 3
REPLAY_HISTORY_DEPTH = 1000   # samples a slow reliable subscriber may lag (1 s at 1 kHz)
ACK_TIMEOUT_S = 5.0   # wall s to wait at the end for subscribers to acknowledge the last messages


@dataclass(frozen=True)
class ReplayItem:
    """One message to publish: wall offset from the replay start [s], bag stamp [ns], loop."""

    wall_s: float
    stamp_ns: int
    topic: str
    raw: bytes
    loop: int


class ReplayPlan:
    """Turn bag messages into a paced schedule.

    ``rate`` > 0 speeds up (2.0 = twice real time); ``start_offset_s`` skips that much bag time
    from the first message; ``loops`` repeats the bag (0 = forever).
    """

    def __init__(self, messages: Sequence[tuple[str, int, bytes]], rate: float = 1.0,
                 start_offset_s: float = 0.0, loops: int = 1) -> None:
        if not rate > 0.0:
            raise ValueError(f'rate: expected > 0, got {rate}')
        if not start_offset_s >= 0.0:
            raise ValueError(f'start_offset: expected >= 0 s, got {start_offset_s}')
        if loops < 0:
            raise ValueError(f'loop count: expected >= 0 (0 = forever), got {loops}')
        ordered = sorted(messages, key=lambda m: m[1])
        if ordered:
            first = ordered[0][1] + int(round(start_offset_s * 1e9))
            ordered = [m for m in ordered if m[1] >= first]
        if not ordered:
            raise ValueError(f'start_offset: {start_offset_s} s is past the end of the bag')
        self.messages = ordered
        self.rate, self.loops = rate, loops
        self.start_ns = ordered[0][1]
        self.span_s = (ordered[-1][1] - self.start_ns) * 1e-9

    def __iter__(self) -> Iterator[ReplayItem]:
        loop = 0
        while self.loops == 0 or loop < self.loops:
            base = loop * (self.span_s / self.rate + 1e-3)
            for topic, stamp, raw in self.messages:
                yield ReplayItem(base + (stamp - self.start_ns) * 1e-9 / self.rate, stamp,
                                 topic, raw, loop)
            loop += 1


def message_type(type_string: str):
    """Return the rclpy message class of ``type_string``, or None when it cannot be imported."""
    try:
        return names.message_class(type_string)
    except (ValueError, ImportError, AttributeError):
        return None


def load_messages(reader: bag_io.BagReader, topics: Sequence[str] | None, warn
                  ) -> tuple[list, dict[str, type], str]:
    """Raw messages to replay, the classes of their topics, and the damage note ('' if none)."""
    classes, skipped = {}, set()
    for topic, type_string in reader.info.topics.items():
        if topic == names.CLOCK or (topics and topic not in topics):
            continue
        cls = message_type(type_string)
        if cls is None:
            skipped.add(type_string)
            warn(f'skipping {topic}: type {type_string} cannot be imported here '
                 '(not a message package of this workspace)')
            continue
        classes[topic] = cls
    messages, damage = [], ''
    try:
        for topic, _, stamp, raw in reader.raw_messages(list(classes)):
            messages.append((topic, stamp, raw))
    except bag_io.BagCorruptError as err:
        damage = str(err)
    return messages, classes, damage


def replay(bag: str, rate: float, start_offset_s: float, loops: int,
           topics: Sequence[str] | None, wait_subscribers_s: float = 0.0, ros_args=None) -> int:
    """Open, plan and run the replay; returns the exit code."""
    from cdpr_msgs_py.qos import CLOCK, qos_for
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    def warn(message):
        print(f'cdpr replay: {message}', file=sys.stderr)

    try:
        reader = bag_io.open_bag(bag, warn=warn)
        messages, classes, damage = load_messages(reader, topics, warn)
        if damage:
            warn(f'{damage}; replaying what was read')
        if not messages:
            warn(f'{bag}: nothing to replay (no message on a replayable topic)')
            return EXIT_ERROR
        plan = ReplayPlan(messages, rate, start_offset_s, loops)
    except (bag_io.BagError, ValueError) as err:
        warn(str(err))
        return EXIT_ERROR

    stop = []
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, lambda *_: stop.append(True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = Node('replay')
    try:
        publishers = {}
        for topic, cls in classes.items():
            try:
                profile = copy.copy(qos_for(topic))
            except KeyError:
                profile = QoSProfile(depth=REPLAY_HISTORY_DEPTH)
            profile.depth = max(profile.depth, REPLAY_HISTORY_DEPTH)
            publishers[topic] = node.create_publisher(cls, topic, profile)
        clock_pub = node.create_publisher(Clock, names.CLOCK, CLOCK)
        log = node.get_logger()
        if not wait_for_subscribers(node, publishers.values(), wait_subscribers_s, stop):
            log.warning(f'not every topic has a subscriber after {wait_subscribers_s} s; '
                        'replaying anyway')
        log.info(f'replaying {len(plan.messages)} messages on {len(publishers)} topics from '
                 f'{bag} at {rate}x ({plan.span_s:.3f} s of bag time per loop)')
        published = run_plan(plan, publishers, clock_pub, Clock, log, stop)
        if not all_acknowledged([*publishers.values(), clock_pub], ACK_TIMEOUT_S):
            log.warning(f'not every subscriber acknowledged the last messages within '
                        f'{ACK_TIMEOUT_S} s')
        log.info(f'replay done: {published} messages published')
        return EXIT_DAMAGED if damage else EXIT_OK
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        node.destroy_node()
        rclpy.try_shutdown()


def wait_for_subscribers(node, publishers, timeout_s: float, stop) -> bool:
    """Spin until every publisher is matched (or ``timeout_s``); True when all are."""
    import rclpy
    deadline = time.monotonic() + timeout_s
    while not all(p.get_subscription_count() for p in publishers):
        if stop or time.monotonic() >= deadline:
            return timeout_s <= 0.0
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def all_acknowledged(publishers, timeout_s: float) -> bool:
    """Wait until every matched reliable subscriber acknowledged what was published.

    So the last messages are not lost when the process exits; True when all did within timeout_s.
    """
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout_s
    return all(p.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
               for p in publishers)


def run_plan(plan: ReplayPlan, publishers, clock_pub, clock_type, log, stop) -> int:
    """Publish the plan paced on the wall clock; /clock before each new bag stamp."""
    start = time.monotonic()
    clock_msg = clock_type()
    last_stamp, loop, published = None, 0, 0
    for item in plan:
        if stop:
            break
        if item.loop != loop:
            loop = item.loop
            log.info(f'clock reset: loop {loop + 1} starts, /clock jumps back from '
                     f'{last_stamp * 1e-9:.3f} s to {item.stamp_ns * 1e-9:.3f} s')
        delay = start + item.wall_s - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)  # pacing the replay, not synchronisation
        if item.stamp_ns != last_stamp:
            clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(item.stamp_ns, 1_000_000_000)
            clock_pub.publish(clock_msg)
            last_stamp = item.stamp_ns
        publishers[item.topic].publish(item.raw)
        published += 1
    return published


def register(subparsers) -> None:
    """Add the ``replay`` subcommand."""
    parser = subparsers.add_parser('replay', help='republish a bag with its original timing',
                                   description=__doc__.split('\n\n')[0])
    add_arguments(parser)
    parser.set_defaults(func=run)


def add_arguments(parser) -> None:
    """Arguments shared by ``cdpr replay`` and the ``replay`` console script."""
    parser.add_argument('bag', help='rosbag2 directory (or .mcap / .db3 file)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='speed factor (2 = twice real time; default %(default)s)')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip this many seconds of bag time (default %(default)s)')
    parser.add_argument('--loop', type=int, default=1, metavar='N',
                        help='play the bag N times, 0 = forever (default %(default)s)')
    parser.add_argument('--topics', nargs='+', default=None,
                        help='replay only these (absolute) topics')
    parser.add_argument('--wait-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds until every topic has a subscriber')


def run(args, ros_args=None) -> int:
    """Run ``cdpr replay``; returns the exit code."""
    return replay(args.bag, args.rate, args.start_offset, args.loop, args.topics,
                  args.wait_subscribers, ros_args)


def main(args=None) -> int:
    """Console script ``replay`` (ROS arguments after ``--ros-args`` are passed on)."""
    import argparse
    argv = sys.argv[1:] if args is None else list(args)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    parser = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n\n')[0])
    add_arguments(parser)
    return run(parser.parse_args(argv[:len(argv) - len(ros_args)]), ['replay', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
