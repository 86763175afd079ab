"""Message <-> NumPy converters: round trips, reordering, and a typed error per malformation."""

import math

from cdpr_msgs_py import convert as cv
from cdpr_msgs_py import wire
from cdpr_msgs_py.names import CABLE_NAMES, WINCH_NAMES
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped, WrenchStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
import numpy as np
import pytest
from sensor_msgs.msg import JointState

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
vector8 = hnp.arrays(np.float64, 8, elements=finite)
stamps = st.integers(min_value=-2 ** 31 * cv.NS_PER_S, max_value=(2 ** 31 - 1) * cv.NS_PER_S)


def quaternions():
    return hnp.arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(
        lambda q: np.linalg.norm(q) > 0.1).map(lambda q: q / np.linalg.norm(q))


def good_joint_state(names=CABLE_NAMES):
    values = [float(i) for i in range(len(names))]
    return JointState(name=list(names), position=values, velocity=values, effort=values)


@given(stamps)
def test_stamp_round_trip(ns):
    assert cv.stamp_to_ns(cv.ns_to_stamp(ns)) == ns


@given(stamps)
def test_raw_stamp_is_read_without_decoding(ns):
    from rclpy.serialization import serialize_message
    msg = cv.arrays_to_joint_state(ns, CABLE_NAMES[:2], effort=[1.0, 2.0])
    assert cv.raw_stamp_ns(serialize_message(msg)) == ns


def test_raw_stamp_refuses_short_or_impossible_bytes():
    with pytest.raises(cv.MessageError, match='header.stamp'):
        cv.raw_stamp_ns(b'\x00\x01\x00\x00\x01')
    with pytest.raises(cv.OutOfRangeError, match='nanosec'):
        cv.raw_stamp_ns(b'\x00\x01\x00\x00' + (5).to_bytes(4, 'little')
                        + (2_000_000_000).to_bytes(4, 'little'))


def test_stamp_refuses_float_and_overflow():
    with pytest.raises(TypeError, match='stamp_ns'):
        cv.ns_to_stamp(1.5)
    with pytest.raises(cv.OutOfRangeError, match='int32'):
        cv.ns_to_stamp(2 ** 31 * cv.NS_PER_S)
    stamp = cv.ns_to_stamp(0)
    stamp.nanosec = cv.NS_PER_S
    with pytest.raises(cv.OutOfRangeError, match='stamp.nanosec'):
        cv.stamp_to_ns(stamp)


@given(stamps, vector8, vector8, vector8)
def test_joint_state_round_trip(ns, position, velocity, effort):
    msg = cv.arrays_to_joint_state(ns, CABLE_NAMES, position, velocity, effort)
    assert cv.stamp_to_ns(msg.header.stamp) == ns
    arrays = cv.joint_state_to_arrays(msg, CABLE_NAMES)
    for field, expected in (('position', position), ('velocity', velocity), ('effort', effort)):
        assert arrays[field].dtype == np.float64
        assert np.array_equal(arrays[field], expected)


@given(vector8, st.permutations(range(8)))
def test_shuffled_names_are_reordered(values, order):
    msg = JointState(name=[CABLE_NAMES[i] for i in order],
                     effort=[float(values[i]) for i in order])
    arrays = cv.joint_state_to_arrays(msg, CABLE_NAMES, fields=('effort',))
    assert np.array_equal(arrays['effort'], values)


def test_message_reused_and_optional_fields():
    msg = JointState()
    effort = np.arange(8.0)
    assert cv.arrays_to_joint_state(5, WINCH_NAMES, effort=effort, msg=msg) is msg
    assert len(msg.position) == 0 and list(msg.name) == list(WINCH_NAMES)
    arrays = cv.joint_state_to_arrays(msg, WINCH_NAMES, optional=('position', 'velocity'))
    assert arrays['position'] is None and arrays['velocity'] is None
    assert np.array_equal(arrays['effort'], effort)
    with pytest.raises(cv.WrongLengthError, match='^position: expected 8 values, got 0$'):
        cv.joint_state_to_arrays(msg, WINCH_NAMES)


def _malformed(change):
    msg = good_joint_state()
    change(msg)
    return msg


