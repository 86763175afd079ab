"""``cdpr bench --only floor``: what rclpy + Fast DDS alone cost the cell's lockstep graph.

The cell's lockstep message pattern with no computation: the same nodes (names, namespace,
``use_sim_time`` from ``cell_graph.cell_nodes``), the same per-tick topics, message types and
QoS (``cell_graph.STREAM_ENDPOINTS``, ``cdpr_msgs_py.qos``), payloads of the same serialised
size (the project's CDR encoders, constant arrays, only the stamp patched per tick), and the
same lockstep rule (ARCHITECTURE §3):

- ``hw_bridge`` (the ticker) publishes ``winch/joint_states``, ``cables/measured``,
  ``cables/held``, ``platform/pose``, ``sim/contact`` of tick k only once
  ``winch/torque_command`` of tick k-1 arrived, and ``/clock`` every ``clock_period_ms`` of sim
  time and on the last tick;
- ``controller`` answers each joint state with ``winch/torque_command``, ``cables/desired``,
  ``platform/desired_pose``, ``platform/desired_twist`` once the management command of tick
  k - ``management_delay_ticks`` is in (ticks before the first need none);
- ``monitor`` publishes ``collision/residuals`` of a stamp once ``cables/measured``,
  ``cables/desired``, ``platform/desired_pose`` and ``cables/held`` of it are in;
- ``arbiter`` publishes ``management/command`` of a stamp once ``collision/residuals``,
  ``cables/measured`` and ``platform/desired_pose`` of it are in (``ArbiterNode._add``);
- ``recorder`` takes every topic of ``names.TOPICS`` raw with the real recorder's QoS and
  batching, counting (``count``), or the real ``recorder`` executable writes the bag
  (``bag``), or there is none (``none``).

Every other subscription of the nodes (``collision/state``, ``management/managed``, ``/clock``
through ``use_sim_time``) exists too; the event-driven
publishes (``sim/contact_point`` outside a contact, ``collision/state``, ``/diagnostics``,
``management/managed`` after its first latch) are not made: a few per second. Like
``cdpr sim``, the bench process watches the graph (``GraphWatcher``), takes ``/clock`` while
the run lasts and waits for the ticker's latched ``~/finished`` (after the answer to the last
tick).

Variants: one process per node, and the nodes grouped as ``cdpr sim --composed`` groups them
(``composed_cell.GROUPS``: all of them in one process on one ``LeanExecutor``; the floor's
nodes still talk over DDS, in-process, where the composed cell's nodes hand their 1 kHz
streams over locally). The figures are measured by the ticker from the answer to tick 0
to the answer to the last tick (start-up, discovery and shutdown excluded), per tick:
``floor_wall_ms_per_tick``, ``floor_lockstep_realtime_factor`` (1 ms of sim time per tick /
wall ms per tick) and ``floor_composed_*``, with the counting recorder; ``floor_*no_recorder_*``
and ``floor_*bag_recorder_*`` for the other recorders. With ``with_cell`` the real cell runs
the same number of ticks (``cdpr sim`` on the nominal scenario, same window, from the
bridge's ``answered_wall_ms_per_tick``): ``cell_wall_ms_per_tick``,
``cell_composed_wall_ms_per_tick``, and ``cell_code_ms_per_tick`` /
``cell_composed_code_ms_per_tick``, what the cell's own code adds to the floor with the bag
recorder.

One role process: ``python -m cdpr_bringup.bench_floor ROLE[,ROLE...] --ticks N ...``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import struct
import sys
import tempfile
import time

from cdpr_msgs_py import names, wire
from cdpr_msgs_py.qos import qos_for
from cdpr_msgs_py.start_gate import (
    GATE_POLL_S, parse_expected_ready, parse_expected_subscribers, ReadyAnnouncer, ReadyListener,
    WriterGate
)
import numpy as np

NAMESPACE = names.DEFAULT_NAMESPACE
DEFAULT_TICKS = 20_000
TICK_NS = 1_000_000
#: the four nodes of the control loop, in ``cell_graph.cell_nodes`` / ``composed_cell`` order
LOOP_ROLES = ('hw_bridge', 'controller', 'monitor', 'arbiter')
RECORDERS = ('count', 'none', 'bag')
#: what each node pairs by stamp before it answers (monitor_node / arbiter_node StampPairer)
PAIRED = {
    'monitor': (names.CABLES_MEASURED, names.CABLES_DESIRED, names.DESIRED_POSE,
                names.CABLES_HELD),
    'arbiter': (names.COLLISION_RESIDUALS, names.CABLES_MEASURED, names.DESIRED_POSE),
}
#: publishers of STREAM_ENDPOINTS that are event-driven, not per tick (no publish in the floor)
EVENT_DRIVEN = (names.SIM_CONTACT_POINT, names.MANAGED_CABLES)
#: the nodes' subscriptions outside STREAM_ENDPOINTS (monitor_node, arbiter_node)
EXTRA_SUBSCRIPTIONS = {'arbiter': (names.COLLISION_STATE,)}
START_TIMEOUT_S = 60.0
#: wall s allowed per tick before a run counts as hung (start-up aside)
TICK_TIMEOUT_S = 0.05
#: the per-tick topics of the last ticks' answers (they need the management command, so the
#: residuals, of two ticks before): their last two may come while the cell stops
ANSWERED_AFTER_THE_END = frozenset({names.MANAGEMENT_COMMAND, names.COLLISION_RESIDUALS})
#: wall s the counting recorder waits, after the stop, for what reliable writers resend
REPAIR_WAIT_S = 6.0
_ROS_KEYS = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')
_RESIDUAL_STAMP = struct.Struct('<2d')


class StampedPayload:
    """A serialised message of fixed content whose stamp is rewritten per tick."""

    def __init__(self, template: bytes, offset: int, packer: struct.Struct):
        self._buffer = bytearray(template)
        self._offset = offset
        self._packer = packer

    def at(self, stamp_ns: int) -> bytes:
        """Return the message stamped ``stamp_ns`` [ns]."""
        self._packer.pack_into(self._buffer, self._offset, *divmod(stamp_ns, 1_000_000_000))
        return bytes(self._buffer)

    def stamp_ns(self, raw: bytes) -> int:
        """Return the stamp [ns] of a message of this layout."""
        sec, nanosec = self._packer.unpack_from(raw, self._offset)
        return int(sec) * 1_000_000_000 + int(nanosec)


def payloads() -> dict[str, StampedPayload]:
    """Return per-tick topic -> payload, constant arrays.

    Encoded with the encoders (layouts, frames, fields) the nodes use.
    """
    from cdpr_msgs_py import convert, held_readings
    from cdpr_msgs_py.residuals import ResidualsCdr

    ones8, zeros3 = np.ones(8), np.zeros(3)
    joint = {
        names.WINCH_JOINT_STATES: convert.JointStateCdr(names.WINCH_NAMES).encode(
            0, position=ones8, velocity=ones8, effort=ones8),
        names.CABLES_MEASURED: convert.JointStateCdr(names.CABLE_NAMES).encode(
            0, position=ones8, velocity=ones8, effort=ones8),
        names.CABLES_HELD: convert.JointStateCdr(names.CABLE_NAMES, held_readings.FIELDS).encode(
            0, effort=held_readings.to_flags(np.zeros(8, dtype=bool))),
        names.CABLES_DESIRED: convert.JointStateCdr(names.CABLE_NAMES).encode(
            0, position=ones8, velocity=ones8, effort=ones8),
        names.MANAGEMENT_COMMAND: convert.JointStateCdr(names.CABLE_NAMES).encode(
            0, position=ones8, velocity=ones8, effort=ones8),
        names.TORQUE_COMMAND: convert.JointStateCdr(names.WINCH_NAMES, ('effort',)).encode(
            0, effort=ones8),
        names.PLATFORM_POSE: convert.PoseStampedCdr().encode(0, zeros3, np.eye(3)),
        names.DESIRED_POSE: convert.PoseStampedCdr().encode(0, zeros3, np.eye(3)),
        names.DESIRED_TWIST: convert.TwistStampedCdr().encode(0, np.zeros(6)),
        names.SIM_CONTACT: convert.WrenchStampedCdr().encode(0, zeros3, zeros3),
    }
    built = {topic: StampedPayload(raw, wire.BODY, wire.STAMP) for topic, raw in joint.items()}
    zeros8 = np.zeros(8)
    residuals = ResidualsCdr()
    marked = residuals.encode(1234 * 1_000_000_000 + 5678, zeros8, zeros8, zeros3)
    offset = marked.index(_RESIDUAL_STAMP.pack(1234.0, 5678.0))
    built[names.COLLISION_RESIDUALS] = _ResidualsPayload(
        residuals.encode(0, zeros8, zeros8, zeros3), offset)
    return built


class _ResidualsPayload(StampedPayload):
    """Residuals carry their stamp as two doubles (sec, nanosec) in the ``stamp`` dim."""

    def __init__(self, template: bytes, offset: int):
        super().__init__(template, offset, _RESIDUAL_STAMP)

    def at(self, stamp_ns: int) -> bytes:
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        self._packer.pack_into(self._buffer, self._offset, float(sec), float(nanosec))
        return bytes(self._buffer)


# ------------------------------------------------------------------ the role nodes (rclpy)

def _make_role_node(role: str, settings: argparse.Namespace, payload: dict):
    """Make the node of one role; see the module docstring for what it does."""
    from cdpr_bringup.cell_graph import STREAM_ENDPOINTS
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    publishes, subscribes = STREAM_ENDPOINTS[role]
    subscribes = subscribes + EXTRA_SUBSCRIPTIONS.get(role, ())
    overrides = [Parameter('use_sim_time', Parameter.Type.BOOL, role in settings.sim_time)]
    node = Node(role, namespace=NAMESPACE, parameter_overrides=overrides)
    publishers = {topic: node.create_publisher(_message_class(topic), topic, qos_for(topic))
                  for topic in publishes}
    behaviour = _BEHAVIOURS[role](node, settings, payload, publishers)
    if role != 'hw_bridge':                 # the cell's start gate (cdpr_msgs_py.start_gate)
        behaviour.ready = ReadyAnnouncer(node, publishers,
                                         settings.expected_subscribers.get(role, ''))
    for topic in subscribes:
        callback = behaviour.callbacks.get(topic, _ignore)
        node.create_subscription(_message_class(topic), topic, callback, qos_for(topic),
                                 raw=True)
    return node


def _message_class(topic: str):
    return names.message_class(names.topic_spec(topic).type)


def _ignore(raw: bytes) -> None:
    """Return a subscription whose messages the floor only takes."""


class _Ticker:
    """The bridge's lockstep: tick k after the torque command of tick k-1."""

    def __init__(self, node, settings, payload, publishers):
        from cdpr_hw_bridge.bridge_node import FINISHED, FINISHED_QOS
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Bool
        from std_srvs.srv import Trigger

        self.node, self.settings, self.payload = node, settings, payload
        self.publishers = publishers
        self.streams = [(publishers[t], payload[t]) for t in (
            names.WINCH_JOINT_STATES, names.CABLES_MEASURED, names.CABLES_HELD,
            names.PLATFORM_POSE, names.SIM_CONTACT)]
        self.writer_gate = WriterGate(node, publishers, parse_expected_subscribers(
            settings.expected_subscribers.get('hw_bridge', ''), publishers))
        self.ready = ReadyListener(node)
        self.clock_publisher = node.create_publisher(Clock, names.CLOCK, qos_for(names.CLOCK))
        self.finished_publisher = node.create_publisher(Bool, FINISHED, FINISHED_QOS)
        self.clock_msg = Clock()
        self.callbacks = {names.TORQUE_COMMAND: self.on_torque}
        self.tick = -1
        self.answer_wall_ns: list[int] = []
        self.out_of_order: list[tuple[int, int]] = []
        self.gate_timer = None
        node.create_service(Trigger, '~/start', self.on_start)

    def on_start(self, request, response):
        """Start ticking once every stream and every expected node is matched.

        Every stream has its expected matched subscriptions and every expected node said its own
        have theirs (the bridge's start gate).
        """
        if self.gate_timer is None and self.tick < 0:
            self.gate_timer = self.node.create_timer(GATE_POLL_S, self.on_gate)
        response.success = True
        return response

    def on_gate(self) -> None:
        if not self.writer_gate.open() or self.ready.missing(self.settings.expected_ready):
            return
        self.node.destroy_timer(self.gate_timer)
        self.publish(0)

    def publish(self, tick: int) -> None:
        self.tick = tick
        stamp_ns = tick * TICK_NS
        if tick % self.settings.clock_period_ticks == 0 or tick == self.settings.ticks - 1:
            self.clock_msg.clock.sec, self.clock_msg.clock.nanosec = divmod(stamp_ns,
                                                                            1_000_000_000)
            self.clock_publisher.publish(self.clock_msg)
        for publisher, payload in self.streams:
            publisher.publish(payload.at(stamp_ns))

    def on_torque(self, raw: bytes) -> None:
        stamp_ns = self.payload[names.TORQUE_COMMAND].stamp_ns(raw)
        if stamp_ns != self.tick * TICK_NS:
            self.out_of_order.append((self.tick, stamp_ns))
            return
        self.answer_wall_ns.append(time.monotonic_ns())
        if self.tick + 1 < self.settings.ticks:
            self.publish(self.tick + 1)
        else:
            self.finish()

    def finish(self) -> None:
        """Write the result and say so on ``~/finished`` (as the bridge does)."""
        from std_msgs.msg import Bool

        walls = self.answer_wall_ns
        result = {'ticks': self.settings.ticks, 'answered': len(walls),
                  'out_of_order': self.out_of_order,
                  'wall_ms_per_tick': (walls[-1] - walls[0]) * 1e-6 / (len(walls) - 1)
                  if len(walls) > 1 else -1.0}
        Path(self.settings.result).write_text(json.dumps(result))
        self.finished_publisher.publish(Bool(data=True))


