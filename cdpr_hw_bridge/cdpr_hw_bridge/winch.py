"""Winch drum dynamics of the mock hardware: motor + gearbox + a non-backdrivable drive (no rclpy).

Per drum (arrays over the 8 winches, angle q [rad] winds cable in, ARCHITECTURE section 1):
`I_m q_ddot = Gamma - r_d tau - f_c sign(q_dot) - (f_v + c_b a) q_dot`, with `Gamma` the
applied (saturated) motor torque [N m] and `tau` the cable tension [N].

Drive model (our choice, documented): the servo drive and gearbox are non-reversible. While the
motor torque is non-negative (holding the cable) the gearbox can be backdriven by the cable
only through a strong viscous slip `c_b a` on unwinding (load-dependent, efficiency-type
friction of a nearly self-locking gear), engaged (a -> 1) when either
- the cable overhauls the motor: `r_d tau - Gamma > overhaul_threshold` [N m] (normal
  tracking stays below ~0.3 N m: the motor carries the cable and only friction differs), or
- the drive is released: `Gamma < release_torque` [N m] (Strategy 1 ends at r_d tau_min =
  0.05 N m; normal tracking keeps Gamma ~ r_d tau_d >= 0.6 N m),
each ramped over `engagement_ramp` [N m]. A motor that actively pays out (Gamma < 0,
Strategy 2) drives the gear forwards: transparent. Result: a small excess tension on a released
cable bleeds off within seconds, without overshoot, down to the Coulomb limit
`tau = tau_min + f_c / r_d` (~5 N, paper Fig. 8); a hand that keeps pushing deeper keeps the
tension high, because the slip rate is capped at (excess torque) / c_b (Fig. 9); Strategy 2's
q_d shift makes the position loop pay out actively and relieves it (Fig. 11). The same brake
resists any payout of a released cable, including one the trajectory asks for.

Integration (one substep of length h): Coulomb friction as a stick-slip impulse projection and
the viscous terms implicitly, so the stiff brake (c_b / I_m ~ 2000 1/s) stays stable.
"""

import numpy as np


class WinchBank:
    """Eight winch drums with saturated torque input; state `angle` and `rate` (8,).

    Scalar parameters are also kept as arrays over the drums: on arrays of 8 an array-array
    ufunc costs about two thirds of a scalar-array one (NumPy's scalar conversion), for the
    same IEEE results.
    """

    def __init__(self, robot, config):
        """`robot`: the true RobotParams; `config`: a HardwareConfig (drive parameters)."""
        n = robot.num_cables
        self.drum_radius = np.array(robot.drum_radius)
        self.inertia = np.array(robot.motor_inertia)
        self.coulomb = np.array(robot.coulomb_friction)
        self.viscous = np.array(robot.viscous_friction)
        self.torque_limit = np.array(robot.torque_limit)
        self.brake_damping = config.backdrive_damping_nm_s_per_rad
        self.overhaul_threshold = config.overhaul_threshold_nm
        self.release_torque = config.release_torque_nm
        self.engagement_ramp = config.engagement_ramp_nm
        self.angle = np.zeros(n)
        self.rate = np.zeros(n)
        self._lower_limit = -self.torque_limit
        self._zero, self._one = np.zeros(n), np.ones(n)
        self._brake_damping = np.full(n, self.brake_damping)            # [N m s/rad]
        self._overhaul_threshold = np.full(n, self.overhaul_threshold)  # [N m]
        self._release_torque = np.full(n, self.release_torque)          # [N m]
        self._ramp = np.full(n, self.engagement_ramp)                   # [N m]
        self._h = None

    def _set_substep(self, h: float) -> None:
        """Per-substep constants of the drums for substep `h` [s] (computed once per `h`)."""
        inertia = self.inertia
        self._h = h
        self._h_array = np.full(inertia.shape, h)
        self._tension_step = h * self.drum_radius / inertia
        self._stick = h * self.coulomb / inertia
        self._winding_factor = 1.0 / (1.0 + h * self.viscous / inertia)

    def saturate(self, torque) -> np.ndarray:
        """Motor torque [N m] clipped to +-torque_limit."""
        # minimum(maximum()) is np.clip's result without its Python wrapper (1 kHz path)
        return np.minimum(np.maximum(torque, self._lower_limit), self.torque_limit)

    def brake_engagement(self, applied, tension) -> np.ndarray:
        """Backdrive brake engagement a in [0, 1] from motor torque [N m] and tension [N].

        a = clip(max(overhaul, release) / ramp, 0, 1) * clip(applied / ramp + 1, 0, 1); the
        larger excess is divided once (a positive divisor keeps the order: the same bytes). The
        holding factor is exactly 1 where `applied` >= 0: skipped when it is 1 on every drum.
        """
        zero, one, ramp = self._zero, self._one, self._ramp
        overhauled = self.drum_radius * tension - applied - self._overhaul_threshold
        released = self._release_torque - applied
        engagement = np.minimum(np.maximum(np.maximum(overhauled, released) / ramp, zero), one)
        if np.minimum.reduce(applied) >= 0.0:
            return engagement
        return engagement * np.minimum(np.maximum(applied / ramp + one, zero), one)

    def begin_tick(self, applied, tension, h: float) -> None:
        """Fix the tick's motor torque `applied` [N m] (saturated) and substep `h` [s].

        The brake engagement is evaluated once per tick from the tick-start `tension` [N].
        """
        if h != self._h:
            self._set_substep(h)
        inertia, h_array = self.inertia, self._h_array
        self._drive_step = h_array * applied / inertia
        engaged = self.viscous + self._brake_damping * self.brake_engagement(applied, tension)
        self._unwinding_factor = self._one / (self._one + h_array * engaged / inertia)

    def substep(self, tension) -> None:
        """Advance the drums by one substep under the cable `tension` (8,) [N].

        Stick-slip: the free rate loses `stick` towards 0 (sign kept, 0 inside the band),
        then the unwinding (< 0) or winding factor applies; written as the sum of the
        unwinding and winding parts, one of them 0 (np.where's result, cheaper).
        """
        free = self.rate + self._drive_step - self._tension_step * tension
        zero, stick = self._zero, self._stick
        self.rate = (np.minimum(free + stick, zero) * self._unwinding_factor
                     + np.maximum(free - stick, zero) * self._winding_factor)
        self.angle += self._h_array * self.rate
