"""`controller` node: one ControllerCore step per received winch joint state.

Subscribes `winch/joint_states` (q [rad], q_dot [rad/s]; names winch_1..8), `cables/measured`
(watched for staleness only) and `management/command`. Publishes `winch/torque_command`
(effort = Gamma [N m], header.stamp = the joint-state stamp it answers), `cables/desired`
(l_d [m], l_dot_d [m/s], tau_d [N]), `platform/desired_pose`, `platform/desired_twist` (world)
and `/diagnostics` at 1 Hz (wall time). QoS from `cdpr_msgs_py.qos`.

The bridge is the clock: trajectory time `t = stamp - stamp of the first accepted joint state`
(equal to the stamp itself when the bridge starts at 0). Management pairing by stamp per
`cdpr_control.lockstep` (command stamped `t_{k-d}`, d = `management_delay_ticks`); a tick
waiting for its command is parked, never slept on, and computed when the command arrives or
after `management_timeout_ms` (wall time; a deadline miss, latest command held). Invalid input
(NaN, wrong length, unknown names, stamps not increasing) is refused and counted, never
computed on. Without a valid joint state for `input_timeout_ms` (wall time) the node holds
(publishes nothing, the bridge zero-order-holds the last command); after `safe_hold_after_ms`
it reports ERROR and calls the bridge's `hw_bridge/safe_hold` (std_srvs/Trigger) once,
asynchronously, if the service is up.
"""

import time

from cdpr_control.controller_core import ControllerCore, ControllerInputError
from cdpr_control.joint_control import JointGains
from cdpr_control.lockstep import ManagementPairing
from cdpr_control.robot import load_robot
from cdpr_control.tension import TdaStatus
from cdpr_control.trajectory import Trajectory
from cdpr_msgs_py import names, qos
from cdpr_msgs_py.convert import JointStateCdr, MessageError, PoseStampedCdr, TwistStampedCdr
from cdpr_msgs_py.management import ManagementCommand, ManagementCommandCdr
from cdpr_msgs_py.node_runtime import (
    declare_parameters, EXPECTED_SUBSCRIBERS, LATEST_ONLY, ParameterSpec, run_node,
    TIME_JUMP_TOLERANCE
)
from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.scenario import load_scenario
from cdpr_msgs_py.start_gate import ReadyAnnouncer
from cdpr_msgs_py.time_jump import StampVerdict, TimeJumpGuard
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

NS = 1e-9
_DEFAULT_GAINS = JointGains()
PARAMS = (
    ParameterSpec('robot_file', 'craft', 'robot YAML: a name in cdpr_bringup/config or a path',
                  read_only=True),
    ParameterSpec('trajectory', 'craft_8phase',
                  'trajectory YAML: a name in cdpr_control/config or a path', read_only=True),
    ParameterSpec('scenario_file', '', "scenario whose trajectory (and loop) to run ('' = use "
                  '`trajectory`); the 60 s trajectory loops when the scenario is longer',
                  read_only=True),
    ParameterSpec('loop_trajectory', False, 'wrap the trajectory time past its end',
                  read_only=True),
    ParameterSpec('control_period_s', 0.001, 'tick period of the bridge', 's', 1e-4, 0.1,
                  read_only=True),
    ParameterSpec('gains.kp', _DEFAULT_GAINS.kp, 'joint PID proportional gain, eq. (1)',
                  '1/s^2', 0.0, 1e8),
    ParameterSpec('gains.kd', _DEFAULT_GAINS.kd, 'joint PID derivative gain, eq. (1)', '1/s',
                  0.0, 1e5),
    ParameterSpec('gains.ki', _DEFAULT_GAINS.ki, 'joint PID integral gain, eq. (1)', '1/s^3',
                  0.0, 1e10),
    ParameterSpec('gains.kr', _DEFAULT_GAINS.kr, 'following gain of a cable whose feedback is '
                  'faded (k_fb < 1): (1 - k_fb) (I_m (kr (q_dot_d - q_dot) + kr^2/4 min(q_d - q, '
                  "0)) + friction feed-forward) added to eq. (7); 0 = the paper's eq. (7)",
                  '1/s', 0.0, 1e4),
    ParameterSpec('management_delay_ticks', 2, 'a tick uses the management command stamped '
                  'this many ticks earlier', 'ticks', 0, 100, read_only=True),
    ParameterSpec('wait_for_management', True, 'park a tick until its management command '
                  'arrives (lockstep); false = compute at once with the latest command at or '
                  'before t_{k-d} (real time: the answer must not wait for the arbiter)',
                  read_only=True),
    ParameterSpec('management_timeout_ms', 200.0, 'wall time a tick waits for its management '
                  'command once an arbiter was heard (then: miss, last command held)', 'ms',
                  0.1, 10000.0),
    ParameterSpec('input_timeout_ms', 100.0, 'wall time without a valid joint state before '
                  'the node holds', 'ms', 1.0, 60000.0),
    ParameterSpec('safe_hold_after_ms', 2000.0, 'wall time without a valid joint state before '
                  'ERROR and the safe-hold call', 'ms', 1.0, 600000.0),
    LATEST_ONLY,
    ParameterSpec('safe_hold_service', 'hw_bridge/safe_hold',
                  'std_srvs/Trigger service of the bridge (relative to the namespace)',
                  read_only=True),
    TIME_JUMP_TOLERANCE,
    EXPECTED_SUBSCRIBERS,
)
_REFUSAL_STREAMS = ('joint_states', 'cables_measured', 'management', 'core')


