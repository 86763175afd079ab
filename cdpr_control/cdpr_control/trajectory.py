"""Multi-phase fifth-order polynomial platform trajectory (no rclpy).

Each phase moves position `p` [m] (`world`) and roll-pitch-yaw `rpy` [rad] from the previous
waypoint to its own with `x(t) = x_a + (x_b - x_a) s(tau)`, `s = 10 tau^3 - 15 tau^4 + 6 tau^5`,
`tau = (t - t_a) / T`: zero velocity and acceleration at both ends. The twist is
`v = [p_dot, omega]` with `omega = E(rpy) rpy_dot` in `world` (docs/ARCHITECTURE.md section 1).
"""

import bisect
import math
from pathlib import Path
from typing import NamedTuple

from cdpr_control.dynamics import InverseDynamics
from cdpr_control.kinematics import cable_geometry
from cdpr_control.tension import TdaStatus, TensionDistributor
from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.yaml_fields import (
    ConfigError, get_list, get_mapping, get_number, get_vector, load_yaml_mapping,
    reject_unknown_keys, to_mapping
)
import numpy as np

FEASIBILITY_STEP_S = 0.05


class TrajectorySample(NamedTuple):
    """Desired platform state at one time."""

    position: np.ndarray    # (3,) [m] world
    rotation: np.ndarray    # (3, 3)
    rpy: np.ndarray         # (3,) [rad]
    twist: np.ndarray       # (6,) [m/s, rad/s] world
    twist_rate: np.ndarray  # (6,) [m/s^2, rad/s^2] world


def resolve_trajectory_path(name_or_path) -> Path:
    """Path of a trajectory given as a YAML path or a name in cdpr_control's config folder."""
    try:
        return resolve_named('trajectory', name_or_path)
    except (FileNotFoundError, ValueError) as error:
        raise ConfigError('trajectory', str(error).removeprefix('trajectory: ')) from None


