"""A rosbag2 writer whose storage work runs in a child process (no rclpy).

:class:`SpooledBagWriter` has :class:`~cdpr_bringup.bag_io.BagWriter`'s interface. ``write``
only appends the raw CDR bytes to a batch; every ``flush_messages`` messages (or
``flush_age_ns`` after the first unsent one) the batch goes down a pipe to
``python -m cdpr_bringup.bag_spool``, which runs a ``BagWriter``. rosbags serialises MCAP
records in pure Python, about 5 us per message: a recorder composed with the 1 kHz cell
(a dozen messages per tick) spent ~7 % of the cell process's thread on it. The child runs on
the other core.

Errors stay where they were: opening the bag, adding a topic and closing it wait for the
child's answer and raise the same :class:`~cdpr_bringup.bag_io.BagError` subclasses. If the
child dies, the next ``flush`` / ``close`` raises ``BagError`` naming its exit code. The child
ignores SIGINT and SIGTERM (a Ctrl-C of the terminal's process group reaches it too): it
closes the bag when asked, or with what it has when its pipe ends (the parent died), so a bag
is finished either way.

Pipe protocol (parent -> child stdin): frames ``<B kind><I length><payload>``; OPEN and TOPIC
carry a pickled tuple (local IPC between two copies of this module), BATCH the records
``<H topic index><q stamp_ns><I size><raw>``, CLOSE and ABORT nothing. The child answers OPEN,
TOPIC and CLOSE with one pickled ``(error class name or None, message, counts)`` frame on its
stdout.
"""

from __future__ import annotations

from collections.abc import Mapping
import fcntl
import os
from pathlib import Path
import pickle
import signal
import struct
import subprocess
import sys
import time

from cdpr_bringup import bag_io

_FRAME = struct.Struct('<BI')
_RECORD = struct.Struct('<HqI')
_OPEN, _TOPIC, _BATCH, _CLOSE, _ABORT = range(1, 6)
#: messages per batch sent to the child (about 5 ticks of the cell)
FLUSH_MESSAGES = 64
#: wall time [ns] an unsent message waits at most (checked on the next write)
FLUSH_AGE_NS = 20_000_000
#: wall time [s] the child gets to answer or to finish the bag
ANSWER_TIMEOUT_S = 60.0
#: bytes the pipe to the child holds (Linux; the default 64 KiB is 4 batches): a burst the
#: child is slow to take (it shares a core with the DDS threads and whatever else runs) does
#: not block the 1 kHz thread
PIPE_BYTES = 1 << 20


