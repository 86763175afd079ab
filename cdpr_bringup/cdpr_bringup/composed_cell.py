r"""The composed cell: the cell's nodes in one process, spun by one executor.

``cdpr sim --composed`` starts this module once instead of one process per node (see
:data:`GROUPS`): hw_bridge, controller, monitor, arbiter and the recorder. The nodes are the
same classes with the same parameters (``--params-file``) and names, in the namespace given by
the ROS arguments, spun by one :class:`~cdpr_msgs_py.node_runtime.LeanExecutor` on one thread.
Every node takes the streams its process-mates publish straight from their publishers
(:func:`tap_publisher`, ``cell_graph.local_taps``): the recorder records them, the others get
them through a local queue (:func:`_local_subscription`), drained as soon as the publishing
callback has returned (``LeanExecutor.call_soon``); no DDS delivery, no take and no wait per
message. Only the latched ``management/managed`` still reaches the monitor over DDS. The
publishers still publish on DDS for any other subscriber (``ros2 topic echo``, a rerun
bridge). The recorder writes the bag from a child process (``bag_spool``), on the other core.
One process beat two (bridge, controller and recorder; monitor and arbiter, the collision
chain in parallel on the second core) once the local hops needed no spin: every 1 kHz stream
that crosses between two processes costs its publisher tens of microseconds on a loaded
2-core machine, five of them per tick, about what the collision chain's own work costs
(cdpr_bringup/README.md). The start gate and the runner's graph check leave the local
subscriptions out (``cell_graph.cell_nodes(groups=GROUPS)``); ``--nodes`` composes any subset.
Usage::

    python -m cdpr_bringup.composed_cell --nodes hw_bridge,controller,monitor,arbiter,recorder \
        --record BAG_DIR --ros-args -r __ns:=/cdpr --params-file params.yaml
"""

from __future__ import annotations

import argparse
from collections import deque
import sys
from typing import Callable

from cdpr_bringup.cell_graph import local_taps
from cdpr_msgs_py.node_runtime import run_node
from rclpy.qos import HistoryPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.utilities import remove_ros_args

#: node name -> (package, executable) of the nodes this module can compose
NODES = {'hw_bridge': ('cdpr_hw_bridge', 'hw_bridge'),
         'controller': ('cdpr_control', 'controller'),
         'monitor': ('cdpr_collision', 'monitor'),
         'arbiter': ('cdpr_collision', 'arbiter'),
         'recorder': ('cdpr_bringup', 'recorder')}
#: the processes of ``cdpr sim --composed``: process name -> its nodes, in spin order
GROUPS = {'cell': ('hw_bridge', 'controller', 'monitor', 'arbiter', 'recorder')}


def make_nodes(nodes: tuple[str, ...], record_to: str | None = None) -> list:
    """Build the named nodes of :data:`NODES` (after ``rclpy.init``) in the order given.

    Each takes its :func:`~cdpr_bringup.cell_graph.local_taps` straight from the publishers of its
    process-mates; the recorder writes the bag directory ``record_to``.
    """
    problem = _problem(nodes, record_to)
    if problem:
        raise ValueError(problem)
    built = []
    for name in nodes:
        if name == 'hw_bridge':
            from cdpr_hw_bridge.bridge_node import HwBridgeNode
            built.append(HwBridgeNode())
        elif name == 'controller':
            from cdpr_control.controller_node import ControllerNode
            built.append(ControllerNode())
        elif name == 'monitor':
            from cdpr_collision.monitor_node import MonitorNode
            built.append(MonitorNode())
        elif name == 'arbiter':
            from cdpr_collision.arbiter_node import ArbiterNode
            built.append(ArbiterNode())
        else:
            from cdpr_bringup.recorder_node import RecorderNode
            built.append(RecorderNode(record_to, tapped=local_taps(name, nodes)))
    publishers = {}     # absolute topic -> [(node, publisher)]
    for node in built:
        for publisher in node.publishers:
            publishers.setdefault(publisher.topic_name, []).append((node, publisher))
    for name, node in zip(nodes, built):
        for topic in local_taps(name, nodes):
            absolute = node.resolve_topic_name(topic)
            mates = [p for owner, p in publishers.get(absolute, ()) if owner is not node]
            if not mates:
                raise ValueError(f'{name}: no publisher in this process for {topic}')
            deliver = node.tap(topic) if name == 'recorder' else \
                _local_subscription(node, absolute)
            for publisher in mates:
                tap_publisher(publisher, deliver)
    return built


