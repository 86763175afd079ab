"""CDPR real-time-target UDP protocol, version 1 (no rclpy; documented in the package README).

Every datagram is ``header | payload | crc32``, little-endian, no padding between fields:

header (24 bytes, struct ``<4sBBHQq``)
    magic ``b'CDPR'``, version (u8, = 1), message type (u8), payload length in bytes (u16),
    sequence number (u64, per sender, +1 per datagram sent), stamp (i64, ns of sim/target time).
crc32 (4 bytes, ``<I``)
    zlib/IEEE CRC-32 of header + payload.

Message types
    MEASUREMENT (1, target -> bridge): stamp = the tick's time; payload ``<64dB7x`` =
    q (8) [rad], q_dot (8) [rad/s], applied torque (8) [N m], cable lengths (8) [m],
    measured tensions (8) [N], platform position p (3) [m, world], rotation R (9, row-major,
    platform -> world), twist (6) [m/s, rad/s, world], contact force (3) [N, world],
    contact point (3) [m, world], contact cable (u8: 0 = none, 1..8), 7 pad bytes.
    TORQUE (2, bridge -> target): stamp = the stamp of the measurement this command answers;
    payload ``<8d`` = motor torques at the drums [N m].
    STATE_REQUEST (3, bridge -> target): empty payload; the target answers with its latest
    MEASUREMENT without advancing (used at start-up and while waiting in lockstep).

Arrays are 0-based: index i is cable/winch i + 1.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import struct
import time
import zlib

import numpy as np

MAGIC = b'CDPR'
VERSION = 1
N_CABLES = 8

_HEADER = struct.Struct('<4sBBHQq')
_CRC = struct.Struct('<I')
_MEASUREMENT = struct.Struct('<64dB7x')  # layout of the payload (its size is used)
_TORQUE = struct.Struct('<8d')
HEADER_SIZE = _HEADER.size
MAX_SEQUENCE = 2 ** 64 - 1


class MessageType(enum.IntEnum):
    """Datagram kinds of protocol version 1."""

    MEASUREMENT = 1
    TORQUE = 2
    STATE_REQUEST = 3


_PAYLOAD_SIZE = {
    MessageType.MEASUREMENT: _MEASUREMENT.size,
    MessageType.TORQUE: _TORQUE.size,
    MessageType.STATE_REQUEST: 0,
}


class ProtocolError(ValueError):
    """A datagram that must not be applied; ``reason`` is a short counter key."""

    reason = 'malformed'


class BadLengthError(ProtocolError):
    """Datagram or payload length does not match its type."""

    reason = 'bad_length'


class BadMagicError(ProtocolError):
    """The first four bytes are not ``b'CDPR'``."""

    reason = 'bad_magic'


class BadVersionError(ProtocolError):
    """A protocol version this decoder does not speak."""

    reason = 'bad_version'


class BadCrcError(ProtocolError):
    """CRC-32 mismatch (corrupted datagram)."""

    reason = 'bad_crc'


class UnknownTypeError(ProtocolError):
    """A message type number outside :class:`MessageType`."""

    reason = 'unknown_type'


class NonFiniteError(ProtocolError):
    """A NaN or infinite value in a numeric field."""

    reason = 'non_finite'


@dataclass(frozen=True)
class Header:
    """Decoded header: message type, sender sequence number, stamp [ns]."""

    msg_type: MessageType
    seq: int
    stamp_ns: int


@dataclass(frozen=True)
class Measurement:
    """One tick of the target: joint, cable, pose and contact data (see module docstring)."""

    stamp_ns: int
    q: np.ndarray
    q_dot: np.ndarray
    applied_torque: np.ndarray
    cable_lengths: np.ndarray
    tension_measured: np.ndarray
    p: np.ndarray
    R: np.ndarray
    twist: np.ndarray
    contact_cable: int
    contact_force: np.ndarray
    contact_point: np.ndarray


@dataclass(frozen=True)
class Torque:
    """Torque command (8,) [N m] answering the measurement stamped ``stamp_ns``."""

    stamp_ns: int
    torque: np.ndarray


_MEASUREMENT_FIELDS = (
    ('q', N_CABLES), ('q_dot', N_CABLES), ('applied_torque', N_CABLES),
    ('cable_lengths', N_CABLES), ('tension_measured', N_CABLES), ('p', 3), ('R', 9),
    ('twist', 6), ('contact_force', 3), ('contact_point', 3),
)
_MEASUREMENT_DOUBLES = sum(length for _, length in _MEASUREMENT_FIELDS)


def _frame(msg_type: MessageType, seq: int, stamp_ns: int, payload: bytes) -> bytes:
    if not 0 <= seq <= MAX_SEQUENCE:
        raise ValueError(f'seq: expected 0..2^64-1, got {seq}')
    header = _HEADER.pack(MAGIC, VERSION, int(msg_type), len(payload), seq, int(stamp_ns))
    body = header + payload
    return body + _CRC.pack(zlib.crc32(body))


def _finite_vector(name: str, values, length: int) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.size != length:
        raise BadLengthError(f'{name}: expected {length} values, got {array.size}')
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise NonFiniteError(f'{name}[{bad[0]}] is not finite ({array[bad[0]]})')
    return array


def encode_measurement(seq: int, m) -> bytes:
    """Encode any object with the :class:`Measurement` fields (e.g. a SimMeasurement)."""
    parts = [np.asarray(getattr(m, name), dtype=np.float64).reshape(-1)
             for name, _ in _MEASUREMENT_FIELDS]
    values = np.concatenate(parts).astype('<f8', copy=False)
    sizes_ok = all(part.size == length for (_, length), part in zip(_MEASUREMENT_FIELDS, parts))
    if not (sizes_ok and np.isfinite(values).all()):
        for (name, length), part in zip(_MEASUREMENT_FIELDS, parts):
            _finite_vector(name, part, length)
    cable = int(m.contact_cable)
    if not 0 <= cable <= N_CABLES:
        raise ValueError(f'contact_cable: expected 0..8, got {cable}')
    payload = values.tobytes() + bytes((cable,)) + bytes(7)
    return _frame(MessageType.MEASUREMENT, seq, int(m.stamp_ns), payload)


def encode_torque(seq: int, stamp_ns: int, torque) -> bytes:
    """Encode a torque command (8,) [N m] answering the measurement stamped ``stamp_ns``."""
    values = _finite_vector('torque', torque, N_CABLES)
    return _frame(MessageType.TORQUE, seq, stamp_ns, _TORQUE.pack(*values))


def encode_state_request(seq: int, stamp_ns: int = 0) -> bytes:
    """Encode a STATE_REQUEST (the target answers with its latest measurement)."""
    return _frame(MessageType.STATE_REQUEST, seq, stamp_ns, b'')


def decode(datagram: bytes) -> tuple[Header, Measurement | Torque | None]:
    """Decode and check one datagram; raise a :class:`ProtocolError` subclass when bad.

    Returns the header and the payload object (None for STATE_REQUEST).
    """
    size = len(datagram)
    if size < HEADER_SIZE + _CRC.size:
        raise BadLengthError(f'datagram: {size} bytes, shorter than header + crc '
                             f'({HEADER_SIZE + _CRC.size})')
    magic, version, type_code, payload_size, seq, stamp_ns = _HEADER.unpack_from(datagram)
    if magic != MAGIC:
        raise BadMagicError(f'magic: expected {MAGIC!r}, got {magic!r}')
    if version != VERSION:
        raise BadVersionError(f'version: expected {VERSION}, got {version}')
    if size != HEADER_SIZE + payload_size + _CRC.size:
        raise BadLengthError(f'payload length: header says {payload_size} bytes, datagram '
                             f'holds {size - HEADER_SIZE - _CRC.size}')
    (crc,) = _CRC.unpack_from(datagram, size - _CRC.size)
    if crc != zlib.crc32(memoryview(datagram)[:size - _CRC.size]):
        raise BadCrcError('crc32: mismatch')
    try:
        msg_type = MessageType(type_code)
    except ValueError:
        raise UnknownTypeError(f'message type: unknown code {type_code}') from None
    if payload_size != _PAYLOAD_SIZE[msg_type]:
        raise BadLengthError(f'payload length: {msg_type.name} needs '
                             f'{_PAYLOAD_SIZE[msg_type]} bytes, got {payload_size}')
    header = Header(msg_type, seq, stamp_ns)
    if msg_type is MessageType.TORQUE:
        values = np.array(_TORQUE.unpack_from(datagram, HEADER_SIZE))
        return header, Torque(stamp_ns, _finite_vector('torque', values, N_CABLES))
    if msg_type is MessageType.MEASUREMENT:
        return header, _decode_measurement(datagram, stamp_ns)
    return header, None


def _decode_measurement(datagram: bytes, stamp_ns: int) -> Measurement:
    values = np.frombuffer(datagram, dtype='<f8', count=_MEASUREMENT_DOUBLES,
                           offset=HEADER_SIZE).copy()
    cable = datagram[HEADER_SIZE + 8 * _MEASUREMENT_DOUBLES]
    fields = {}
    start = 0
    for name, length in _MEASUREMENT_FIELDS:
        fields[name] = values[start:start + length]
        start += length
    if not np.isfinite(values).all():
        for name, length in _MEASUREMENT_FIELDS:
            _finite_vector(name, fields[name], length)
    if cable > N_CABLES:
        raise ProtocolError(f'contact_cable: expected 0..8, got {cable}')
    fields['R'] = fields['R'].reshape(3, 3)
    return Measurement(stamp_ns=stamp_ns, contact_cable=cable, **fields)


class SequenceTracker:
    """Classify incoming sequence numbers of one peer; only ``'new'`` datagrams are applied.

    ``accept(seq)`` returns 'new' (applied; a gap before it counts lost datagrams),
    'duplicate' (seen within the last 64) or 'reordered' (older than the newest, not seen, or
    too old to tell). A late datagram first counted as lost is then also counted as reordered.
    """

    WINDOW = 64

    def __init__(self):
        self.reset()

    def reset(self):
        """Forget the peer (e.g. after it restarted)."""
        self.newest: int | None = None
        self._seen_mask = 0
        self.counts = {'new': 0, 'lost': 0, 'duplicate': 0, 'reordered': 0}

    def accept(self, seq: int) -> str:
        """Classify ``seq`` and update the counters; return the verdict."""
        verdict = self._classify(seq)
        self.counts[verdict] += 1
        return verdict

    def _classify(self, seq: int) -> str:
        if self.newest is None:
            self.newest, self._seen_mask = seq, 1
            return 'new'
        if seq > self.newest:
            gap = seq - self.newest
            self.counts['lost'] += gap - 1
            self._seen_mask = ((self._seen_mask << gap) | 1) & ((1 << self.WINDOW) - 1)
            self.newest = seq
            return 'new'
        age = self.newest - seq
        if age < self.WINDOW and self._seen_mask >> age & 1:
            return 'duplicate'
        if age < self.WINDOW:
            self._seen_mask |= 1 << age
        return 'reordered'


def benchmark_protocol(iterations: int = 5000) -> dict:
    """Mean cost [us] of encoding / decoding one datagram of each kind (a figure, no assert)."""
    sample = Measurement(
        stamp_ns=1_000_000, q=np.ones(N_CABLES), q_dot=np.ones(N_CABLES),
        applied_torque=np.ones(N_CABLES), cable_lengths=np.full(N_CABLES, 3.0),
        tension_measured=np.full(N_CABLES, 20.0), p=np.ones(3), R=np.eye(3), twist=np.zeros(6),
        contact_cable=0, contact_force=np.zeros(3), contact_point=np.zeros(3))
    measurement = encode_measurement(1, sample)
    torque = encode_torque(1, 0, np.ones(N_CABLES))

    def mean_us(action) -> float:
        start = time.perf_counter()
        for _ in range(iterations):
            action()
        return (time.perf_counter() - start) / iterations * 1e6

    return {
        'udp_encode_measurement_us': mean_us(lambda: encode_measurement(1, sample)),
        'udp_decode_measurement_us': mean_us(lambda: decode(measurement)),
        'udp_encode_torque_us': mean_us(lambda: encode_torque(1, 0, sample.q)),
        'udp_decode_torque_us': mean_us(lambda: decode(torque)),
    }
