"""`monitor` node: residuals, verdict and collision state from stamped tensions and pose.

Subscribes `cables/measured` (tau_m = effort), `cables/desired` (tau_d = effort),
`platform/desired_pose` and `cables/held` (the bridge's mask of the readings it holds in place
of non-finite ones, `cdpr_msgs_py.held_readings`; not with `held_mask: false`), paired by
header.stamp; optionally `management/command` (to show the strategy). Publishes
`collision/residuals` every paired tick, `collision/state` (latched) on change and at 10 Hz
(with the last management command heard for the collided cable, which a restarted arbiter
resumes from), `/diagnostics` at 1 Hz. Input stamps jumping back (a looped replay) reset the
core and the pairing (`cdpr_msgs_py.time_jump`).

Restart pickup: the node reads the arbiter's latched `management/managed` and, on its first
tick, rebuilds the records of the cables under management (`CollisionMonitor.restore`), so a
restarted monitor neither detects them anew nor reports idle (which would make the arbiter
recover). While an arbiter publishes it, ticks paired before that sample arrived are dropped
for at most `restore_wait_s` (steady time from the node start; then the monitor starts idle);
it starts idle at once with no arbiter in the graph (a bag replayed into the monitor alone) or
when its first tick is the start of a run (t < 0.1 s: nothing can be under management yet).
Core: `monitor_core.CollisionMonitor` (with its `sensor_health.SensorHealth`).
"""

import math

from cdpr_collision.identification import RANKINGS
from cdpr_collision.monitor_core import CollisionMonitor, IDENTIFICATION_METHODS, MonitorParams
from cdpr_collision.node_common import (
    core_check, core_params, core_spec, EventSink, publish_status
)
from cdpr_collision.pairing import StampPairer
from cdpr_collision.sensor_health import SensorHealthParams
from cdpr_control.kinematics import cable_unit_vectors_batch
from cdpr_control.robot import load_robot
from cdpr_msgs_py import held_readings, managed_cables, names, qos
from cdpr_msgs_py.collision_state import CollisionState, Phase, Severity
from cdpr_msgs_py.convert import JointStateCdr, MessageError, PoseStampedCdr
from cdpr_msgs_py.management import ManagementCommand, ManagementCommandCdr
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

