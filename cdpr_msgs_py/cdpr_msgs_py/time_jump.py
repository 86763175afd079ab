"""Backward time jumps of input stamps (a bag replayed in loop, a restarted simulation); no rclpy.

A node feeds every input stamp [ns] (all its streams) through one :class:`TimeJumpGuard`.
Streams interleave a little (a few ticks apart in lockstep, at most a pairing depth when
replayed), so only a stamp more than ``tolerance_ns`` older than the newest one seen is a jump:
the node then resets its state and carries on from the new stamp. Samples still in flight from
before the jump arrive just after it with stamps far ahead of the new time line; for the next
``grace_samples`` samples, a stamp more than ``tolerance_ns`` ahead of the newest one since the
jump is such a straggler and is to be dropped (it would otherwise look like the newest stamp and
make the next sample a jump again).
"""

from enum import Enum


class StampVerdict(Enum):
    """What to do with one input sample."""

    OK = 'ok'            # use it
    JUMP = 'jump'        # time went back: reset, then use it
    STALE = 'stale'      # straggler from before the last jump: drop it


class TimeJumpGuard:
    """Watch the stamps [ns] of a node's inputs for backward jumps (see the module doc)."""

    def __init__(self, tolerance_ns: int = 200_000_000, grace_samples: int = 500):
        if tolerance_ns < 0:
            raise ValueError(f'tolerance_ns: expected >= 0, got {tolerance_ns}')
        if grace_samples < 0:
            raise ValueError(f'grace_samples: expected >= 0, got {grace_samples}')
        self.tolerance_ns = int(tolerance_ns)
        self.grace_samples = int(grace_samples)
        self.jumps = 0            # backward jumps seen
        self.stale = 0            # stragglers dropped
        self.jumped_from_ns: int | None = None   # newest stamp before the last jump
        self._newest: int | None = None
        self._grace = 0

    @classmethod
    def from_seconds(cls, tolerance_s: float) -> 'TimeJumpGuard':
        """A guard with a tolerance given in seconds (the nodes' `time_jump_tolerance_s`)."""
        return cls(int(round(tolerance_s * 1e9)))

    def check(self, stamp_ns: int) -> StampVerdict:
        """Classify one input stamp [ns] and advance the guard."""
        newest = self._newest
        if newest is None:
            self._newest = stamp_ns
            return StampVerdict.OK
        if stamp_ns < newest - self.tolerance_ns:
            self.jumps += 1
            self.jumped_from_ns = newest
            self._newest = stamp_ns
            self._grace = self.grace_samples
            return StampVerdict.JUMP
        if self._grace:
            self._grace -= 1
            if stamp_ns > newest + self.tolerance_ns:
                self.stale += 1
                return StampVerdict.STALE
        if stamp_ns > newest:
            self._newest = stamp_ns
        return StampVerdict.OK

    def describe(self, stamp_ns: int) -> str:
        """The log line of the jump to ``stamp_ns`` [ns] just reported by :meth:`check`."""
        return (f'input time jumped back from {self.jumped_from_ns * 1e-9:.3f} s to '
                f'{stamp_ns * 1e-9:.3f} s (jump {self.jumps}): state and buffers reset')
