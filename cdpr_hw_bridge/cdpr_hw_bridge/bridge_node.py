"""hw_bridge: lifecycle node between the cell and the (mock) hardware.

A thin adapter around :class:`~cdpr_hw_bridge.bridge_core.BridgeCore`, which schedules the
ticks. configure: load robot / hardware / scenario, build the backend (``sim`` or ``udp``) and
the core; activate: arm publishers, start the core, its start gate and the tick timer;
deactivate / cleanup / shutdown: release. With ``autostart`` (default) the node configures and
activates itself. The node turns the core's measurements into messages (ground truth with the
sim backend or ``udp_ground_truth``), commands into arrays, the core's status into
/diagnostics. The 1 kHz streams go out as serialised CDR (``convert.JointStateCdr`` and
friends: no message object per tick); ``cables/held`` goes out with every ``cables/measured``,
same stamp (``cdpr_msgs_py.held_readings``).
Topics, services, parameters and time modes: see the package README.
"""

from __future__ import annotations

import math

from cdpr_control.robot import load_robot
from cdpr_hw_bridge.backends import build_simulator, SimBackend
from cdpr_hw_bridge.bridge_core import BridgeCore, Gate
from cdpr_hw_bridge.udp_backend import UdpBackend
from cdpr_hw_bridge.watchdog import HoldingLaw
from cdpr_msgs_py import convert, held_readings, names, qos
from cdpr_msgs_py.node_runtime import (
    declare_parameters, EXPECTED_SUBSCRIBERS, ParameterSpec, run_node
)
from cdpr_msgs_py.paths import config_file, resolve_named
from cdpr_msgs_py.start_gate import (
    GATE_POLL_S, parse_expected_ready, parse_expected_subscribers, ReadyListener, WriterGate
)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from lifecycle_msgs.srv import ChangeState
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

WORLD = 'world'
FINISHED = '~/finished'
FINISHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
_ZERO3 = np.zeros(3)
#: the core's timeouts: a change of these parameters applies at once
_LIVE = {'lockstep_timeout_ms': 'lockstep_timeout_ms', 'udp_resend_ms': 'resend_ms'}