_PHASE_CODES = {member.label: int(member) for member in Phase}       # MonitorState labels
_SEVERITY_CODES = {member.label: int(member) for member in Severity}
NS_PER_S = 1e9     # t [s] = stamp_ns / NS_PER_S (true division: 5430000000 -> 5.43 exactly)
RUN_START_S = 0.1  # [s] a first tick before this is the start of a run, not a restart
_MONITOR, _SENSORS = MonitorParams(), SensorHealthParams()   # the core defaults
PARAMS = (
    ParameterSpec('robot_file', 'craft', 'robot YAML: a name in cdpr_bringup/config or a path',
                  read_only=True),
    ParameterSpec('events_file', '', "events.jsonl to append to ('' = off)", read_only=True),
    LATEST_ONLY,
    ParameterSpec('pairing_depth', 1000, 'stamps buffered while pairing the inputs',
                  'stamps', 1, 10000, read_only=True),
    ParameterSpec('held_mask', True, "pair every tick with the bridge's cables/held mask "
                  '(false: a source without it, e.g. a bag recorded before it; no reading is '
                  'then taken as held)', read_only=True),
    core_spec(_MONITOR, 'detection_threshold_n', 'T_h, eq. (9)', 'N', 0.1, 1000.0),
    core_spec(_MONITOR, 'detection_samples', 'consecutive ticks above T_h (1 = paper)', 'ticks',
              1, 1000),
    core_spec(_MONITOR, 'identification_window_s', 'averaging after detection (0 = paper)',
              's', 0.0, 5.0),
    core_spec(_MONITOR, 'identification_lead_s', 'the averaging starts this long before '
              'detection (0 = paper)', 's', 0.0, 2.0),
    core_spec(_MONITOR, 'identification_method', 'wrench-consistency fit or the paper '
              'composite rule', choices=IDENTIFICATION_METHODS),
    core_spec(_MONITOR, 'baseline_window_s', 'median dtau over this window is subtracted before '
              'identifying (0 = none)', 's', 0.0, 2.0),
    core_spec(_MONITOR, 'baseline_gap_s', 'the baseline window ends this long before detection',
              's', 0.0, 2.0),
    core_spec(_MONITOR, 'secondary_fit_ratio', 'a second detection an active collision fits '
              'this much as well as a new cable is that collision evolving (0 = off)', '',
              0.0, 100.0),
    core_spec(_MONITOR, 'desired_fall_share', 'while cables are managed, a detection whose tau_d '
              'fell by this share of its residual rise is a tension lag (0 = off)', '',
              0.0, 100.0),
    core_spec(_MONITOR, 'slack_guard_n', 'while a collision is on record, no second '
              'detection while an unmanaged cable reads below this (slack; 0 = off)', 'N',
              0.0, 100.0),
    core_spec(_MONITOR, 'pair_check_s', 'a name of low confidence is checked against its '
              'diagonal partner this long after identification, before classifying (0 = off)',
              's', 0.0, 5.0),
    core_spec(_MONITOR, 'severe_hold_s', 'severe needs |f_eq| above severe_threshold_n this '
              'long', 's', 0.0, 5.0),
    core_spec(_MONITOR, 'severe_threshold_n', '|f_eq| above which a collision is severe', 'N',
              0.1, 1000.0),
    core_spec(_MONITOR, 'classification_window_s', 'max |f_eq| window after identification',
              's', 0.0, 5.0),
    core_spec(_MONITOR, 'end_threshold_n', '|U_d dtau| below which the contact may have ended',
              'N', 0.1, 1000.0),
    core_spec(_MONITOR, 'end_cable_threshold_n', '|dtau| of the collided cable (low-passed) '
              'below which the contact may have ended', 'N', 0.0, 1000.0),
    core_spec(_MONITOR, 'end_hold_s', 'time both must stay below their thresholds', 's',
              0.0, 60.0),
    core_spec(_MONITOR, 'recovery_time_s', 'a cable stays excluded after its end (= arbiter)',
              's', 0.0, 60.0),
    core_spec(_MONITOR, 'g_ranking', 'identification ranks cables by signed g or by abs(g)',
              choices=RANKINGS),
    core_spec(_MONITOR, 'secondary_holdoff_s', 'pattern learning after an identification', 's',
              0.0, 10.0),
    core_spec(_SENSORS, 'sensor_spike_step_n', 'a tension step above this in one tick is a '
              'sensor spike (0 = off)', 'N', 0.0, 1000.0),
    core_spec(_SENSORS, 'sensor_spike_company_s', 'a spike is no fault when another cable '
              'stepped by half the spike bound within this', 's', 0.0, 1.0),
    core_spec(_SENSORS, 'sensor_dropout_threshold_n', 'a reading below this is a dropout while '
              'tau_d is above sensor_dropout_expected_n (0 = off)', 'N', 0.0, 100.0),
    core_spec(_SENSORS, 'sensor_dropout_expected_n', 'tau_d above which a near-zero reading is '
              'a dropout', 'N', 0.0, 1000.0),
    core_spec(_SENSORS, 'sensor_dropout_hold_s', 'a dropout needs the low reading this long '
              '(at once after a jump)', 's', 0.0, 10.0),
    core_spec(_SENSORS, 'sensor_dropout_step_n', 'a dropout is a fall by more than this in one '
              'tick (a cable going slack falls gradually)', 'N', 0.0, 1000.0),
    core_spec(_SENSORS, 'sensor_noise_std_n', 'dynamometer noise std; > 0 enables the stuck '
              'check (0 = readings may repeat)', 'N', 0.0, 100.0),
    core_spec(_SENSORS, 'sensor_stuck_hold_s', 'bit-identical readings this long are a stuck '
              'sensor', 's', 0.0, 10.0),
    core_spec(_SENSORS, 'sensor_readmit_hold_s', 'a faulty cable is re-admitted after this long '
              'without a flag', 's', 0.0, 60.0),
    ParameterSpec('restore_wait_s', 3.0, "steady time from the start to wait for the arbiter's "
                  'managed cables before processing ticks (0 = start idle at once)', 's',
                  0.0, 60.0, read_only=True),
    SENSOR_QOS,
    TIME_JUMP_TOLERANCE,
    EXPECTED_SUBSCRIBERS,
)


