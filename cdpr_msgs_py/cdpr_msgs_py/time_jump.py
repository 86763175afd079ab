"""Backward time jumps of input stamps (a bag replayed in loop, a restarted simulation); no rclpy.

A node feeds every input stamp [ns] through one :class:`TimeJumpGuard`, naming the stream it
came on. Each stream is monotonic but for a jump; streams interleave a little (a few ticks in
lockstep), and much more when the node falls behind a replay: its queues then hold up to a
second of one stream's samples from before the jump while another stream already delivers
the new time line. So the guard follows each stream on its own:

- a stream whose stamp is more than ``tolerance_ns`` older than its own newest one has jumped
  back. If no stream jumped before it, time has jumped: the node resets and carries on from the
  new stamp (:attr:`StampVerdict.JUMP`). A stream that jumps after the first one has only caught
  up with the new time line (OK, no second reset);
- until it does, a stream still on the old time line gives stragglers: stamps more than
  ``tolerance_ns`` ahead of the newest stamp of the new time line. They are dropped (STALE),
  however many there are. A stream that comes back in line without a jump (a sparse stream,
  silent across the jump) is back on the new time line.

One limit: a stream lagging the others by more than the whole loop (its stragglers falling in
line with the new time line before it jumps itself) is taken for a second jump.
"""

from dataclasses import dataclass
from enum import Enum


class StampVerdict(Enum):
    """What to do with one input sample."""

    OK = 'ok'            # use it
    JUMP = 'jump'        # time went back: reset, then use it
    STALE = 'stale'      # straggler from before the last jump: drop it


@dataclass(slots=True)
class _Stream:
    newest_ns: int       # the newest stamp seen on this stream
    line: int            # the time line (count of jumps) the stream is on


class TimeJumpGuard:
    """Watch the stamps [ns] of a node's input streams for backward jumps (see the module doc)."""

    def __init__(self, tolerance_ns: int = 200_000_000):
        if tolerance_ns < 0:
            raise ValueError(f'tolerance_ns: expected >= 0, got {tolerance_ns}')
        self.tolerance_ns = int(tolerance_ns)
        self.jumps = 0            # backward jumps seen (the current time line)
        self.stale = 0            # stragglers dropped
        self.jumped_from_ns: int | None = None   # newest stamp before the last jump
        self._newest: int | None = None          # newest stamp of the current time line
        self._streams: dict[str, _Stream] = {}

    @classmethod
    def from_seconds(cls, tolerance_s: float) -> 'TimeJumpGuard':
        """Return a guard with a tolerance given in seconds.

        The tolerance is the nodes' `time_jump_tolerance_s`.
        """
        return cls(int(round(tolerance_s * 1e9)))

    def check(self, stamp_ns: int, stream: str) -> StampVerdict:
        """Classify one input stamp [ns] of ``stream`` and advance the guard."""
        newest, tolerance = self._newest, self.tolerance_ns
        if newest is None:
            self._newest = stamp_ns
            self._streams[stream] = _Stream(stamp_ns, self.jumps)
            return StampVerdict.OK
        state = self._streams.get(stream)
        if state is None:             # a new stream: judged against the current time line
            state = self._streams[stream] = _Stream(stamp_ns, self.jumps)
            went_back = stamp_ns < newest - tolerance
        else:
            went_back = stamp_ns < state.newest_ns - tolerance
            if stamp_ns > state.newest_ns or went_back:
                state.newest_ns = stamp_ns
        if went_back and state.line == self.jumps:
            self.jumps += 1
            state.line = self.jumps
            self.jumped_from_ns = newest
            self._newest = stamp_ns
            return StampVerdict.JUMP
        if state.line != self.jumps:
            if not went_back and stamp_ns > newest + tolerance:
                self.stale += 1
                return StampVerdict.STALE
            state.line = self.jumps   # jumped after another stream, or back in line
        if stamp_ns > newest:
            self._newest = stamp_ns
        return StampVerdict.OK

    def describe(self, stamp_ns: int) -> str:
        """Return the log line of the jump to ``stamp_ns`` [ns] just reported by :meth:`check`."""
        return (f'input time jumped back from {self.jumped_from_ns * 1e-9:.3f} s to '
                f'{stamp_ns * 1e-9:.3f} s (jump {self.jumps}): state and buffers reset')