@pytest.mark.parametrize('change, error, match', [
    (lambda m: setattr(m, 'effort', m.effort[:7]), cv.WrongLengthError,
     r'^effort: expected 8 values, got 7$'),
    (lambda m: m.position.__setitem__(3, math.nan), cv.NonFiniteError,
     r'^position\[3\] \(cable_4\) is NaN$'),
    (lambda m: m.velocity.__setitem__(0, -math.inf), cv.NonFiniteError,
     r'^velocity\[0\] \(cable_1\) is -inf$'),
    (lambda m: m.name.__setitem__(2, 'cable_9'), cv.UnknownNameError,
     r"^name\[2\]: unknown joint 'cable_9'"),
    (lambda m: m.name.__setitem__(2, 'cable_1'), cv.DuplicateNameError,
     r"^name\[2\]: duplicate 'cable_1' \(also name\[0\]\)"),
    (lambda m: setattr(m, 'name', m.name[:7]), cv.MissingNameError, r'^name: missing cable_8$'),
    (lambda m: setattr(m, 'name', []), cv.WrongLengthError, r'^name: expected 8 names, got 0'),
])
def test_malformed_joint_state_raises_typed_error(change, error, match):
    with pytest.raises(error, match=match) as raised:
        cv.joint_state_to_arrays(_malformed(change), CABLE_NAMES)
    assert isinstance(raised.value, cv.MessageError)


@pytest.mark.parametrize('field', ['position', 'velocity', 'effort'])
def test_nan_from_any_position_is_refused(field):
    for index in range(8):
        msg = good_joint_state()
        getattr(msg, field)[index] = math.nan
        with pytest.raises(cv.NonFiniteError, match=rf'^{field}\[{index}\]'):
            cv.joint_state_to_arrays(msg, CABLE_NAMES)


def test_large_finite_values_whose_sum_overflows_are_accepted():
    msg = JointState(name=list(CABLE_NAMES), effort=[1.7e308] * 8)
    assert cv.joint_state_to_arrays(msg, CABLE_NAMES, fields=('effort',))['effort'][0] == 1.7e308


def test_writing_refuses_bad_arrays():
    with pytest.raises(cv.WrongLengthError, match='^effort: expected 8 values, got 7$'):
        cv.arrays_to_joint_state(0, CABLE_NAMES, effort=np.zeros(7))
    with pytest.raises(cv.NonFiniteError, match=r'^position\[5\] \(cable_6\) is NaN$'):
        bad = np.zeros(8)
        bad[5] = math.nan
        cv.arrays_to_joint_state(0, CABLE_NAMES, position=bad)
    with pytest.raises(cv.MessageError, match='^velocity: expected 8 numbers'):
        cv.arrays_to_joint_state(0, CABLE_NAMES, velocity=['a'] * 8)
    with pytest.raises(ValueError, match='fields'):
        cv.joint_state_to_arrays(good_joint_state(), CABLE_NAMES, fields=('name',))


@settings(max_examples=200)
@given(stamps, hnp.arrays(np.float64, 3, elements=finite), quaternions())
def test_pose_round_trip(ns, p, q):
    R = cv.quaternion_to_matrix(*q)
    msg = cv.arrays_to_pose(ns, p, R)
    assert isinstance(msg, PoseStamped) and msg.header.frame_id == 'world'
    p_back, R_back = cv.pose_to_arrays(msg)
    assert np.array_equal(p_back, p)
    np.testing.assert_allclose(R_back, R, atol=1e-12)
    assert np.allclose(R_back.T @ R_back, np.eye(3), atol=1e-12)
    assert np.linalg.det(R_back) == pytest.approx(1.0)


@pytest.mark.parametrize('quaternion, error, match', [
    ((0, 0, 0, 0), cv.QuaternionError, 'zero quaternion'),
    ((0, 0, 0, 1.01), cv.QuaternionError, 'norm 1.01 is not 1'),
    ((0, 0, math.nan, 1), cv.NonFiniteError, r'^pose\.orientation\.z is NaN'),
])
def test_bad_quaternion(quaternion, error, match):
    msg = PoseStamped()
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    with pytest.raises(error, match=match):
        cv.pose_to_arrays(msg)


def test_slightly_non_unit_quaternion_is_normalised():
    msg = PoseStamped()
    msg.pose.orientation.w = 1.0005
    _, R = cv.pose_to_arrays(msg)
    assert np.array_equal(R, np.eye(3))