def _local_subscription(node, topic: str) -> Callable[[object], None]:
    """Replace ``node``'s DDS subscription of ``topic`` (absolute) by a local queue.

    Return the function a publisher in this process hands its messages to.

    The queue keeps what the subscription's history would (KEEP_LAST depth: the newest ones).
    Its drain hands every queued message to the subscription's callback in order, serialised
    or deserialised as it expects, in the executor's thread, after the publishing callback has
    returned, as with DDS; but no DDS reader, delivery and take per message (tens of
    microseconds each). A message published in a callback of the executor is drained as soon
    as that callback has returned (``LeanExecutor.call_soon``: no spin per hop), any other
    through a guard condition that wakes the executor.
    """
    subscription = next(s for s in node.subscriptions if s.topic_name == topic)
    callback, raw, msg_type = subscription.callback, subscription.raw, subscription.msg_type
    profile = subscription.qos_profile
    depth = profile.depth if profile.history == HistoryPolicy.KEEP_LAST else None
    queue = deque(maxlen=depth)
    node.destroy_subscription(subscription)

    scheduled = False       # the drain is due with call_soon

    def drain() -> None:
        nonlocal scheduled
        scheduled = False
        while queue:
            message = queue.popleft()
            if raw and not isinstance(message, bytes):
                message = serialize_message(message)
            elif not raw and isinstance(message, bytes):
                message = deserialize_message(message, msg_type)
            callback(message)
    guard = node.create_guard_condition(drain)

    def deliver(message) -> None:
        nonlocal scheduled
        queue.append(message)
        if scheduled:
            return
        call_soon = getattr(node.executor, 'call_soon', None)
        scheduled = call_soon is not None and call_soon(drain)
        if not scheduled:
            guard.trigger()
    return deliver


def tap_publisher(publisher, deliver: Callable[[object], None]) -> None:
    """Wrap ``publisher.publish`` so ``deliver(msg)`` follows every message it published.

    A lifecycle publisher: only while it is active, as it publishes.
    """
    publish = publisher.publish
    lifecycle = hasattr(publisher, 'is_activated')

    def publish_and_deliver(msg) -> None:
        publish(msg)
        if not lifecycle or publisher.is_activated:
            deliver(msg)
    publisher.publish = publish_and_deliver


def main(args: list[str] | None = None) -> int:
    """Spin the named nodes until SIGINT / SIGTERM; return the exit code."""
    argv = sys.argv if args is None else ['composed_cell', *args]
    parser = argparse.ArgumentParser(prog='composed_cell', description=__doc__.split('\n\n')[0])
    parser.add_argument('--nodes', default='hw_bridge,controller,monitor,arbiter',
                        help='comma-separated nodes to compose (default: %(default)s)')
    parser.add_argument('--record', metavar='BAG_DIR', default=None,
                        help="the recorder's bag directory (MCAP), with recorder in --nodes")
    own = parser.parse_args(remove_ros_args(argv)[1:])
    nodes = tuple(filter(None, own.nodes.split(',')))
    problem = _problem(nodes, own.record)
    if problem:
        parser.error(problem)
    return run_node(lambda: make_nodes(nodes, own.record), argv)


def _problem(nodes: tuple[str, ...], record_to: str | None) -> str:
    """Return what is wrong with a composition ('' when nothing)."""
    unknown = [name for name in nodes if name not in NODES]
    if unknown or not nodes:
        return f'--nodes: unknown {unknown or "none given"}, expected some of {sorted(NODES)}'
    if 'recorder' in nodes and record_to is None:
        return '--nodes: the recorder needs --record BAG_DIR'
    return ''


if __name__ == '__main__':
    sys.exit(main())
