"""One control tick of the CDPR (Fig. 2 of the paper without the collision blocks; no rclpy).

trajectory -> (p_d, R_d, v_d, v_dot_d) -> IGM (l_d, W_d, u_d) -> IDM eq. (4) -> tension
distribution eq. (5)-(6) with the management tau_max -> IGEM (q_d from l_d and tau_d) + the
management delta_q -> joint PID eq. (1), (3) scaled by the feedback factor -> eq. (7).

Desired winch rates: `q_d = (L0 - l_u) / r_d`, `l_u = l_d / s`, `s = 1 + tau_d / ES`, so
`q_dot_d = -(l_dot_d - l_u tau_dot_d / ES) / (s r_d)` with `l_dot_d = -W^T v_d` exact and
`tau_dot_d` a backward difference over one tick, clamped to +-`tension_rate_limit` [N/s] so a
step of tau_d (a management ramp restarting, a switch to the relaxed distribution) cannot kick
the PID through its derivative term. `q_ddot_d` is the backward difference of the rigid part
`-l_dot_d / (s r_d)` (tension steps excluded for the same reason). Both differences are 0 when
the previous tick is not exactly one `dt` back (first tick, a jump in t).
"""

import math
from typing import NamedTuple

from cdpr_control.dynamics import InverseDynamics
from cdpr_control.joint_control import JointController, JointGains
from cdpr_control.kinematics import cable_lengths_and_wrench
from cdpr_control.tension import TdaStatus, TensionDistributor
import numpy as np

_add_reduce = np.add.reduce


class ControllerInputError(ValueError):
    """A controller input (q, q_dot, t) is malformed; the message names the field."""


class ControllerOutput(NamedTuple):
    """Everything one tick computes (arrays 0-based over cables 1..8)."""

    torque: np.ndarray      # (8,) [N m] winch torque command, eq. (7)
    l_d: np.ndarray         # (8,) [m] desired cable path lengths
    l_dot_d: np.ndarray     # (8,) [m/s]
    tau_d: np.ndarray       # (8,) [N] desired tensions
    q_d: np.ndarray         # (8,) [rad] desired winch angles, management delta_q included
    q_dot_d: np.ndarray     # (8,) [rad/s]
    p_d: np.ndarray         # (3,) [m] desired platform position, world
    R_d: np.ndarray         # (3, 3) desired platform orientation
    twist_d: np.ndarray     # (6,) [m/s, rad/s] desired twist, world
    unit_d: np.ndarray      # (3, 8) desired cable unit vectors (anchor -> pulley)
    gamma_c: np.ndarray     # (8,) [N m] joint PID torque before the feedback factor
    tda_flag: TdaStatus     # tension distribution outcome (0 = nominal)
    saturated: np.ndarray   # (8,) bool, torque limited by eq. (7)


def _checked(q, q_dot):
    """q, q_dot as (8,) float arrays; ControllerInputError naming the first bad one."""
    q, q_dot = np.asarray(q, dtype=float), np.asarray(q_dot, dtype=float)
    if q.shape != (8,) or q_dot.shape != (8,) or not math.isfinite(
            _add_reduce(q) + _add_reduce(q_dot)):
        for field, array in (('q', q), ('q_dot', q_dot)):
            if array.shape != (8,):
                raise ControllerInputError(f'{field}: expected 8 values, got shape '
                                           f'{array.shape}')
            if not np.isfinite(array).all():
                raise ControllerInputError(f'{field}: values must be finite')
    return q, q_dot