class _Controller:
    """Answer each joint state once the management command of k - delay is in."""

    def __init__(self, node, settings, payload, publishers):
        self.payload = payload
        self.delay_ns = settings.delay_ticks * TICK_NS
        self.outputs = [(publishers[t], payload[t]) for t in (
            names.TORQUE_COMMAND, names.CABLES_DESIRED, names.DESIRED_POSE,
            names.DESIRED_TWIST)]
        self.first_ns = None
        self.parked = None
        self.management: set[int] = set()
        self.callbacks = {names.WINCH_JOINT_STATES: self.on_joint_state,
                          names.MANAGEMENT_COMMAND: self.on_management}

    def on_joint_state(self, raw: bytes) -> None:
        self.parked = self.payload[names.WINCH_JOINT_STATES].stamp_ns(raw)
        if self.first_ns is None:
            self.first_ns = self.parked
        self.answer()

    def on_management(self, raw: bytes) -> None:
        self.management.add(self.payload[names.MANAGEMENT_COMMAND].stamp_ns(raw))
        self.answer()

    def answer(self) -> None:
        if self.parked is None:
            return
        needed = self.parked - self.delay_ns
        if needed >= self.first_ns:
            if needed not in self.management:
                return
            self.management.discard(needed)
        stamp_ns, self.parked = self.parked, None
        for publisher, payload in self.outputs:
            publisher.publish(payload.at(stamp_ns))


