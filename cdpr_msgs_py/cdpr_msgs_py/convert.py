"""Validated converters between standard messages and NumPy (1 kHz hot path: kept lean).

Every malformed message raises a :class:`MessageError` subclass whose text names the field,
topic-agnostic (the node adds the topic): ``effort: expected 8 values, got 7``,
``position[3] (cable_4) is NaN``. Nothing non-finite is ever passed on. Stamps are integer
nanoseconds; poses are (p (3,) [m], R (3, 3)) in the message's frame (``world`` by default);
twists are ``[p_dot (3) [m/s], omega (3) [rad/s]]``.
"""

import array
import math
import operator
import struct
import time

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

NS_PER_S = 1_000_000_000
JOINT_STATE_FIELDS = ('position', 'velocity', 'effort')
#: largest accepted deviation of a quaternion's norm from 1
QUATERNION_NORM_TOLERANCE = 1e-3
#: largest accepted entry of |R^T R - I| for a rotation matrix
ROTATION_TOLERANCE = 1e-6
_INT32_MIN, _INT32_MAX = -2 ** 31, 2 ** 31 - 1
_FLOAT64 = np.dtype(np.float64)
# the ufunc itself: ndarray.sum() adds a Python-level wrapper (~0.3 us) on the 1 kHz path
_add_reduce = np.add.reduce


class MessageError(ValueError):
    """A message (or an array to put in one) is malformed; ``field`` names where."""

    def __init__(self, field: str, text: str):
        self.field = field
        super().__init__(text)


class WrongLengthError(MessageError):
    """An array field has the wrong number of values."""


class NonFiniteError(MessageError):
    """A value is NaN or infinite."""


class UnknownNameError(MessageError):
    """A joint name is not one of the expected names."""


class MissingNameError(MessageError):
    """An expected joint name is absent."""


class DuplicateNameError(MessageError):
    """A joint name appears twice."""


class OutOfRangeError(MessageError):
    """A value is outside its valid range."""


class QuaternionError(MessageError):
    """A quaternion is zero or not of unit norm, or a matrix is not a rotation."""


def deserialize_raw(raw: bytes, msg_type: type):
    """``rclpy.serialization.deserialize_message`` that raises a MessageError (field ``raw``)
    instead of the middleware's error when the bytes are not a serialised ``msg_type``."""
    try:
        return deserialize_message(raw, msg_type)
    except Exception as error:  # RMWError and friends: all mean "not this message"
        raise MessageError('raw', f'not a serialised {msg_type.__name__} '
                                  f'({len(raw)} bytes): {type(error).__name__}') from None


class LayoutError(MessageError):
    """A multi-array layout or a diagnostic status does not match the documented one."""


def _non_finite_text(value: float) -> str:
    return 'NaN' if math.isnan(value) else ('inf' if value > 0 else '-inf')


def _raise_if_not_finite(field: str, values, labels) -> None:
    """Raise NonFiniteError for the first non-finite entry (sum overflow alone is fine)."""
    for index, value in enumerate(values):
        if not math.isfinite(value):
            label = f' ({labels[index]})' if labels is not None and index < len(labels) else ''
            raise NonFiniteError(field, f'{field}[{index}]{label} is {_non_finite_text(value)}')


def _check_scalars(field: str, **components) -> None:
    for name, value in components.items():
        if not math.isfinite(value):
            raise NonFiniteError(f'{field}.{name}',
                                 f'{field}.{name} is {_non_finite_text(value)}')


def checked_vector(values, field: str, length: int, labels=None) -> np.ndarray:
    """Return ``values`` as a finite float64 (length,) array or raise naming ``field``."""
    try:
        vector = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise MessageError(field, f'{field}: expected {length} numbers, got {values!r}') \
            from None
    if vector.shape != (length,):
        got = vector.shape[0] if vector.ndim == 1 else f'shape {vector.shape}'
        raise WrongLengthError(field, f'{field}: expected {length} values, got {got}')
    if not math.isfinite(_add_reduce(vector)):
        _raise_if_not_finite(field, vector.tolist(), labels)
    return vector