class SpooledBagWriter(bag_io.WriterContext):
    """BagWriter's interface with the storage in a child process (module docstring).

    ``counts`` are the messages queued per topic until ``close``, then the messages the child
    wrote; after a failed ``flush`` the messages sent before it (the child may have written
    fewer: its storage file is then truncated, which bag_io's reader salvages).
    """

    def __init__(self, path: str | os.PathLike, storage: str = 'mcap',
                 custom_data: Mapping[str, str] | None = None,
                 flush_messages: int = FLUSH_MESSAGES, flush_age_ns: int = FLUSH_AGE_NS) -> None:
        if storage not in bag_io.STORAGES:
            raise bag_io.BagFormatError(
                f'storage: expected one of {sorted(bag_io.STORAGES)}, got {storage!r}')
        self.path = Path(path)
        self.storage = storage
        self.counts: dict[str, int] = {}
        self._sent_counts: dict[str, int] = {}
        self._custom_data = dict(custom_data or {})
        self._flush_messages = int(flush_messages)
        self._flush_age_ns = int(flush_age_ns)
        self._index: dict[str, int] = {}
        self._pending: list[bytes] = []
        self._pending_since_ns = 0
        self._process: subprocess.Popen | None = None
        self._open = False

    def open(self) -> 'SpooledBagWriter':  # noqa: A003 (public API name)
        """Start the child and create the bag directory and storage file there."""
        self._process = subprocess.Popen(
            [sys.executable, '-m', 'cdpr_bringup.bag_spool'], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE)
        _enlarge_pipe(self._process.stdin)
        self._open = True
        try:
            self._ask(_OPEN, (str(self.path), self.storage, self._custom_data))
        except bag_io.BagError:
            self._open = False
            self._process.wait(timeout=ANSWER_TIMEOUT_S)
            raise
        return self

    def add_topic(self, topic: str, msgtype: str, qos=()) -> None:
        """Register ``topic`` of ``msgtype`` (errors as BagWriter.add_topic)."""
        if topic in self._index:
            raise bag_io.BagError(f'{self.path}: topic {topic!r} added twice')
        self._ask(_TOPIC, (topic, msgtype, qos))
        self._index[topic] = len(self._index)
        self.counts[topic] = self._sent_counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, raw: bytes | memoryview) -> None:
        """Queue one serialised (CDR) message received at ``stamp_ns`` [ns]."""
        try:
            index = self._index[topic]
        except KeyError:
            raise bag_io.BagError(f'{self.path}: topic {topic!r} was not added') from None
        pending = self._pending
        if not pending:
            self._pending_since_ns = time.monotonic_ns()
        pending.append(_RECORD.pack(index, stamp_ns, len(raw)))
        pending.append(raw)
        self.counts[topic] += 1
        if (len(pending) >= 2 * self._flush_messages
                or time.monotonic_ns() - self._pending_since_ns >= self._flush_age_ns):
            self.flush()

    def flush(self) -> None:
        """Send the queued messages to the child (BagError when it has died)."""
        if self._pending:
            payload = b''.join(self._pending)
            self._pending.clear()
            try:
                self._send(_BATCH, payload)
            except bag_io.BagError:
                self.counts = dict(self._sent_counts)
                raise
            self._sent_counts = dict(self.counts)

    def close(self) -> None:
        """Send what is queued, let the child finish the bag, take its counts (idempotent)."""
        if not self._open:
            return
        self._open = False
        try:
            self.flush()
            self.counts = self._ask(_CLOSE, None)
        finally:
            self._reap()

    def abort(self) -> None:
        """Drop the storage without index or metadata."""
        if self._open:
            self._open = False
            self._pending.clear()
            try:
                self._send(_ABORT, b'')
            except bag_io.BagError:
                pass
            self._reap()

    def _send(self, kind: int, payload: bytes) -> None:
        try:
            self._process.stdin.write(_FRAME.pack(kind, len(payload)) + payload)   # one write
            self._process.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            raise bag_io.BagError(f'{self.path}: {self._death()}') from None

    def _ask(self, kind: int, request):
        """Send a pickled request and return the child's answer (raise its error)."""
        self._send(kind, pickle.dumps(request))
        header = _read_exact(self._process.stdout, _FRAME.size)
        answer = header and _read_exact(self._process.stdout, _FRAME.unpack(header)[1])
        if not answer:
            raise bag_io.BagError(f'{self.path}: {self._death()}')
        error, message, counts = pickle.loads(answer)
        if error is not None:
            raise getattr(bag_io, error, bag_io.BagError)(message)
        return counts

    def _death(self) -> str:
        try:
            code = self._process.wait(timeout=ANSWER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            return 'the bag writer process stopped answering'
        return f'the bag writer process exited with code {code}'

    def _reap(self) -> None:
        for stream in (self._process.stdin, self._process.stdout):
            try:
                stream.close()
            except OSError:
                pass
        try:
            self._process.wait(timeout=ANSWER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()


def _enlarge_pipe(stream) -> None:
    """Ask for a PIPE_BYTES pipe buffer (capped by /proc/sys/fs/pipe-max-size).

    Keep the default where the system has no such call or refuses.
    """
    set_size = getattr(fcntl, 'F_SETPIPE_SZ', None)
    if set_size is not None:
        try:
            fcntl.fcntl(stream.fileno(), set_size, PIPE_BYTES)
        except OSError:
            pass


def _read_exact(stream, size: int) -> bytes | None:
    """``size`` bytes from ``stream``, or None at its end."""
    data = stream.read(size)
    return data if data is not None and len(data) == size else None


def _answer(stream, error: Exception | None = None, counts=None) -> None:
    reply = pickle.dumps((type(error).__name__ if error else None, str(error or ''), counts))
    stream.write(_FRAME.pack(0, len(reply)))
    stream.write(reply)
    stream.flush()


def _write_batch(writer: bag_io.BagWriter, topics: list[str], payload: bytes) -> None:
    view = memoryview(payload)
    offset, end = 0, len(payload)
    while offset < end:
        index, stamp_ns, size = _RECORD.unpack_from(payload, offset)
        offset += _RECORD.size
        writer.write(topics[index], stamp_ns, view[offset:offset + size])
        offset += size


def main() -> int:
    """Run the child: serve one bag over stdin / stdout until CLOSE, ABORT or the pipe's end."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    requests, answers = sys.stdin.buffer, sys.stdout.buffer
    writer: bag_io.BagWriter | None = None
    topics: list[str] = []
    while (header := _read_exact(requests, _FRAME.size)) is not None:
        kind, length = _FRAME.unpack(header)
        payload = _read_exact(requests, length) if length else b''
        if payload is None:
            break
        try:
            if kind == _BATCH:
                _write_batch(writer, topics, payload)
            elif kind == _OPEN:
                path, storage, custom_data = pickle.loads(payload)
                writer = bag_io.BagWriter(path, storage, custom_data).open()
                _answer(answers)
            elif kind == _TOPIC:
                topic, msgtype, qos = pickle.loads(payload)
                writer.add_topic(topic, msgtype, qos)
                topics.append(topic)
                _answer(answers)
            elif kind == _CLOSE:
                writer.close()
                _answer(answers, counts=writer.counts)
                return 0
            elif kind == _ABORT:
                writer.abort()
                return 0
        except bag_io.BagError as error:
            if kind == _BATCH:
                print(f'bag_spool: {error}', file=sys.stderr)
                return 1
            _answer(answers, error)
            if kind in (_OPEN, _CLOSE):
                return 1
    if writer is not None:   # the parent went away: finish the bag with what came
        writer.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