def test_pose_position_nan_and_bad_matrix():
    msg = PoseStamped()
    msg.pose.orientation.w = 1.0
    msg.pose.position.y = math.inf
    with pytest.raises(cv.NonFiniteError, match=r'^pose\.position\.y is inf'):
        cv.pose_to_arrays(msg)
    with pytest.raises(cv.QuaternionError, match='^R: not a rotation matrix'):
        cv.arrays_to_pose(0, np.zeros(3), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(cv.QuaternionError, match='^R: not a rotation matrix'):
        cv.arrays_to_pose(0, np.zeros(3), 2 * np.eye(3))
    with pytest.raises(cv.WrongLengthError, match=r'^R: expected shape \(3, 3\)'):
        cv.arrays_to_pose(0, np.zeros(3), np.eye(2))
    with pytest.raises(cv.WrongLengthError, match='^p: expected 3 values, got 2'):
        cv.arrays_to_pose(0, np.zeros(2), np.eye(3))


@given(stamps, hnp.arrays(np.float64, 6, elements=finite))
def test_twist_round_trip(ns, v):
    msg = cv.array_to_twist(ns, v)
    assert isinstance(msg, TwistStamped) and cv.stamp_to_ns(msg.header.stamp) == ns
    assert np.array_equal(cv.twist_to_array(msg), v)


@given(hnp.arrays(np.float64, 3, elements=finite), hnp.arrays(np.float64, 3, elements=finite))
def test_wrench_round_trip(force, torque):
    msg = cv.arrays_to_wrench(3, force, torque, frame_id='platform')
    assert isinstance(msg, WrenchStamped) and msg.header.frame_id == 'platform'
    force_back, torque_back = cv.wrench_to_arrays(msg)
    assert np.array_equal(force_back, force) and np.array_equal(torque_back, torque)


@given(hnp.arrays(np.float64, 3, elements=finite))
def test_point_round_trip(p):
    msg = cv.array_to_point(7, p)
    assert isinstance(msg, PointStamped)
    assert np.array_equal(cv.point_to_array(msg), p)


def test_non_finite_twist_wrench_point_refused():
    twist = TwistStamped()
    twist.twist.angular.x = math.nan
    with pytest.raises(cv.NonFiniteError, match=r'^twist\.angular\.x is NaN'):
        cv.twist_to_array(twist)
    wrench = WrenchStamped()
    wrench.wrench.force.z = math.inf
    with pytest.raises(cv.NonFiniteError, match=r'^wrench\.force\.z is inf'):
        cv.wrench_to_arrays(wrench)
    point = PointStamped()
    point.point.x = math.nan
    with pytest.raises(cv.NonFiniteError, match=r'^point\.x is NaN'):
        cv.point_to_array(point)
    with pytest.raises(cv.NonFiniteError, match=r'^v\[4\] is NaN'):
        cv.array_to_twist(0, [0, 0, 0, 0, math.nan, 0])


# --- JointStateCdr: the serialised fast path is byte-exact and validates like the slow one ---

@settings(max_examples=50, deadline=None)
@given(stamp=stamps.filter(lambda ns: ns >= 0), q=vector8, v=vector8, e=vector8)
def test_cdr_encode_is_the_rclpy_serialisation_and_decodes_back(stamp, q, v, e):
    from rclpy.serialization import deserialize_message
    full = cv.JointStateCdr(WINCH_NAMES)
    raw = full.encode(stamp, position=q, velocity=v, effort=e)
    assert deserialize_message(raw, JointState) == cv.arrays_to_joint_state(
        stamp, WINCH_NAMES, q, v, e)
    stamp_ns, arrays = full.decode(raw)
    assert stamp_ns == stamp
    for field, values in (('position', q), ('velocity', v), ('effort', e)):
        np.testing.assert_array_equal(arrays[field], values)
    torque = cv.JointStateCdr(WINCH_NAMES, ('effort',))
    assert deserialize_message(torque.encode(stamp, effort=e), JointState) == \
        cv.arrays_to_joint_state(stamp, WINCH_NAMES, effort=e)


def test_cdr_decode_skips_padding_whatever_its_bytes(monkeypatch):
    from rclpy.serialization import serialize_message
    layout = cv.JointStateCdr(CABLE_NAMES)
    raw = bytearray(serialize_message(cv.arrays_to_joint_state(
        9, CABLE_NAMES, np.arange(8.0), -np.arange(8.0), np.ones(8))))
    padding = _padding(wire.joint_state(CABLE_NAMES, dict.fromkeys(cv.JOINT_STATE_FIELDS, 8)),
                       len(raw))
    assert padding                         # after frame_id and before the doubles
    for index in padding:
        raw[index] = 0xA5
    monkeypatch.setattr(cv, 'deserialize_message', None)    # the fast path must not need it
    stamp_ns, arrays = layout.decode(bytes(raw))
    assert stamp_ns == 9
    np.testing.assert_array_equal(arrays['velocity'], -np.arange(8.0))


def test_cdr_decode_of_another_layout_goes_through_the_validating_converter():
    from rclpy.serialization import serialize_message
    layout = cv.JointStateCdr(CABLE_NAMES)
    shuffled = JointState(name=list(reversed(CABLE_NAMES)), effort=[float(i) for i in range(8)])
    shuffled.header.frame_id = 'world'
    stamp_ns, arrays = layout.decode(serialize_message(shuffled), ('effort',))
    np.testing.assert_array_equal(arrays['effort'], np.arange(8.0)[::-1])
    with pytest.raises(cv.WrongLengthError, match='position: expected 8 values, got 0'):
        layout.decode(serialize_message(shuffled), ('position',))


@pytest.mark.parametrize('field', ['position', 'velocity', 'effort'])
def test_cdr_decode_refuses_non_finite_values_naming_field_and_cable(field):
    values = {f: np.zeros(8) for f in ('position', 'velocity', 'effort')}
    layout = cv.JointStateCdr(CABLE_NAMES)
    raw = bytearray(layout.encode(7, **values))
    offset = layout._offsets[field] + 3 * 8
    raw[offset:offset + 8] = np.float64(math.nan).tobytes()
    with pytest.raises(cv.NonFiniteError, match=rf'{field}\[3\] \(cable_4\) is NaN'):
        layout.decode(bytes(raw))


def test_cdr_encode_refuses_what_arrays_to_joint_state_refuses():
    layout = cv.JointStateCdr(WINCH_NAMES, ('effort',))
    with pytest.raises(cv.WrongLengthError, match='effort: expected 8 values, got 7'):
        layout.encode(0, effort=np.zeros(7))
    with pytest.raises(cv.NonFiniteError, match=r'effort\[0\] \(winch_1\) is inf'):
        layout.encode(0, effort=[math.inf] + [0.0] * 7)
    with pytest.raises(cv.OutOfRangeError, match='stamp.sec'):
        layout.encode(2 ** 40 * cv.NS_PER_S, effort=np.zeros(8))


def test_cdr_decode_refuses_a_bad_nanosec():
    layout = cv.JointStateCdr(WINCH_NAMES, ('effort',))
    raw = bytearray(layout.encode(0, effort=np.zeros(8)))
    raw[8:12] = (cv.NS_PER_S).to_bytes(4, 'little')
    with pytest.raises(cv.OutOfRangeError, match='stamp.nanosec'):
        layout.decode(bytes(raw))


@settings(max_examples=30, deadline=None)
@given(stamp=stamps.filter(lambda ns: ns >= 0), p=hnp.arrays(np.float64, 3, elements=finite),
       q=quaternions(), v=hnp.arrays(np.float64, 6, elements=finite))
def test_pose_and_twist_cdr_match_the_message_converters(stamp, p, q, v):
    from rclpy.serialization import deserialize_message, serialize_message
    rotation = cv.quaternion_to_matrix(*q)
    pose = cv.PoseStampedCdr()
    raw = pose.encode(stamp, p, rotation)
    assert deserialize_message(raw, PoseStamped) == cv.arrays_to_pose(stamp, p, rotation)
    stamp_ns, (position, matrix) = pose.decode(raw)
    assert stamp_ns == stamp
    np.testing.assert_array_equal(position, p)
    np.testing.assert_allclose(matrix, rotation, atol=1e-12)
    other = serialize_message(cv.arrays_to_pose(stamp, p, rotation, frame_id='platform'))
    assert pose.decode(other)[0] == stamp                   # another layout: deserialised
    assert deserialize_message(cv.TwistStampedCdr().encode(stamp, v), TwistStamped) == \
        cv.array_to_twist(stamp, v)
    assert deserialize_message(cv.WrenchStampedCdr().encode(stamp, v[:3], v[3:]),
                               WrenchStamped) == cv.arrays_to_wrench(stamp, v[:3], v[3:])
    assert deserialize_message(cv.PointStampedCdr().encode(stamp, p), PointStamped) == \
        cv.array_to_point(stamp, p)


def test_pose_cdr_decode_refuses_what_pose_to_arrays_refuses():
    pose = cv.PoseStampedCdr()
    raw = bytearray(pose.encode(0, np.zeros(3), np.eye(3)))
    raw[pose._offset + 8:pose._offset + 16] = np.float64(math.nan).tobytes()
    with pytest.raises(cv.NonFiniteError, match='pose.position.y is NaN'):
        pose.decode(bytes(raw))
    raw = bytearray(pose.encode(0, np.zeros(3), np.eye(3)))
    raw[pose._offset + 48:pose._offset + 56] = np.float64(2.0).tobytes()     # w = 2
    with pytest.raises(cv.QuaternionError, match='pose.orientation: quaternion norm'):
        pose.decode(bytes(raw))
    with pytest.raises(cv.QuaternionError):
        pose.encode(0, np.zeros(3), 2 * np.eye(3))


# --- the block fast paths of JointStateCdr give what the per-field computation gives ---

def _decoded_by_the_converter(raw, names, fields):
    from rclpy.serialization import deserialize_message
    msg = deserialize_message(raw, JointState)
    return cv.stamp_to_ns(msg.header.stamp), cv.joint_state_to_arrays(msg, names, fields)


@settings(max_examples=30, deadline=None)
@given(stamp=stamps.filter(lambda ns: ns >= 0), q=vector8, v=vector8, e=vector8,
       fields=st.sampled_from([('position', 'velocity', 'effort'), ('position', 'velocity'),
                               ('velocity', 'effort'), ('effort',), ('position', 'effort'),
                               ('effort', 'position'), ('velocity',)]))
def test_cdr_block_decode_equals_the_converter_for_any_fields(stamp, q, v, e, fields):
    layout = cv.JointStateCdr(CABLE_NAMES)
    raw = layout.encode(stamp, position=q, velocity=v, effort=e)
    stamp_ns, arrays = layout.decode(raw, fields)
    expected_stamp, expected = _decoded_by_the_converter(raw, CABLE_NAMES, fields)
    assert stamp_ns == expected_stamp and list(arrays) == list(fields)
    for field in fields:
        assert arrays[field].dtype == np.float64 and arrays[field].shape == (8,)
        assert arrays[field].tobytes() == expected[field].tobytes()
    arrays[fields[0]][:] = 7.0                  # the rows are the caller's own, writable
    assert layout.decode(raw, fields)[1][fields[0]].tobytes() == expected[fields[0]].tobytes()


def test_cdr_block_paths_accept_finite_values_whose_sum_overflows():
    big = np.full(8, 1e308)
    layout = cv.JointStateCdr(CABLE_NAMES)
    raw = layout.encode(3, position=big, velocity=big, effort=-big)
    _, arrays = layout.decode(raw)
    np.testing.assert_array_equal(arrays['effort'], -big)


def test_cdr_encode_fast_path_bytes_equal_the_checked_path():
    from rclpy.serialization import deserialize_message
    layout = cv.JointStateCdr(WINCH_NAMES)
    q = np.linspace(-1.0, 2.0, 8)
    fast = layout.encode(5, position=q, velocity=2 * q, effort=3 * q)
    checked = layout.encode(5, position=q.tolist(), velocity=(2 * q).tolist(),
                            effort=(3 * q).astype(np.float32).astype(np.float64).tolist())
    assert deserialize_message(fast, JointState).position == \
        deserialize_message(checked, JointState).position
    assert layout.encode(5, position=q, velocity=2 * q, effort=3 * q) == fast
    ints = layout.encode(5, position=np.arange(8), velocity=np.arange(8), effort=np.arange(8))
    assert layout.decode(ints)[1]['position'].tolist() == [float(i) for i in range(8)]


def test_cdr_encode_raises_for_the_first_bad_field_in_order():
    layout = cv.JointStateCdr(CABLE_NAMES)
    nan = np.r_[np.zeros(7), math.nan]
    with pytest.raises(cv.NonFiniteError, match=r'^position\[7\] \(cable_8\) is NaN$'):
        layout.encode(0, position=nan, velocity=np.zeros(3), effort=np.zeros(8))
    with pytest.raises(cv.WrongLengthError, match='^velocity: expected 8 values, got 3$'):
        layout.encode(0, position=np.zeros(8), velocity=np.zeros(3), effort=nan)
    with pytest.raises(cv.NonFiniteError, match=r'^effort\[7\] \(cable_8\) is NaN$'):
        layout.encode(0, position=np.zeros(8), velocity=np.zeros(8), effort=nan)
    with pytest.raises(KeyError):
        layout.encode(0, position=np.zeros(8), velocity=np.zeros(8))


@given(quaternions())
def test_quaternion_to_matrix_is_the_nested_formula(q):
    x, y, z, w = q.tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    expected = np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)]])
    matrix = cv.quaternion_to_matrix(*q.tolist())
    assert matrix.shape == (3, 3) and matrix.tobytes() == expected.tobytes()