def _to_double_array(vector: np.ndarray) -> array.array:
    buffer = array.array('d')
    buffer.frombytes(vector.tobytes())
    return buffer


# --- stamps ---

def stamp_to_ns(stamp) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    if stamp.nanosec >= NS_PER_S:
        raise OutOfRangeError('stamp.nanosec',
                              f'stamp.nanosec: expected < 1e9, got {stamp.nanosec}')
    return stamp.sec * NS_PER_S + stamp.nanosec


def raw_stamp_ns(raw: bytes) -> int:
    """header.stamp [ns] of a serialised stamped message, read without decoding the rest (CDR:
    a 4-byte encapsulation header, then the Header's int32 sec and uint32 nanosec)."""
    if len(raw) < 12:
        raise WrongLengthError('header.stamp',
                               f'header.stamp: expected at least 12 bytes, got {len(raw)}')
    sec, nanosec = struct.unpack_from('<iI' if raw[1] & 1 else '>iI', raw, 4)
    if nanosec >= NS_PER_S:
        raise OutOfRangeError('header.stamp.nanosec',
                              f'header.stamp.nanosec: expected < 1e9, got {nanosec}')
    return sec * NS_PER_S + nanosec


def ns_to_stamp(ns: int, msg_stamp=None) -> Time:
    """Write integer nanoseconds into ``msg_stamp`` (a new Time if None) and return it."""
    sec, nanosec = _split_stamp(ns)
    stamp = Time() if msg_stamp is None else msg_stamp
    stamp.sec = sec
    stamp.nanosec = nanosec
    return stamp


# --- JointState ---

def _name_order(message_names, names: tuple) -> np.ndarray | None:
    """Return None when the names come in ``names`` order, else the reordering index."""
    if len(message_names) == len(names) and tuple(message_names) == names:
        return None
    if len(message_names) == 0:
        raise WrongLengthError('name', f'name: expected {len(names)} names, got 0')
    wanted = set(names)
    seen = {}
    for index, name in enumerate(message_names):
        if name in seen:
            raise DuplicateNameError(
                'name', f'name[{index}]: duplicate {name!r} (also name[{seen[name]}])')
        if name not in wanted:
            raise UnknownNameError(
                'name', f'name[{index}]: unknown joint {name!r} '
                        f'(expected {names[0]}..{names[-1]})')
        seen[name] = index
    missing = [name for name in names if name not in seen]
    if missing:
        raise MissingNameError('name', f'name: missing {", ".join(missing)}')
    return np.array([seen[name] for name in names], dtype=np.intp)


def joint_state_to_arrays(msg: JointState, names, fields=JOINT_STATE_FIELDS,
                          optional=()) -> dict:
    """Return {field: (n,) float64 array in ``names`` order} from a JointState.

    Names may come in any order (reordered). A field listed in ``optional`` may be empty
    (-> None); any other wrong length, unknown / missing / duplicate name or non-finite value
    raises a :class:`MessageError` subclass.
    """
    names = tuple(names)
    order = _name_order(msg.name, names)
    count = len(names)
    arrays = {}
    for field in fields:
        if field not in JOINT_STATE_FIELDS:
            raise ValueError(f'fields: {field!r} is not a JointState array field')
        values = getattr(msg, field)
        if len(values) != count:
            if not values and field in optional:
                arrays[field] = None
                continue
            raise WrongLengthError(field, f'{field}: expected {count} values, got {len(values)}')
        if not math.isfinite(sum(values)):
            _raise_if_not_finite(field, values, msg.name)
        vector = np.array(values, dtype=np.float64)
        arrays[field] = vector if order is None else vector[order]
    return arrays


def arrays_to_joint_state(stamp_ns: int, names, position=None, velocity=None, effort=None,
                          msg: JointState | None = None) -> JointState:
    """Fill ``msg`` (a new JointState if None) with the stamp, names and finite arrays.

    A field given as None is left empty; every other must have one value per name.
    """
    msg = JointState() if msg is None else msg
    names = tuple(names)
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.name = list(names)
    count = len(names)
    for field, values in (('position', position), ('velocity', velocity), ('effort', effort)):
        if values is None:
            setattr(msg, field, array.array('d'))
        else:
            setattr(msg, field, _to_double_array(checked_vector(values, field, count, names)))
    return msg


