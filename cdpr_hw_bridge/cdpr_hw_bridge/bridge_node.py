"""hw_bridge: lifecycle node between the cell and the (mock) hardware.

configure: load robot / hardware / scenario, build the backend (``sim`` or ``udp``);
activate: arm publishers, start the backend and the tick; deactivate / cleanup / shutdown:
release. With ``autostart`` (default) the node configures and activates itself.
Per tick it publishes the measurement (and ground truth with the sim backend; /clock every
``clock_period_ms`` of sim time and on the last tick) and answers it with one torque from the
:class:`~cdpr_hw_bridge.watchdog.CommandSupervisor`. The 1 kHz streams go out as serialised
CDR (``convert.JointStateCdr`` and friends: no message object per tick).
Topics, services, parameters and time modes: see the package README.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from cdpr_control.robot import load_robot
from cdpr_hw_bridge.backends import Backend, SimBackend, build_simulator
from cdpr_hw_bridge.loop_stats import LoopStats
from cdpr_hw_bridge.tension_guard import TensionGuard
from cdpr_hw_bridge.udp_backend import UdpBackend
from cdpr_hw_bridge.watchdog import CommandSupervisor, HoldingLaw, SupervisorState
from cdpr_msgs_py import convert, names, qos
from cdpr_msgs_py.node_runtime import (
    EXPECTED_SUBSCRIBERS, ParameterSpec, declare_parameters, run_node)
from cdpr_msgs_py.paths import config_file, resolve_named
from cdpr_msgs_py.start_gate import (
    GATE_POLL_S, ReadyListener, WriterGate, parse_expected_ready, parse_expected_subscribers)

TICK_NS = 1_000_000
WORLD = 'world'
FINISHED = '~/finished'
FINISHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
STARTUP_REPUBLISH_S = 0.1
RCLError = _rclpy.RCLError
_ZERO3 = np.zeros(3)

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
    ParameterSpec('drop_measured_ratio', 0.0, 'test fault injection: share of cables/measured '
                  'publications dropped at random (the other streams, so the lockstep loop, go '
                  'on)', min=0.0, max=0.9, read_only=True),
    ParameterSpec('drop_seed', 0, 'seed of the cables/measured drops', min=0, max=2 ** 31 - 1,
                  read_only=True),
    EXPECTED_SUBSCRIBERS,
    ParameterSpec('expected_ready', '', "start gate: names of the nodes (in this namespace) "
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
        self.params = declare_parameters(self, PARAMETERS, on_change=self._on_parameter)
        # the timers' clock; its time is CLOCK_MONOTONIC, which the node reads as
        # time.monotonic_ns() (no rclpy Time object per tick)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        stream = qos.STREAM
        self._pub_clock = self.create_lifecycle_publisher(ClockMsg, names.CLOCK, qos.CLOCK)
        self._pub_joints = self.create_lifecycle_publisher(
            JointState, names.WINCH_JOINT_STATES, stream)
        self._pub_cables = self.create_lifecycle_publisher(
            JointState, names.CABLES_MEASURED, stream)
        self._pub_pose = self.create_lifecycle_publisher(PoseStamped, names.PLATFORM_POSE, stream)
        self._pub_contact = self.create_lifecycle_publisher(
            WrenchStamped, names.SIM_CONTACT, stream)
        self._pub_contact_point = self.create_lifecycle_publisher(
            PointStamped, names.SIM_CONTACT_POINT, stream)
        self._stream_publishers = {
            names.WINCH_JOINT_STATES: self._pub_joints, names.CABLES_MEASURED: self._pub_cables,
            names.PLATFORM_POSE: self._pub_pose, names.SIM_CONTACT: self._pub_contact,
            names.SIM_CONTACT_POINT: self._pub_contact_point}
        self._pub_diag = self.create_lifecycle_publisher(
            DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self._pub_finished = self.create_publisher(Bool, FINISHED, FINISHED_QOS)
        self.create_subscription(
            JointState, names.TORQUE_COMMAND, self._on_command,
            qos.stream_reader(self.params['time_mode'] == 'realtime'), raw=True)
        self.create_service(Trigger, '~/safe_hold', self._on_safe_hold)
        self.create_service(Trigger, '~/resume', self._on_resume)
        self._guard_change_state_service()
        self._ready = ReadyListener(self)
        self._clock_msg = ClockMsg()
        self._pose_cdr = convert.PoseStampedCdr(WORLD)
        self._contact_cdr = convert.WrenchStampedCdr(WORLD)
        self._point_cdr = convert.PointStampedCdr(WORLD)
        self._joints_cdr = convert.JointStateCdr(names.WINCH_NAMES)
        self._cables_cdr = convert.JointStateCdr(names.CABLE_NAMES)
        self._command_cdr = convert.JointStateCdr(names.WINCH_NAMES, ('effort',))
        self._drop_ratio = self.params['drop_measured_ratio']
        self._drop_rng = np.random.default_rng(self.params['drop_seed'])
        self.measured_dropped = 0
        self._backend: Backend | None = None
        self._supervisor: CommandSupervisor | None = None
        self._tension_guard = TensionGuard(len(names.CABLE_NAMES))
        self._tension_change_ns = 0
        self._timers = []
        self._active = False
        self._finished = False
        self._last_tick_published = False    # the duration's tick is out, its answer not yet
        self._current = None
        self._loop_stats: LoopStats | None = None
        if self.params['autostart']:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()

    def _guard_change_state_service(self) -> None:
        """Answer an impossible ~/change_state request with success=false instead of dying.

        rclpy 7.1 raises RCLError out of the service callback (ending the process) when a
        client requests a transition the current state does not have, e.g. configure while
        autostart already activated the node.
        """
        service = getattr(self, '_service_change_state', None)
        if service is None:  # enable_communication_interface=False
            return
        handle_request = service.callback

        def guarded(request, response):
            try:
                return handle_request(request, response)
            except RCLError as error:
                self.get_logger().error(
                    f'change_state refused (transition {request.transition.id} '
                    f'{request.transition.label!r} not possible now; launched with '
                    f'autostart:=true?): {error}')
                response.success = False
                return response

        service.callback = guarded

    def _on_parameter(self, name: str, value) -> None:
        """Take an accepted change; it applies at the next configure (timeouts at once)."""
        self.params[name] = value

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load the configuration and build the backend."""
        p = self.params
        try:
            robot_file = p['robot_file'] or str(config_file('cdpr_bringup', 'craft.yaml'))
            robot = load_robot(robot_file)
            self._lockstep = p['time_mode'] == 'lockstep'
            duration = p['duration']
            if p['backend'] == 'sim':
                simulator, scenario = build_simulator(
                    robot_file, p['hardware_file'],
                    str(resolve_named('scenario', p['scenario_file'])),
                    p['seed'])
                self._backend = SimBackend(simulator)
                duration = duration or scenario.duration
            else:
                self._backend = UdpBackend(p['udp_target_host'], p['udp_target_port'],
                                           local_port=p['udp_local_port'])
        except Exception as error:  # noqa: BLE001 - reported, and the transition fails
            self.get_logger().error(f'configure failed: {type(error).__name__}: {error}')
            self._backend = None
            return TransitionCallbackReturn.FAILURE
        try:
            self._writer_gate = WriterGate(self, self._stream_publishers,
                                           parse_expected_subscribers(
                                               p['expected_subscribers'],
                                               self._stream_publishers))
            self._expected_ready = parse_expected_ready(p['expected_ready'])
        except ValueError as error:
            self.get_logger().error(f'configure failed: {error}')
            self._backend = None
            return TransitionCallbackReturn.FAILURE
        self._configured = dict(p)
        self._publish_clock = self._backend.simulated or self._lockstep
        self._publish_truth = self._backend.simulated or p['udp_ground_truth']
        self._duration_ns = round(duration * 1e9) if duration > 0 else None
        self._clock_period_ns = max(TICK_NS, round(p['clock_period_ms'] * 1e6))
        self._negative_drum_radius = -robot.drum_radius    # cable rate = -r_d q_dot [m/s]
        holding = HoldingLaw(robot.drum_radius, robot.torque_limit, p['hold_kp'], p['hold_kd'])
        self._supervisor = CommandSupervisor(
            holding, max(1, round(p['watchdog_ms'] * 1e6 / TICK_NS)), self._lockstep)
        self.get_logger().info(f'configured: backend {p["backend"]}, {p["time_mode"]}, '
                               f'duration {duration or math.inf} s')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Arm the publishers, start the backend and the tick."""
        self._supervisor.reset()
        self._tension_guard.reset()
        self._tension_change_ns = 0
        self._current = None
        self._submitted_for_ns: int | None = None
        self._submitted = None
        self._last_event_ns = time.monotonic_ns()
        self._deadline_misses = 0
        self._target_timeouts = 0
        self._ticks = 0
        self._ticks_at_last_diag = 0
        self._last_diag_ns = self._last_event_ns
        self._finished = False
        self._last_tick_published = False
        try:
            self._backend.start()
        except OSError as error:
            self.get_logger().error(f'activate failed: backend: {error}')
            return TransitionCallbackReturn.FAILURE
        self._pub_finished.publish(Bool(data=False))
        result = super().on_activate(state)
        self._active = True
        if not self._backend.simulated:
            period = self._configured['udp_poll_ms'] * 1e-3
        elif not self._lockstep:
            period = TICK_NS * 1e-9
        else:
            period = min(0.01, self.params['lockstep_timeout_ms'] * 1e-4)
        self._loop_stats = LoopStats(TICK_NS)
        if self._backend.simulated and not self._lockstep:   # lateness of the real-time tick
            self._loop_stats.timer_started(time.monotonic_ns())
        self._timers.append(self.create_timer(1.0, self._publish_diagnostics,
                                              clock=self._steady))
        self._tick_period_s = period
        self._gate_deadline_ns = (time.monotonic_ns()
                                  + round(self.params['subscriber_wait_s'] * 1e9))
        if self._gate_open():
            self._start_ticking()
        else:
            self._gate_timer = self.create_timer(GATE_POLL_S, self._on_gate, clock=self._steady)
            self._timers.append(self._gate_timer)
        return result

    def _gate_open(self) -> bool:
        """Start gate: every stream has its expected matched subscriptions, and every node of
        ``expected_ready`` said its own have theirs."""
        return self._writer_gate.open() and not self._ready.missing(self._expected_ready)

    def _on_gate(self) -> None:
        opened = self._gate_open()
        if not opened and time.monotonic_ns() < self._gate_deadline_ns:
            return
        self._gate_timer.cancel()
        if not opened:
            self.get_logger().warning(
                f'starting without every expected subscriber after '
                f'{self.params["subscriber_wait_s"]} s: {self._writer_gate.lacking()}, nodes '
                f'not ready: {self._ready.missing(self._expected_ready)}')
        self._start_ticking()

    def _start_ticking(self) -> None:
        """Publish the first measurement and start the tick timer."""
        self._timers.append(self.create_timer(self._tick_period_s, self._on_timer,
                                              clock=self._steady))
        self._last_event_ns = time.monotonic_ns()
        self._drain()

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop ticking and release the backend's transport."""
        self._stop()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the backend and the supervisor."""
        self._backend = None
        self._supervisor = None
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything."""
        self._stop()
        self._backend = None
        return super().on_shutdown(state)

    def destroy_node(self) -> None:
        """Close the backend's transport, then destroy the node."""
        self._stop()
        super().destroy_node()

    def _stop(self) -> None:
        if self._active:
            self._write_stats()
        self._active = False
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers.clear()
        if self._backend is not None:
            self._backend.close()

    # ------------------------------------------------------------------ ticking
    def _drain(self) -> None:
        """Publish every measurement the backend has produced."""
        if not self._active:
            return
        while (sample := self._backend.poll()) is not None:
            self._on_sample(sample)

    def _on_sample(self, sample) -> None:
        if self._finished:
            return
        tension, changed = self._tension_guard.clean(sample.tension_measured)
        if tension is not sample.tension_measured:
            sample = _with_tension(sample, tension)
        if changed:
            self._tension_change_ns = sample.stamp_ns
            self._publish_tension_status()
        self._current = sample
        self._submitted_for_ns = None
        self._last_event_ns = time.monotonic_ns()
        self._ticks += 1
        self._publish(sample)
        if self._duration_ns is not None and sample.stamp_ns >= self._duration_ns:
            self._last_tick_published = True    # finished with its answer (_on_command)
        elif not self._lockstep and not self._backend.simulated:
            self._advance()

    def _advance(self) -> None:
        """Answer the current measurement with the supervisor's torque."""
        current = self._current
        torque = self._supervisor.torque_for_tick(current.q, current.q_dot,
                                                  current.tension_measured)
        self._submitted = torque
        self._submitted_for_ns = current.stamp_ns
        self._last_event_ns = time.monotonic_ns()
        self._backend.submit(torque, current.stamp_ns)

    def _on_timer(self) -> None:
        """Fixed-rate step: UDP poll; real-time sim tick; lockstep timeouts."""
        if self._finished:
            return
        if self._last_tick_published:
            if (time.monotonic_ns() - self._last_event_ns) * 1e-6 >= \
                    self.params['lockstep_timeout_ms']:
                self._deadline_misses += 1
                self.get_logger().warning('no command answered the last tick within '
                                          f'{self.params["lockstep_timeout_ms"]} ms')
                self._finish()
            return
        if not self._backend.simulated:
            self._drain()
            if not self._lockstep:
                return
        elif not self._lockstep:
            now_ns = time.monotonic_ns()
            self._loop_stats.tick(now_ns, self._supervisor.last_command_stamp_ns,
                                  self._current.stamp_ns)
            late_ticks = (now_ns - self._last_event_ns) // TICK_NS - 1
            self._deadline_misses += max(0, late_ticks)
            if self._submitted_for_ns is None:      # not stepped early: hold the last command
                self._advance()
            self._drain()
            return
        waited_ms = (time.monotonic_ns() - self._last_event_ns) * 1e-6
        if self._current is None or self._supervisor.last_command_stamp_ns is None:
            if waited_ms >= STARTUP_REPUBLISH_S * 1e3:
                self._republish_start()
        elif self._submitted_for_ns is None:
            if waited_ms >= self.params['lockstep_timeout_ms']:
                self._deadline_misses += 1
                self.get_logger().warning(
                    f'deadline miss: no command for t = {self._current.stamp_ns * 1e-9:.3f} s '
                    f'within {self.params["lockstep_timeout_ms"]} ms', throttle_duration_sec=1.0)
                self._advance()
                self._drain()
        elif waited_ms >= self.params['udp_resend_ms']:
            self._target_timeouts += 1
            self._last_event_ns = time.monotonic_ns()
            self._backend.submit(self._submitted, self._submitted_for_ns)

    def _republish_start(self) -> None:
        """Lockstep start-up: repeat tick 0 until a controller answers (time does not move)."""
        self._last_event_ns = time.monotonic_ns()
        if self._current is None:
            self._backend.request_state()
            self._drain()
        else:
            self._publish(self._current)

    def _finish(self) -> None:
        """End the run: nothing is stepped any more; ``finished`` says so (latched)."""
        self._finished = True
        self._pub_finished.publish(Bool(data=True))
        self.get_logger().info(f'finished at t = {self._current.stamp_ns * 1e-9:.3f} s')
        self._publish_diagnostics()
        self._write_stats()

    def _write_stats(self) -> None:
        """Write the run's loop figures to ``stats_file`` (if set); a failure is logged."""
        path = self.params['stats_file']
        if not path or self._loop_stats is None:
            return
        try:
            self._loop_stats.write(path, time_mode=self._configured['time_mode'],
                                   deadline_misses=self._deadline_misses,
                                   t=self._current.stamp_ns * 1e-9 if self._current else 0.0)
        except (OSError, ValueError) as error:
            self.get_logger().error(f'stats_file: cannot write {path}: {error}')

    # ------------------------------------------------------------------ commands
    def _on_command(self, raw: bytes) -> None:
        """A serialised JointState (effort = Gamma [N m] per winch_1..8)."""
        if self._finished:
            return
        if not self._active or self._current is None:
            if self._supervisor is not None:
                self._supervisor.refuse('not_ticking')
            return
        try:
            stamp_ns, arrays = self._command_cdr.decode(raw, ('effort',))
            self._loop_stats.command_received(stamp_ns, time.monotonic_ns())
            torque = arrays['effort']
        except convert.MessageError as error:
            self._supervisor.refuse(_reason(error))
            self.get_logger().warning(f'torque command refused: {error}',
                                      throttle_duration_sec=1.0)
            return
        reason = self._supervisor.admit(stamp_ns, torque, self._current.stamp_ns)
        if reason not in (None, 'safe_hold'):
            self.get_logger().warning(f'torque command stamped {stamp_ns} ns refused: {reason}',
                                      throttle_duration_sec=1.0)
            return
        if self._last_tick_published:
            if stamp_ns == self._current.stamp_ns:
                self._finish()      # the chain answered the run's last tick
            return
        if self._submitted_for_ns is not None:
            return
        if self._lockstep:
            self._advance()
            self._drain()
        elif self._backend.simulated and stamp_ns == self._current.stamp_ns:
            self._advance()     # real time: step now, the tick only publishes the result

    def _on_safe_hold(self, request, response):
        if self._supervisor is None:
            response.success, response.message = False, 'not configured'
            return response
        if self._finished:
            response.success = True
            response.message = 'run finished: the bridge no longer drives the winches'
            return response
        self._supervisor.request_hold('requested via ~/safe_hold')
        self.get_logger().warning('safe hold requested')
        response.success = True
        response.message = f'safe hold ({self._supervisor.state.value})'
        return response

    def _on_resume(self, request, response):
        if self._supervisor is None:
            response.success, response.message = False, 'not configured'
            return response
        response.success, response.message = self._supervisor.resume()
        self.get_logger().info(f'resume: {response.message}')
        return response

    # ------------------------------------------------------------------ publishing
    def _publish(self, s) -> None:
        if self._publish_clock and (s.stamp_ns % self._clock_period_ns == 0 or (
                self._duration_ns is not None and s.stamp_ns >= self._duration_ns)):
            convert.ns_to_stamp(s.stamp_ns, self._clock_msg.clock)
            self._pub_clock.publish(self._clock_msg)
        self._loop_stats.measurement_published(s.stamp_ns, time.monotonic_ns())
        self._pub_joints.publish(self._joints_cdr.encode(
            s.stamp_ns, position=s.q, velocity=s.q_dot, effort=s.applied_torque))
        if self._drop_ratio and self._drop_rng.random() < self._drop_ratio:
            self.measured_dropped += 1
        else:
            self._pub_cables.publish(self._cables_cdr.encode(
                s.stamp_ns, position=s.cable_lengths,
                velocity=self._negative_drum_radius * s.q_dot, effort=s.tension_measured))
        if not self._publish_truth:
            return
        self._pub_pose.publish(self._pose_cdr.encode(s.stamp_ns, s.p, s.R))
        self._pub_contact.publish(self._contact_cdr.encode(s.stamp_ns, s.contact_force, _ZERO3))
        if s.contact_cable:
            self._pub_contact_point.publish(self._point_cdr.encode(s.stamp_ns, s.contact_point))

    def _publish_diagnostics(self) -> None:
        sup = self._supervisor
        if sup is None or not self._active:
            return
        now_ns = time.monotonic_ns()
        elapsed_s = max(1e-9, (now_ns - self._last_diag_ns) * 1e-9)
        rate = (self._ticks - self._ticks_at_last_diag) / elapsed_s
        self._ticks_at_last_diag, self._last_diag_ns = self._ticks, now_ns
        if sup.state in (SupervisorState.TRIPPED, SupervisorState.HOLD_REQUESTED):
            level, message = DiagnosticStatus.ERROR, f'safe hold: {sup.hold_reason}'
        elif self._finished:
            level, message = DiagnosticStatus.OK, 'finished'
        elif sup.state is SupervisorState.WAITING:
            level, message = DiagnosticStatus.WARN, 'waiting for the first torque command'
        else:
            level, message = DiagnosticStatus.OK, 'running'
        values = {
            'state': sup.state.value, 'hold_reason': sup.hold_reason,
            'finished': str(self._finished).lower(), 'backend': self._configured['backend'],
            'time_mode': self._configured['time_mode'],
            't': '' if self._current is None else f'{self._current.stamp_ns * 1e-9:.3f}',
            'tick_rate_hz': f'{rate:.1f}', 'deadline_misses': str(self._deadline_misses),
            'target_timeouts': str(self._target_timeouts), 'watchdog_trips': str(sup.trips),
            'measured_dropped': str(self.measured_dropped),
            'refused_total': str(sum(sup.refused.values())),
            **{f'refused_{k}': str(v) for k, v in sorted(sup.refused.items())},
            **{f'udp_{k}': str(v) for k, v in sorted(self._backend.counters().items())},
            'tension_held_cables': ' '.join(map(str, self._tension_guard.held_cables)),
            'nonfinite_tension_readings': str(self._tension_guard.nonfinite_readings),
            **_loop_values(self._loop_stats.window()),
        }
        status = DiagnosticStatus(
            level=level, name=names.status_name(self.get_namespace(), 'hw_bridge'),
            message=message, hardware_id='cdpr',
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status, self._tension_status()])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)

    def _tension_status(self) -> DiagnosticStatus:
        """The held-tension status (names.TENSION_SENSORS_STATUS): WARN while one is held."""
        guard = self._tension_guard
        held = guard.held_cables
        values = {'stamp_ns': str(self._tension_change_ns),
                  'held_cables': ' '.join(map(str, held)),
                  'nonfinite_readings': str(guard.nonfinite_readings)}
        return DiagnosticStatus(
            level=DiagnosticStatus.WARN if held else DiagnosticStatus.OK,
            name=names.status_name(self.get_namespace(), names.TENSION_SENSORS_STATUS),
            message=f'non-finite reading held on cables {values["held_cables"]}' if held
            else 'ok', hardware_id='cdpr',
            values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def _publish_tension_status(self) -> None:
        """Publish the held-tension status now (a change, before that tick's measurement)."""
        msg = DiagnosticArray(status=[self._tension_status()])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)


def _with_tension(sample, tension: np.ndarray):
    """``sample`` (a SimMeasurement or a udp Measurement) with other tension readings."""
    if hasattr(sample, '_replace'):
        return sample._replace(tension_measured=tension)
    return dataclasses.replace(sample, tension_measured=tension)


def _loop_values(window: dict) -> dict[str, str]:
    """Diagnostic values of the loop figures of the last period ('' where nothing was timed)."""
    keys = ('fresh_command_ratio', 'loop_latency_ms_p50', 'loop_latency_ms_p99',
            'tick_lateness_ms_p99')
    return {key: '' if window[key] < 0 else f'{window[key]:.4g}' for key in keys}


def _reason(error: Exception) -> str:
    """Counter key of a converter error: WrongLengthError -> 'wrong_length'."""
    name = type(error).__name__.removesuffix('Error')
    return ''.join(f'_{c.lower()}' if c.isupper() else c for c in name).lstrip('_') or 'malformed'


def main(args=None) -> None:
    """Console entry point ``hw_bridge``."""
    run_node(HwBridgeNode, args)