class _Pairer:
    """Publish one message of a stamp once every paired stream of that stamp is in."""

    def __init__(self, node, settings, payload, publishers, role: str, output: str):
        self.payload = payload
        self.need = len(PAIRED[role])
        self.output = (publishers[output], payload[output])
        self.seen: dict[int, int] = {}
        self.callbacks = {topic: self._callback(topic) for topic in PAIRED[role]}

    def _callback(self, topic: str):
        stamp_of = self.payload[topic].stamp_ns
        seen, publisher, payload = self.seen, *self.output

        def on_message(raw: bytes) -> None:
            stamp_ns = stamp_of(raw)
            count = seen.get(stamp_ns, 0) + 1
            if count < self.need:
                seen[stamp_ns] = count
                return
            seen.pop(stamp_ns, None)
            publisher.publish(payload.at(stamp_ns))
        return on_message


def _monitor(node, settings, payload, publishers):
    return _Pairer(node, settings, payload, publishers, 'monitor', names.COLLISION_RESIDUALS)


def _arbiter(node, settings, payload, publishers):
    from cdpr_msgs_py import managed_cables

    pairer = _Pairer(node, settings, payload, publishers, 'arbiter', names.MANAGEMENT_COMMAND)
    publishers[names.MANAGED_CABLES].publish(managed_cables.to_msg(0, ()))   # the first latch
    return pairer


