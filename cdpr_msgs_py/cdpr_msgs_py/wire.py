"""The CDR layouts the cell encodes and decodes by hand, each written once here.

Plain CDR, little endian, as rmw_fastrtps serialises the standard messages: a 4-byte
encapsulation header (``00 01 00 00``), then the fields in declaration order, each primitive
aligned to its own size counted from the end of that header. Padding bytes are undefined:
written here as zeros, never compared on read. A string is a uint32 length (its NUL included),
the UTF-8 bytes and the NUL; a sequence is a uint32 count, then the elements (a float64 one is
aligned to 8 only when it is not empty). rclpy's serialised length counts that alignment for an
empty float64 sequence too, so a message may end in a few bytes of no field: templates keep
them (zeroed), so they are exactly as long as rclpy's messages.

Offsets are bytes from the start of the serialised message. No rclpy: the nodes' codecs
(``convert``, ``residuals``, ``management``) and the bag reader (``cdpr_bringup.bag_io``, from
the first message of a topic) take their layouts from here.
"""

from dataclasses import dataclass
import struct

import numpy as np

#: plain CDR, little endian (representation identifier, then two option bytes)
ENCAPSULATION = b'\x00\x01\x00\x00'
#: offset of the first field; alignment counts from here
BODY = len(ENCAPSULATION)
#: header.stamp of a stamped message, at BODY: int32 sec, uint32 nanosec
STAMP = struct.Struct('<iI')
#: first byte after header.stamp
STAMP_END = BODY + STAMP.size
NS_PER_S = 1_000_000_000
#: the float64 sequences of a JointState, in wire order
JOINT_STATE_FIELDS = ('position', 'velocity', 'effort')
_BIG_ENDIAN_STAMP = struct.Struct('>iI')
_UINT32 = struct.Struct('<I')


class WireError(ValueError):
    """Bytes that are not a message of the layout being read."""


@dataclass(frozen=True)
class Layout:
    """One message shape on the wire: its strings and sequence lengths fixed.

    ``template``: a message of this shape (stamp and doubles 0, padding zeroed), as long as
    rclpy serialises it. ``constant``: the (start, end, bytes) runs after the stamp that every
    message of this shape repeats (strings and counts, not the padding). ``doubles``: {field:
    offset of its first float64}. ``end``: the first byte after the last field.
    """

    template: bytes
    constant: tuple[tuple[int, int, bytes], ...]
    doubles: dict[str, int]
    end: int

    def matches(self, raw) -> bool:
        """Return True when the serialised message ``raw`` has this shape.

        Padding is not compared.
        """
        if len(raw) < self.end:
            return False
        for start, end, run in self.constant:
            if raw[start:end] != run:
                return False
        return True

    def matches_rows(self, rows: np.ndarray) -> bool:
        """Return True when every row of ``rows`` has this shape.

        ``rows`` is (N, L) uint8, one message a row.
        """
        return rows.shape[1] >= self.end and all(
            (rows[:, start:end] == np.frombuffer(run, np.uint8)).all()
            for start, end, run in self.constant)


def read_stamp(raw) -> tuple[int, int]:
    """(sec, nanosec) of header.stamp of a serialised stamped message, either byte order."""
    return (STAMP if raw[1] & 1 else _BIG_ENDIAN_STAMP).unpack_from(raw, BODY)


def stamps_ns(rows: np.ndarray) -> np.ndarray:
    """header.stamp [ns] (N,) int64 of (N, L) uint8 rows of little-endian stamped messages."""
    sec = rows[:, BODY:BODY + 4].view('<i4')[:, 0].astype(np.int64)
    nanosec = rows[:, BODY + 4:STAMP_END].view('<u4')[:, 0].astype(np.int64)
    return sec * NS_PER_S + nanosec


def float64_rows(rows: np.ndarray, offset: int, count: int) -> np.ndarray:
    """Return the (N, count) float64 at ``offset`` of (N, L) uint8 rows (a copy)."""
    return rows[:, offset:offset + 8 * count].view('<f8').copy()


