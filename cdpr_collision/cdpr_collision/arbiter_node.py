"""`arbiter` node: one management command per tick from the monitor verdict.

Subscribes `collision/residuals` (the verdict), `cables/measured` (tau_m = effort; the
encoder lengths in `position` are used as the unstretched lengths l_u of eq. 19) and
`platform/desired_pose` (release-feasibility LP), paired by stamp. Publishes
`management/command` (stamp = the tick answered; nominal when idle or disabled), the managed
cables on `management/managed` (latched, on change and every
`managed_republish_s` of steady time: what a restarted monitor rebuilds its records from; a
late joiner's latched sample can take seconds on a loaded machine) and `/diagnostics` at 1 Hz.
Services: `~/enable` (std_srvs/SetBool), `~/reset` (std_srvs/Trigger).
Core: `arbiter_core.Arbiter`.

Restart pickup: the node also reads the monitor's latched `collision/state`; on its first tick
it resumes the management of the collided cable from the command the state carries
(`Arbiter.resume`), so a restarted arbiter never jumps back to the nominal ceiling. Input
stamps jumping back (a looped replay) reset the core and the pairing (`cdpr_msgs_py.time_jump`).
"""

from cdpr_collision.arbiter_core import Arbiter, ArbiterParams, MODES, PAYOUTS
from cdpr_collision.node_common import (
    core_check, core_params, core_spec, EventSink, publish_status
)
from cdpr_collision.pairing import StampPairer
from cdpr_control.robot import load_robot
from cdpr_msgs_py import managed_cables, names, qos
from cdpr_msgs_py.collision_state import CollisionState
from cdpr_msgs_py.convert import JointStateCdr, MessageError, PoseStampedCdr
from cdpr_msgs_py.management import ManagementCommandCdr
from cdpr_msgs_py.node_runtime import (
    declare_parameters, EXPECTED_SUBSCRIBERS, LATEST_ONLY, ParameterSpec, run_node, SENSOR_QOS,
    TIME_JUMP_TOLERANCE
)
from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.residuals import ResidualsCdr
from cdpr_msgs_py.start_gate import ReadyAnnouncer
from cdpr_msgs_py.time_jump import StampVerdict, TimeJumpGuard
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

NS_PER_S = 1e9     # t [s] = stamp_ns / NS_PER_S
_ARBITER = ArbiterParams()   # the core defaults
PARAMS = (
    ParameterSpec('robot_file', 'craft', 'robot YAML: a name in cdpr_bringup/config or a path',
                  read_only=True),
    ParameterSpec('events_file', '', "events.jsonl to append to ('' = off)", read_only=True),
    LATEST_ONLY,
    ParameterSpec('pairing_depth', 1000, 'stamps buffered while pairing the three inputs',
                  'stamps', 1, 10000, read_only=True),
    core_spec(_ARBITER, 'mode', 'management mode', choices=MODES),
    core_spec(_ARBITER, 'management_time_s', 'ramp of the ceiling from v_col to its floor (and '
              'of the feedback factor)', 's', 0.0, 60.0),
    core_spec(_ARBITER, 'recovery_time_s', 'duration of the ramps back to nominal', 's',
              0.0, 60.0),
    core_spec(_ARBITER, 'alpha', 'safety factor of the eq. (19) pay-out', '', 0.0, 10.0),
    core_spec(_ARBITER, 'strategy1_feedback_factor', 'joint-feedback factor under Strategy 1 '
              '(0: the paper)', '', 0.0, 1.0),
    core_spec(_ARBITER, 'strategy2_feedback_factor', 'joint-feedback factor under Strategy 2',
              '', 0.0, 1.0),
    core_spec(_ARBITER, 'release_margin_n', 'margin above the least feasible tension', 'N',
              0.0, 100.0),
    core_spec(_ARBITER, 'uncollided_margin_n', 'the release LP keeps the other cables this far '
              'above tau_min', 'N', 0.0, 100.0),
    core_spec(_ARBITER, 'feasibility_period_s', 'period of the release-feasibility LP', 's',
              0.0, 10.0),
    core_spec(_ARBITER, 'escalation_excess_n', 'Strategy 1 escalates when the measured tension '
              'stays this far above the desired one after its ramp', 'N', 0.0, 1000.0),
    core_spec(_ARBITER, 'escalation_hold_s', 'for this long', 's', 0.0, 60.0),
    core_spec(_ARBITER, 'strategy2_payout', 'Strategy 2 pay-out: relieve on the measured '
              'tension (tracking) or eq. (19) fixed at its start (paper)', choices=PAYOUTS),
    core_spec(_ARBITER, 'strategy2_tracking_time_s', 'time constant of the tracking pay-out',
              's', 0.001, 10.0),
    core_spec(_ARBITER, 'strategy2_max_payout_m', 'bound of the Strategy 2 pay-out', 'm',
              0.0, 2.0),
    core_spec(_ARBITER, 'relief_excess_n', 'tracking: relieved at this excess over the desired '
              'tension (a hand still there shows in it)', 'N', 0.0, 100.0),
    core_spec(_ARBITER, 'payout_check_m', 'tracking: the pay-out effect is judged over this '
              'much cable let out', 'm', 1e-5, 0.1),
    core_spec(_ARBITER, 'payout_stop_ratio', 'tracking: stop when the excess falls by less than '
              'this share of what a held cable would give', '', 0.0, 1.0),
    core_spec(_ARBITER, 'probe_drop_n', 'tracking: a relieved excess falling this much below its '
              'peak winds the pay-out back in', 'N', 0.0, 100.0),
    core_spec(_ARBITER, 'probe_guard_n', 'the wind-in stops when the excess rises this much '
              'above the relieved one', 'N', 0.0, 100.0),
    core_spec(_ARBITER, 'probe_rate_m_s', 'wind-in rate of a taut cable', 'm/s', 1e-4, 1.0),
    core_spec(_ARBITER, 'probe_slack_rate_m_s', 'wind-in rate of a loose cable (below 2 N, or '
              'probe_guard_n below its desired tension)', 'm/s', 1e-4, 1.0),
    core_spec(_ARBITER, 'tension_filter_s', 'low-pass time constant of the measured tension',
              's', 0.001, 1.0),
    ParameterSpec('managed_republish_s', 0.5, 'steady-time period of management/managed',
                  's', 0.05, 60.0, read_only=True),
    SENSOR_QOS,
    TIME_JUMP_TOLERANCE,
    EXPECTED_SUBSCRIBERS,
)