_BEHAVIOURS = {'hw_bridge': _Ticker, 'controller': _Controller, 'monitor': _monitor,
               'arbiter': _arbiter}


def ready_file(recorded: str | Path) -> Path:
    """Return the file the counting recorder writing ``recorded`` creates once matched.

    It is created once its readers of every per-tick topic and ``/clock`` have matched their
    writer.
    """
    return Path(recorded).with_suffix('.ready')


def _counting_recorder(recorded: str):
    """Return a node with the real recorder's subscriptions, QoS and polling, counting.

    Polling every ``BATCH_S``, counting instead of writing; destroyed, it takes what is still
    queued and writes the counts per topic to the JSON file ``recorded``.

    The start gate counts matched subscriptions at the writers, but a VOLATILE reader drops
    what a writer sent before the reader itself matched that writer, so the recorder says when
    its own readers have matched (:func:`ready_file`) and the runner starts the ticker only
    then. Under CI load it still came up short (96 of 300 desired poses, 181 of 300 desired
    twists) when it stopped 0.2 s after the last message: what the transport dropped for a
    reader that polls every 5 ms comes again only with the writer's next heartbeat, so
    :func:`_run_counting_recorder` waits for those repairs.
    """
    from cdpr_bringup.recorder_node import BATCH_S, QUEUE_DEPTH, subscription_qos, take_queued
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    class CountingRecorder(Node):
        executor_poll_period_s = BATCH_S

        def __init__(self):
            super().__init__('recorder', namespace=NAMESPACE, parameter_overrides=[
                Parameter('use_sim_time', Parameter.Type.BOOL, True)])
            self.received = {spec.name: 0 for spec in names.TOPICS}
            self._counted = [self.create_subscription(
                names.message_class(spec.type), spec.name, self._callback(spec.name),
                subscription_qos(qos_for(spec.name), QUEUE_DEPTH), raw=True)
                for spec in names.TOPICS]
            ticked = set(payloads()) | {names.CLOCK}
            self._ticked = [subscription for subscription, spec in zip(self._counted, names.TOPICS)
                            if spec.name in ticked]
            self._ready_timer = self.create_timer(
                0.01, self._say_when_matched, clock=Clock(clock_type=ClockType.STEADY_TIME))

        def _say_when_matched(self) -> None:
            if all(s.get_publisher_count() > 0 for s in self._ticked):
                ready_file(recorded).touch()
                self.destroy_timer(self._ready_timer)

        def _callback(self, topic: str):
            received = self.received

            def on_message(raw: bytes) -> None:
                received[topic] += 1
            return on_message

        def total_received(self) -> int:
            """Messages received on all topics so far (recorder_node.drain)."""
            return sum(self.received.values())

        def destroy_node(self) -> None:
            take_queued(self._counted)
            Path(recorded).write_text(json.dumps(self.received))
            super().destroy_node()

    return CountingRecorder()