class _Walk:
    """Goes through the fields of one message and records its layout.

    A value given is written; a value left None is read from ``raw`` (then written the same),
    so one field list gives both the layout of known values and that of a received message.
    """

    def __init__(self, raw=None):
        if raw is not None and bytes(raw[:2]) != ENCAPSULATION[:2]:
            raise WireError('not little-endian plain CDR (the only encoding read)')
        self._raw = raw
        self._out = bytearray(ENCAPSULATION)
        self._end = self._length = BODY       # end of the fields so far; rclpy's length so far
        self._constant: list[list[int]] = []
        self._doubles: dict[str, int] = {}

    def _field(self, size: int, alignment: int, constant: bool) -> int:
        """Start offset of the next field, ``size`` bytes aligned to ``alignment``."""
        start = self._end + (BODY - self._end) % alignment
        self._end = start + size
        self._length += (BODY - self._length) % alignment + size
        if self._raw is not None and self._end > len(self._raw):
            raise WireError(f'{len(self._raw)} bytes: the field at byte {start} needs '
                            f'{self._end}')
        self._out.extend(bytes(self._end - len(self._out)))
        if constant:
            if self._constant and self._constant[-1][1] == start:
                self._constant[-1][1] = self._end
            else:
                self._constant.append([start, self._end])
        return start

    def stamp(self) -> None:
        """header.stamp: not constant (the codecs write it per message)."""
        self._field(STAMP.size, 4, constant=False)

    def uint32(self, value: int | None = None) -> int:
        start = self._field(4, 4, constant=True)
        if value is None:
            (value,) = _UINT32.unpack_from(self._raw, start)
        _UINT32.pack_into(self._out, start, value)
        return value

    def string(self, text: str | None = None) -> str:
        data = None if text is None else text.encode() + b'\0'
        size = self.uint32(None if data is None else len(data))
        start = self._field(size, 1, constant=True)
        if data is None:
            data = bytes(self._raw[start:self._end])
            if not data.endswith(b'\0'):
                raise WireError(f'the string at byte {start} does not end in NUL')
            try:
                text = data[:-1].decode()
            except UnicodeDecodeError:
                raise WireError(f'the string at byte {start} is not UTF-8') from None
        self._out[start:self._end] = data
        return text

    def float64s(self, field: str, count: int) -> None:
        """``count`` float64 of a fixed-size field (no count on the wire)."""
        self._doubles[field] = self._field(8 * count, 8, constant=False)

    def float64_sequence(self, field: str, count: int | None = None) -> int:
        count = self.uint32(count)
        if count:
            self.float64s(field, count)
        else:
            self._length += (BODY - self._length) % 8
        return count

    def layout(self) -> Layout:
        template = bytes(self._out) + bytes(self._length - self._end)
        return Layout(template, tuple((a, b, template[a:b]) for a, b in self._constant),
                      dict(self._doubles), self._end)


# --- the message layouts ---

def _header(walk: _Walk, frame_id: str | None = None) -> str:
    walk.stamp()
    return walk.string(frame_id)


def _joint_state(walk: _Walk, names=None, counts=None, frame_id=None):
    frame_id = _header(walk, frame_id)
    count = walk.uint32(None if names is None else len(names))
    names = tuple(walk.string(None if names is None else names[index])
                  for index in range(count))
    counts = {field: walk.float64_sequence(field, None if counts is None
                                           else counts.get(field, 0))
              for field in JOINT_STATE_FIELDS}
    return names, counts


def _stamped(walk: _Walk, field: str, count: int, frame_id=None) -> None:
    _header(walk, frame_id)
    walk.float64s(field, count)


def joint_state(names, counts: dict, frame_id: str = '') -> Layout:
    """Return the layout of a sensor_msgs/JointState with ``names``.

    ``counts[field]`` float64 in each field of JOINT_STATE_FIELDS (a field absent: empty);
    doubles keyed by field.
    """
    walk = _Walk()
    _joint_state(walk, tuple(names), counts, frame_id)
    return walk.layout()


def read_joint_state(raw) -> tuple[Layout, tuple[str, ...], dict[str, int]]:
    """Return the layout, joint names and per-field counts of a serialised JointState.

    Raises WireError if it is not one.
    """
    walk = _Walk(raw)
    names, counts = _joint_state(walk)
    return walk.layout(), names, counts


def stamped(field: str, count: int, frame_id: str = 'world') -> Layout:
    """Return the layout of a Header then ``count`` float64 keyed ``field``.

    PoseStamped ('pose', 7: position, orientation x y z w), TwistStamped ('twist', 6),
    WrenchStamped ('wrench', 6), PointStamped ('point', 3).
    """
    walk = _Walk()
    _stamped(walk, field, count, frame_id)
    return walk.layout()


def read_stamped(raw, field: str, count: int) -> Layout:
    """Return the layout of a serialised message of :func:`stamped` shape.

    Its frame_id is read from it; raises WireError if it is not one.
    """
    walk = _Walk(raw)
    _stamped(walk, field, count)
    return walk.layout()


def float64_multi_array(dims, count: int, data_offset: int = 0) -> Layout:
    """Return the layout of a std_msgs/Float64MultiArray.

    ``dims`` as (label, size, stride) each, ``data_offset``, then ``count`` float64 keyed
    'data'.
    """
    walk = _Walk()
    walk.uint32(len(dims))
    for label, size, stride in dims:
        walk.string(label)
        walk.uint32(size)
        walk.uint32(stride)
    walk.uint32(data_offset)
    walk.float64_sequence('data', count)
    return walk.layout()