class ControllerNode(Node):
    """Thin rclpy wrapper around ControllerCore."""

    def __init__(self, **kwargs):
        """Load robot and trajectory from the parameters, create the topics and timers."""
        super().__init__('controller', **kwargs)
        self._core = None       # on_change also runs for the start-up values: nothing to do
        self._values = declare_parameters(self, PARAMS, self._on_param)
        values = self._values
        self._robot = load_robot(resolve_named('robot', values['robot_file']))
        trajectory, loop = values['trajectory'], values['loop_trajectory']
        if values['scenario_file']:
            scenario = load_scenario(values['scenario_file'])
            trajectory = scenario.trajectory
            loop = loop or scenario.duration > Trajectory.load(trajectory, self._robot).duration
        self._core = ControllerCore(
            self._robot, Trajectory.load(trajectory, self._robot, loop=loop), self._gains(),
            values['control_period_s'])
        self._period_ns = int(round(values['control_period_s'] * 1e9))
        self._pairing = self._new_pairing()
        self._time_guard = TimeJumpGuard.from_seconds(values['time_jump_tolerance_s'])
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._first_stamp_ns = None
        self._last_stamp_ns = None
        self._parked = None               # (stamp_ns, q, q_dot) waiting for its command
        self._last_input_wall = None      # time.monotonic() of the last valid joint state
        self._last_measured_wall = None
        self._holding = False
        self._safe_hold_called = False
        self.refused = dict.fromkeys(_REFUSAL_STREAMS, 0)
        self.counters = {'ticks': 0, 'management_misses': 0, 'management_held': 0,
                         'tda_relaxed': 0,
                         'tda_fallback': 0, 'saturated_ticks': 0, 'cables_measured': 0}
        self._period_counters = {'ticks': 0, 'step_us_max': 0.0}
        self._joint_states_cdr = JointStateCdr(names.WINCH_NAMES)
        self._measured_cdr = JointStateCdr(names.CABLE_NAMES)
        self._torque_cdr = JointStateCdr(names.WINCH_NAMES, ('effort',))
        self._desired_cdr = JointStateCdr(names.CABLE_NAMES)
        self._management_cdr = ManagementCommandCdr()
        self._pose_cdr = PoseStampedCdr()
        self._twist_cdr = TwistStampedCdr()
        self._torque_pub = self.create_publisher(JointState, names.TORQUE_COMMAND, qos.STREAM)
        self._desired_pub = self.create_publisher(JointState, names.CABLES_DESIRED, qos.STREAM)
        self._pose_pub = self.create_publisher(PoseStamped, names.DESIRED_POSE, qos.STREAM)
        self._twist_pub = self.create_publisher(TwistStamped, names.DESIRED_TWIST, qos.STREAM)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                                      qos.DIAGNOSTICS)
        self.ready = ReadyAnnouncer(self, {
            names.TORQUE_COMMAND: self._torque_pub, names.CABLES_DESIRED: self._desired_pub,
            names.DESIRED_POSE: self._pose_pub, names.DESIRED_TWIST: self._twist_pub},
            values['expected_subscribers'])
        stream = qos.stream_reader(values['latest_only'])
        self.create_subscription(JointState, names.WINCH_JOINT_STATES, self._on_joint_state,
                                 stream, raw=True)
        self.create_subscription(JointState, names.CABLES_MEASURED, self._on_cables_measured,
                                 stream, raw=True)
        self.create_subscription(JointState, names.MANAGEMENT_COMMAND, self._on_management,
                                 qos.COMMAND, raw=True)
        self._safe_hold = self.create_client(Trigger, values['safe_hold_service'])
        self._wait_timer = self.create_timer(values['management_timeout_ms'] * 1e-3,
                                             self._on_wait_timeout, clock=self._steady,
                                             autostart=False)
        self.create_timer(0.01, self._watch_inputs, clock=self._steady)
        self._diagnostics_wall = time.monotonic()
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)

    def _new_pairing(self) -> ManagementPairing:
        return ManagementPairing(self._values['management_delay_ticks'], self._period_ns,
                                 self._robot.tension_max)

    # --- parameters ---

    def _gains(self) -> JointGains:
        values = self._values
        return JointGains(values['gains.kp'], values['gains.kd'], values['gains.ki'],
                          values['gains.kr'])

    def _on_param(self, name: str, value) -> None:
        if self._core is None:
            return
        self._values[name] = value
        if name.startswith('gains.'):
            self._core.set_gains(self._gains())
        elif name == 'management_timeout_ms':
            self._wait_timer.timer_period_ns = int(value * 1e6)

    # --- inputs ---

    def _refuse(self, stream: str, error: Exception) -> None:
        self.refused[stream] += 1
        self.get_logger().warning(f'{stream}: refused ({error})', throttle_duration_sec=1.0)

    def _on_joint_state(self, raw: bytes) -> None:
        """Handle a serialised JointState: q [rad], q_dot [rad/s] per winch_1..8."""
        try:
            stamp_ns, arrays = self._joint_states_cdr.decode(raw, ('position', 'velocity'))
        except MessageError as error:
            self._refuse('joint_states', error)
            return
        if not self._in_time(stamp_ns, 'joint_states'):
            return
        last = self._parked[0] if self._parked is not None else self._last_stamp_ns
        if last is not None and stamp_ns <= last:
            self._refuse('joint_states', ValueError(
                f'header.stamp {stamp_ns} ns not after the previous {last} ns'))
            return
        self._last_input_wall = time.monotonic()
        self._holding = False
        self._safe_hold_called = False
        if self._parked is not None:      # a newer tick came: the parked one cannot wait more
            self._compute_parked_with_held()
        if self._first_stamp_ns is None:
            self._first_stamp_ns = stamp_ns
        command = self._pairing.ready(stamp_ns)
        if command is None and not self._values['wait_for_management']:
            self.counters['management_held'] += 1
            command = self._pairing.held(stamp_ns)
        if command is None:
            self._parked = (stamp_ns, arrays['position'], arrays['velocity'])
            self._wait_timer.reset()
            return
        self._compute(stamp_ns, arrays['position'], arrays['velocity'], command)

    def _in_time(self, stamp_ns: int, stream: str) -> bool:
        """Guard an input stamp [ns] of ``stream``.

        Restart on a backward jump; return False for a straggler.
        """
        verdict = self._time_guard.check(stamp_ns, stream)
        if verdict is StampVerdict.JUMP:
            self.get_logger().warning(self._time_guard.describe(stamp_ns))
            self._core.reset()
            self._pairing = self._new_pairing()
            self._first_stamp_ns = self._last_stamp_ns = self._parked = None
            self._wait_timer.cancel()
        return verdict is not StampVerdict.STALE

    def _on_cables_measured(self, raw: bytes) -> None:
        try:
            self._measured_cdr.decode(raw, ('effort',))
        except MessageError as error:
            self._refuse('cables_measured', error)
            return
        self.counters['cables_measured'] += 1
        self._last_measured_wall = time.monotonic()

    def _on_management(self, raw: bytes) -> None:
        """Handle a serialised management JointState (layout: cdpr_msgs_py.management)."""
        try:
            command = self._management_cdr.decode(raw)
        except MessageError as error:
            self._refuse('management', error)
            return
        if not self._in_time(command.stamp_ns, 'management'):
            return
        self._pairing.add(command)
        if self._parked is not None:
            stamp_ns, q, q_dot = self._parked
            ready = self._pairing.ready(stamp_ns)
            if ready is not None:
                self._parked = None
                self._wait_timer.cancel()
                self._compute(stamp_ns, q, q_dot, ready)

    def _on_wait_timeout(self) -> None:
        self._wait_timer.cancel()
        if self._parked is not None:
            self._compute_parked_with_held()

    def _compute_parked_with_held(self) -> None:
        stamp_ns, q, q_dot = self._parked
        self._parked = None
        self._wait_timer.cancel()
        self.counters['management_misses'] += 1
        self.get_logger().warning('management command missing: last one held',
                                  throttle_duration_sec=1.0)
        self._compute(stamp_ns, q, q_dot, self._pairing.held(stamp_ns))

    # --- the tick ---

    def _compute(self, stamp_ns: int, q, q_dot, command: ManagementCommand) -> None:
        start = time.perf_counter()
        t = (stamp_ns - self._first_stamp_ns) * NS
        try:
            out = self._core.step(t, q, q_dot, command)
        except ControllerInputError as error:
            self._refuse('core', error)
            return
        self._last_stamp_ns = stamp_ns
        self._torque_pub.publish(self._torque_cdr.encode(stamp_ns, effort=out.torque))
        self._desired_pub.publish(self._desired_cdr.encode(
            stamp_ns, position=out.l_d, velocity=out.l_dot_d, effort=out.tau_d))
        self._pose_pub.publish(self._pose_cdr.encode(stamp_ns, out.p_d, out.R_d))
        self._twist_pub.publish(self._twist_cdr.encode(stamp_ns, out.twist_d))
        counters = self.counters
        counters['ticks'] += 1
        if out.tda_flag == TdaStatus.RELAXED:
            counters['tda_relaxed'] += 1
        elif out.tda_flag == TdaStatus.FALLBACK:
            counters['tda_fallback'] += 1
        if out.saturated.any():
            counters['saturated_ticks'] += 1
        period = self._period_counters
        period['ticks'] += 1
        period['step_us_max'] = max(period['step_us_max'], (time.perf_counter() - start) * 1e6)

    # --- watchdog and diagnostics (wall time) ---

    def _silence_ms(self):
        if self._last_input_wall is None:
            return None
        return (time.monotonic() - self._last_input_wall) * 1e3

    def _watch_inputs(self) -> None:
        silence = self._silence_ms()
        if silence is None:
            return
        if silence > self._values['input_timeout_ms'] and not self._holding:
            self._holding = True
            self.get_logger().warning(f'no valid joint state for {silence:.0f} ms: holding')
        if silence > self._values['safe_hold_after_ms'] and not self._safe_hold_called:
            self._safe_hold_called = True
            self.get_logger().error(f'no valid joint state for {silence:.0f} ms: safe hold')
            if self._safe_hold.service_is_ready():
                self._safe_hold.call_async(Trigger.Request())
            else:
                self.get_logger().error('safe-hold service not available')

    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the controller's health: rates, stale inputs, TDA flags, deadline misses."""
        now = time.monotonic()
        elapsed = max(now - self._diagnostics_wall, 1e-9)
        self._diagnostics_wall = now
        period = self._period_counters
        silence = self._silence_ms()
        measured_age = (None if self._last_measured_wall is None
                        else (now - self._last_measured_wall) * 1e3)
        values = {'tick_rate_hz': f'{period["ticks"] / elapsed:.1f}',
                  'step_us_max': f'{period["step_us_max"]:.1f}',
                  'joint_states_age_ms': 'never' if silence is None else f'{silence:.0f}',
                  'cables_measured_age_ms': ('never' if measured_age is None
                                             else f'{measured_age:.0f}'),
                  'arbiter_heard': str(self._pairing.arbiter_heard),
                  'time_jumps': str(self._time_guard.jumps),
                  **{k: str(v) for k, v in self.counters.items()},
                  **{f'refused_{k}': str(v) for k, v in self.refused.items()}}
        period['ticks'] = 0
        period['step_us_max'] = 0.0
        if self._safe_hold_called:
            level, message = DiagnosticStatus.ERROR, 'joint states lost: safe hold requested'
        elif self._holding:
            level, message = DiagnosticStatus.WARN, 'joint states stale: holding'
        elif silence is None:
            level, message = DiagnosticStatus.OK, 'waiting for the first joint state'
        elif (any(self.refused.values()) or self.counters['management_misses']
              or self.counters['tda_fallback']):
            level, message = DiagnosticStatus.WARN, 'inputs refused, misses or TDA fallback'
        else:
            level, message = DiagnosticStatus.OK, 'ok'
        return DiagnosticStatus(level=level, name=self.get_fully_qualified_name(),
                                message=message, hardware_id='cdpr_controller',
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray(status=[self.diagnostic_status()])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(msg)


def main(args=None):
    """Console entry: `ros2 run cdpr_control controller`."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    main()