def _run_counting_recorder(recorded: str, ticks: int) -> int:
    """Spin like ``recorder_node.record`` until SIGINT / SIGTERM; then write the counts.

    After the signal, while the writers live, wait up to :data:`REPAIR_WAIT_S` more for every tick
    of each per-tick topic (the reliable writers resend what the reader missed).
    """
    from cdpr_bringup.recorder_node import drain
    from cdpr_msgs_py.node_runtime import make_executor
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    recorder = _counting_recorder(recorded)
    executor = make_executor()
    executor.add_node(recorder)
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.1)
        drain(executor, recorder)
        every_tick = set(payloads()) - ANSWERED_AFTER_THE_END
        deadline = time.monotonic() + REPAIR_WAIT_S
        while time.monotonic() < deadline and any(
                recorder.received[topic] < ticks for topic in every_tick):
            executor.spin_once(timeout_sec=0.05)
    finally:
        recorder.destroy_node()
        rclpy.try_shutdown()
    return 0


def _recorder_node(settings: argparse.Namespace):
    """Return the recorder composed with the loop roles.

    The real one writing ``--record``, else the counting one.
    """
    if not settings.record:
        return _counting_recorder(settings.recorded)
    from cdpr_bringup.recorder_node import RecorderNode
    from rclpy.parameter import Parameter

    return RecorderNode(settings.record, namespace=NAMESPACE, parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, True)])


