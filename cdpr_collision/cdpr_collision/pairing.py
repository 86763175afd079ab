"""Pair several input streams by header stamp (ARCHITECTURE section 3), never by arrival order."""


class StampPairer:
    """Collects one sample per stream for each stamp [ns]; complete sets come out in stamp order.

    Streams may arrive in any interleaving; each stream on its own arrives in stamp order (one
    DDS writer per topic delivers in order). A complete set waits while an older stamp is still
    incomplete, so the consumer always sees increasing stamps. An incomplete stamp is dropped
    as soon as every stream it lacks has delivered a newer stamp (that sample was lost), and
    the buffer holds at most `depth` stamps: on overflow the oldest incomplete stamp is
    dropped. A sample for a stamp already emitted or dropped is dropped. Drops are counted in
    `dropped`, emitted sets in `paired`.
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
        self._newest: dict[str, int] = {}      # newest stamp [ns] each stream delivered

    def reset(self) -> None:
        """Forget every buffered sample."""
        self._pending.clear()
        self._last_out = None
        self._newest.clear()

    def _lost(self, stamp_ns: int, samples: dict) -> bool:
        """Return True when every stream missing from `samples` has delivered a newer stamp."""
        newest = self._newest
        for stream in self.streams:     # a loop, not all(<generator>): twice per 1 kHz tick
            if stream not in samples and newest.get(stream, stamp_ns) <= stamp_ns:
                return False
        return True

    def add(self, stream: str, stamp_ns: int, sample) -> list:
        """Store a sample; return the sets now ready, in order: [(stamp_ns, {stream: sample})]."""
        if stream not in self.streams:
            raise KeyError(f'stream: unknown {stream!r}, expected one of {self.streams}')
        if self._last_out is not None and stamp_ns <= self._last_out:
            self.dropped += 1
            return []
        pending = self._pending
        samples = pending.get(stamp_ns)
        if samples is None:
            samples = pending[stamp_ns] = {}
        samples[stream] = sample
        if stamp_ns > self._newest.get(stream, stamp_ns - 1):
            self._newest[stream] = stamp_ns
        ready = []
        while pending:
            oldest = min(pending)
            samples = pending[oldest]
            if len(samples) == len(self.streams):
                ready.append((oldest, samples))
                self.paired += 1
            elif len(pending) > self.depth or self._lost(oldest, samples):
                self.dropped += 1
            else:
                break
            del pending[oldest]
            self._last_out = oldest
        return ready
