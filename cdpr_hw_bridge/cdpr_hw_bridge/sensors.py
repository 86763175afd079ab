"""Sensors of the mock hardware: drum encoders and cable dynamometers (no rclpy, seeded).

- Encoder: the drum angle quantised to `counts_per_rev` counts per drum revolution; the rate is
  the difference of successive quantised angles over the tick, low-passed (first order,
  `velocity_filter_hz`; 0 = raw difference).
- Dynamometer (at the platform anchor): true tension + a per-cable bias + white Gaussian noise,
  from the scenario's numpy Generator, so the same seed gives identical readings.
- Measured cable length: the unstretched length estimate `l_u = L0 - r_d q` from the quantised
  encoder angle with the *nominal* drum model (what the controller and eq. (19) use as l_u).
"""

import math

import numpy as np


class Encoders:
    """Quantised drum angles [rad] and a filtered rate [rad/s]."""

    def __init__(self, counts_per_rev: int, velocity_filter_hz: float, dt: float):
        """`dt` [s]: sample period (the 1 ms tick)."""
        self.resolution = 2.0 * math.pi / counts_per_rev
        self.dt = dt
        self.smoothing = (1.0 - math.exp(-2.0 * math.pi * velocity_filter_hz * dt)
                          if velocity_filter_hz > 0.0 else 1.0)
        self.last_angle = None
        self.rate = None

    def reset(self, angle) -> np.ndarray:
        """Start from `angle` (8,) at rest; returns the quantised angle."""
        self.last_angle = self.quantise(angle)
        self.rate = np.zeros_like(self.last_angle)
        return self.last_angle.copy()

    def quantise(self, angle) -> np.ndarray:
        """Angle rounded to whole encoder counts [rad]."""
        return np.round(np.asarray(angle) / self.resolution) * self.resolution

    def read(self, angle):
        """(quantised angle, filtered rate) for the true `angle` (8,) at this tick."""
        measured = self.quantise(angle)
        raw_rate = (measured - self.last_angle) / self.dt
        self.rate = self.rate + self.smoothing * (raw_rate - self.rate)
        self.last_angle = measured
        return measured.copy(), self.rate.copy()


class Dynamometers:
    """Cable tension readings [N]: true tension + bias + Gaussian noise (seeded Generator)."""

    def __init__(self, rng: np.random.Generator, noise_std: float, bias_std: float,
                 count: int = 8):
        """`rng` is shared with the simulator so one seed fixes every random number."""
        self.rng = rng
        self.noise_std = noise_std
        self.bias = rng.normal(0.0, bias_std, count) if bias_std > 0.0 else np.zeros(count)

    def read(self, tension) -> np.ndarray:
        """Measured tensions (8,) [N] for the true `tension` (8,)."""
        noise = self.rng.normal(0.0, self.noise_std, tension.shape) if self.noise_std else 0.0
        return tension + self.bias + noise
