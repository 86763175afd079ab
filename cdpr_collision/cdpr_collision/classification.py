"""Equivalent force on the platform, paper eq. (17), for classification and end detection."""

import numpy as np


def equivalent_force(unit_d: np.ndarray, dtau: np.ndarray, collided: np.ndarray) -> np.ndarray:
    """f_eq [N] (3,) in `world`: sum of u_jd delta_tau_j over the cables not in `collided`.

    unit_d (3, 8); dtau (8,) [N]; collided (8,) bool (all False -> U_d delta_tau, no collision).
    The collided cables are left out: their real direction differs from u_jd (paper section IV).
    """
    return unit_d @ np.where(collided, 0.0, dtau)
