"""Pair several input streams by header stamp (ARCHITECTURE section 3), never by arrival order."""


class StampPairer:
    """Collects one sample per stream for each stamp [ns]; complete sets come out in order.

    Buffers are bounded to `depth` stamps; when full, the oldest incomplete stamp is dropped.
    A sample older than the last completed stamp can never complete and is dropped too. Both
    are counted in `dropped`.
    """

    def __init__(self, streams: tuple, depth: int = 100):
        if depth < 1:
            raise ValueError(f'depth: expected >= 1, got {depth}')
        self.streams = tuple(streams)
        self.depth = int(depth)
        self.dropped = 0
        self.paired = 0
        self._pending: dict[int, dict] = {}
        self._last_completed: int | None = None

    def reset(self) -> None:
        """Forget every buffered sample."""
        self._pending.clear()
        self._last_completed = None

    def add(self, stream: str, stamp_ns: int, sample) -> list:
        """Store a sample; return [(stamp_ns, {stream: sample})] of the sets it completed."""
        if stream not in self.streams:
            raise KeyError(f'stream: unknown {stream!r}, expected one of {self.streams}')
        if self._last_completed is not None and stamp_ns <= self._last_completed:
            self.dropped += 1
            return []
        samples = self._pending.setdefault(stamp_ns, {})
        samples[stream] = sample
        if len(samples) < len(self.streams):
            if len(self._pending) > self.depth:
                del self._pending[min(self._pending)]
                self.dropped += 1
            return []
        del self._pending[stamp_ns]
        stale = [stamp for stamp in self._pending if stamp < stamp_ns]
        for stamp in stale:
            del self._pending[stamp]
        self.dropped += len(stale)
        self._last_completed = stamp_ns
        self.paired += 1
        return [(stamp_ns, samples)]