# --- JointState as serialised CDR (the 1 kHz streams: no message object per tick) ---

_STAMP = struct.Struct('<iI')
_STAMP_OFFSET = 4           # after the 4-byte CDR encapsulation header
#: first byte after the header stamp of a serialised stamped message
STAMP_END = _STAMP_OFFSET + _STAMP.size

_MARKERS = {field: 1e300 * (index + 1) for index, field in enumerate(JOINT_STATE_FIELDS)}


class JointStateCdr:
    """The fixed CDR layout of a JointState with ``names`` and the ``fields`` filled (n each).

    The layout (frame_id '', the other fields empty) is walked here and checked against
    rclpy's own serialiser at construction (whose total size, trailing padding included, the
    encoded messages keep). :meth:`encode` writes a stamp and arrays into it
    (alignment padding zeroed); :meth:`decode` reads a message in this layout with one slice
    comparison per constant run (padding, whose bytes a serialiser may leave undefined, is
    skipped) and ``numpy.frombuffer`` per field, and falls back to ``deserialize_message`` +
    :func:`joint_state_to_arrays` for any other layout (names reordered, other lengths or
    frame_id), so every message is validated exactly as there.
    """

    def __init__(self, names, fields=JOINT_STATE_FIELDS):
        self.names = tuple(names)
        self.fields = tuple(fields)
        count = len(self.names)
        template = JointState(name=list(self.names))
        for field in self.fields:
            setattr(template, field, [_MARKERS[field]] * count)
        serialised = serialize_message(template)
        constant, self._offsets, size = _joint_state_layout(self.names, self.fields)
        for field, offset in self._offsets.items():
            marker = struct.pack(f'<{count}d', *[_MARKERS[field]] * count)
            if serialised[offset:offset + 8 * count] != marker or size > len(serialised):
                raise RuntimeError('JointState CDR layout differs from the serialiser\'s')
        self._end = size                 # the serialiser may add trailing padding after it
        size = len(serialised)
        self._constant = [(a, b, serialised[a:b]) for a, b in constant]
        self._buffer = bytearray(size)
        self._buffer[:_STAMP_OFFSET] = serialised[:_STAMP_OFFSET]
        for a, b, run in self._constant:
            self._buffer[a:b] = run
        self._views = {field: np.frombuffer(self._buffer, np.float64, count, offset)
                       for field, offset in self._offsets.items()}
        self._count = count
        self._written = (self._views[self.fields[0]] if len(self.fields) == 1
                         else self._block(self._buffer, self.fields))
        self._plans = {}

    def _block(self, buffer, fields):
        """The doubles of ``fields`` in ``buffer`` as one strided (len(fields), n) view, or
        None when they are not equally spaced in this layout's field order."""
        if not fields:
            return None
        offsets = [self._offsets[field] for field in fields]
        stride = offsets[1] - offsets[0] if len(offsets) > 1 else 8 * self._count
        if [field for field in self.fields if field in fields] != list(fields) or any(
                b - a != stride for a, b in zip(offsets, offsets[1:])):
            return None
        return np.ndarray((len(fields), self._count), np.float64, buffer, offsets[0],
                          (stride, 8))

    def _plan(self, fields):
        """(offset, shape, strides) of the block read for ``fields``, or None: read the message
        through the validating converter (a field not in the layout, another order)."""
        plan = self._plans.get(fields, False)
        if plan is False:
            plan = None
            if fields and all(field in self._offsets for field in fields):
                block = self._block(self._buffer, fields)
                if block is not None:
                    plan = (self._offsets[fields[0]], block.shape, block.strides)
            self._plans[fields] = plan
        return plan

    def encode(self, stamp_ns: int, **arrays) -> bytes:
        """Serialised JointState of ``stamp_ns`` and one finite (n,) array per field.

        Raises like :func:`arrays_to_joint_state` (a field of the layout missing: KeyError).
        """
        sec, nanosec = _split_stamp(stamp_ns)
        buffer = self._buffer
        _STAMP.pack_into(buffer, _STAMP_OFFSET, sec, nanosec)
        views, shape = self._views, (self._count,)
        written = self._written
        if written is not None:
            # Fast path (float64 arrays of the right length, the usual case): copy them in and
            # check all of them finite with one sum over the written block; anything else,
            # including a non-finite value, takes the per-field checks below, which raise for
            # the first bad field exactly as they always did.
            for field in self.fields:
                values = arrays[field]
                if (type(values) is not np.ndarray or values.dtype is not _FLOAT64
                        or values.shape != shape):
                    break
                views[field][:] = values
            else:
                if math.isfinite(_add_reduce(written, None)):
                    return bytes(buffer)
        for field in self.fields:
            views[field][:] = checked_vector(arrays[field], field, self._count, self.names)
        return bytes(buffer)

    def decode(self, raw: bytes, fields=None) -> tuple[int, dict]:
        """Return (stamp_ns, {field: (n,) float64 array in ``names`` order}) of a raw message.

        ``fields`` (default: the layout's) are required; raises a :class:`MessageError`
        subclass naming the field for a malformed message.
        """
        fields = self.fields if fields is None else tuple(fields)
        plan = self._plan(fields)
        if plan is not None and len(raw) >= self._end and self._constant_runs_match(raw):
            sec, nanosec = _STAMP.unpack_from(raw, _STAMP_OFFSET)
            # One strided read of all the fields (equally spaced: n doubles, then the next
            # field's count and its alignment padding), one copy, one finiteness sum; each
            # field a row of the copy. Non-finite (or a sum that overflows): the converter
            # below names the field, or accepts the message.
            offset, shape, strides = plan
            block = np.ndarray(shape, np.float64, raw, offset, strides).copy()
            if nanosec < NS_PER_S and math.isfinite(_add_reduce(block, None)):
                return sec * NS_PER_S + nanosec, dict(zip(fields, block))
        msg = deserialize_raw(raw, JointState)
        return stamp_to_ns(msg.header.stamp), joint_state_to_arrays(msg, self.names, fields)

    def _constant_runs_match(self, raw) -> bool:
        for a, b, constant in self._constant:
            if raw[a:b] != constant:
                return False
        return True


