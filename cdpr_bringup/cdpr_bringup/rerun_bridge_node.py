"""Live rerun bridge (node ``rerun_bridge``, ``cdpr view`` without a bag).

Subscribes ``collision/residuals``, ``cables/measured``, ``cables/desired``,
``platform/desired_pose``, ``management/command``, ``sim/contact`` and ``sim/contact_point``
(relative names, node namespace) and logs them on the ``sim_time`` timeline [s] (the tick
stamps) with the blueprint of :mod:`cdpr_bringup.rerun_view`: plots every ``plot_every``
ticks, the 3D scene at ``scene_rate_hz`` of sim time. The logging lives in :class:`LiveView`
(no rclpy); the node only converts messages and forwards them.
"""

import argparse
import signal
import sys
import time

from cdpr_bringup import rerun_view
from cdpr_control.kinematics import quaternion_from_rotation
from cdpr_control.robot import load_robot
from cdpr_msgs_py import convert, names
from cdpr_msgs_py.collision_state import CollisionState, Phase
from cdpr_msgs_py.convert import MessageError
from cdpr_msgs_py.management import ManagementCommand
from cdpr_msgs_py.qos import qos_for
from cdpr_msgs_py.residuals import Residuals
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
import rerun as rr
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

PLOT_EVERY = 5
HANDLED = (int(Phase.DETECTED), int(Phase.MANAGING))


class LiveView:
    """Log live samples into a rerun recording; times are tick stamps [ns]."""

    def __init__(self, recording: rr.RecordingStream, robot, plot_every: int = PLOT_EVERY,
                 scene_rate_hz: float = rerun_view.SCENE_RATE_HZ) -> None:
        if plot_every < 1:
            raise ValueError(f'plot_every: expected >= 1, got {plot_every}')
        if not scene_rate_hz > 0.0:
            raise ValueError(f'scene_rate_hz: expected > 0, got {scene_rate_hz}')
        self.recording, self.robot = recording, robot
        self.plot_every, self.scene_period_ns = plot_every, int(1e9 / scene_rate_hz)
        self.collided = -1
        self._ticks = 0
        self._last_scene_ns = None
        self._tau = {'measured': None, 'desired': None}
        self._hand_force = None
        self._contact_point = None
        rerun_view.log_static_scene(recording, robot)

    def _at(self, stamp_ns: int) -> None:
        self.recording.set_time(rerun_view.TIMELINE, duration=stamp_ns * 1e-9)

    def _scalar(self, path: str, values) -> None:
        self.recording.log(path, rr.Scalars(np.atleast_1d(np.asarray(values, dtype=float))))

    def residuals(self, stamp_ns: int, dtau, g, f_eq, phase_code: int, cable: int) -> None:
        """One tick of the monitor: dtau, g (8,) [N], f_eq (3,) [N], verdict phase / cable."""
        self.collided = cable - 1 if (phase_code in HANDLED and cable) else -1
        self._ticks += 1
        if self._ticks % self.plot_every:
            return
        self._at(stamp_ns)
        threshold = rerun_view.DETECTION_THRESHOLD_N
        self._scalar('plots/dtau/cables', dtau)
        self._scalar('plots/dtau/plus_T_h', threshold)
        self._scalar('plots/dtau/minus_T_h', -threshold)
        self._scalar('plots/g/cables', g)
        self._scalar('plots/f_eq/norm', float(np.linalg.norm(f_eq)))
        self._scalar('plots/f_eq/severe_10N', rerun_view.SEVERE_THRESHOLD_N)
        self._scalar('plots/f_eq/end_5N', rerun_view.END_THRESHOLD_N)
        if self._hand_force is not None:
            self._scalar('plots/f_eq/hand_force', float(np.linalg.norm(self._hand_force)))
        shown = self.collided if self.collided >= 0 else int(np.argmax(np.abs(dtau)))
        for kind, path in (('measured', 'plots/tension/tau_m'),
                           ('desired', 'plots/tension/tau_d')):
            if self._tau[kind] is not None:
                self._scalar(path, self._tau[kind][shown])

    def tensions(self, kind: str, effort) -> None:
        """Log the latest tensions [N], (8,); ``kind`` 'measured' or 'desired'."""
        if kind not in self._tau:
            raise ValueError(f"kind: expected 'measured' or 'desired', got {kind!r}")
        self._tau[kind] = np.asarray(effort, dtype=float)

    def management(self, stamp_ns: int, delta_q, factor, tau_max) -> None:
        """Log the management command of a tick.

        (8,) each: delta_q [rad], factor [0..1], tau_max [N].
        """
        if self._ticks % self.plot_every or self.collided < 0:
            return
        self._at(stamp_ns)
        c = self.collided
        self._scalar('plots/management/tau_max', tau_max[c])
        self._scalar('plots/management/factor', factor[c])
        self._scalar('plots/management/delta_q', delta_q[c])

    def contact(self, force, point=None) -> None:
        """Log the simulated hand force (3,) [N] and, when known, its contact point (3,) [m]."""
        self._hand_force = np.asarray(force, dtype=float)
        if point is not None:
            self._contact_point = np.asarray(point, dtype=float)

    def pose(self, stamp_ns: int, position, rotation) -> None:
        """Desired platform pose; logs the 3D scene at most every scene period."""
        if self._last_scene_ns is not None and \
                0 <= stamp_ns - self._last_scene_ns < self.scene_period_ns:
            return
        self._last_scene_ns = stamp_ns
        self._at(stamp_ns)
        rerun_view.log_scene_frame(self.recording, self.robot, position, rotation,
                                   quaternion_from_rotation(rotation), self.collided,
                                   self._hand_force)
        if self._contact_point is not None:
            self.recording.log('world/contact_point', rr.Points3D(
                [self._contact_point], radii=0.03, colors=[(20, 150, 60)]))

    def event(self, stamp_ns: int, text: str) -> None:
        """Log a line in the events log."""
        self._at(stamp_ns)
        self.recording.log('events', rr.TextLog(text))