def _padding(layout, length):
    """Return the byte offsets of a message of ``layout`` that belong to no field."""
    covered = set(range(wire.STAMP_END))
    for a, b, _ in layout.constant:
        covered |= set(range(a, b))
    for field, offset in layout.doubles.items():
        covered |= set(range(offset, offset + 8 * (7 if field == 'pose' else 8)))
    return sorted(set(range(length)) - covered)


def test_stamped_encoders_zero_the_alignment_padding():
    from rclpy.serialization import deserialize_message
    pose = cv.PoseStampedCdr()
    raw = pose.encode(5, np.ones(3), np.eye(3))
    padding = _padding(wire.stamped('pose', 7), len(raw))
    assert padding and all(raw[index] == 0 for index in padding)
    assert deserialize_message(raw, PoseStamped) == cv.arrays_to_pose(5, np.ones(3), np.eye(3))


# --- odd-length names and frame ids: every alignment case against rclpy's serialiser ---

# any UTF-8 text but NUL (ROS strings end at it): byte lengths of every residue mod 4
ros_text = st.characters(exclude_characters='\x00', codec='utf-8')
odd_names = st.lists(st.text(ros_text, min_size=1, max_size=9), min_size=1, max_size=5,
                     unique=True)
frame_ids = st.text(ros_text, max_size=9)