class StampedDoublesCdr:
    """The CDR layout of a stamped message whose body is ``count`` float64 and nothing else.

    PoseStamped (7: position x y z, orientation x y z w), TwistStamped (6: linear, angular),
    WrenchStamped (6: force, torque) with a fixed ``frame_id``. :meth:`encode_values` /
    :meth:`decode_values` move the stamp and the doubles; a message of any other layout
    (another frame_id) is deserialised instead, so nothing is ever misread.
    """

    def __init__(self, msg_type, count: int, frame_id: str = 'world'):
        self.msg_type = msg_type
        self.frame_id = frame_id
        template = msg_type()
        template.header.frame_id = frame_id
        serialised = serialize_message(template)
        text = frame_id.encode() + b'\0'
        start = _STAMP_OFFSET + _STAMP.size
        body = 8 + 4 + len(text)
        body += -body % 8
        self._run = (start, start + 4 + len(text), serialised[start:start + 4 + len(text)])
        self._offset = body + _STAMP_OFFSET
        self._end = self._offset + 8 * count
        if len(serialised) < self._end or serialised[start + 4:start + 4 + len(text)] != text:
            raise RuntimeError(f'{msg_type.__name__} CDR layout differs from the serialiser\'s')
        # Alignment padding zeroed (the serialiser leaves it undefined): the same bytes each run.
        self._buffer = bytearray(len(serialised))
        self._buffer[:self._run[1]] = serialised[:self._run[1]]
        self._buffer[self._offset:] = serialised[self._offset:]
        self._view = np.frombuffer(self._buffer, np.float64, count, self._offset)
        self._count = count

    def encode_values(self, stamp_ns: int, values) -> bytes:
        """Serialised message of ``stamp_ns`` and ``count`` doubles (checked by the caller)."""
        _STAMP.pack_into(self._buffer, _STAMP_OFFSET, *_split_stamp(stamp_ns))
        self._view[:] = values
        return bytes(self._buffer)

    def decode_values(self, raw: bytes):
        """Return (stamp_ns, (count,) doubles) in this layout, or (None, message) otherwise."""
        a, b, run = self._run
        if len(raw) >= self._end and raw[a:b] == run:
            sec, nanosec = _STAMP.unpack_from(raw, _STAMP_OFFSET)
            if nanosec < NS_PER_S:
                return sec * NS_PER_S + nanosec, np.frombuffer(raw, np.float64, self._count,
                                                               self._offset)
        return None, deserialize_raw(raw, self.msg_type)


