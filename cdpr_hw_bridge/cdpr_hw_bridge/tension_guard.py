"""The bridge never publishes a non-finite tension (no rclpy).

A dynamometer reading that is NaN or infinite is replaced by the last finite reading of that
cable (0 N before the first one) and the cable is marked *held* until its reading is finite
again. The bridge publishes the held mask of every tick on ``cables/held`` (paired by stamp
with ``cables/measured``), which the monitor reads to flag a ``nan`` sensor fault, and reports
the held cables to people in its ``hw_bridge/tension_sensors`` /diagnostics status; the values
on the wire are always finite.
"""

import math

import numpy as np


class TensionGuard:
    """Hold-last-finite filter over the tension readings (8,) [N] of each tick."""

    def __init__(self, count: int = 8):
        self.count = count
        self.reset()

    def reset(self) -> None:
        """Forget the last readings (0 N) and the held cables."""
        self.last = np.zeros(self.count)
        self.held = np.zeros(self.count, dtype=bool)
        self.nonfinite_readings = 0

    @property
    def held_cables(self) -> list[int]:
        """Cables (1..8) whose reading is currently held."""
        return [int(c) + 1 for c in np.flatnonzero(self.held)]

    def clean(self, tension: np.ndarray) -> tuple[np.ndarray, bool]:
        """(finite readings (8,) [N], True when the set of held cables changed).

        The input array is returned as is when it is finite and nothing was held.
        """
        if math.isfinite(tension.sum()):
            self.last = tension
            if not self.held.any():
                return tension, False
            self.held = np.zeros(self.count, dtype=bool)
            return tension, True
        finite = np.isfinite(tension)
        held = ~finite
        self.nonfinite_readings += int(held.sum())
        cleaned = np.where(finite, tension, self.last)
        changed = not np.array_equal(held, self.held)
        self.held = held
        self.last = cleaned
        return cleaned, changed