class MonitorNode(Node):
    """Thin wrapper around CollisionMonitor."""

    def __init__(self, **kwargs):
        super().__init__('monitor', **kwargs)
        self._values = declare_parameters(self, PARAMS, self._on_param,
                                          core_check(MonitorParams, SensorHealthParams))
        values = self._values
        self._robot = load_robot(resolve_named('robot', values['robot_file']))
        self._core = CollisionMonitor(self._robot, core_params(MonitorParams, values),
                                      core_params(SensorHealthParams, values))
        streams = ('measured', 'desired', 'pose') + (('held',) if values['held_mask'] else ())
        self._pairer = StampPairer(streams, values['pairing_depth'])
        self._events = EventSink(self, values['events_file'])
        self._time_guard = TimeJumpGuard.from_seconds(values['time_jump_tolerance_s'])
        self.refused = {'measured': 0, 'desired': 0, 'pose': 0, 'held': 0, 'management': 0,
                        'core': 0, 'managed': 0}
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._restore_deadline_ns = (self._steady.now().nanoseconds
                                     + round(values['restore_wait_s'] * 1e9))
        self._restore_pending = True
        self._managed_heard = None      # the arbiter's managed cables, until restored
        self._managed_topic = self.resolve_topic_name(names.MANAGED_CABLES)
        self.restore_dropped = 0
        self._last_stamp_ns = 0
        self._last_f_eq_norm = 0.0
        self._published_state = None
        self._strategy = {}
        self._command: ManagementCommand | None = None   # the last one heard
        self._nominal_tau_max = self._robot.tension_max.tolist()
        self._residuals_cdr = ResidualsCdr()
        self._residuals_pub = self.create_publisher(
            Float64MultiArray, names.COLLISION_RESIDUALS, qos.STREAM)
        self.ready = ReadyAnnouncer(self, {names.COLLISION_RESIDUALS: self._residuals_pub},
                                    values['expected_subscribers'])
        self._state_pub = self.create_publisher(DiagnosticArray, names.COLLISION_STATE,
                                                qos.STATE)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                                      qos.DIAGNOSTICS)
        self._tensions_cdr = JointStateCdr(names.CABLE_NAMES)
        sensor_qos = qos.sensor_stream(values['sensor_qos'], values['latest_only'])
        self.create_subscription(JointState, names.CABLES_MEASURED,
                                 lambda raw: self._on_tensions('measured', raw), sensor_qos,
                                 raw=True)
        self.create_subscription(JointState, names.CABLES_DESIRED,
                                 lambda raw: self._on_tensions('desired', raw), sensor_qos,
                                 raw=True)
        self._pose_cdr = PoseStampedCdr()
        self._management_cdr = ManagementCommandCdr()
        self.create_subscription(PoseStamped, names.DESIRED_POSE, self._on_pose, sensor_qos,
                                 raw=True)
        self.create_subscription(JointState, names.MANAGEMENT_COMMAND, self._on_management,
                                 qos.COMMAND, raw=True)
        if values['held_mask']:
            self._held_cdr = JointStateCdr(names.CABLE_NAMES, held_readings.FIELDS)
            self.create_subscription(JointState, names.CABLES_HELD, self._on_held, sensor_qos,
                                     raw=True)
        self.create_subscription(DiagnosticArray, names.MANAGED_CABLES, self._on_managed,
                                 qos.STATE)
        self.create_timer(0.1, self._publish_state)
        self.create_timer(1.0, self._publish_diagnostics)

    def _on_param(self, name: str, value) -> None:
        self._values[name] = value
        if name.startswith('sensor_'):
            self._core.sensor_health.set_params(core_params(SensorHealthParams, self._values))
        else:
            self._core.set_params(core_params(MonitorParams, self._values))

    def _refuse(self, stream: str, error: Exception) -> None:
        self.refused[stream] += 1
        self.get_logger().warning(f'{stream}: refused ({error})', throttle_duration_sec=1.0)

    def _on_tensions(self, stream: str, raw: bytes) -> None:
        """Take a serialised JointState; effort = tension [N] per cable_1..8."""
        try:
            stamp_ns, arrays = self._tensions_cdr.decode(raw, ('effort',))
            effort = arrays['effort']
        except MessageError as error:
            self._refuse(stream, error)
            return
        self._add(stream, stamp_ns, effort)

    def _on_pose(self, raw: bytes) -> None:
        """Take a serialised PoseStamped: p_d [m], R_d in world."""
        try:
            stamp_ns, pose = self._pose_cdr.decode(raw)
        except MessageError as error:
            self._refuse('pose', error)
            return
        self._add('pose', stamp_ns, pose)

    def _on_held(self, raw: bytes) -> None:
        """Take a serialised JointState; effort = held flag (1 / 0) per cable_1..8.

        It is the mask of the cables/measured message with the same stamp.
        """
        try:
            stamp_ns, arrays = self._held_cdr.decode(raw, held_readings.FIELDS)
            held = held_readings.from_flags(arrays['effort'])
        except ValueError as error:     # MessageError, HeldFlagError
            self._refuse('held', error)
            return
        self._add('held', stamp_ns, held)

    def _on_management(self, raw: bytes) -> None:
        """Take a serialised management JointState (layout: cdpr_msgs_py.management)."""
        try:
            command = self._management_cdr.decode(raw)
        except MessageError as error:
            self._refuse('management', error)
            return
        # The arbiter repeats its arrays tick after tick (nominal while idle); the decoder then
        # hands the same arrays back restamped, so the strategy stands as it is (also through
        # a time-jump reset)
        kept = self._strategy if self._command is not None \
            and command.tau_max is self._command.tau_max else None
        if not self._in_time(command.stamp_ns, 'management'):
            return
        self._command = command
        if kept is not None:
            self._strategy = kept
            return
        delta_q, tau_max = command.delta_q.tolist(), command.tau_max.tolist()
        factor, nominal = command.feedback_factor.tolist(), self._nominal_tau_max
        self._strategy = {c + 1: 2 if delta_q[c] != 0.0 else 1 for c in range(8)
                          if delta_q[c] != 0.0 or tau_max[c] < nominal[c] or factor[c] < 1.0}

    def _on_managed(self, msg: DiagnosticArray) -> None:
        """Take the arbiter's latched managed cables: kept until the first tick restores them.

        They are checked and refused when malformed also after that.
        """
        try:
            managed = managed_cables.from_msg(msg)[1]
        except MessageError as error:
            self._refuse('managed', error)
            return
        if self._restore_pending:
            self._managed_heard = managed

    def _restored(self, t: float) -> bool:
        """Before the first tick: restore the arbiter's managed cables once heard.

        False while still waiting for them (the tick is dropped).
        """
        if self._managed_heard is None and t >= RUN_START_S \
                and self._steady.now().nanoseconds < self._restore_deadline_ns \
                and self.count_publishers(self._managed_topic) > 0:
            self.restore_dropped += 1
            return False
        self._restore_pending = False
        if self._managed_heard is None:
            self.get_logger().warning('no managed cables heard from an arbiter: starting idle')
        elif self._managed_heard:
            self._core.restore(t, self._managed_heard)
            self.get_logger().info('restored the records of the managed cables ' + ', '.join(
                f'{m.cable} ({m.phase.label}, {m.severity.label})' for m in self._managed_heard))
        self._managed_heard = None
        return True

    def _in_time(self, stamp_ns: int, stream: str) -> bool:
        """Guard an input stamp [ns] of ``stream``: reset on a backward jump.

        False for a straggler.
        """
        verdict = self._time_guard.check(stamp_ns, stream)
        if verdict is StampVerdict.JUMP:
            self.get_logger().warning(self._time_guard.describe(stamp_ns))
            self._core.reset()
            self._pairer.reset()
            self._strategy = {}
            self._command = None
            self._last_stamp_ns = stamp_ns
            self._last_f_eq_norm = 0.0
            self._publish_state()
        return verdict is not StampVerdict.STALE

    def _add(self, stream: str, stamp_ns: int, sample) -> None:
        if not self._in_time(stamp_ns, stream):
            return
        for stamp, samples in self._pairer.add(stream, stamp_ns, sample):
            self._process(stamp, samples)

    def _process(self, stamp_ns: int, samples: dict) -> None:
        if self._restore_pending and not self._restored(stamp_ns / NS_PER_S):
            return
        position, rotation = samples['pose']
        # only the unit vectors (bit for bit cable_geometry's): ~5 us less than the full IGM
        unit = cable_unit_vectors_batch(self._robot, position[None], rotation[None])[0]
        try:
            out = self._core.step(stamp_ns / NS_PER_S, samples['measured'],
                                  samples['desired'], unit, samples.get('held'))
        except ValueError as error:
            self._refuse('core', error)
            return
        state = out.state
        strategy = self._strategy.get(state.cable, 0)
        self._events.write(out.events)      # before the verdict: a verdict seen is on record
        self._residuals_pub.publish(self._residuals_cdr.encode(
            stamp_ns, out.dtau, out.g, out.f_eq, _PHASE_CODES[state.phase], state.cable,
            _SEVERITY_CODES[state.severity], strategy))
        self._last_stamp_ns = stamp_ns
        self._last_f_eq_norm = math.sqrt(out.f_eq.dot(out.f_eq))   # np.linalg.norm's sum
        if (state, strategy) != self._published_state:
            self._publish_state()

    def collision_state(self) -> CollisionState:
        """Return the current state as the wire dataclass (times in seconds of trajectory).

        With it goes the last management command heard for its cable (what a restarted arbiter
        resumes from).
        """
        state = self._core.state
        command, c = self._command, state.cable - 1
        management = {} if command is None or c < 0 else {
            'tau_max': float(command.tau_max[c]),
            'feedback_factor': float(command.feedback_factor[c]),
            'delta_q': float(command.delta_q[c])}
        return CollisionState(
            self._last_stamp_ns, phase=state.phase, cable=state.cable,
            cable_max_dtau=state.cable_max_dtau, severity=state.severity,
            strategy=self._strategy.get(state.cable, 0), f_eq_norm=self._last_f_eq_norm,
            t_detected=state.t_detected, t_ended=state.t_ended, t=self._last_stamp_ns / NS_PER_S,
            **management)

    def _publish_state(self) -> None:
        state = self.collision_state()
        self._state_pub.publish(state.to_msg())
        self._published_state = (self._core.state, state.strategy)

    def _publish_diagnostics(self) -> None:
        faults = self._core.sensor_health.faults
        values = {'paired': self._pairer.paired, 'unpaired_dropped': self._pairer.dropped,
                  'time_jumps': self._time_guard.jumps, 'stale_dropped': self._time_guard.stale,
                  'restore_dropped': self.restore_dropped,
                  **{f'refused_{k}': v for k, v in self.refused.items()},
                  'phase': self._core.state.phase,
                  'sensor_faults': ' '.join(f'{c}:{k}' for c, k in faults.items())}
        bad = self._pairer.dropped or any(self.refused.values())
        message = 'inputs refused or dropped' if bad else 'ok'
        if faults:
            message = f'tension sensor faults on cables {" ".join(map(str, faults))}' + (
                f'; {message}' if bad else '')
        publish_status(self, self._diagnostics_pub, bad or bool(faults), message, values)

    def destroy_node(self):
        self._events.close()
        return super().destroy_node()


def main(args=None):
    """Console entry: `ros2 run cdpr_collision monitor`."""
    return run_node(MonitorNode, args)