class PoseStampedCdr(StampedDoublesCdr):
    """Serialised PoseStamped <-> (stamp_ns, p (3,) [m], R (3, 3)), validated as the others."""

    def __init__(self, frame_id: str = 'world'):
        super().__init__(PoseStamped, 7, frame_id)

    def encode(self, stamp_ns: int, p, R) -> bytes:
        """Like :func:`arrays_to_pose`, as bytes."""
        position = checked_vector(p, 'p', 3).tolist()
        return self.encode_values(stamp_ns, position + list(matrix_to_quaternion(R)))

    def decode(self, raw: bytes) -> tuple[int, tuple[np.ndarray, np.ndarray]]:
        """Like :func:`pose_to_arrays` (MessageError subclasses naming the field)."""
        stamp_ns, values = self.decode_values(raw)
        if stamp_ns is None:
            return stamp_to_ns(values.header.stamp), pose_to_arrays(values)
        x, y, z, qx, qy, qz, qw = values.tolist()
        if not math.isfinite(x + y + z):
            _check_scalars('pose.position', x=x, y=y, z=z)
        return stamp_ns, (np.array((x, y, z)),
                          quaternion_to_matrix(qx, qy, qz, qw, 'pose.orientation'))


class TwistStampedCdr(StampedDoublesCdr):
    """Serialised TwistStamped of v (6,) = [p_dot [m/s], omega [rad/s]] (encode only)."""

    def __init__(self, frame_id: str = 'world'):
        super().__init__(TwistStamped, 6, frame_id)

    def encode(self, stamp_ns: int, v) -> bytes:
        """Like :func:`array_to_twist`, as bytes."""
        return self.encode_values(stamp_ns, checked_vector(v, 'v', 6))


class WrenchStampedCdr(StampedDoublesCdr):
    """Serialised WrenchStamped of force (3,) [N] and torque (3,) [N m] (encode only)."""

    def __init__(self, frame_id: str = 'world'):
        super().__init__(WrenchStamped, 6, frame_id)

    def encode(self, stamp_ns: int, force, torque) -> bytes:
        """Like :func:`arrays_to_wrench`, as bytes."""
        return self.encode_values(stamp_ns, checked_vector(force, 'force', 3).tolist()
                                  + checked_vector(torque, 'torque', 3).tolist())


class PointStampedCdr(StampedDoublesCdr):
    """Serialised PointStamped of p (3,) [m] (encode only)."""

    def __init__(self, frame_id: str = 'world'):
        super().__init__(PointStamped, 3, frame_id)

    def encode(self, stamp_ns: int, p) -> bytes:
        """Like :func:`array_to_point`, as bytes."""
        return self.encode_values(stamp_ns, checked_vector(p, 'p', 3))


