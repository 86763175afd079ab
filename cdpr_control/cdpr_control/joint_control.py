"""Computed-torque joint PID of the winches, eq. (1), (3), (7) (no rclpy).

Eq. (1) `e_ddot + Kd e_dot + Kp e + Ki int(e) = 0` with `e = q_d - q` gives
`q_ddot_cmd = q_ddot_d + Kd (q_dot_d - q_dot) + Kp (q_d - q) + Ki int(q_d - q) dt`
(the paper's eq. (2) prints the error signs flipped, which diverges; docs/ARCHITECTURE.md).
Eq. (3): `Gamma_c = I_m q_ddot_cmd + f_s sign(q_dot_d) + f_v q_dot_d` [N m]. Eq. (7):
`Gamma = sat(r_d tau_d + k_fb Gamma_c)` at +-torque_limit, with `k_fb` the per-cable feedback
factor of the management command (Strategy 1).

Beyond the paper, a faded cable keeps following the trajectory (docs/ARCHITECTURE.md):
`Gamma = sat(r_d tau_d + k_fb Gamma_c + (1 - k_fb) Gamma_f)` with
`Gamma_f = I_m (kr (q_dot_d - q_dot) + kr^2/4 min(q_d - q, 0)) + f_s sign(q_dot_d) + f_v q_dot_d`.
A non-backdrivable drive cannot be dragged into the pay-out the trajectory asks of a released
cable (it slips at the cable's excess torque over the backdrive damping), so eq. (7) alone lets
the trajectory tension it. `Gamma_f` pays that out actively: it follows q_dot_d and corrects a
drum lagging behind the pay-out (q > q_d, critically damped with the rate gain), but never
pulls back a drum paid out beyond q_d, so a hand's extra path length still only slips out
against the brake. `kr = 0` (term off) is eq. (7) exactly.

Anti-windup: the integral does not grow while the output is saturated in the error's direction,
its increment is scaled by `k_fb` (frozen while the loop is faded out) and `Ki I_m int(e)` is
bounded by the torque limit.
"""

import dataclasses
from typing import NamedTuple

from cdpr_msgs_py.yaml_fields import ConfigError
import numpy as np

# Reductions called directly: the ndarray methods .min() / .any() add a Python-level wrapper.
_min_reduce = np.minimum.reduce
_any = np.logical_or.reduce

# Default: triple real pole at -60 rad/s (about 10 Hz), critically damped.
_DEFAULT_POLE = 60.0
# Faded-cable following: double pole at -50 rad/s; 200 1/s makes the encoder's rate quantum
# (0.05 rad/s) chatter the drive in and out of its brake band, 50 1/s lags the pay-out.
_DEFAULT_FOLLOW_GAIN = 100.0


@dataclasses.dataclass(frozen=True)
class JointGains:
    """PID gains on the winch angle and the faded-cable following gain.

    kp [1/s^2], kd [1/s], ki [1/s^3]; faded-cable following gain kr [1/s] (all >= 0; kr = 0 is
    the paper's eq. (7)).
    """

    kp: float = 3.0 * _DEFAULT_POLE ** 2
    kd: float = 3.0 * _DEFAULT_POLE
    ki: float = _DEFAULT_POLE ** 3
    kr: float = _DEFAULT_FOLLOW_GAIN

    def __post_init__(self):
        """Refuse negative or non-finite gains (ConfigError naming the gain)."""
        for name in ('kp', 'kd', 'ki', 'kr'):
            value = getattr(self, name)
            if isinstance(value, bool) or not np.isfinite(value) or value < 0.0:
                raise ConfigError(f'gains.{name}', f'must be a finite number >= 0, got {value}')
            object.__setattr__(self, name, float(value))

    @classmethod
    def critically_damped(cls, pole_rad_s: float) -> 'JointGains':
        """Gains placing the three closed-loop poles of eq. (1) at -pole_rad_s [rad/s]."""
        return cls(kp=3.0 * pole_rad_s ** 2, kd=3.0 * pole_rad_s, ki=pole_rad_s ** 3)


class JointCommand(NamedTuple):
    """Winch torque [N m] (8,), PID torque Gamma_c [N m] (8,), saturated mask (8,)."""

    torque: np.ndarray
    gamma_c: np.ndarray
    saturated: np.ndarray


