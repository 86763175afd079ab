"""Sensors of the mock hardware: drum encoders and cable dynamometers (no rclpy, seeded).

- Encoder: the drum angle quantised to `counts_per_rev` counts per drum revolution; the rate is
  the difference of successive quantised angles over the tick, low-passed (first order,
  `velocity_filter_hz`; 0 = raw difference).
- Dynamometer (at the platform anchor): true tension + a per-cable bias + white Gaussian noise,
  from the scenario's numpy Generator, so the same seed gives identical readings.
- Dynamometer faults (scenario ``sensor_faults``, :class:`DynamometerFaults`): while a fault is
  active the reading of its cable is replaced after the noise is drawn (so the other cables'
  readings stay those of the fault-free run): dropout -> exactly 0 N; stuck -> the last reading
  before the fault, bit-identical; spike -> single-tick outliers of alternately +/- magnitude
  every ``interval``; nan -> NaN.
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
        # the scalars of `read` as arrays of the angle's shape (array-array ufuncs: 1 kHz path)
        shape = self.last_angle.shape
        self._resolution = np.full(shape, self.resolution)
        self._dt, self._smoothing = np.full(shape, self.dt), np.full(shape, self.smoothing)
        return self.last_angle.copy()

    def quantise(self, angle) -> np.ndarray:
        """Angle rounded to whole encoder counts [rad]."""
        return _quantised(np.asarray(angle), self.resolution)

    def read(self, angle):
        """(quantised angle, filtered rate) of the true `angle` (8,) at this tick (after reset)."""
        measured = _quantised(angle, self._resolution)
        raw_rate = (measured - self.last_angle) / self._dt
        self.rate = self.rate + self._smoothing * (raw_rate - self.rate)
        self.last_angle = measured
        return measured.copy(), self.rate.copy()


def _quantised(angle: np.ndarray, resolution) -> np.ndarray:
    """`angle` [rad] rounded to whole multiples of `resolution` [rad] (scalar or array)."""
    # rint: np.round's result for 0 decimals (half to even) without its Python wrapper
    return np.rint(angle / resolution) * resolution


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


class DynamometerFaults:
    """Scripted dynamometer faults (`cdpr_msgs_py.scenario.SensorFault`, cables 1..8)."""

    def __init__(self, faults, dt: float, count: int = 8):
        """`faults`: the scenario's sensor faults; `dt` [s]: the tick."""
        self.dt = dt
        self.faults = tuple(faults)
        for index, fault in enumerate(self.faults):
            if not 1 <= fault.cable <= count:
                raise ValueError(f'sensor_faults.{index}.cable: expected 1..{count}, '
                                 f'got {fault.cable}')
        # fault windows and spike periods in whole ticks: exact on float tick times
        self._ticks = [(round(f.start / dt), round(f.end / dt),
                        max(1, round(f.interval / dt)) if f.kind == 'spike' else 0)
                       for f in self.faults]
        self._last = None

    def apply(self, tick: int, reading: np.ndarray) -> np.ndarray:
        """Return the reported readings (8,) [N] at tick `tick`.

        `reading` (8,) is the fault-free reading.
        """
        if not self.faults:
            return reading
        out = reading.copy()
        for fault, (first, end, period) in zip(self.faults, self._ticks):
            if not first <= tick < end:
                continue
            c = fault.cable - 1
            if fault.kind == 'dropout':
                out[c] = 0.0
            elif fault.kind == 'stuck':
                out[c] = reading[c] if self._last is None else self._last[c]
            elif fault.kind == 'nan':
                out[c] = math.nan
            elif (tick - first) % period == 0:
                sign = 1.0 if (tick - first) // period % 2 == 0 else -1.0
                out[c] = reading[c] + sign * fault.magnitude
        self._last = out
        return out