class ArbiterNode(Node):
    """Thin wrapper around Arbiter."""

    def __init__(self, **kwargs):
        super().__init__('arbiter', **kwargs)
        self._values = declare_parameters(self, PARAMS, self._on_param,
                                          core_check(ArbiterParams))
        values = self._values
        robot = load_robot(resolve_named('robot', values['robot_file']))
        self._core = Arbiter(robot, core_params(ArbiterParams, values))
        self._pairer = StampPairer(('residuals', 'measured', 'pose'), values['pairing_depth'])
        self._events = EventSink(self, values['events_file'])
        self._time_guard = TimeJumpGuard.from_seconds(values['time_jump_tolerance_s'])
        self.refused = {'residuals': 0, 'measured': 0, 'pose': 0, 'state': 0}
        self._latched_state: CollisionState | None = None
        self._first_tick = True
        self.commands_sent = 0
        self._command_pub = self.create_publisher(JointState, names.MANAGEMENT_COMMAND,
                                                  qos.COMMAND)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                                      qos.DIAGNOSTICS)
        self._managed_pub = self.create_publisher(DiagnosticArray, names.MANAGED_CABLES,
                                                  qos.STATE)
        self.ready = ReadyAnnouncer(self, {names.MANAGEMENT_COMMAND: self._command_pub,
                                           names.MANAGED_CABLES: self._managed_pub},
                                    values['expected_subscribers'])
        self._published_managed = ()
        self._managed_pub.publish(managed_cables.to_msg(0, ()))
        self._managed_stamp_ns = 0
        self.create_timer(values['managed_republish_s'], self._republish_managed,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._residuals_cdr = ResidualsCdr()
        self.create_subscription(DiagnosticArray, names.COLLISION_STATE, self._on_state,
                                 qos.STATE)
        self.create_subscription(Float64MultiArray, names.COLLISION_RESIDUALS,
                                 self._on_residuals,
                                 qos.sensor_stream('reliable', values['latest_only']), raw=True)
        self._measured_cdr = JointStateCdr(names.CABLE_NAMES)
        self._pose_cdr = PoseStampedCdr()
        self._command_cdr = ManagementCommandCdr()
        sensor_qos = qos.sensor_stream(values['sensor_qos'], values['latest_only'])
        self.create_subscription(JointState, names.CABLES_MEASURED, self._on_measured,
                                 sensor_qos, raw=True)
        self.create_subscription(PoseStamped, names.DESIRED_POSE, self._on_pose, sensor_qos,
                                 raw=True)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(1.0, self._publish_diagnostics)

    def _on_param(self, name: str, value) -> None:
        self._values[name] = value
        self._core.params = core_params(ArbiterParams, self._values)

    def _refuse(self, stream: str, error: Exception) -> None:
        self.refused[stream] += 1
        self.get_logger().warning(f'{stream}: refused ({error})', throttle_duration_sec=1.0)

    def _on_residuals(self, raw: bytes) -> None:
        """Take serialised residuals (layout: cdpr_msgs_py.residuals), validated on decode."""
        try:
            residuals = self._residuals_cdr.decode(raw)
        except MessageError as error:
            self._refuse('residuals', error)
            return
        self._add('residuals', residuals.stamp_ns, residuals)

    def _on_state(self, msg: DiagnosticArray) -> None:
        """Take the monitor's latched collision state: kept to resume from on the first tick."""
        try:
            self._latched_state = CollisionState.from_msg(msg)
        except MessageError as error:
            self._refuse('state', error)

    def _resume(self, t: float, measured: dict) -> None:
        """First tick after a (re)start: pick up the management the collision state shows."""
        self._first_tick = False
        state = self._latched_state
        if state is None or state.cable == 0 or state.management is None \
                or state.strategy == 0:
            return
        c = state.cable - 1
        self._core.resume(t, state.cable, state.phase, state.strategy, *state.management,
                          float(measured['effort'][c]), float(measured['position'][c]),
                          state.severity, state.t_ended)
        if self._core.managed:
            tau_max, factor, delta_q = state.management
            self.get_logger().info(
                f'resumed management of cable {state.cable} ({state.phase.label}, strategy '
                f'{state.strategy}) from the collision state: tau_max {tau_max:.2f} N, '
                f'factor {factor:.3f}, delta_q {delta_q:.5f} rad')

    def _on_measured(self, raw: bytes) -> None:
        """Take a serialised JointState: encoder length [m], tau_m [N] per cable_1..8."""
        try:
            stamp_ns, arrays = self._measured_cdr.decode(raw, ('position', 'effort'))
        except MessageError as error:
            self._refuse('measured', error)
            return
        self._add('measured', stamp_ns, arrays)

    def _on_pose(self, raw: bytes) -> None:
        """Take a serialised PoseStamped: p_d [m], R_d in world."""
        try:
            stamp_ns, pose = self._pose_cdr.decode(raw)
        except MessageError as error:
            self._refuse('pose', error)
            return
        self._add('pose', stamp_ns, pose)

    def _add(self, stream: str, stamp_ns: int, sample) -> None:
        verdict = self._time_guard.check(stamp_ns, stream)
        if verdict is StampVerdict.STALE:
            return
        if verdict is StampVerdict.JUMP:
            self.get_logger().warning(self._time_guard.describe(stamp_ns))
            self._core.reset()
            self._pairer.reset()
        for stamp, samples in self._pairer.add(stream, stamp_ns, sample):
            measured = samples['measured']
            if self._first_tick:
                self._resume(stamp / NS_PER_S, measured)
            residuals = samples['residuals']
            command, events = self._core.step(
                stamp / NS_PER_S, residuals, measured['effort'], measured['position'],
                *samples['pose'], stamp_ns=stamp, tau_d=measured['effort'] - residuals.dtau)
            self._events.write(events)      # before the command: a command seen is on record
            self._command_pub.publish(self._command_cdr.encode(command))
            self.commands_sent += 1
            self._publish_managed(stamp)

    def _publish_managed(self, stamp_ns: int) -> None:
        """Latch the managed cables when they changed (nothing to compare while idle)."""
        if not self._published_managed and not self._core.managed:
            return
        managed = self._core.managed_cables()
        if managed != self._published_managed:
            self._managed_pub.publish(managed_cables.to_msg(stamp_ns, managed))
            self._published_managed = managed
            self._managed_stamp_ns = stamp_ns

    def _republish_managed(self) -> None:
        """Repeat the latched state, also when nothing is managed.

        A restarted monitor waits for it before its first tick.
        """
        self._managed_pub.publish(managed_cables.to_msg(self._managed_stamp_ns,
                                                        self._published_managed))

    def _on_enable(self, request, response):
        self._core.set_enabled(request.data)
        if not request.data:
            self.get_logger().warning('management disabled: nominal command from now on')
        response.success = True
        response.message = 'management enabled' if request.data else 'management disabled'
        return response

    def _on_reset(self, request, response):
        self._core.reset()
        self.get_logger().warning('management reset: nominal command, state cleared')
        response.success = True
        response.message = 'reset'
        return response

    def _publish_diagnostics(self) -> None:
        values = {'commands': self.commands_sent, 'unpaired_dropped': self._pairer.dropped,
                  'time_jumps': self._time_guard.jumps, 'stale_dropped': self._time_guard.stale,
                  'enabled': self._core.enabled, 'mode': self._core.params.mode,
                  'managed': self._core.managed,
                  **{f'refused_{k}': v for k, v in self.refused.items()}}
        bad = self._pairer.dropped or any(self.refused.values()) or not self._core.enabled
        publish_status(self, self._diagnostics_pub, bad,
                       'disabled' if not self._core.enabled else
                       'inputs refused or dropped' if bad else 'ok', values)

    def destroy_node(self):
        self._events.close()
        return super().destroy_node()


def main(args=None):
    """Console entry: `ros2 run cdpr_collision arbiter`."""
    return run_node(ArbiterNode, args)