class Float64MultiArrayCdr:
    """The CDR layout of a Float64MultiArray with a fixed layout and ``len(template.data)`` data.

    :meth:`encode` writes the data into the template's bytes; :meth:`decode` fills (and
    returns) one reused message with the data of a message in this layout, else returns the
    deserialised message, for the caller's own validation either way (e.g.
    ``Residuals.from_msg``).
    """

    def __init__(self, template):
        from std_msgs.msg import Float64MultiArray
        self.msg_type = Float64MultiArray
        count = len(template.data)
        runs, offset, end = _multi_array_layout(template.layout, count)
        serialised = serialize_message(template)
        if len(serialised) < end:
            raise RuntimeError('Float64MultiArray CDR layout differs from the serialiser\'s')
        self._constant = [(a, b, serialised[a:b]) for a, b in runs]
        self._offset, self._end, self._count = offset, end, count
        # Alignment padding zeroed (the serialiser leaves it undefined): the same bytes each run.
        self._buffer = bytearray(len(serialised))
        self._buffer[:_STAMP_OFFSET] = serialised[:_STAMP_OFFSET]
        for a, b, run in self._constant:
            self._buffer[a:b] = run
        self._buffer[offset:] = serialised[offset:]
        self._view = np.frombuffer(self._buffer, np.float64, count, offset)
        self._message = Float64MultiArray()
        self._message.layout = deserialize_message(serialised, Float64MultiArray).layout

    def encode(self, data) -> bytes:
        """Serialised message of this layout with ``data`` (checked by the caller)."""
        self._view[:] = data
        return bytes(self._buffer)

    def decode(self, raw: bytes):
        """Return a message with the data of ``raw`` (the reused one when the layout matches)."""
        if len(raw) >= self._end and all(raw[a:b] == run for a, b, run in self._constant):
            data = array.array('d')
            data.frombytes(raw[self._offset:self._end])
            self._message.data = data
            return self._message
        return deserialize_raw(raw, self.msg_type)


def _multi_array_layout(layout, count: int) -> tuple[list, int, int]:
    """Walk the CDR of a Float64MultiArray: (constant byte runs, offset of the data, end)."""
    runs = []
    position = 0

    def constant(length: int, alignment: int = 4) -> None:
        nonlocal position
        position += -position % alignment
        start = position + _STAMP_OFFSET
        position += length
        if runs and runs[-1][1] == start:
            runs[-1] = (runs[-1][0], start + length)
        else:
            runs.append((start, start + length))

    constant(4)                                     # dim: count
    for dim in layout.dim:
        constant(4 + len(dim.label.encode()) + 1)   # label
        constant(8)                                 # size, stride
    constant(4)                                     # data_offset
    constant(4)                                     # data: count
    position += -position % 8
    offset = position + _STAMP_OFFSET
    return runs, offset, offset + 8 * count


def _joint_state_layout(names, fields) -> tuple[list, dict, int]:
    """Walk the CDR of a JointState: (constant byte runs, {field: offset of its doubles}, size).

    Offsets count from the start of the serialised message (4-byte encapsulation header
    first; alignment is relative to the end of that header).
    """
    runs, offsets = [], {}
    position = 8                                    # header.stamp: sec, nanosec

    def take(length: int, alignment: int = 4) -> int:
        nonlocal position
        position += -position % alignment
        start = position
        position += length
        return start

    def constant(length: int) -> None:
        start = take(length) + _STAMP_OFFSET
        if runs and runs[-1][1] == start:
            runs[-1] = (runs[-1][0], start + length)
        else:
            runs.append((start, start + length))

    constant(4 + 1)                                 # frame_id: length 1, '\0'
    constant(4)                                     # name: count
    for name in names:
        constant(4 + len(name.encode()) + 1)
    for field in JOINT_STATE_FIELDS:
        constant(4)                                 # the field's count
        if field in fields:
            offsets[field] = take(8 * len(names), 8) + _STAMP_OFFSET
    return runs, offsets, position + _STAMP_OFFSET


def _split_stamp(ns: int) -> tuple[int, int]:
    try:
        ns = operator.index(ns)
    except TypeError:
        raise TypeError(f'stamp_ns: expected an integer number of nanoseconds, got {ns!r}') \
            from None
    sec, nanosec = divmod(ns, NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise OutOfRangeError('stamp.sec', f'stamp.sec: {sec} does not fit in int32')
    return sec, nanosec


# --- PoseStamped ---

def quaternion_to_matrix(x: float, y: float, z: float, w: float,
                         field: str = 'orientation') -> np.ndarray:
    """Return R (3, 3) of a quaternion whose norm is within 1e-3 of 1 (normalised first)."""
    if not math.isfinite(x + y + z + w):
        _check_scalars(field, x=x, y=y, z=z, w=w)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0:
        raise QuaternionError(field, f'{field}: zero quaternion')
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise QuaternionError(field, f'{field}: quaternion norm {norm:.6g} is not 1 '
                                     f'(tolerance {QUATERNION_NORM_TOLERANCE:g})')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array((   # built flat, then shaped: a nested list costs twice as much
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w),
        2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w),
        2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y),
    )).reshape(3, 3)


