"""Management time function s(t) and value ramps (paper section V-A, step 1)."""

from dataclasses import dataclass


def smoothstep_quintic(x: float) -> float:
    """Return s = 10 x^3 - 15 x^4 + 6 x^5 for x in [0, 1] (clipped).

    Zero velocity and acceleration at both ends, so the ceiling, the feedback factor and delta_q
    move without a jerk step.
    """
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


@dataclass(frozen=True)
class Ramp:
    """A value going from `start` to `target` along s(t) over `duration_s`, from `t0` [s]."""

    start: float
    target: float
    t0: float
    duration_s: float

    @classmethod
    def hold(cls, value: float) -> 'Ramp':
        """Return a ramp that is already at `value`."""
        return cls(value, value, 0.0, 0.0)

    def value(self, t: float) -> float:
        """Ramp value at time t [s]."""
        if self.duration_s <= 0.0:
            return self.target
        s = smoothstep_quintic((t - self.t0) / self.duration_s)
        return self.start + (self.target - self.start) * s

    def done(self, t: float) -> bool:
        """Return True once t [s] is at or past the end of the ramp."""
        return t >= self.t0 + self.duration_s
