"""Inverse dynamic model of the moving platform, eq. (4) (no rclpy).

`w_ext = I_p v_dot + C v - w_e - w_g` [N, N m] is the wrench the cables must supply, moments
about the platform origin, all in `world` (docs/ARCHITECTURE.md section 1). With the centre of
mass at `c = R c_p` from the origin, mass `m` and inertia `I_c` about the CoM:

    I_p = [[m 1, -m [c]x], [m [c]x, I_o]],   I_o = R I_c R^T - m [c]x [c]x,
    C v = [m w x (w x c); w x (I_o w)],      w_g = [m g; c x m g].
"""

import numpy as np


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


class InverseDynamics:
    """Eq. (4) for one robot; `required_wrench` is cheap enough for the 1 kHz loop."""

    def __init__(self, robot):
        """Keep the platform mass [kg], inertia [kg m^2], CoM [m] and gravity [m/s^2]."""
        self._mass = robot.mass
        self._inertia = np.array(robot.inertia)
        self._com = np.array(robot.center_of_mass)
        self._weight = robot.mass * np.array(robot.gravity)
        self._com_at_origin = not np.any(self._com)
        # Isotropic case: w_ext = diag(m, m, m, I, I, I) v_dot - [m g; 0]
        self._mass_inertia = np.r_[np.full(3, robot.mass), np.full(3, self._inertia[0, 0])]
        self._gravity_wrench = np.r_[self._weight, np.zeros(3)]
        # Isotropic inertia about a CoM at the origin: R I R^T = I and w x (I w) = 0.
        self._isotropic = (self._com_at_origin
                           and np.allclose(self._inertia, self._inertia[0, 0] * np.eye(3)))

    def required_wrench(self, rotation, twist, twist_rate, external_wrench=None) -> np.ndarray:
        """Cable wrench w_ext (6,) [N, N m] for R (3, 3), v (6,), v_dot (6,), w_e (6,) or None."""
        if self._isotropic:    # two operations on 6-vectors
            wrench = self._mass_inertia * twist_rate - self._gravity_wrench
            if external_wrench is not None:
                wrench -= external_wrench
            return wrench
        wrench = np.empty(6)
        omega = twist[3:]
        inertia_o = rotation @ self._inertia @ rotation.T
        if self._com_at_origin:
            wrench[:3] = self._mass * twist_rate[:3] - self._weight
            wrench[3:] = inertia_o @ twist_rate[3:] + _cross(omega, inertia_o @ omega)
        else:
            com = rotation @ self._com
            m_com = self._mass * com
            inertia_o += self._mass * (com @ com * np.eye(3) - np.outer(com, com))
            wrench[:3] = (self._mass * twist_rate[:3] - _cross(m_com, twist_rate[3:])
                          + _cross(omega, _cross(omega, m_com)) - self._weight)
            wrench[3:] = (_cross(m_com, twist_rate[:3]) + inertia_o @ twist_rate[3:]
                          + _cross(omega, inertia_o @ omega) - _cross(com, self._weight))
        if external_wrench is not None:
            wrench -= external_wrench
        return wrench
