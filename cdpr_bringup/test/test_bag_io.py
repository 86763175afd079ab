"""bag_io: our writer's metadata, round trips, the real rosbag2 fixtures, damage handling."""

from cdpr_bringup import bag_io
import numpy as np
import pytest

JOINT_STATE = 'sensor_msgs/msg/JointState'
POSE = 'geometry_msgs/msg/PoseStamped'
NAMES = [f'cable_{i}' for i in range(1, 9)]


def joint_state(store, k, frame='world'):
    types = store.types
    stamp = types['builtin_interfaces/msg/Time'](sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    return types[JOINT_STATE](
        header=types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame), name=NAMES,
        position=np.arange(8.0) + k, velocity=np.full(8, -0.25 * k), effort=np.full(8, 0.5 * k))


def pose(store, k):
    types = store.types
    stamp = types['builtin_interfaces/msg/Time'](sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    point = types['geometry_msgs/msg/Point'](x=1.0 + k, y=2.0, z=3.0)
    quat = types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.6, w=0.8)
    return types[POSE](header=types['std_msgs/msg/Header'](stamp=stamp, frame_id='world'),
                       pose=types['geometry_msgs/msg/Pose'](position=point, orientation=quat))


def write_bag(path, count, storage='mcap'):
    store = bag_io.typestore()
    with bag_io.BagWriter(path, storage=storage, custom_data={'run': 'test'}) as writer:
        writer.add_topic('/cdpr/cables/measured', JOINT_STATE, bag_io.make_qos(depth=50))
        writer.add_topic('/cdpr/platform/desired_pose', POSE, bag_io.make_qos(depth=50))
        for k in range(count):
            writer.write('/cdpr/cables/measured', k * 1_000_000,
                         bag_io.serialize(joint_state(store, k), JOINT_STATE, store))
            writer.write('/cdpr/platform/desired_pose', k * 1_000_000,
                         bag_io.serialize(pose(store, k), POSE, store))
    return path


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_and_jazzy_metadata_v9(tmp_path, storage):
    bag = write_bag(tmp_path / 'bag', 200, storage)
    info = bag_io.metadata(bag)
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    assert info['ros_distro'] == 'jazzy'
    assert info['custom_data'] == {'writer': 'cdpr_bringup.bag_io', 'run': 'test'}
    assert info['message_count'] == 400
    assert info['files'][0]['message_count'] == 400
    assert info['relative_file_paths'] == [info['files'][0]['path']]
    assert {'compression_format', 'compression_mode', 'duration', 'starting_time'} <= set(info)
    topic = info['topics_with_message_count'][0]['topic_metadata']
    assert topic['type_description_hash'].startswith('RIHS01_')
    assert topic['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topic['offered_qos_profiles'][0]['depth'] == 50

    reader = bag_io.open_bag(bag)
    seen = [(t, s) for t, _, s, _ in reader.messages()]
    assert len(seen) == 400
    msgs = [m for t, _, _, m in reader.messages(['/cdpr/cables/measured'])]
    assert len(msgs) == 200 and msgs[7].effort[0] == pytest.approx(3.5)


def test_raw_bytes_are_written_unchanged(tmp_path):
    store = bag_io.typestore()
    raw = bag_io.serialize(joint_state(store, 3), JOINT_STATE, store)
    with bag_io.BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/x', JOINT_STATE)
        writer.write('/x', 5, raw)
    [(topic, msgtype, stamp, got)] = list(bag_io.open_bag(tmp_path / 'bag').raw_messages())
    assert (topic, msgtype, stamp, got) == ('/x', JOINT_STATE, 5, raw)


def test_joint_and_pose_arrays_vectorised(tmp_path):
    bag = write_bag(tmp_path / 'bag', 50)
    raws, damage = bag_io.read_topics_raw(
        bag_io.open_bag(bag), ['/cdpr/cables/measured', '/cdpr/platform/desired_pose'])
    assert damage is None
    joints = bag_io.joint_arrays(raws['/cdpr/cables/measured'], joints=8)
    assert joints.names == tuple(NAMES)
    assert joints.position.shape == (50, 8) and joints.effort.shape == (50, 8)
    np.testing.assert_array_equal(joints.stamps_ns, np.arange(50) * 1_000_000)
    np.testing.assert_allclose(joints.position[10], np.arange(8.0) + 10)
    np.testing.assert_allclose(joints.velocity[10], -2.5)
    poses = bag_io.pose_arrays(raws['/cdpr/platform/desired_pose'])
    np.testing.assert_allclose(poses.position[4], [5.0, 2.0, 3.0])
    np.testing.assert_allclose(poses.quaternion[4], [0.0, 0.0, 0.6, 0.8])


def test_joint_arrays_refuse_mixed_layouts():
    store = bag_io.typestore()
    raws = [bag_io.serialize(joint_state(store, 0, frame), JOINT_STATE, store)
            for frame in ('world', 'other')]
    with pytest.raises(bag_io.BagError, match='one layout'):
        bag_io.joint_arrays(raws, topic='/cdpr/cables/measured')


def test_truncated_mcap_gives_error_and_what_came_before(tmp_path):
    bag = write_bag(tmp_path / 'bag', 6000)
    storage = next(bag.glob('*.mcap'))
    data = storage.read_bytes()
    storage.write_bytes(data[:len(data) * 2 // 3])
    reader = bag_io.open_bag(bag)
    raws, damage = bag_io.read_topics_raw(reader, ['/cdpr/cables/measured'])
    assert isinstance(damage, bag_io.BagCorruptError)
    assert 'truncated' in str(damage)
    got = len(raws['/cdpr/cables/measured'])
    assert 1000 < got < 6000
    assert damage.messages_read >= got
    np.testing.assert_array_equal(
        bag_io.joint_arrays(raws['/cdpr/cables/measured']).stamps_ns,
        np.arange(got) * 1_000_000)


def _stacked(raws):
    return np.frombuffer(b''.join(raws), np.uint8).reshape(len(raws), len(raws[0]))


def test_stacked_messages_decode_as_the_message_list_on_a_truncated_bag_too(tmp_path):
    bag = write_bag(tmp_path / 'bag', 3000)
    storage = next(bag.glob('*.mcap'))
    storage.write_bytes(storage.read_bytes()[:storage.stat().st_size // 2])
    topics = ['/cdpr/cables/measured', '/cdpr/platform/desired_pose']
    raws, damage = bag_io.read_topics_raw(bag_io.open_bag(bag), topics)
    assert isinstance(damage, bag_io.BagCorruptError) and 500 < len(raws[topics[0]]) < 3000
    for topic, decode in zip(topics, (bag_io.joint_arrays, bag_io.pose_arrays)):
        listed, stacked = decode(raws[topic], topic), decode(_stacked(raws[topic]), topic)
        for name, value in vars(listed).items():
            np.testing.assert_array_equal(getattr(stacked, name), value)
    store = bag_io.typestore()
    wrenches = [bag_io.serialize(store.types['geometry_msgs/msg/WrenchStamped'](
        header=store.types['std_msgs/msg/Header'](
            stamp=store.types['builtin_interfaces/msg/Time'](sec=k, nanosec=0), frame_id='w'),
        wrench=store.types['geometry_msgs/msg/Wrench'](
            force=store.types['geometry_msgs/msg/Vector3'](x=k, y=0.0, z=1.0),
            torque=store.types['geometry_msgs/msg/Vector3'](x=0.0, y=2.0, z=0.0))),
        'geometry_msgs/msg/WrenchStamped', store) for k in range(5)]
    listed, stacked = bag_io.wrench_arrays(wrenches), bag_io.wrench_arrays(_stacked(wrenches))
    for name, value in listed.items():
        np.testing.assert_array_equal(stacked[name], value)


def test_stacked_messages_of_mixed_layouts_are_refused():
    store = bag_io.typestore()
    raws = [bag_io.serialize(joint_state(store, 0, frame), JOINT_STATE, store)
            for frame in ('world', 'other')]          # as long as each other
    with pytest.raises(bag_io.BagError, match='one layout'):
        bag_io.joint_arrays(_stacked(raws), topic='/cdpr/cables/measured')


@pytest.mark.parametrize('frame', ['', 'w', 'abc', 'world', 'platform'])
def test_arrays_of_any_frame_id_ignore_the_padding_bytes(frame):
    """The arrays of any frame id are the type store's values, whatever the padding bytes.

    Odd-length frame ids (every alignment case), padding bytes that differ from message to message
    (a serialiser leaves them undefined).
    """
    from cdpr_msgs_py import wire
    store = bag_io.typestore()
    joints = [bytearray(bag_io.serialize(joint_state(store, k, frame), JOINT_STATE, store))
              for k in range(6)]
    poses = []
    for k in range(6):
        msg = pose(store, k)
        msg.header.frame_id = frame
        poses.append(bytearray(bag_io.serialize(msg, POSE, store)))
    for raws, (layout, *_) in ((joints, wire.read_joint_state(bytes(joints[0]))),
                               (poses, (wire.read_stamped(bytes(poses[0]), 'pose', 7),))):
        fields = set()
        for a, b, _ in layout.constant:
            fields |= set(range(a, b))
        for offset in layout.doubles.values():
            fields |= set(range(offset, layout.end))
        for k, raw in enumerate(raws):
            for index in set(range(wire.STAMP_END, layout.end)) - fields:
                raw[index] = 0x11 * (k + 1)
    decoded = bag_io.joint_arrays([bytes(r) for r in joints], joints=8)
    for k, raw in enumerate(joints):
        msg = store.deserialize_cdr(bytes(raw), JOINT_STATE)
        assert decoded.names == tuple(msg.name) == tuple(NAMES)
        for field in ('position', 'velocity', 'effort'):
            np.testing.assert_array_equal(getattr(decoded, field)[k], getattr(msg, field))
        assert decoded.stamps_ns[k] == msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
    decoded = bag_io.pose_arrays([bytes(r) for r in poses])
    for k, raw in enumerate(poses):
        msg = store.deserialize_cdr(bytes(raw), POSE).pose
        np.testing.assert_array_equal(decoded.position[k], [msg.position.x, 2.0, 3.0])
        np.testing.assert_array_equal(decoded.quaternion[k], [0.0, 0.0, 0.6, 0.8])


def test_arrays_refuse_big_endian_and_cut_messages():
    store = bag_io.typestore()
    raw = bag_io.serialize(joint_state(store, 0), JOINT_STATE, store)
    with pytest.raises(bag_io.BagFormatError, match='little-endian'):
        bag_io.joint_arrays([b'\x00\x00' + raw[2:]], topic='/x')
    with pytest.raises(bag_io.BagFormatError, match='^/x: '):
        bag_io.joint_arrays([raw[:40]], topic='/x')
    with pytest.raises(bag_io.BagError, match='one layout'):
        bag_io.joint_arrays([raw, raw[:-8]], topic='/x')


def test_directory_without_metadata_is_read_from_storage(tmp_path):
    bag = write_bag(tmp_path / 'bag', 20)
    (bag / 'metadata.yaml').unlink()
    reader = bag_io.open_bag(bag)
    assert any('no metadata.yaml' in note for note in reader.info.notes)
    assert len(list(reader.messages())) == 40


def test_writer_refuses_existing_path_and_unknown_type(tmp_path):
    write_bag(tmp_path / 'bag', 1)
    with pytest.raises(bag_io.BagError, match='exists'):
        bag_io.BagWriter(tmp_path / 'bag').open()
    with bag_io.BagWriter(tmp_path / 'other') as writer:
        with pytest.raises(bag_io.BagFormatError, match='no_pkg/msg/Nothing'):
            writer.add_topic('/y', 'no_pkg/msg/Nothing')
    with pytest.raises(bag_io.BagFormatError, match='storage'):
        bag_io.BagWriter(tmp_path / 'third', storage='rosbag1')


# ----------------------------------------------------------------- real rosbag2 fixtures

@pytest.mark.parametrize('name, expected', [
    ('jazzy_mcap_topics_and_services', {'/test_topic1': 1, '/test_topic2': 1}),
    ('jazzy_sqlite3_topics_and_services', {'/test_topic1': 1, '/test_topic2': 1}),
    ('mcap_cdr_test', {'/test_topic': 3, '/array_topic': 4}),
    ('sqlite3_talker_v4', {'/topic': 10, '/rosout': 10}),
    ('mcap_split_wbag', {t * 3: n for t, n in zip(
        'ABCDEFGH', (804, 742, 742, 753, 804, 772, 731, 726))}),
])
def test_fixture_bags_decode(rosbag2_fixtures, name, expected):
    warnings = []
    reader = bag_io.open_bag(rosbag2_fixtures / name, warn=warnings.append)
    counts = {}
    for topic, _, _, _ in reader.messages():
        counts[topic] = counts.get(topic, 0) + 1
    assert counts == expected
    if 'topics_and_services' in name:
        assert list(reader.skipped_types) == ['test_msgs/srv/BasicTypes_Event']
        assert len(warnings) == 1 and 'BasicTypes_Event' in warnings[0]
    else:
        assert warnings == []


def test_fixture_embedded_definitions_are_decoded(rosbag2_fixtures):
    reader = bag_io.open_bag(rosbag2_fixtures / 'mcap_cdr_test')
    msgs = {t: m for t, _, _, m in reader.messages()}
    assert hasattr(msgs['/test_topic'], 'float64_value')


def test_fixture_empty_bag_says_empty(rosbag2_fixtures):
    empty = rosbag2_fixtures / 'sqlite3_empty_bag'
    with pytest.raises(bag_io.EmptyBagError, match='empty'):
        bag_io.open_bag(empty)
    assert bag_io.open_bag(empty, require_messages=False).is_empty


def test_fixture_wrong_serialization_format_refused(rosbag2_fixtures):
    with pytest.raises(bag_io.BagFormatError, match='wrong_format'):
        bag_io.open_bag(rosbag2_fixtures / 'sqlite3_wrong_serialization_format')


def test_not_a_bag(tmp_path):
    with pytest.raises(bag_io.BagError, match='no such bag'):
        bag_io.open_bag(tmp_path / 'missing')
    (tmp_path / 'dir').mkdir()
    with pytest.raises(bag_io.BagFormatError, match='not a rosbag2 bag'):
        bag_io.open_bag(tmp_path / 'dir')


def test_corrupt_sqlite_reports_clearly(tmp_path):
    bag = write_bag(tmp_path / 'bag', 20, 'sqlite3')
    storage = next(bag.glob('*.db3'))
    storage.write_bytes(b'garbage' * 100)
    with pytest.raises(bag_io.BagCorruptError, match=storage.name):
        reader = bag_io.open_bag(bag)
        list(reader.messages())