class JointController:
    """Eq. (1), (3), (7) for the 8 winches, integral state kept between ticks of `dt` [s]."""

    def __init__(self, robot, gains: JointGains = JointGains(), dt: float = 1e-3):
        """Keep the motor model of `robot` (inertia, friction, drum radius, torque limit)."""
        if not (np.isfinite(dt) and dt > 0.0):
            raise ConfigError('dt', f'must be > 0 s, got {dt}')
        self.dt = float(dt)
        self._inertia = np.array(robot.motor_inertia)
        self._coulomb = np.array(robot.coulomb_friction)
        self._viscous = np.array(robot.viscous_friction)
        self._drum = np.array(robot.drum_radius)
        self._limit = np.array(robot.torque_limit)
        self._negative_limit = -self._limit
        # dt also as an (8,) array: an array-array product costs less than one with a Python
        # scalar (same numbers); the gains are in _term_weights (set_gains).
        self._dt = np.full(robot.num_cables, self.dt)
        self._integral = np.zeros(robot.num_cables)
        # Gamma_c = I_m q_ddot_cmd + f_s sign(q_dot_d) + f_v q_dot_d as one weighted sum over
        # the rows of _terms: q_ddot_d, q_dot_d, q_dot, e, int(e), sign(q_dot_d) (set_gains)
        self._terms = np.empty((6, robot.num_cables))
        self.set_gains(gains)

    def set_gains(self, gains: JointGains):
        """Use new gains from the next tick (the integral is kept, re-bounded)."""
        self.gains = gains
        inertia = self._inertia
        self._term_weights = np.vstack((
            inertia, inertia * gains.kd + self._viscous, -inertia * gains.kd,
            inertia * gains.kp, inertia * gains.ki, self._coulomb))
        self._integral_bound = self._limit / np.maximum(self._inertia * gains.ki, 1e-12)
        self._negative_integral_bound = -self._integral_bound
        self._integral = np.minimum(np.maximum(self._integral, self._negative_integral_bound),
                                    self._integral_bound)

    def reset(self):
        """Zero the integral (bumpless start)."""
        self._integral[:] = 0.0

    def step(self, q_d, q_dot_d, q_ddot_d, q, q_dot, tau_d, feedback_factor) -> JointCommand:
        """Torque for desired angles [rad], rates [rad/s], accelerations [rad/s^2], tau_d [N].

        `feedback_factor` (8,) in [0, 1], or None for all 1 (the nominal command: the same
        numbers without the products by 1).
        """
        gains = self.gains
        error = q_d - q
        if feedback_factor is None:
            increment = error * self._dt
        else:
            increment = error * (self._dt * feedback_factor)
        integral = np.minimum(np.maximum(self._integral + increment,
                                         self._negative_integral_bound), self._integral_bound)
        terms = self._terms
        terms[0], terms[1], terms[2], terms[3], terms[4] = (
            q_ddot_d, q_dot_d, q_dot, error, integral)
        np.sign(q_dot_d, out=terms[5])
        gamma_c = np.vecdot(self._term_weights, terms, axis=0)
        if feedback_factor is None:
            raw = self._drum * tau_d + gamma_c
        else:
            raw = self._drum * tau_d + feedback_factor * gamma_c
        if (feedback_factor is not None and gains.kr > 0.0
                and _min_reduce(feedback_factor) < 1.0):    # some cable is faded
            behind_payout = np.minimum(error, 0.0)
            friction = self._coulomb * terms[5] + self._viscous * q_dot_d
            gamma_follow = self._inertia * (gains.kr * (q_dot_d - q_dot)
                                            + 0.25 * gains.kr ** 2 * behind_payout) + friction
            raw = raw + (1.0 - feedback_factor) * gamma_follow
        torque = np.minimum(np.maximum(raw, self._negative_limit), self._limit)
        saturated = torque != raw     # |raw| > limit
        if _any(saturated):
            # Saturated in the error's direction (sign(raw) == sign(error), raw != 0): hold.
            winding_up = saturated & (raw * error > 0.0)
            self._integral = np.where(winding_up, self._integral, integral)
        else:
            self._integral = integral
        return JointCommand(torque, gamma_c, saturated)