def matrix_to_quaternion(rotation, field: str = 'R') -> tuple[float, float, float, float]:
    """Return (x, y, z, w) with w >= 0 of a rotation matrix (checked orthonormal, det +1)."""
    matrix = np.asarray(rotation, dtype=np.float64)
    if matrix.shape != (3, 3):
        raise WrongLengthError(field, f'{field}: expected shape (3, 3), got {matrix.shape}')
    entries = matrix.ravel().tolist()
    if not math.isfinite(sum(entries)):
        _raise_if_not_finite(field, entries, None)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = entries
    error = max(abs(m00 * m00 + m10 * m10 + m20 * m20 - 1.0),
                abs(m01 * m01 + m11 * m11 + m21 * m21 - 1.0),
                abs(m02 * m02 + m12 * m12 + m22 * m22 - 1.0),
                abs(m00 * m01 + m10 * m11 + m20 * m21),
                abs(m00 * m02 + m10 * m12 + m20 * m22),
                abs(m01 * m02 + m11 * m12 + m21 * m22))
    determinant = (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20)
                   + m02 * (m10 * m21 - m11 * m20))
    if error > ROTATION_TOLERANCE or determinant < 0.0:
        raise QuaternionError(field, f'{field}: not a rotation matrix '
                                     f'(|R^T R - I| = {error:.3g}, det = {determinant:.6g})')
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    return x, y, z, w


def pose_to_arrays(msg) -> tuple[np.ndarray, np.ndarray]:
    """Return (p (3,) [m], R (3, 3)) of a PoseStamped (or Pose)."""
    pose = getattr(msg, 'pose', msg)
    position, orientation = pose.position, pose.orientation
    x, y, z = position.x, position.y, position.z
    if not math.isfinite(x + y + z):
        _check_scalars('pose.position', x=x, y=y, z=z)
    rotation = quaternion_to_matrix(orientation.x, orientation.y, orientation.z,
                                    orientation.w, 'pose.orientation')
    return np.array((x, y, z)), rotation


def arrays_to_pose(stamp_ns: int, p, R, frame_id: str = 'world',
                   msg: PoseStamped | None = None) -> PoseStamped:
    """Fill ``msg`` (a new PoseStamped if None) with p (3,) [m] and rotation R (3, 3)."""
    msg = PoseStamped() if msg is None else msg
    px, py, pz = checked_vector(p, 'p', 3).tolist()
    x, y, z, w = matrix_to_quaternion(R)
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.header.frame_id = frame_id
    position, orientation = msg.pose.position, msg.pose.orientation
    position.x, position.y, position.z = px, py, pz
    orientation.x, orientation.y, orientation.z, orientation.w = x, y, z, w
    return msg


# --- TwistStamped, WrenchStamped, PointStamped ---

def _xyz(vector3, field: str) -> tuple[float, float, float]:
    x, y, z = vector3.x, vector3.y, vector3.z
    if not math.isfinite(x + y + z):
        _check_scalars(field, x=x, y=y, z=z)
    return x, y, z


def _set_xyz(vector3, values) -> None:
    vector3.x, vector3.y, vector3.z = values


def twist_to_array(msg) -> np.ndarray:
    """Return v = [p_dot (3) [m/s], omega (3) [rad/s]] of a TwistStamped (or Twist)."""
    twist = getattr(msg, 'twist', msg)
    return np.array(_xyz(twist.linear, 'twist.linear') + _xyz(twist.angular, 'twist.angular'))


def array_to_twist(stamp_ns: int, v, frame_id: str = 'world',
                   msg: TwistStamped | None = None) -> TwistStamped:
    """Fill ``msg`` (a new TwistStamped if None) with v (6,) = [p_dot, omega]."""
    msg = TwistStamped() if msg is None else msg
    values = checked_vector(v, 'v', 6).tolist()
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.header.frame_id = frame_id
    _set_xyz(msg.twist.linear, values[:3])
    _set_xyz(msg.twist.angular, values[3:])
    return msg


