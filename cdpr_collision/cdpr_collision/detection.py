"""Collision detection, paper eq. (8)-(10): a cable whose tension residual exceeds T_h."""

import numpy as np


class Detector:
    """Threshold rule on delta_tau = tau_m - tau_d [N], optionally debounced.

    A detection fires when, for `samples` consecutive ticks, some cable that is not excluded
    (already under management: its tau_d is lowered on purpose) has delta_tau_i > threshold.
    `samples = 1` is the paper's unfiltered rule.
    """

    def __init__(self, threshold_n: float = 5.0, samples: int = 1):
        if not threshold_n > 0.0:
            raise ValueError(f'threshold_n: expected > 0, got {threshold_n}')
        if samples < 1:
            raise ValueError(f'samples: expected >= 1, got {samples}')
        self.threshold_n = float(threshold_n)
        self.samples = int(samples)
        self._count = 0

    def reset(self) -> None:
        """Forget the debounce count."""
        self._count = 0

    def update(self, dtau: np.ndarray, excluded: np.ndarray) -> int | None:
        """Feed one tick; return the 0-based cable with the largest residual on detection.

        dtau: (8,) [N]; excluded: (8,) bool, cables left out of the rule.
        """
        candidates = np.where(excluded, -np.inf, dtau)
        cable = int(np.argmax(candidates))
        if candidates[cable] > self.threshold_n:
            self._count += 1
        else:
            self._count = 0
        if self._count >= self.samples:
            self._count = 0
            return cable
        return None