PARAMETERS = (
    ParameterSpec('autostart', True, 'configure and activate at start (no lifecycle manager)',
                  read_only=True),
    ParameterSpec('backend', 'sim', 'sim (in-process CraftSimulator) | udp (real-time target)',
                  choices=('sim', 'udp')),
    ParameterSpec('time_mode', 'lockstep', 'lockstep (tick on the answering command) | '
                  'realtime (1 kHz wall clock, zero-order hold)',
                  choices=('lockstep', 'realtime')),
    ParameterSpec('robot_file', '', 'robot YAML, empty = cdpr_bringup/config/craft.yaml'),
    ParameterSpec('hardware_file', '', 'mock-hardware YAML (sim backend), empty = '
                  'cdpr_hw_bridge/config/mock_hardware.yaml'),
    ParameterSpec('scenario_file', 'nominal', 'scenario name or YAML path (sim backend)'),
    ParameterSpec('seed', -1, 'simulation seed, -1 = the scenario seed', min=-1,
                  max=2 ** 31 - 1),
    ParameterSpec('duration', 0.0, 'run length in sim time, 0 = the scenario duration (sim) '
                  'or unlimited (udp)', unit='s', min=0.0, max=1e6),
    ParameterSpec('lockstep_timeout_ms', 1000.0, 'wall time to wait for the command answering '
                  'a tick before a deadline miss (zero-order hold)', unit='ms', min=0.5,
                  max=60000.0),
    ParameterSpec('clock_period_ms', 10.0, '/clock is published on the ticks whose stamp is a '
                  'multiple of this (and on the last tick); nodes compute on header stamps',
                  unit='ms', min=1.0, max=1000.0, read_only=True),
    ParameterSpec('watchdog_ms', 10.0, 'no valid command for this long (in 1 ms ticks) -> '
                  'safe hold', unit='ms', min=1.0, max=60000.0),
    ParameterSpec('hold_kp', 50.0, 'holding-law stiffness', unit='N m/rad', min=0.0, max=1e4),
    ParameterSpec('hold_kd', 1.0, 'holding-law damping', unit='N m s/rad', min=0.0, max=1e3),
    ParameterSpec('udp_resend_ms', 20.0, 'lockstep, udp backend: resend the torque when the '
                  'target has not answered for this long (a datagram was lost)', unit='ms',
                  min=0.5, max=60000.0),
    ParameterSpec('udp_ground_truth', False, 'udp backend: also publish platform/pose and '
                  'sim/contact from the target (true for mock_rt_target)'),
    ParameterSpec('udp_poll_ms', 0.5, 'udp backend: period of the fixed-rate poll of received '
                  'measurements', unit='ms', min=0.05, max=10.0),
    ParameterSpec('udp_target_host', '127.0.0.1', 'real-time target address (udp backend)'),
    ParameterSpec('udp_target_port', 25001, 'real-time target UDP port', min=1, max=65535),
    ParameterSpec('drop_measured_ratio', 0.0, 'test fault injection (sim backend): share of '
                  'cables/measured publications (with their cables/held) dropped at random (the '
                  'other streams, so the lockstep loop, go on)', min=0.0, max=0.9,
                  read_only=True),
    ParameterSpec('drop_seed', 0, 'seed of the cables/measured drops', min=0, max=2 ** 31 - 1,
                  read_only=True),
    EXPECTED_SUBSCRIBERS,
    ParameterSpec('expected_ready', '', 'start gate: names of the nodes (in this namespace) '
                  'whose own stream writers must be matched first: each says so on '
                  "lockstep/ready (cdpr_msgs_py.start_gate; '' = none; the cell runner fills "
                  'it in)', read_only=True),
    ParameterSpec('subscriber_wait_s', 30.0, 'longest wait of that start gate (then WARN and '
                  'start)', 's', 0.0, 600.0, read_only=True),
    ParameterSpec('udp_local_port', 0, 'UDP port the bridge binds, 0 = any free one', min=0,
                  max=65535),
    ParameterSpec('stats_file', '', 'JSON file receiving the loop figures (fresh-command ratio, '
                  'loop latency, tick lateness) on finish and shutdown; empty = none',
                  read_only=True),
)