def wrench_to_arrays(msg) -> tuple[np.ndarray, np.ndarray]:
    """Return (force (3,) [N], torque (3,) [N m]) of a WrenchStamped (or Wrench)."""
    wrench = getattr(msg, 'wrench', msg)
    return (np.array(_xyz(wrench.force, 'wrench.force')),
            np.array(_xyz(wrench.torque, 'wrench.torque')))


def arrays_to_wrench(stamp_ns: int, force, torque, frame_id: str = 'world',
                     msg: WrenchStamped | None = None) -> WrenchStamped:
    """Fill ``msg`` (a new WrenchStamped if None) with force (3,) [N] and torque (3,) [N m]."""
    msg = WrenchStamped() if msg is None else msg
    force_values = checked_vector(force, 'force', 3).tolist()
    torque_values = checked_vector(torque, 'torque', 3).tolist()
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.header.frame_id = frame_id
    _set_xyz(msg.wrench.force, force_values)
    _set_xyz(msg.wrench.torque, torque_values)
    return msg


def point_to_array(msg) -> np.ndarray:
    """Return the (3,) point [m] of a PointStamped (or Point)."""
    point = getattr(msg, 'point', msg)
    return np.array(_xyz(point, 'point'))


def array_to_point(stamp_ns: int, p, frame_id: str = 'world',
                   msg: PointStamped | None = None) -> PointStamped:
    """Fill ``msg`` (a new PointStamped if None) with the point p (3,) [m]."""
    msg = PointStamped() if msg is None else msg
    values = checked_vector(p, 'p', 3).tolist()
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.header.frame_id = frame_id
    _set_xyz(msg.point, values)
    return msg


# --- benchmark ---

def _round_trip_us(round_trip, iterations: int) -> float:
    start = time.perf_counter_ns()
    for _ in range(iterations):
        round_trip()
    return (time.perf_counter_ns() - start) / iterations / 1000.0


def benchmark_converters(iterations: int = 2000) -> dict:
    """Return the mean round-trip time [us] of each converter (array -> message -> array)."""
    names = tuple(f'cable_{number}' for number in range(1, 9))
    values = np.linspace(0.5, 4.0, 8)
    joint_state = JointState()
    shuffled = JointState(name=list(reversed(names)), position=values.tolist(),
                          velocity=values.tolist(), effort=values.tolist())
    pose, twist, wrench = PoseStamped(), TwistStamped(), WrenchStamped()
    rotation = quaternion_to_matrix(0.1, -0.2, 0.3, 0.927)
    p, v = np.array([0.1, 0.2, 0.3]), np.arange(6.0)

    def joint_state_round_trip():
        arrays_to_joint_state(1, names, values, values, values, msg=joint_state)
        joint_state_to_arrays(joint_state, names)

    def pose_round_trip():
        arrays_to_pose(1, p, rotation, msg=pose)
        pose_to_arrays(pose)

    def twist_round_trip():
        array_to_twist(1, v, msg=twist)
        twist_to_array(twist)

    def wrench_round_trip():
        arrays_to_wrench(1, p, p, msg=wrench)
        wrench_to_arrays(wrench)

    layout = JointStateCdr(names)
    raw = layout.encode(1, position=values, velocity=values, effort=values)

    return {
        'joint_state_round_trip_us': _round_trip_us(joint_state_round_trip, iterations),
        'joint_state_cdr_encode_us': _round_trip_us(
            lambda: layout.encode(1, position=values, velocity=values, effort=values),
            iterations),
        'joint_state_cdr_decode_us': _round_trip_us(lambda: layout.decode(raw), iterations),
        'joint_state_reordered_read_us': _round_trip_us(
            lambda: joint_state_to_arrays(shuffled, names), iterations),
        'pose_round_trip_us': _round_trip_us(pose_round_trip, iterations),
        'twist_round_trip_us': _round_trip_us(twist_round_trip, iterations),
        'wrench_round_trip_us': _round_trip_us(wrench_round_trip, iterations),
    }