def main(argv: list[str] | None = None) -> int:
    """One process of the floor: the roles given (comma-separated) on one LeanExecutor."""
    parser = argparse.ArgumentParser(prog='bench_floor', description=__doc__.split('\n\n')[0])
    parser.add_argument('roles', help=f'comma-separated: {", ".join(LOOP_ROLES)} or recorder')
    parser.add_argument('--ticks', type=int, default=DEFAULT_TICKS)
    parser.add_argument('--delay-ticks', type=int, default=2,
                        help='management_delay_ticks of the controller')
    parser.add_argument('--clock-period-ticks', type=int, default=10,
                        help='clock_period_ms of the bridge, in ticks')
    parser.add_argument('--expected-subscribers', default='{}', type=json.loads,
                        help="the start gate: JSON {role: 'topic=count ...'} "
                             '(cdpr_msgs_py.start_gate)')
    parser.add_argument('--expected-ready', default='',
                        help="the bridge's start gate: the roles whose writers must be matched")
    parser.add_argument('--sim-time', default='', help='comma-separated roles on sim time')
    parser.add_argument('--result', default='', help='JSON file of the ticker')
    parser.add_argument('--recorded', default='',
                        help='JSON file of the counting recorder (messages per topic)')
    parser.add_argument('--record', default='',
                        help='composed recorder role: the real recorder writes this bag')
    settings = parser.parse_args(argv)
    roles = settings.roles.split(',')
    unknown = set(roles) - set(LOOP_ROLES) - {'recorder'}
    if unknown:
        parser.error(f'roles: unknown {sorted(unknown)}')
    if settings.ticks < 2:
        parser.error(f'--ticks: expected >= 2, got {settings.ticks}')
    settings.sim_time = set(filter(None, settings.sim_time.split(',')))
    settings.expected_ready = parse_expected_ready(settings.expected_ready)
    if roles == ['recorder']:
        return _run_counting_recorder(settings.recorded, settings.ticks)
    from cdpr_msgs_py.node_runtime import run_node

    payload = payloads()
    return run_node(lambda: [_make_role_node(role, settings, payload) if role != 'recorder'
                             else _recorder_node(settings) for role in roles],
                    ['bench_floor'])


# ------------------------------------------------------------------ the bench (runner)