class HwBridgeNode(LifecycleNode):
    """The hardware bridge; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('hw_bridge', **kwargs)
        self._core: BridgeCore | None = None
        self.params = declare_parameters(self, PARAMETERS, on_change=self._on_parameter)
        # the timers' clock; its time is CLOCK_MONOTONIC, the core's wall time
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        stream = qos.STREAM
        self._pub_clock = self.create_lifecycle_publisher(ClockMsg, names.CLOCK, qos.CLOCK)
        self._pub_joints = self.create_lifecycle_publisher(
            JointState, names.WINCH_JOINT_STATES, stream)
        self._pub_cables = self.create_lifecycle_publisher(
            JointState, names.CABLES_MEASURED, stream)
        self._pub_held = self.create_lifecycle_publisher(JointState, names.CABLES_HELD, stream)
        self._pub_pose = self.create_lifecycle_publisher(PoseStamped, names.PLATFORM_POSE, stream)
        self._pub_contact = self.create_lifecycle_publisher(
            WrenchStamped, names.SIM_CONTACT, stream)
        self._pub_contact_point = self.create_lifecycle_publisher(
            PointStamped, names.SIM_CONTACT_POINT, stream)
        self._stream_publishers = {
            names.WINCH_JOINT_STATES: self._pub_joints, names.CABLES_MEASURED: self._pub_cables,
            names.CABLES_HELD: self._pub_held, names.PLATFORM_POSE: self._pub_pose,
            names.SIM_CONTACT: self._pub_contact, names.SIM_CONTACT_POINT: self._pub_contact_point}
        self._pub_diag = self.create_lifecycle_publisher(
            DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self._pub_finished = self.create_publisher(Bool, FINISHED, FINISHED_QOS)
        self.create_subscription(
            JointState, names.TORQUE_COMMAND, self._on_command,
            qos.stream_reader(self.params['time_mode'] == 'realtime'), raw=True)
        self.create_service(Trigger, '~/safe_hold', self._on_safe_hold)
        self.create_service(Trigger, '~/resume', self._on_resume)
        _refuse_impossible_transitions(self)
        self._ready = ReadyListener(self)
        self._clock_msg = ClockMsg()
        self._pose_cdr = convert.PoseStampedCdr(WORLD)
        self._contact_cdr = convert.WrenchStampedCdr(WORLD)
        self._point_cdr = convert.PointStampedCdr(WORLD)
        self._joints_cdr = convert.JointStateCdr(names.WINCH_NAMES)
        self._cables_cdr = convert.JointStateCdr(names.CABLE_NAMES)
        self._held_cdr = convert.JointStateCdr(names.CABLE_NAMES, held_readings.FIELDS)
        self._command_cdr = convert.JointStateCdr(names.WINCH_NAMES, ('effort',))
        self._timers = []
        self._gate_timer = None
        if self.params['autostart']:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()

    def _on_parameter(self, name: str, value) -> None:
        """Take an accepted change; it applies at the next configure (timeouts at once)."""
        self.params[name] = value
        if self._core is not None and name in _LIVE:
            setattr(self._core, _LIVE[name], value)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load the configuration, build the backend and the core."""
        p = self.params
        try:
            robot_file = p['robot_file'] or str(config_file('cdpr_bringup', 'craft.yaml'))
            robot = load_robot(robot_file)
            duration = p['duration']
            if p['backend'] == 'sim':
                simulator, scenario = build_simulator(
                    robot_file, p['hardware_file'],
                    str(resolve_named('scenario', p['scenario_file'])),
                    p['seed'])
                backend = SimBackend(simulator, p['drop_measured_ratio'], p['drop_seed'])
                duration = duration or scenario.duration
            else:
                backend = UdpBackend(p['udp_target_host'], p['udp_target_port'],
                                     local_port=p['udp_local_port'])
            holding = HoldingLaw(robot.drum_radius, robot.torque_limit, p['hold_kp'],
                                 p['hold_kd'])
        except Exception as error:  # noqa: BLE001 - reported, and the transition fails
            self.get_logger().error(f'configure failed: {type(error).__name__}: {error}')
            return TransitionCallbackReturn.FAILURE
        try:
            self._writer_gate = WriterGate(self, self._stream_publishers,
                                           parse_expected_subscribers(
                                               p['expected_subscribers'],
                                               self._stream_publishers))
            self._expected_ready = parse_expected_ready(p['expected_ready'])
        except ValueError as error:
            self.get_logger().error(f'configure failed: {error}')
            return TransitionCallbackReturn.FAILURE
        self._publish_truth = backend.simulated or p['udp_ground_truth']
        self._negative_drum_radius = -robot.drum_radius    # cable rate = -r_d q_dot [m/s]
        self._core = BridgeCore(
            backend, holding, self, lockstep=p['time_mode'] == 'lockstep',
            watchdog_ms=p['watchdog_ms'], duration_s=duration,
            clock_period_ms=p['clock_period_ms'], lockstep_timeout_ms=p['lockstep_timeout_ms'],
            resend_ms=p['udp_resend_ms'], poll_ms=p['udp_poll_ms'],
            gate_wait_s=p['subscriber_wait_s'])
        self.get_logger().info(f'configured: backend {p["backend"]}, {p["time_mode"]}, '
                               f'duration {duration or math.inf} s')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Arm the publishers, start the core; the tick starts once the start gate opens."""
        try:
            self._core.activate()
        except OSError as error:
            self.get_logger().error(f'activate failed: backend: {error}')
            return TransitionCallbackReturn.FAILURE
        self._pub_finished.publish(Bool(data=False))
        result = super().on_activate(state)
        self._timers.append(self.create_timer(1.0, self._publish_diagnostics,
                                              clock=self._steady))
        if not self._start_if_gate_open():
            self._gate_timer = self.create_timer(GATE_POLL_S, self._on_gate, clock=self._steady)
            self._timers.append(self._gate_timer)
        return result

    def _on_gate(self) -> None:
        if self._start_if_gate_open():
            self._gate_timer.cancel()

    def _start_if_gate_open(self) -> bool:
        """Start the ticking if the start gate is open; return True when it started.

        Start gate: every stream has its expected matched subscriptions and every node of
        ``expected_ready`` said its own have theirs (or the wait is over); then publish the first
        measurement and start the tick timer.
        """
        missing = self._ready.missing(self._expected_ready)
        verdict = self._core.gate(self._writer_gate.open() and not missing)
        if verdict is Gate.WAIT:
            return False
        if verdict is Gate.TIMED_OUT:
            self.get_logger().warning(
                f'starting without every expected subscriber after '
                f'{self.params["subscriber_wait_s"]} s: {self._writer_gate.lacking()}, nodes '
                f'not ready: {missing}')
        self._timers.append(self.create_timer(self._core.tick_period_s, self._core.on_timer,
                                              clock=self._steady))
        self._core.start_ticking()
        return True

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop ticking and release the backend's transport."""
        self._stop()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the core and its backend."""
        self._core = None
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything."""
        self._stop()
        self._core = None
        return super().on_shutdown(state)

    def destroy_node(self) -> None:
        """Close the backend's transport, then destroy the node."""
        self._stop()
        super().destroy_node()

    def _stop(self) -> None:
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers.clear()
        self._gate_timer = None
        if self._core is not None and self._core.stop():
            self._write_stats()

    def _write_stats(self) -> None:
        """Write the run's loop figures to ``stats_file`` (if set); a failure is logged."""
        path = self.params['stats_file']
        if not path or self._core is None:
            return
        try:
            self._core.write_stats(path)
        except (OSError, ValueError) as error:
            self.get_logger().error(f'stats_file: cannot write {path}: {error}')

    # ------------------------------------------------------------------ commands
    def _on_command(self, raw: bytes) -> None:
        """Handle a serialised JointState (effort = Gamma [N m] per winch_1..8)."""
        core = self._core
        if core is None or core.finished:
            return
        if not core.ticking:
            core.refuse('not_ticking')
            return
        try:
            stamp_ns, arrays = self._command_cdr.decode(raw, ('effort',))
        except convert.MessageError as error:
            core.refuse(_reason(error))
            self.get_logger().warning(f'torque command refused: {error}',
                                      throttle_duration_sec=1.0)
            return
        reason = core.command(stamp_ns, arrays['effort'])
        if reason not in (None, 'safe_hold'):
            self.get_logger().warning(f'torque command stamped {stamp_ns} ns refused: {reason}',
                                      throttle_duration_sec=1.0)

    def _on_safe_hold(self, request, response):
        if self._core is None:
            response.success, response.message = False, 'not configured'
        else:
            response.success, response.message = self._core.request_hold()
            self.get_logger().warning(f'safe hold requested: {response.message}')
        return response

    def _on_resume(self, request, response):
        if self._core is None:
            response.success, response.message = False, 'not configured'
        else:
            response.success, response.message = self._core.supervisor.resume()
            self.get_logger().info(f'resume: {response.message}')
        return response

    # ------------------------------------------------------------------ core outputs
    def publish_measurement(self, s, held: np.ndarray, cables: bool, clock: bool) -> None:
        """Publish the tick's streams (BridgeOutputs).

        /clock when ``clock``, cables/measured and the ``held`` (8,) bool mask of its tensions on
        cables/held when ``cables``, ground truth when configured.
        """
        if clock:
            convert.ns_to_stamp(s.stamp_ns, self._clock_msg.clock)
            self._pub_clock.publish(self._clock_msg)
        self._pub_joints.publish(self._joints_cdr.encode(
            s.stamp_ns, position=s.q, velocity=s.q_dot, effort=s.applied_torque))
        if cables:
            self._pub_cables.publish(self._cables_cdr.encode(
                s.stamp_ns, position=s.cable_lengths,
                velocity=self._negative_drum_radius * s.q_dot, effort=s.tension_measured))
            self._pub_held.publish(self._held_cdr.encode(
                s.stamp_ns, effort=held_readings.to_flags(held)))
        if not self._publish_truth:
            return
        self._pub_pose.publish(self._pose_cdr.encode(s.stamp_ns, s.p, s.R))
        self._pub_contact.publish(self._contact_cdr.encode(s.stamp_ns, s.contact_force, _ZERO3))
        if s.contact_cable:
            self._pub_contact_point.publish(self._point_cdr.encode(s.stamp_ns, s.contact_point))

    def publish_tension_status(self) -> None:
        """Publish the held-tension status now (BridgeOutputs: a change), for people.

        The monitor reads the held mask on cables/held.
        """
        msg = DiagnosticArray(status=[self._tension_status()])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)

    def deadline_missed(self, stamp_ns: int, last_tick: bool) -> None:
        """Log a lockstep deadline miss (BridgeOutputs)."""
        timeout_ms = self._core.lockstep_timeout_ms
        if last_tick:
            self.get_logger().warning(f'no command answered the last tick within {timeout_ms} ms')
        else:
            self.get_logger().warning(
                f'deadline miss: no command for t = {stamp_ns * 1e-9:.3f} s within '
                f'{timeout_ms} ms', throttle_duration_sec=1.0)

    def run_finished(self, stamp_ns: int) -> None:
        """End of the run (BridgeOutputs): ``finished`` says so (latched), figures out."""
        self._pub_finished.publish(Bool(data=True))
        self.get_logger().info(f'finished at t = {stamp_ns * 1e-9:.3f} s')
        self._publish_diagnostics()
        self._write_stats()

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        if self._core is None or not self._core.active:
            return
        msg = DiagnosticArray(status=[self._status('hw_bridge', *self._core.status()),
                                      self._tension_status()])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)

    def _tension_status(self) -> DiagnosticStatus:
        """Return the held-tension status (names.TENSION_SENSORS_STATUS)."""
        return self._status(names.TENSION_SENSORS_STATUS, *self._core.tension_status())

    def _status(self, name: str, level: str, message: str, values: dict) -> DiagnosticStatus:
        return DiagnosticStatus(
            level=getattr(DiagnosticStatus, level),
            name=names.status_name(self.get_namespace(), name), message=message,
            hardware_id='cdpr', values=[KeyValue(key=k, value=v) for k, v in values.items()])