def bridge(robot, save: str | None, namespace: str, duration_s: float | None,
           ros_args=None) -> int:
    """Run the live bridge until SIGINT / SIGTERM (or ``duration_s``); returns the exit code."""
    stop = []
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, lambda *_: stop.append(True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    recording = rerun_view.open_recording(save)
    node = None
    try:
        node = RerunBridgeNode(LiveView(recording, robot), namespace=namespace)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop and (end is None or time.monotonic() < end):
            executor.spin_once(timeout_sec=0.1)
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        recording.flush()
        recording.disconnect()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


class RerunBridgeNode(Node):
    """Thin node: convert and validate each message, forward it to :class:`LiveView`."""

    def __init__(self, view: LiveView, **kwargs) -> None:
        super().__init__('rerun_bridge', **kwargs)
        self.view = view
        self._phase = None
        self._point = None
        subscriptions = (
            (Float64MultiArray, names.COLLISION_RESIDUALS, self._on_residuals),
            (JointState, names.CABLES_MEASURED, lambda m: self._on_tensions('measured', m)),
            (JointState, names.CABLES_DESIRED, lambda m: self._on_tensions('desired', m)),
            (PoseStamped, names.DESIRED_POSE, self._on_pose),
            (JointState, names.MANAGEMENT_COMMAND, self._on_management),
            (WrenchStamped, names.SIM_CONTACT, self._on_contact),
            (PointStamped, names.SIM_CONTACT_POINT, self._on_contact_point),
            (DiagnosticArray, names.COLLISION_STATE, self._on_state))
        self._bridge_subscriptions = [self.create_subscription(t, n, cb, qos_for(n))
                                      for t, n, cb in subscriptions]

    def _guard(self, forward) -> None:
        try:
            forward()
        except (MessageError, TypeError, ValueError) as err:
            self.get_logger().warning(f'dropped a message: {err}', throttle_duration_sec=2.0)

    def _on_residuals(self, msg) -> None:
        def forward():
            r = Residuals.from_msg(msg)
            self.view.residuals(r.stamp_ns, r.dtau, r.g, r.f_eq, r.phase_code, r.cable)
        self._guard(forward)

    def _on_tensions(self, kind: str, msg) -> None:
        self._guard(lambda: self.view.tensions(kind, convert.joint_state_to_arrays(
            msg, names.CABLE_NAMES, ('effort',))['effort']))

    def _on_pose(self, msg) -> None:
        def forward():
            p, rotation = convert.pose_to_arrays(msg)
            self.view.pose(convert.stamp_to_ns(msg.header.stamp), p, rotation)
        self._guard(forward)

    def _on_management(self, msg) -> None:
        def forward():
            cmd = ManagementCommand.from_msg(msg)
            self.view.management(cmd.stamp_ns, cmd.delta_q, cmd.feedback_factor, cmd.tau_max)
        self._guard(forward)

    def _on_contact(self, msg) -> None:
        self._guard(lambda: self.view.contact(convert.wrench_to_arrays(msg)[0], self._point))

    def _on_contact_point(self, msg) -> None:
        def forward():
            self._point = convert.point_to_array(msg)
        self._guard(forward)

    def _on_state(self, msg) -> None:
        def forward():
            state = CollisionState.from_msg(msg)
            if state.phase != self._phase:
                self._phase = state.phase
                self.view.event(state.stamp_ns, f'phase {state.phase.name.lower()}, cable '
                                f'{state.cable}, severity {state.severity.name.lower()}')
        self._guard(forward)


def main(args=None) -> int:
    """Console script ``rerun_bridge [--save FILE.rrd] [--robot FILE] [--duration S]``."""
    argv = sys.argv[1:] if args is None else list(args)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    parser = argparse.ArgumentParser(prog='rerun_bridge', description=__doc__.split('\n\n')[0])
    parser.add_argument('--save', default=None, metavar='FILE.rrd')
    parser.add_argument('--robot', default=None, help='robot YAML (default: craft.yaml)')
    parser.add_argument('--namespace', default=names.DEFAULT_NAMESPACE)
    parser.add_argument('--duration', type=float, default=None)
    parsed = parser.parse_args(argv[:len(argv) - len(ros_args)])
    robot = load_robot(parsed.robot or rerun_view.analyze.default_robot_file())
    return bridge(robot, parsed.save, parsed.namespace, parsed.duration,
                  ['rerun_bridge', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
