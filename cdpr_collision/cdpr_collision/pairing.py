"""Pair several input streams by header stamp (ARCHITECTURE section 3), never by arrival order."""


class StampPairer:
    """Collects one sample per stream for each stamp [ns]; complete sets come out in stamp order.

    Streams may arrive in any interleaving. A complete set waits while an older stamp is still
    incomplete, so the consumer always sees increasing stamps. The buffer holds at most `depth`
    stamps: on overflow the oldest incomplete stamp is dropped (a lost message stalls output by
    at most `depth` stamps). A sample for a stamp already emitted or dropped is dropped. Drops
    are counted in `dropped`, emitted sets in `paired`.
    """

    def __init__(self, streams: tuple, depth: int = 50):
        if depth < 1:
            raise ValueError(f'depth: expected >= 1, got {depth}')
        self.streams = tuple(streams)
        self.depth = int(depth)
        self.dropped = 0
        self.paired = 0
        self._pending: dict[int, dict] = {}
        self._last_out: int | None = None

    def reset(self) -> None:
        """Forget every buffered sample."""
        self._pending.clear()
        self._last_out = None

    def add(self, stream: str, stamp_ns: int, sample) -> list:
        """Store a sample; return the sets now ready, in order: [(stamp_ns, {stream: sample})]."""
        if stream not in self.streams:
            raise KeyError(f'stream: unknown {stream!r}, expected one of {self.streams}')
        if self._last_out is not None and stamp_ns <= self._last_out:
            self.dropped += 1
            return []
        self._pending.setdefault(stamp_ns, {})[stream] = sample
        ready = []
        while self._pending:
            oldest = min(self._pending)
            samples = self._pending[oldest]
            if len(samples) == len(self.streams):
                ready.append((oldest, samples))
                self.paired += 1
            elif len(self._pending) > self.depth:
                self.dropped += 1
            else:
                break
            del self._pending[oldest]
            self._last_out = oldest
        return ready
