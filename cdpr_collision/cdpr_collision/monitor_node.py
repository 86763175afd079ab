"""`monitor` node: residuals, verdict and collision state from stamped tensions and pose.

Subscribes `cables/measured` (tau_m = effort), `cables/desired` (tau_d = effort) and
`platform/desired_pose`, paired by header.stamp; optionally `management/command` (to show the
strategy). Publishes `collision/residuals` every paired tick, `collision/state` (latched) on
change and at 10 Hz, `/diagnostics` at 1 Hz. Core: `monitor_core.CollisionMonitor`.
"""


import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from cdpr_collision.identification import RANKINGS
from cdpr_collision.monitor_core import IDENTIFICATION_METHODS, CollisionMonitor, MonitorParams
from cdpr_collision.node_common import EventSink, core_params, publish_status
from cdpr_collision.pairing import StampPairer
from cdpr_control.kinematics import cable_geometry
from cdpr_control.robot import load_robot
from cdpr_msgs_py import names, qos
from cdpr_msgs_py.collision_state import CollisionState, Phase, Severity
from cdpr_msgs_py.convert import (
    Float64MultiArrayCdr, JointStateCdr, MessageError, PoseStampedCdr)
from cdpr_msgs_py.management import ManagementCommand
from cdpr_msgs_py.node_runtime import LATEST_ONLY, ParameterSpec, declare_parameters, run_node
from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.residuals import Residuals

_ZERO8, _ZERO3 = np.zeros(8), np.zeros(3)
NS_PER_S = 1e9     # t [s] = stamp_ns / NS_PER_S (true division: 5430000000 -> 5.43 exactly)
PARAMS = (
    ParameterSpec('robot_file', 'craft', 'robot YAML: a name in cdpr_bringup/config or a path',
                  read_only=True),
    ParameterSpec('events_file', '', "events.jsonl to append to ('' = off)", read_only=True),
    LATEST_ONLY,
    ParameterSpec('pairing_depth', 50, 'stamps buffered while pairing the three inputs',
                  'stamps', 1, 10000, read_only=True),
    ParameterSpec('detection_threshold_n', 5.0, 'T_h, eq. (9)', 'N', 0.1, 1000.0),
    ParameterSpec('detection_samples', 1, 'consecutive ticks above T_h (1 = paper)', 'ticks',
                  1, 1000),
    ParameterSpec('identification_window_s', 0.04, 'averaging after detection (0 = paper)',
                  's', 0.0, 5.0),
    ParameterSpec('identification_method', 'wrench', 'wrench-consistency fit or the paper '
                  'composite rule', choices=IDENTIFICATION_METHODS),
    ParameterSpec('baseline_window_s', 0.2, 'median dtau over this window is subtracted before '
                  'identifying (0 = none)', 's', 0.0, 2.0),
    ParameterSpec('baseline_gap_s', 0.2, 'the baseline window ends this long before detection',
                  's', 0.0, 2.0),
    ParameterSpec('secondary_fit_ratio', 1.5, 'a second detection an active collision fits '
                  'this much as well as a new cable is that collision evolving (0 = off)', '',
                  0.0, 100.0),
    ParameterSpec('severe_hold_s', 0.05, 'severe needs |f_eq| above severe_threshold_n this '
                  'long', 's', 0.0, 5.0),
    ParameterSpec('severe_threshold_n', 10.0, '|f_eq| above which a collision is severe', 'N',
                  0.1, 1000.0),
    ParameterSpec('classification_window_s', 0.2, 'max |f_eq| window after identification',
                  's', 0.0, 5.0),
    ParameterSpec('end_threshold_n', 5.0, '|f_eq| below which the contact may have ended', 'N',
                  0.1, 1000.0),
    ParameterSpec('end_hold_s', 1.0, 'time |f_eq| must stay below end_threshold_n', 's',
                  0.0, 60.0),
    ParameterSpec('recovery_time_s', 5.0, 'a cable stays excluded after its end (= arbiter)',
                  's', 0.0, 60.0),
    ParameterSpec('g_ranking', 'signed', 'identification ranks cables by signed g or by abs(g)',
                  choices=RANKINGS),
    ParameterSpec('secondary_holdoff_s', 0.3, 'pattern learning after an identification', 's',
                  0.0, 10.0),
)


