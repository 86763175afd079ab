"""Bridge side of the UDP real-time-target protocol (no rclpy).

A receiver thread decodes datagrams from the target; only MEASUREMENTs that are new (sequence
tracking) and newer in stamp than the last one delivered are queued for :meth:`poll` (the
bridge polls at a fixed rate, ros2_control style). Lost, duplicated, reordered, malformed and
foreign datagrams are counted, never delivered.
"""

from __future__ import annotations

import collections
from collections import Counter
import socket
import threading

from cdpr_hw_bridge import udp_protocol as up
import numpy as np

_RECEIVE_POLL_S = 0.05
_QUEUE_DEPTH = 1000


class UdpBackend:
    """Measurements from and torques to a target at (target_host, target_port)."""

    simulated = False
    name = 'udp'

    def __init__(self, target_host: str, target_port: int, local_host: str = '127.0.0.1',
                 local_port: int = 0):
        """local_port 0 = any free port (see :attr:`local_address` after start)."""
        self.target = (socket.gethostbyname(target_host), int(target_port))
        self._local = (local_host, int(local_port))
        self._socket: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._queue: collections.deque = collections.deque(maxlen=_QUEUE_DEPTH)
        self._tracker = up.SequenceTracker()
        self._counts: Counter[str] = Counter()
        self._newest_stamp_ns: int | None = None
        self._send_seq = 0

    @property
    def local_address(self) -> tuple[str, int]:
        """(host, port) the bridge receives on."""
        return self._socket.getsockname()

    def start(self) -> None:
        """Bind, start the receiver thread and ask the target for its state."""
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind(self._local)
        self._socket.settimeout(_RECEIVE_POLL_S)
        self._stop.clear()
        self._thread = threading.Thread(target=self._receive_loop, name='udp_backend',
                                        daemon=True)
        self._thread.start()
        self.request_state()

    def request_state(self) -> None:
        """Send a STATE_REQUEST (the target answers with its latest measurement)."""
        self._send(up.encode_state_request(self._next_seq()))

    def submit(self, torque: np.ndarray, answering_stamp_ns: int) -> None:
        """Send a TORQUE datagram answering the measurement stamped ``answering_stamp_ns``."""
        self._send(up.encode_torque(self._next_seq(), answering_stamp_ns, torque))

    def poll(self):
        """Return the oldest queued measurement, or None."""
        with self._lock:
            return self._queue.popleft() if self._queue else None

    def cables_lost(self, stamp_ns: int) -> bool:
        """Never: what the target sent is delivered (it injects its own transport faults)."""
        return False

    def counters(self) -> dict[str, int]:
        """Datagrams sent, received, delivered and refused by reason."""
        with self._lock:
            counts = dict(self._counts)
            counts.update({f'seq_{key}': value for key, value in self._tracker.counts.items()})
        return counts

    def close(self) -> None:
        """Stop the receiver thread and close the socket (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def _next_seq(self) -> int:
        self._send_seq += 1
        return self._send_seq

    def _send(self, datagram: bytes) -> None:
        self._socket.sendto(datagram, self.target)
        self._counts['sent'] += 1

    def _receive_loop(self) -> None:
        sock = self._socket
        while not self._stop.is_set():
            try:
                datagram, sender = sock.recvfrom(2048)
            except socket.timeout:
                continue
            except OSError:
                return
            self._handle(datagram, sender)

    def _handle(self, datagram: bytes, sender) -> None:
        """Decode, check and queue one datagram."""
        with self._lock:
            self._counts['received'] += 1
            if sender != self.target:
                self._counts['refused_foreign_sender'] += 1
                return
            try:
                header, payload = up.decode(datagram)
            except up.ProtocolError as error:
                self._counts[f'refused_{error.reason}'] += 1
                return
            if header.msg_type is not up.MessageType.MEASUREMENT:
                self._counts['refused_unexpected_type'] += 1
                return
            if self._tracker.accept(header.seq) != 'new':
                return
            if self._newest_stamp_ns is not None and payload.stamp_ns <= self._newest_stamp_ns:
                self._counts['repeated_stamp'] += 1
                return
            self._newest_stamp_ns = payload.stamp_ns
            self._queue.append(payload)
            self._counts['delivered'] += 1
