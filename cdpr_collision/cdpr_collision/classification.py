"""Equivalent force on the platform, paper eq. (17), for classification and end detection."""

import numpy as np


def equivalent_force(unit_d: np.ndarray, dtau: np.ndarray, collided: np.ndarray) -> np.ndarray:
    """f_eq [N] (3,) in `world`: sum of u_jd delta_tau_j over the cables not in `collided`.

    unit_d (3, 8); dtau (8,) [N]; collided (8,) bool (all False -> U_d delta_tau, no collision).
    The collided cables are left out: their real direction differs from u_jd (paper section IV).
    """
    return unit_d @ np.where(collided, 0.0, dtau)


class EndDetector:
    """Collision end: |f_eq| below `threshold_n` [N] continuously for `hold_s` [s]."""

    def __init__(self, threshold_n: float = 5.0, hold_s: float = 1.0):
        if not threshold_n > 0.0:
            raise ValueError(f'end_threshold_n: expected > 0, got {threshold_n}')
        if not hold_s >= 0.0:
            raise ValueError(f'end_hold_s: expected >= 0, got {hold_s}')
        self.threshold_n = float(threshold_n)
        self.hold_s = float(hold_s)
        self._below_since: float | None = None

    def restart(self, t: float) -> None:
        """Start a new wait at time t [s]: the quiet period counts from here."""
        self._below_since = t

    def update(self, t: float, f_eq_norm: float) -> bool:
        """Feed one tick (t [s], |f_eq| [N]); True once the quiet period has lasted hold_s."""
        if f_eq_norm >= self.threshold_n:
            self._below_since = None
            return False
        if self._below_since is None:
            self._below_since = t
        return t - self._below_since >= self.hold_s - 1e-9   # float tick times
