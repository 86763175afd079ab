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
    """Eight winch drums with saturated torque input; state `angle` and `rate` (8,)."""

    def __init__(self, robot, config):
        """`robot`: the true RobotParams; `config`: a HardwareConfig (drive parameters)."""
        self.drum_radius = np.array(robot.drum_radius)
        self.inertia = np.array(robot.motor_inertia)
        self.coulomb = np.array(robot.coulomb_friction)
        self.viscous = np.array(robot.viscous_friction)
        self.torque_limit = np.array(robot.torque_limit)
        self.brake_damping = config.backdrive_damping_nm_s_per_rad
        self.overhaul_threshold = config.overhaul_threshold_nm
        self.release_torque = config.release_torque_nm
        self.engagement_ramp = config.engagement_ramp_nm
        self.angle = np.zeros(robot.num_cables)
        self.rate = np.zeros(robot.num_cables)

    def saturate(self, torque) -> np.ndarray:
        """Motor torque [N m] clipped to +-torque_limit."""
        return np.clip(torque, -self.torque_limit, self.torque_limit)

    def brake_engagement(self, applied, tension) -> np.ndarray:
        """Backdrive brake engagement a in [0, 1] from motor torque [N m] and tension [N]."""
        ramp = self.engagement_ramp
        overhauled = (self.drum_radius * tension - applied - self.overhaul_threshold) / ramp
        released = (self.release_torque - applied) / ramp
        holding = np.clip(applied / ramp + 1.0, 0.0, 1.0)
        return np.clip(np.maximum(overhauled, released), 0.0, 1.0) * holding

    def substep(self, applied, tension, h: float) -> None:
        """Advance the drums by `h` [s] under motor torque `applied` (saturated) and `tension`."""
        drive = applied - self.drum_radius * tension
        free = self.rate + h * drive / self.inertia
        stick = h * self.coulomb / self.inertia
        slipped = np.sign(free) * np.maximum(np.abs(free) - stick, 0.0)
        engagement = self.brake_engagement(applied, tension) * (slipped < 0.0)
        damping = self.viscous + self.brake_damping * engagement
        self.rate = slipped / (1.0 + h * damping / self.inertia)
        self.angle += h * self.rate