class ControllerCore:
    """The controller of one robot along one trajectory, one `step` per tick of `dt` [s]."""

    def __init__(self, robot, trajectory, gains: JointGains = JointGains(), dt: float = 1e-3,
                 tension_rate_limit: float = 50.0):
        """Build IDM, tension distributor and joint controller for `robot` (RobotParams)."""
        self.robot = robot
        self.trajectory = trajectory
        self.dt = float(dt)
        self._dynamics = InverseDynamics(robot)
        self._distributor = TensionDistributor(robot)
        self._joints = JointController(robot, gains, dt)
        self._es = np.array(robot.es)
        self._inv_drum = 1.0 / np.array(robot.drum_radius)
        self._zero_angle = np.array(robot.zero_angle_length) * self._inv_drum   # L0 / r_d [rad]
        # Scalars as (8,) arrays: an array-array operation costs less than one with a scalar.
        self._inv_dt = np.full(8, 1.0 / self.dt)
        # tau_dot_d / ES [1/s] = (tau_d - tau_d,prev) / (dt ES), clamped at +-limit / ES
        self._inv_dt_es = self._inv_dt / self._es
        self._strain_rate_limit = float(tension_rate_limit) / self._es
        self._negative_strain_rate_limit = -self._strain_rate_limit
        self._zeros = np.zeros(8)
        self._tau_max = np.array(robot.tension_max)
        self._previous = None   # (t, tau_d, q_dot_d) of the last tick
        self._seen_mgmt = None  # (delta_q, feedback_factor, tau_max, is nominal) last seen

    @property
    def gains(self) -> JointGains:
        """Joint PID gains in use."""
        return self._joints.gains

    def set_gains(self, gains: JointGains):
        """Use new joint PID gains from the next tick."""
        self._joints.set_gains(gains)

    def reset(self):
        """Forget the previous tick and the PID integral (bumpless restart)."""
        self._previous = None
        self._joints.reset()

    def _is_nominal(self, mgmt) -> bool:
        """Tell whether `mgmt` is the nominal command.

        The answer is kept while its arrays are the same objects (ManagementCommandCdr gives a
        repeated command's arrays again).
        """
        seen = self._seen_mgmt
        if (seen is None or seen[0] is not mgmt.delta_q or seen[1] is not mgmt.feedback_factor
                or seen[2] is not mgmt.tau_max):
            seen = self._seen_mgmt = (mgmt.delta_q, mgmt.feedback_factor, mgmt.tau_max,
                                      mgmt.is_nominal(self._tau_max))
        return seen[3]

    def step(self, t, q, q_dot, mgmt=None) -> ControllerOutput:
        """Compute tick at trajectory time t [s] from winch angles q [rad], rates q_dot [rad/s].

        `mgmt` is a cdpr_msgs_py.management.ManagementCommand or None (nominal command).
        """
        t = float(t)
        if not math.isfinite(t):
            raise ControllerInputError(f't: must be finite, got {t}')
        q, q_dot = _checked(q, q_dot)
        if mgmt is None or self._is_nominal(mgmt):
            # no delta_q, factor 1, the robot's tension bounds: the defaults, same numbers
            delta_q = factor = tau_max = None
        else:
            delta_q, factor = mgmt.delta_q, mgmt.feedback_factor
            tau_max = np.minimum(mgmt.tau_max, self._tau_max)
        position, rotation, _, twist, twist_rate = self.trajectory.sample(t)
        l_d, wrench = cable_lengths_and_wrench(self.robot, position, rotation)
        w_ext = self._dynamics.required_wrench(rotation, twist, twist_rate)
        tda = self._distributor.distribute(wrench, w_ext, None, tau_max)
        tau_d = tda.tensions
        shortening = np.dot(twist, wrench)    # -l_dot_d = W^T v_d
        l_dot_d = -shortening
        inv_stretch = self._es / (self._es + tau_d)    # 1 / s = 1 / (1 + tau_d / ES)
        scale = inv_stretch * self._inv_drum           # 1 / (s r_d) [rad/m]
        unstretched_angle = l_d * scale                # l_u / r_d [rad]
        q_d = self._zero_angle - unstretched_angle
        rigid_rate = shortening * scale
        previous = self._previous
        if previous is not None and abs(t - previous[0] - self.dt) < 0.5 * self.dt:
            strain_rate = np.minimum(np.maximum((tau_d - previous[1]) * self._inv_dt_es,
                                                self._negative_strain_rate_limit),
                                     self._strain_rate_limit)    # tau_dot_d / ES [1/s]
            q_dot_d = rigid_rate + unstretched_angle * inv_stretch * strain_rate
            q_ddot_d = (rigid_rate - previous[2]) * self._inv_dt
        else:
            q_dot_d = rigid_rate
            q_ddot_d = self._zeros
        self._previous = (t, tau_d, rigid_rate)
        if delta_q is not None:
            q_d = q_d + delta_q
        command = self._joints.step(q_d, q_dot_d, q_ddot_d, q, q_dot, tau_d, factor)
        return ControllerOutput(
            command.torque, l_d, l_dot_d, tau_d, q_d, q_dot_d, position, rotation, twist,
            wrench[:3], command.gamma_c, tda.status, command.saturated)
