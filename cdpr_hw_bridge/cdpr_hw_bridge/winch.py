"""Winch drum dynamics of the mock hardware: motor + gearbox + a non-backdrivable drive (no rclpy).

Per drum (arrays over the 8 winches, angle q [rad] winds cable in, ARCHITECTURE section 1):
`I_m q_ddot = Gamma - r_d tau - f_c sign(q_dot) - (f_v + c_b a) q_dot`, with `Gamma` the
applied (saturated) motor torque [N m] and `tau` the cable tension [N].

Drive model (our choice, documented): the servo drive and gearbox are effectively
non-reversible. While the motor carries the cable torque (normal tracking, where
`r_d tau - Gamma` stays below ~0.35 N m) the drive is transparent. When the cable *overhauls*
the motor -- its torque exceeds the motor torque by more than `overhaul_threshold` [N m], as
after Strategy 1 has lowered Gamma to `r_d tau_min` while a hand still loads the cable -- the
gearbox slips backwards only through a strong viscous brake `c_b a` (a in [0, 1] ramps in over
`overhaul_ramp` [N m]). So a small excess tension bleeds off within about a second down to
where the overhaul falls below the threshold, then the drum slips freely to the Coulomb limit
`tau = tau_min + f_c / r_d` (~5 N, paper Fig. 8); a hand that keeps pushing deeper keeps the
tension high, because the slip rate is capped at (excess torque) / c_b (Fig. 9); a motor that
actively pays out (Strategy 2: Gamma_c drives q towards q_d + delta_q) relieves it (Fig. 11).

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
        self.overhaul_ramp = config.overhaul_ramp_nm
        self.angle = np.zeros(robot.num_cables)
        self.rate = np.zeros(robot.num_cables)

    def saturate(self, torque) -> np.ndarray:
        """Motor torque [N m] clipped to +-torque_limit."""
        return np.clip(torque, -self.torque_limit, self.torque_limit)

    def brake_engagement(self, applied, tension) -> np.ndarray:
        """Backdrive brake engagement a in [0, 1] from the overhaul torque r_d tau - Gamma."""
        overhaul = self.drum_radius * tension - applied
        return np.clip((overhaul - self.overhaul_threshold) / self.overhaul_ramp, 0.0, 1.0)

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