def run(ticks: int = DEFAULT_TICKS, composed: bool = True, recorders=RECORDERS,
        with_cell: bool = True) -> dict:
    """Return the figures of the module docstring (``floor_ticks`` = ticks per run).

    Raises RuntimeError (naming the run and the last log lines) when a run fails.
    """
    figures: dict[str, float] = {'floor_ticks': ticks}
    variants = [('', False)] + ([('composed_', True)] if composed else [])
    with tempfile.TemporaryDirectory(prefix='cdpr_bench_floor_') as tmp:
        for prefix, is_composed in variants:
            for recorder in recorders:
                label = {'count': '', 'none': 'no_recorder_', 'bag': 'bag_recorder_'}[recorder]
                result = run_floor(ticks, is_composed, recorder, Path(tmp) / f'{prefix}{label}')
                ms = result['wall_ms_per_tick']
                figures[f'floor_{prefix}{label}wall_ms_per_tick'] = ms
                figures[f'floor_{prefix}{label}lockstep_realtime_factor'] = 1.0 / ms
            if with_cell:
                ms = cell_ms_per_tick(ticks, is_composed, Path(tmp))
                figures[f'cell_{prefix}wall_ms_per_tick'] = ms
                floor = figures.get(f'floor_{prefix}bag_recorder_wall_ms_per_tick')
                if floor is not None:
                    figures[f'cell_{prefix}code_ms_per_tick'] = ms - floor
    return figures


def run_floor(ticks: int, composed: bool, recorder: str, out: Path) -> dict:
    """Run one floor run; return the ticker's result plus ``recorded``.

    The result: ``ticks``, ``answered``, ``out_of_order``, ``wall_ms_per_tick``; ``recorded``: per
    topic, the counting recorder only.
    """
    from cdpr_bringup.graph_watch import GraphTimeout, GraphWatcher
    from cdpr_bringup.processes import NodeDiedError, ProcessGroup, resolve_executable
    from cdpr_hw_bridge.bridge_node import FINISHED_QOS
    from cdpr_msgs_py.isolation import isolate_ros_environment
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Bool
    from std_srvs.srv import Trigger

    if recorder not in RECORDERS:
        raise ValueError(f'recorder: expected one of {RECORDERS}, got {recorder!r}')
    out.mkdir(parents=True, exist_ok=True)
    specs = [spec for spec in _cell_specs(out) if recorder != 'none'
             or spec.executable != 'recorder']
    settings = _role_arguments(ticks, specs, out)
    env = dict(os.environ)
    isolate_ros_environment(env)
    saved = {key: os.environ.get(key) for key in _ROS_KEYS}
    os.environ.update({key: env[key] for key in _ROS_KEYS})     # read by the watcher's init
    command = [sys.executable, '-m', 'cdpr_bringup.bench_floor']
    recording = ['--recorded', str(out / 'recorded.json')] if recorder == 'count' else [
        '--record', str(out / 'bag')] if recorder == 'bag' else []
    if composed:    # grouped as the composed cell (composed_cell.GROUPS)
        from cdpr_bringup.composed_cell import GROUPS
        processes = []
        for group, members in GROUPS.items():
            roles = [role for role in members if role in LOOP_ROLES
                     or (role == 'recorder' and recording)]
            processes.append((group, [*command, ','.join(roles), *settings,
                                      *(recording if 'recorder' in roles else [])]))
    else:
        processes = [(role, [*command, role, *settings]) for role in LOOP_ROLES]
        if recorder == 'count':
            processes.append(('recorder', [*command, 'recorder', '--ticks', str(ticks),
                                           *recording]))
        elif recorder == 'bag':
            processes.append(('recorder', [resolve_executable('cdpr_bringup', 'recorder'),
                                           '--output', str(out / 'bag'), '--ros-args', '-r',
                                           f'__ns:=/{NAMESPACE}', '-p', 'use_sim_time:=true']))
    ready_file(out / 'recorded.json').unlink(missing_ok=True)
    group = ProcessGroup(out / 'logs', env)
    try:
        for name, argv in processes:
            group.start(name, argv)
        with GraphWatcher('cdpr_floor_runner') as watcher:
            watcher.wait_for_nodes([f'/{NAMESPACE}/{s.name}' for s in specs], START_TIMEOUT_S,
                                   group.check_alive)
            watcher.wait_for_streams(specs, START_TIMEOUT_S, group.check_alive)
            watcher.collect(names.CLOCK, Clock, qos_profile_sensor_data)
            finished = watcher.collect(f'/{NAMESPACE}/hw_bridge/finished', Bool, FINISHED_QOS)
            if recorder == 'count':
                matched = ready_file(out / 'recorded.json')
                watcher.wait_until(matched.exists, START_TIMEOUT_S,
                                   "the counting recorder's readers matched", group.check_alive)
            watcher.call(Trigger, f'/{NAMESPACE}/hw_bridge/start', Trigger.Request(),
                         START_TIMEOUT_S, group.check_alive)
            watcher.wait_until(lambda: any(m.data for m in finished),
                               START_TIMEOUT_S + TICK_TIMEOUT_S * ticks,
                               'the answer to the last tick', group.check_alive)
    except (NodeDiedError, GraphTimeout) as error:
        tails = '\n'.join(f'--- {c.name}\n{c.tail(10)}' for c in group.children.values())
        raise RuntimeError(f'floor run {out.name}: {error}\n{tails}') from None
    finally:
        # the recorder (composed: in 'cell') first: it drains while its publishers live
        codes = group.stop(first=('recorder', 'cell'))
        for key in _ROS_KEYS:
            if saved.get(key) is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = saved[key]
    bad = {name: code for name, code in codes.items() if code not in (0, -signal.SIGINT)}
    if bad:
        raise RuntimeError(f'floor run {out.name}: processes exited uncleanly: {bad}')
    result = json.loads((out / 'ticker.json').read_text())
    if result['answered'] != ticks or result['out_of_order']:
        raise RuntimeError(f"floor run {out.name}: {result['answered']} of {ticks} ticks "
                           f"answered, out of order (tick, stamp ns): {result['out_of_order']}")
    if recorder == 'count':
        result['recorded'] = json.loads((out / 'recorded.json').read_text())
    return result


