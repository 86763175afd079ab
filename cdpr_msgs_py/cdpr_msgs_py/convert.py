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

from builtin_interfaces.msg import Time
from cdpr_msgs_py import wire
from cdpr_msgs_py.wire import JOINT_STATE_FIELDS, NS_PER_S
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped, WrenchStamped
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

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
    """Deserialise like ``rclpy.serialization.deserialize_message``, raising a MessageError.

    The MessageError (field ``raw``) replaces the middleware's error when the bytes are not a
    serialised ``msg_type``.
    """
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
    """header.stamp [ns] of a serialised stamped message, read without decoding the rest."""
    if len(raw) < wire.STAMP_END:
        raise WrongLengthError('header.stamp', f'header.stamp: expected at least '
                                               f'{wire.STAMP_END} bytes, got {len(raw)}')
    sec, nanosec = wire.read_stamp(raw)
    if nanosec >= NS_PER_S:
        raise OutOfRangeError('header.stamp.nanosec',
                              f'header.stamp.nanosec: expected < 1e9, got {nanosec}')
    return sec * NS_PER_S + nanosec


def ns_to_stamp(ns: int, msg_stamp=None) -> Time:
    """Write integer nanoseconds into ``msg_stamp`` (a new Time if None) and return it."""
    sec, nanosec = split_stamp(ns)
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

class JointStateCdr:
    """Serialised JointState with ``names`` and the ``fields`` filled (n each) <-> arrays.

    The layout (frame_id '', the other fields empty) is ``wire.joint_state``'s.
    :meth:`encode` writes a stamp and arrays into it (alignment padding zeroed);
    :meth:`decode` reads a message in this layout with one slice comparison per constant run
    (padding, whose bytes a serialiser may leave undefined, is skipped) and one strided read
    of the doubles, and falls back to ``deserialize_message`` + :func:`joint_state_to_arrays`
    for any other layout (names reordered, other lengths or frame_id), so every message is
    validated exactly as there.
    """

    def __init__(self, names, fields=JOINT_STATE_FIELDS):
        self.names = tuple(names)
        self.fields = tuple(fields)
        count = len(self.names)
        self._layout = wire.joint_state(self.names, dict.fromkeys(self.fields, count))
        self._offsets = self._layout.doubles
        self._buffer = bytearray(self._layout.template)
        self._views = {field: np.frombuffer(self._buffer, np.float64, count, offset)
                       for field, offset in self._offsets.items()}
        self._count = count
        self._written = (self._views[self.fields[0]] if len(self.fields) == 1
                         else self._block(self._buffer, self.fields))
        self._plans = {}

    def _block(self, buffer, fields):
        """Return the doubles of ``fields`` in ``buffer`` as one strided (len(fields), n) view.

        Return None when they are not equally spaced in this layout's field order.
        """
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
        """Return (offset, shape, strides) of the block read for ``fields``, or None.

        None: read the message through the validating converter (a field not in the layout, another
        order).
        """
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
        """Return the serialised JointState of ``stamp_ns`` and one finite (n,) array per field.

        Raises like :func:`arrays_to_joint_state` (a field of the layout missing: KeyError).
        """
        sec, nanosec = split_stamp(stamp_ns)
        buffer = self._buffer
        wire.STAMP.pack_into(buffer, wire.BODY, sec, nanosec)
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
        if plan is not None and self._layout.matches(raw):
            sec, nanosec = wire.STAMP.unpack_from(raw, wire.BODY)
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


class StampedDoublesCdr:
    """Serialised stamped message of ``count`` float64 keyed ``field``, with a fixed ``frame_id``.

    Its layout is ``wire.stamped``.

    :meth:`encode_values` / :meth:`decode_values` move the stamp and the doubles; a message of
    any other layout (another frame_id) is deserialised instead, so nothing is ever misread.
    """

    def __init__(self, msg_type, field: str, count: int, frame_id: str = 'world'):
        self.msg_type = msg_type
        self.frame_id = frame_id
        self._layout = wire.stamped(field, count, frame_id)
        self._offset = self._layout.doubles[field]
        self._buffer = bytearray(self._layout.template)
        self._view = np.frombuffer(self._buffer, np.float64, count, self._offset)
        self._count = count

    def encode_values(self, stamp_ns: int, values) -> bytes:
        """Return the serialised message of ``stamp_ns`` and ``count`` doubles.

        The doubles are checked by the caller.
        """
        wire.STAMP.pack_into(self._buffer, wire.BODY, *split_stamp(stamp_ns))
        self._view[:] = values
        return bytes(self._buffer)

    def decode_values(self, raw: bytes):
        """Return (stamp_ns, (count,) doubles) in this layout, or (None, message) otherwise."""
        if self._layout.matches(raw):
            sec, nanosec = wire.STAMP.unpack_from(raw, wire.BODY)
            if nanosec < NS_PER_S:
                return sec * NS_PER_S + nanosec, np.frombuffer(raw, np.float64, self._count,
                                                               self._offset)
        return None, deserialize_raw(raw, self.msg_type)


class PoseStampedCdr(StampedDoublesCdr):
    """Serialised PoseStamped <-> (stamp_ns, p (3,) [m], R (3, 3)), validated as the others."""

    def __init__(self, frame_id: str = 'world'):
        super().__init__(PoseStamped, 'pose', 7, frame_id)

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
        super().__init__(TwistStamped, 'twist', 6, frame_id)

    def encode(self, stamp_ns: int, v) -> bytes:
        """Like :func:`array_to_twist`, as bytes."""
        return self.encode_values(stamp_ns, checked_vector(v, 'v', 6))


class WrenchStampedCdr(StampedDoublesCdr):
    """Serialised WrenchStamped of force (3,) [N] and torque (3,) [N m] (encode only)."""

    def __init__(self, frame_id: str = 'world'):
        super().__init__(WrenchStamped, 'wrench', 6, frame_id)

    def encode(self, stamp_ns: int, force, torque) -> bytes:
        """Like :func:`arrays_to_wrench`, as bytes."""
        return self.encode_values(stamp_ns, checked_vector(force, 'force', 3).tolist()
                                  + checked_vector(torque, 'torque', 3).tolist())


class PointStampedCdr(StampedDoublesCdr):
    """Serialised PointStamped of p (3,) [m] (encode only)."""

    def __init__(self, frame_id: str = 'world'):
        super().__init__(PointStamped, 'point', 3, frame_id)

    def encode(self, stamp_ns: int, p) -> bytes:
        """Like :func:`array_to_point`, as bytes."""
        return self.encode_values(stamp_ns, checked_vector(p, 'p', 3))


def split_stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of integer nanoseconds ``ns``; OutOfRangeError when sec is not int32."""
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