class Trajectory:
    """Piecewise quintic trajectory; `sample(t)` for any t (clamped, or wrapped with loop)."""

    def __init__(self, waypoints, durations, loop=False):
        """Take waypoints (n+1, 6) [m, rad] rows [p, rpy] and durations (n,) [s] > 0."""
        self._waypoints = np.array(waypoints, dtype=float)
        self._durations = np.array(durations, dtype=float)
        if self._waypoints.shape != (len(self._durations) + 1, 6) or len(self._durations) < 1:
            raise ConfigError('phases', 'need n >= 1 durations and n + 1 waypoints of 6 numbers')
        if np.any(self._durations <= 0.0) or not np.all(np.isfinite(self._waypoints)):
            raise ConfigError('phases', 'durations must be > 0 and waypoints finite')
        self._starts = np.r_[0.0, np.cumsum(self._durations)]
        # Python floats for the scalar maths of `sample` (NumPy scalars are slower, same IEEE).
        self._start_list = self._starts[:-1].tolist()
        self._duration_list = self._durations.tolist()
        self._waypoint_list = self._waypoints.tolist()
        self._step_list = np.diff(self._waypoints, axis=0).tolist()
        self.duration = float(self._starts[-1])
        self.loop = bool(loop)

    @classmethod
    def load(cls, name_or_path, robot, loop=False, check_step=FEASIBILITY_STEP_S):
        """Load a trajectory YAML and check it wrench-feasible for `robot`.

        Every waypoint and a sampling every `check_step` [s] must admit tensions in
        [tension_min, tension_max] with `W tau = w_ext`; otherwise a ConfigError names the
        first infeasible waypoint (`phases.<k>` or `start`) or time.
        """
        doc = load_yaml_mapping(resolve_trajectory_path(name_or_path))
        reject_unknown_keys(doc, ('start', 'phases', 'description'))
        start = get_mapping(doc, 'start')
        reject_unknown_keys(start, ('position_m', 'rpy_rad'), 'start')
        waypoints = [np.r_[get_vector(start, 'position_m', 'start', 3),
                           get_vector(start, 'rpy_rad', 'start', 3)]]
        durations = []
        for index, item in enumerate(get_list(doc, 'phases', min_length=1)):
            path = f'phases.{index}'
            phase = to_mapping(item, path)
            reject_unknown_keys(phase, ('duration_s', 'position_m', 'rpy_rad'), path)
            durations.append(get_number(phase, 'duration_s', path, min_exclusive=0.0))
            waypoints.append(np.r_[get_vector(phase, 'position_m', path, 3),
                                   get_vector(phase, 'rpy_rad', path, 3)])
        trajectory = cls(waypoints, durations, loop=loop)
        trajectory.check_feasible(robot, check_step)
        return trajectory

    def check_feasible(self, robot, step=FEASIBILITY_STEP_S):
        """Raise ConfigError at the first waypoint or sample time with no feasible tensions."""
        distributor = TensionDistributor(robot)
        dynamics = InverseDynamics(robot)
        bounds = f'[{robot.tension_min.min():g}, {robot.tension_max.max():g}] N'

        def excess_at(t):
            """None when tensions in the bounds exist at time t [s], else the excess [N]."""
            sample = self.sample(t)
            geometry = cable_geometry(robot, sample.position, sample.rotation)
            w_ext = dynamics.required_wrench(sample.rotation, sample.twist, sample.twist_rate)
            result = distributor.distribute(geometry.wrench, w_ext)
            return None if result.status == TdaStatus.OK else result.max_violation

        for index, t in enumerate(self._starts):
            excess = excess_at(t)
            if excess is not None:
                field = 'start' if index == 0 else f'phases.{index - 1}'
                raise ConfigError(field, f'waypoint not wrench-feasible with tensions in '
                                         f'{bounds} (t = {t:.3f} s, excess {excess:.3g} N)')
        for t in np.arange(0.0, self.duration, step):
            excess = excess_at(t)
            if excess is not None:
                raise ConfigError('phases', f'not wrench-feasible with tensions in {bounds} '
                                            f'at t = {t:.3f} s (excess {excess:.3g} N)')

    def sample(self, t) -> TrajectorySample:
        """Desired p, R, rpy, twist, twist rate at time t [s] (clamped past the ends / wrapped)."""
        t = float(t)
        if self.loop:
            t %= self.duration
        t = min(max(t, 0.0), self.duration)
        phase = min(bisect.bisect_right(self._start_list, t) - 1, len(self._duration_list) - 1)
        length = self._duration_list[phase]
        tau = (t - self._start_list[phase]) / length
        tau2 = tau * tau
        s = tau2 * tau * (10.0 - 15.0 * tau + 6.0 * tau2)
        s_dot = tau2 * (30.0 - 60.0 * tau + 30.0 * tau2) / length
        s_ddot = tau * (60.0 - 180.0 * tau + 120.0 * tau2) / (length * length)
        x0, y0, z0, roll0, pitch0, yaw0 = self._waypoint_list[phase]
        dx, dy, dz, d_roll, d_pitch, d_yaw = self._step_list[phase]
        roll, pitch, yaw = roll0 + s * d_roll, pitch0 + s * d_pitch, yaw0 + s * d_yaw
        # omega = E(rpy) rpy_dot and omega_dot = E rpy_ddot + E_dot rpy_dot written out
        # (kinematics.angular_velocity_map / _rate), scalar maths for speed.
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        r_dot, p_dot, y_dot = s_dot * d_roll, s_dot * d_pitch, s_dot * d_yaw
        r_dd, p_dd, y_dd = s_ddot * d_roll, s_ddot * d_pitch, s_ddot * d_yaw
        # One array for the five fields (views of it): one NumPy construction per sample.
        values = np.array([
            x0 + s * dx, y0 + s * dy, z0 + s * dz,
            cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr,
            roll, pitch, yaw,
            s_dot * dx, s_dot * dy, s_dot * dz,
            cy * cp * r_dot - sy * p_dot, sy * cp * r_dot + cy * p_dot, -sp * r_dot + y_dot,
            s_ddot * dx, s_ddot * dy, s_ddot * dz,
            cy * cp * r_dd - sy * p_dd - (sy * cp * y_dot + cy * sp * p_dot) * r_dot
            - cy * y_dot * p_dot,
            sy * cp * r_dd + cy * p_dd + (cy * cp * y_dot - sy * sp * p_dot) * r_dot
            - sy * y_dot * p_dot,
            -sp * r_dd + y_dd - cp * p_dot * r_dot])
        return TrajectorySample(values[0:3], values[3:12].reshape(3, 3), values[12:15],
                                values[15:21], values[21:27])