def _cell_specs(out: Path):
    """Return the cell's NodeSpecs (names, sim time, recorder) of a lockstep run.

    On the nominal scenario with the shipped robot and mock hardware.
    """
    from cdpr_bringup.cell_graph import cell_nodes
    from cdpr_msgs_py.paths import resolve_named, share_dir

    return cell_nodes(resolve_named('scenario', 'nominal'), resolve_named('robot', 'craft'),
                      share_dir('cdpr_hw_bridge') / 'config' / 'mock_hardware.yaml', out)


def _role_arguments(ticks: int, specs, out: Path) -> list[str]:
    """Arguments of every role process: the lockstep parameters the nodes run with."""
    from cdpr_bringup.cell_graph import start_gate_parameters
    from cdpr_control.controller_node import PARAMS as CONTROLLER
    from cdpr_hw_bridge.bridge_node import PARAMETERS as BRIDGE

    delay = next(s.default for s in CONTROLLER if s.name == 'management_delay_ticks')
    clock_ms = next(s.default for s in BRIDGE if s.name == 'clock_period_ms')
    bridge = next(spec for spec in specs if spec.executable == 'hw_bridge')
    sim_time = [spec.executable for spec in specs if spec.parameters.get('use_sim_time')]
    return ['--ticks', str(ticks), '--delay-ticks', str(delay),
            '--clock-period-ticks', str(max(1, round(clock_ms * 1e6 / TICK_NS))),
            '--expected-subscribers', json.dumps(
                {spec.executable: start_gate_parameters(spec, specs)['expected_subscribers']
                 for spec in specs}),
            '--expected-ready', start_gate_parameters(bridge, specs)['expected_ready'],
            '--sim-time', ','.join(sim_time), '--result', str(out / 'ticker.json')]


def cell_ms_per_tick(ticks: int, composed: bool, tmp: Path) -> float:
    """Return the wall ms per tick of the real cell.

    ``cdpr sim``, nominal scenario cut to ``ticks``, lockstep; from the bridge's answer to tick 0
    to its answer to the last tick.
    """
    from cdpr_bringup.bench_graph import nominal_scenario, run_cell

    scenario = nominal_scenario(ticks * TICK_NS * 1e-9, tmp)
    extra = ('--composed',) if composed else ()
    _, stats = run_cell(scenario, tmp / 'cell_run', ticks * TICK_NS * 1e-9, extra)
    return stats['answered_wall_ms_per_tick']


if __name__ == '__main__':
    sys.exit(main())
