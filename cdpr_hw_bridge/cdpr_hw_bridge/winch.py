"""Winch drum dynamics of the mock hardware: motor + gearbox + a non-backdrivable drive (no rclpy).

Per drum (arrays over the 8 winches, angle q [rad] winds cable in, ARCHITECTURE section 1):
`I_m q_ddot = Gamma - r_d tau - f_c sign(q_dot) - (f_v + c_b a) q_dot`, with `Gamma` the
applied (saturated) motor torque [N m] and `tau` the cable tension [N].

Drive model (our choice, documented): the servo drive and gearbox are effectively
non-reversible when *released*. While the motor carries the cable (Gamma >= `release_torque`
[N m]; in normal tracking Gamma ~ r_d tau_d >= 0.6 N m since tau_d stays above ~15 N) or
actively pays out (Gamma < 0), the drive is transparent. When the motor torque is small but
still holding (0 <= Gamma < release_torque, as once Strategy 1 has lowered tau_d to tau_min and
faded Gamma_c), the cable can backdrive the gearbox only through a strong viscous slip
(load-dependent, efficiency-type friction of a nearly self-locking gear, modelled as a
damping `c_b a` on unwinding, with a in [0, 1] ramping over `engagement_ramp` [N m] at both
ends of the window). So a small excess tension bleeds off within about a second, without
overshoot, down to the Coulomb limit `tau = tau_min + f_c / r_d` (~5 N, paper Fig. 8); a hand
that keeps pushing deeper keeps the tension high, because the slip rate is capped at
(excess torque) / c_b (Fig. 9); a motor that actively pays out (Strategy 2: Gamma_c drives q
towards q_d + delta_q) relieves it (Fig. 11).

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
        self.release_torque = config.release_torque_nm
        self.engagement_ramp = config.engagement_ramp_nm
        self.angle = np.zeros(robot.num_cables)
        self.rate = np.zeros(robot.num_cables)

    def saturate(self, torque) -> np.ndarray:
        """Motor torque [N m] clipped to +-torque_limit."""
        return np.clip(torque, -self.torque_limit, self.torque_limit)

    def brake_engagement(self, applied) -> np.ndarray:
        """Backdrive brake engagement a in [0, 1] from the applied motor torque [N m]."""
        ramp = self.engagement_ramp
        return (np.clip((self.release_torque - applied) / ramp, 0.0, 1.0)
                * np.clip(applied / ramp + 1.0, 0.0, 1.0))

    def substep(self, applied, tension, h: float) -> None:
        """Advance the drums by `h` [s] under motor torque `applied` (saturated) and `tension`."""
        drive = applied - self.drum_radius * tension
        free = self.rate + h * drive / self.inertia
        stick = h * self.coulomb / self.inertia
        slipped = np.sign(free) * np.maximum(np.abs(free) - stick, 0.0)
        engagement = self.brake_engagement(applied) * (slipped < 0.0)
        damping = self.viscous + self.brake_damping * engagement
        self.rate = slipped / (1.0 + h * damping / self.inertia)
        self.angle += h * self.rate