def _refuse_impossible_transitions(node: LifecycleNode) -> None:
    """Refuse impossible ~/change_state requests with success=false, logged.

    Impossible: the current state has no transition for the request (e.g. configure while
    autostart already activated the node).

    rclpy 7.1 raises RCLError out of its change_state handler for a transition requested by
    id that the state machine does not have (a label is looked up and refused): the executor
    re-raises it and the process ends. The handler is private and no hook runs before it, so
    the service's public ``callback`` (what the executor calls) is wrapped. The error class is
    not public either: whatever escapes the handler means the transition did not run.
    """
    service = next((s for s in node.services if s.srv_type is ChangeState), None)
    if service is None:     # enable_communication_interface=False
        return
    handle_request = service.callback

    def refuse_impossible(request, response):
        try:
            return handle_request(request, response)
        except Exception as error:  # noqa: BLE001 - see the docstring
            node.get_logger().error(
                f'change_state refused (transition {request.transition.id} '
                f'{request.transition.label!r} not possible now; launched with '
                f'autostart:=true?): {error}')
            response.success = False
            return response

    service.callback = refuse_impossible


def _reason(error: Exception) -> str:
    """Counter key of a converter error: WrongLengthError -> 'wrong_length'."""
    name = type(error).__name__.removesuffix('Error')
    return ''.join(f'_{c.lower()}' if c.isupper() else c for c in name).lstrip('_') or 'malformed'


def main(args=None) -> None:
    """Console entry point ``hw_bridge``."""
    run_node(HwBridgeNode, args)
