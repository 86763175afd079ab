"""wire: every hand-coded layout is rclpy's serialisation, read back from any message of it."""

import subprocess
import sys

from cdpr_msgs_py import wire
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped, WrenchStamped
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

# any UTF-8 text but NUL (ROS strings end at it): byte lengths of every residue mod 4 and 8
ros_text = st.characters(exclude_characters='\x00', codec='utf-8')
names = st.lists(st.text(ros_text, min_size=1, max_size=9), max_size=5, unique=True)
frame_ids = st.text(ros_text, max_size=9)
STAMPED = ((PoseStamped, 'pose', 7), (TwistStamped, 'twist', 6),
           (WrenchStamped, 'wrench', 6), (PointStamped, 'point', 3))


def _same_bytes_but_padding(layout: wire.Layout, raw: bytes, doubles: dict) -> None:
    """Assert that ``raw`` is ``layout``'s template with ``doubles`` written, but for padding.

    ``raw`` is rclpy's (padding undefined), ``doubles`` {field: values}: every byte of a field
    equal, the length equal.
    """
    assert len(raw) == len(layout.template)
    assert raw[:wire.BODY] == layout.template[:wire.BODY] and layout.matches(raw)
    for field, values in doubles.items():
        offset = layout.doubles[field]
        assert raw[offset:offset + 8 * len(values)] == np.asarray(values, '<f8').tobytes()


@settings(max_examples=80, deadline=None)
@given(joints=names, frame_id=frame_ids, counts=st.tuples(*[st.booleans()] * 3))
def test_joint_state_layout_is_rclpys_serialisation_and_reads_back(joints, frame_id, counts):
    filled = {field: [float(i) + 0.25 for i in range(len(joints))]
              for field, full in zip(wire.JOINT_STATE_FIELDS, counts) if full and joints}
    layout = wire.joint_state(joints, {field: len(v) for field, v in filled.items()}, frame_id)
    msg = JointState(name=list(joints), **filled)
    msg.header.frame_id = frame_id
    raw = serialize_message(msg)
    _same_bytes_but_padding(layout, raw, filled)
    empty = JointState(name=list(joints), **{f: [0.0] * len(v) for f, v in filled.items()})
    empty.header.frame_id = frame_id
    assert deserialize_message(layout.template, JointState) == empty
    read, read_names, read_counts = wire.read_joint_state(raw)
    assert read == layout and read_names == tuple(joints)
    assert read_counts == {field: len(filled.get(field, ())) for field in wire.JOINT_STATE_FIELDS}


@settings(max_examples=60, deadline=None)
@given(frame_id=frame_ids, kind=st.sampled_from(STAMPED))
def test_stamped_layouts_are_rclpys_serialisation_and_read_back(frame_id, kind):
    msg_type, field, count = kind
    layout = wire.stamped(field, count, frame_id)
    msg = msg_type()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    body = getattr(msg, field)
    values = list(np.arange(1.0, count + 1))
    if field == 'pose':
        body.position.x, body.position.y, body.position.z = values[:3]
        (body.orientation.x, body.orientation.y, body.orientation.z,
         body.orientation.w) = values[3:]
    elif field == 'point':
        body.x, body.y, body.z = values
    else:
        first, second = ('linear', 'angular') if field == 'twist' else ('force', 'torque')
        for name, part in ((first, values[:3]), (second, values[3:])):
            vector = getattr(body, name)
            vector.x, vector.y, vector.z = part
    raw = serialize_message(msg)
    assert wire.read_stamp(raw) == (12, 345)
    assert len(raw) == len(layout.template) and layout.matches(raw)
    offset = layout.doubles[field]
    assert raw[offset:offset + 8 * count] == np.asarray(values, '<f8').tobytes()
    assert wire.read_stamped(raw, field, count) == layout
    padding = set(range(len(raw))) - set(range(wire.STAMP_END)) - set(
        range(offset, offset + 8 * count)) - {i for a, b, _ in layout.constant
                                              for i in range(a, b)}
    assert all(layout.template[i] == 0 for i in padding)


@settings(max_examples=40, deadline=None)
@given(labels=st.lists(st.text(ros_text, max_size=7), max_size=4),
       count=st.integers(0, 5), data_offset=st.integers(0, 3))
def test_multi_array_layout_is_rclpys_serialisation(labels, count, data_offset):
    dims = [(label, index + 1, 2 * index + 1) for index, label in enumerate(labels)]
    layout = wire.float64_multi_array(dims, count, data_offset)
    msg = Float64MultiArray(data=[float(i) + 0.5 for i in range(count)])
    msg.layout.dim = [MultiArrayDimension(label=a, size=b, stride=c) for a, b, c in dims]
    msg.layout.data_offset = data_offset
    _same_bytes_but_padding(layout, serialize_message(msg), {'data': msg.data} if count else {})
    back = deserialize_message(layout.template, Float64MultiArray)
    assert back.layout == msg.layout and list(back.data) == [0.0] * count


def test_matching_skips_padding_and_refuses_another_shape():
    layout = wire.joint_state(('a', 'bcd'), {'effort': 2}, frame_id='world')
    raw = bytearray(layout.template)
    padding = [i for i in range(wire.STAMP_END, layout.end) if not any(
        a <= i < b for a, b, _ in layout.constant) and i < layout.doubles['effort']]
    assert padding                              # after 'world\0', 'a\0', 'bcd\0'
    for index in padding:
        raw[index] = 0xA5
    assert layout.matches(bytes(raw)) and not layout.matches(bytes(raw[:layout.end - 1]))
    rows = np.frombuffer(bytes(raw) + layout.template, np.uint8).reshape(2, -1)
    assert layout.matches_rows(rows)
    other = wire.joint_state(('a', 'bce'), {'effort': 2}, frame_id='world').template
    assert not layout.matches(other)
    assert not layout.matches_rows(np.frombuffer(other + layout.template, np.uint8)
                                   .reshape(2, -1))


def test_stamp_rows_and_double_rows():
    layout = wire.stamped('point', 3)
    raws = []
    for k in range(4):
        raw = bytearray(layout.template)
        wire.STAMP.pack_into(raw, wire.BODY, -k, 999_999_999 - k)
        raw[layout.doubles['point']:layout.end] = np.array([k, 2.0 * k, 3.0]).tobytes()
        raws.append(bytes(raw))
    rows = np.frombuffer(b''.join(raws), np.uint8).reshape(4, -1)
    expected = [sec * wire.NS_PER_S + nanosec for sec, nanosec in map(wire.read_stamp, raws)]
    assert wire.stamps_ns(rows).tolist() == expected
    assert wire.float64_rows(rows, layout.doubles['point'], 3)[:, 1].tolist() == [0, 2, 4, 6]


def test_big_endian_stamp_and_what_is_not_a_message():
    assert wire.read_stamp(b'\x00\x00\x00\x00' + (7).to_bytes(4, 'big')
                           + (9).to_bytes(4, 'big')) == (7, 9)
    raw = serialize_message(JointState(name=['cable_1']))
    with pytest.raises(wire.WireError, match='little-endian'):
        wire.read_joint_state(b'\x00\x00' + raw[2:])
    with pytest.raises(wire.WireError, match='needs'):
        wire.read_joint_state(raw[:20])
    broken = bytearray(raw)
    broken[wire.STAMP_END + 4] = ord('x')        # frame_id '' without its NUL
    with pytest.raises(wire.WireError, match='NUL'):
        wire.read_joint_state(bytes(broken))


def test_wire_needs_no_rclpy():
    code = 'import sys, cdpr_msgs_py.wire; sys.exit("rclpy" in sys.modules)'
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0