@settings(max_examples=60, deadline=None)
@given(names=odd_names, fields=st.sampled_from([cv.JOINT_STATE_FIELDS, ('effort',),
                                                ('position', 'velocity'), ('velocity',)]),
       stamp=stamps.filter(lambda ns: ns >= 0))
def test_joint_state_cdr_round_trips_any_names(names, fields, stamp):
    from rclpy.serialization import deserialize_message, serialize_message
    layout = cv.JointStateCdr(names, fields)
    values = {field: np.arange(len(names)) + 0.5 * index for index, field in enumerate(fields)}
    raw = layout.encode(stamp, **values)
    expected = cv.arrays_to_joint_state(stamp, names, **values)
    assert deserialize_message(raw, JointState) == expected
    assert len(raw) == len(serialize_message(expected))
    stamp_ns, arrays = layout.decode(serialize_message(expected), fields)   # rclpy's padding
    assert stamp_ns == stamp
    for field in fields:
        np.testing.assert_array_equal(arrays[field], values[field])


@settings(max_examples=60, deadline=None)
@given(frame_id=frame_ids, stamp=stamps.filter(lambda ns: ns >= 0),
       p=hnp.arrays(np.float64, 3, elements=finite), q=quaternions())
def test_stamped_cdr_round_trips_any_frame_id(frame_id, stamp, p, q):
    from rclpy.serialization import deserialize_message, serialize_message
    rotation = cv.quaternion_to_matrix(*q)
    pose = cv.PoseStampedCdr(frame_id)
    raw = pose.encode(stamp, p, rotation)
    expected = cv.arrays_to_pose(stamp, p, rotation, frame_id=frame_id)
    assert deserialize_message(raw, PoseStamped) == expected
    assert len(raw) == len(serialize_message(expected))
    stamp_ns, (position, matrix) = pose.decode(serialize_message(expected))
    assert stamp_ns == stamp
    np.testing.assert_array_equal(position, p)
    np.testing.assert_allclose(matrix, rotation, atol=1e-12)
    for codec, message, expected in (
            (cv.TwistStampedCdr(frame_id).encode(stamp, np.r_[p, p]), TwistStamped,
             cv.array_to_twist(stamp, np.r_[p, p], frame_id)),
            (cv.WrenchStampedCdr(frame_id).encode(stamp, p, -p), WrenchStamped,
             cv.arrays_to_wrench(stamp, p, -p, frame_id)),
            (cv.PointStampedCdr(frame_id).encode(stamp, p), PointStamped,
             cv.array_to_point(stamp, p, frame_id))):
        assert deserialize_message(codec, message) == expected
        assert len(codec) == len(serialize_message(expected))