class MonitorNode(Node):
    """Thin wrapper around CollisionMonitor."""

    def __init__(self, **kwargs):
        super().__init__('monitor', **kwargs)
        self._values = declare_parameters(self, PARAMS, self._on_param)
        values = self._values
        self._robot = load_robot(resolve_named('robot', values['robot_file']))
        self._core = CollisionMonitor(self._robot, core_params(MonitorParams, values))
        self._pairer = StampPairer(('measured', 'desired', 'pose'), values['pairing_depth'])
        self._events = EventSink(self, values['events_file'])
        self.refused = {'measured': 0, 'desired': 0, 'pose': 0, 'management': 0, 'core': 0}
        self._last_stamp_ns = 0
        self._last_f_eq_norm = 0.0
        self._published_state = None
        self._strategy = {}
        self._residuals_msg = Float64MultiArray()
        self._residuals_cdr = Float64MultiArrayCdr(Residuals(0, _ZERO8, _ZERO8, _ZERO3).to_msg())
        self._residuals_pub = self.create_publisher(
            Float64MultiArray, names.COLLISION_RESIDUALS, qos.STREAM)
        self._state_pub = self.create_publisher(DiagnosticArray, names.COLLISION_STATE,
                                                qos.STATE)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                                      qos.DIAGNOSTICS)
        self._tensions_cdr = JointStateCdr(names.CABLE_NAMES)
        stream = qos.stream_reader(values['latest_only'])
        self.create_subscription(JointState, names.CABLES_MEASURED,
                                 lambda raw: self._on_tensions('measured', raw), stream,
                                 raw=True)
        self.create_subscription(JointState, names.CABLES_DESIRED,
                                 lambda raw: self._on_tensions('desired', raw), stream,
                                 raw=True)
        self._pose_cdr = PoseStampedCdr()
        self._management_cdr = JointStateCdr(names.CABLE_NAMES)
        self.create_subscription(PoseStamped, names.DESIRED_POSE, self._on_pose, stream,
                                 raw=True)
        self.create_subscription(JointState, names.MANAGEMENT_COMMAND, self._on_management,
                                 qos.COMMAND, raw=True)
        self.create_timer(0.1, self._publish_state)
        self.create_timer(1.0, self._publish_diagnostics)

    def _on_param(self, name: str, value) -> None:
        self._values[name] = value
        self._core.set_params(core_params(MonitorParams, self._values))

    def _refuse(self, stream: str, error: Exception) -> None:
        self.refused[stream] += 1
        self.get_logger().warning(f'{stream}: refused ({error})', throttle_duration_sec=1.0)

    def _on_tensions(self, stream: str, raw: bytes) -> None:
        """A serialised JointState; effort = tension [N] per cable_1..8."""
        try:
            stamp_ns, arrays = self._tensions_cdr.decode(raw, ('effort',))
            effort = arrays['effort']
        except MessageError as error:
            self._refuse(stream, error)
            return
        self._add(stream, stamp_ns, effort)

    def _on_pose(self, raw: bytes) -> None:
        """A serialised PoseStamped: p_d [m], R_d in world."""
        try:
            stamp_ns, pose = self._pose_cdr.decode(raw)
        except MessageError as error:
            self._refuse('pose', error)
            return
        self._add('pose', stamp_ns, pose)

    def _on_management(self, raw: bytes) -> None:
        """A serialised management JointState (layout: cdpr_msgs_py.management)."""
        try:
            stamp_ns, arrays = self._management_cdr.decode(raw)
            command = ManagementCommand(stamp_ns, arrays['position'], arrays['velocity'],
                                        arrays['effort'])
        except MessageError as error:
            self._refuse('management', error)
            return
        nominal = self._robot.tension_max
        self._strategy = {c + 1: 2 if command.delta_q[c] != 0.0 else 1 for c in range(8)
                          if command.delta_q[c] != 0.0 or command.tau_max[c] < nominal[c]
                          or command.feedback_factor[c] < 1.0}

    def _add(self, stream: str, stamp_ns: int, sample) -> None:
        for stamp, samples in self._pairer.add(stream, stamp_ns, sample):
            self._process(stamp, samples)

    def _process(self, stamp_ns: int, samples: dict) -> None:
        position, rotation = samples['pose']
        unit = cable_geometry(self._robot, position, rotation).unit
        try:
            out = self._core.step(stamp_ns / NS_PER_S, samples['measured'],
                                  samples['desired'], unit)
        except ValueError as error:
            self._refuse('core', error)
            return
        state = out.state
        residuals = Residuals(stamp_ns, out.dtau, out.g, out.f_eq, int(Phase.parse(state.phase)),
                              state.cable, int(Severity.parse(state.severity)),
                              self._strategy.get(state.cable, 0))
        self._residuals_pub.publish(
            self._residuals_cdr.encode(residuals.to_msg(self._residuals_msg).data))
        self._last_stamp_ns = stamp_ns
        self._last_f_eq_norm = float(np.linalg.norm(out.f_eq))
        self._events.write(out.events)
        if (state, residuals.strategy) != self._published_state:
            self._publish_state()

    def collision_state(self) -> CollisionState:
        """The current state as the wire dataclass (times in seconds of trajectory)."""
        state = self._core.state
        return CollisionState(
            self._last_stamp_ns, phase=state.phase, cable=state.cable,
            cable_max_dtau=state.cable_max_dtau, severity=state.severity,
            strategy=self._strategy.get(state.cable, 0), f_eq_norm=self._last_f_eq_norm,
            t_detected=state.t_detected, t_ended=state.t_ended, t=self._last_stamp_ns / NS_PER_S)

    def _publish_state(self) -> None:
        state = self.collision_state()
        self._state_pub.publish(state.to_msg())
        self._published_state = (self._core.state, state.strategy)

    def _publish_diagnostics(self) -> None:
        values = {'paired': self._pairer.paired, 'unpaired_dropped': self._pairer.dropped,
                  **{f'refused_{k}': v for k, v in self.refused.items()},
                  'phase': self._core.state.phase}
        bad = self._pairer.dropped or any(self.refused.values())
        publish_status(self, self._diagnostics_pub, bad,
                       'inputs refused or dropped' if bad else 'ok', values)

    def destroy_node(self):
        self._events.close()
        return super().destroy_node()


def main(args=None):
    """Console entry: `ros2 run cdpr_collision monitor`."""
    return run_node(MonitorNode, args)
