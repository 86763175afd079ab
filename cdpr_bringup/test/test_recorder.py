"""Recorder: a 1 kHz publisher in another process, every message in the bag, per topic."""

import json
import os
import signal
import subprocess
import sys
import time

from cdpr_bringup import bag_io, recorder_node
from cdpr_msgs_py.isolation import isolate_ros_environment
import pytest

PUBLISHER = r"""
import sys
import rclpy
from rclpy.node import Node
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from rclpy.qos import QoSProfile, ReliabilityPolicy
# the recorder is under test, not the writer's history: keep every sample until acknowledged
# (the cell's streams keep 50; a recorder stalled longer than that loses the oldest)
STREAM = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)

count = int(sys.argv[1])
rclpy.init()
node = Node('fake_cell', namespace='cdpr')
pubs = [node.create_publisher(JointState, 'cables/measured', STREAM),
        node.create_publisher(JointState, 'cables/desired', STREAM),
        node.create_publisher(PoseStamped, 'platform/desired_pose', STREAM)]
while any(p.get_subscription_count() == 0 for p in pubs):
    rclpy.spin_once(node, timeout_sec=0.05)
sent = [0]
def tick():
    if sent[0] >= count:
        return
    k = sent[0]
    js = JointState(name=[f'cable_{i}' for i in range(1, 9)], effort=[float(k)] * 8)
    js.header.stamp.sec, js.header.stamp.nanosec = k // 1000, (k % 1000) * 1000000
    pubs[0].publish(js)
    pubs[1].publish(js)
    pose = PoseStamped()
    pose.header = js.header
    pubs[2].publish(pose)
    sent[0] += 1
node.create_timer(0.001, tick)
while sent[0] < count:
    rclpy.spin_once(node, timeout_sec=0.1)
for p in pubs:
    p.wait_for_all_acked()
print('SENT', sent[0], flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out waiting for {what}')


@pytest.mark.timeout(60)
def test_every_message_of_a_1khz_publisher_is_recorded(tmp_path):
    env = dict(os.environ)
    isolate_ros_environment(env)
    bag = tmp_path / 'rec'
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'cdpr_bringup.recorder_node', '--output', str(bag)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        count = 3000
        publisher = subprocess.run([sys.executable, '-c', PUBLISHER, str(count)], env=env,
                                   capture_output=True, text=True, timeout=40)
        assert f'SENT {count}' in publisher.stdout, publisher.stderr
        recorder.send_signal(signal.SIGINT)
        output, _ = recorder.communicate(timeout=20)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert recorder.returncode == 0, output
    summary = json.loads((bag / recorder_node.SUMMARY_FILE).read_text())
    recorded = {t: c for t, c in summary['topics'].items() if c['received']}
    assert recorded == {
        topic: {'type': msgtype, 'received': count, 'written': count}
        for topic, msgtype in (('/cdpr/cables/measured', 'sensor_msgs/msg/JointState'),
                               ('/cdpr/cables/desired', 'sensor_msgs/msg/JointState'),
                               ('/cdpr/platform/desired_pose',
                                'geometry_msgs/msg/PoseStamped'))}
    assert 'received 3000, written 3000' in output
    reader = bag_io.open_bag(bag)
    assert reader.info.counts['/cdpr/cables/measured'] == count
    raws, damage = bag_io.read_topics_raw(reader, ['/cdpr/cables/measured'])
    assert damage is None
    efforts = bag_io.joint_arrays(raws['/cdpr/cables/measured']).effort[:, 0]
    assert sorted(efforts) == list(range(count))
    assert bag_io.metadata(bag)['ros_distro'] == 'jazzy'


def test_sigterm_with_nothing_received_closes_an_empty_bag(tmp_path):
    env = dict(os.environ)
    isolate_ros_environment(env)
    bag = tmp_path / 'rec'
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'cdpr_bringup.recorder_node', '--output', str(bag)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: (bag / 'metadata.yaml').exists() or any(bag.glob('*.mcap')), 20,
                 'the bag to be created')
        recorder.send_signal(signal.SIGTERM)
        output, _ = recorder.communicate(timeout=20)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert recorder.returncode == 0, output
    with pytest.raises(bag_io.EmptyBagError):
        bag_io.open_bag(bag)
    assert 'bag closed' in output


def test_existing_output_is_refused(tmp_path, capsys):
    import argparse
    args = argparse.Namespace(output=str(tmp_path), storage='mcap', namespace='cdpr',
                              duration=None)
    assert recorder_node.run(args) == 1
    assert 'exists already' in capsys.readouterr().err


def test_a_composed_recorder_writes_what_is_still_queued_when_destroyed(tmp_path):
    """A composed recorder writes what is still queued when it is destroyed.

    Composed with the cell (``composed_cell --record``) the recorder is destroyed after the context
    was shut down: what its subscriptions still hold goes into the bag all the same.
    """
    from cdpr_msgs_py import names
    from cdpr_msgs_py.qos import qos_for
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    context = Context()
    rclpy.init(context=context)
    try:
        recorder = recorder_node.RecorderNode(str(tmp_path / 'bag'), namespace='cdpr',
                                              context=context)
        cell = Node('fake_cell', namespace='cdpr', context=context)
        publisher = cell.create_publisher(JointState, names.CABLES_MEASURED,
                                          qos_for(names.CABLES_MEASURED))
        wait_for(lambda: publisher.get_subscription_count() > 0, 10, 'the recorder to match')
        for k in range(25):     # never spun: all 25 stay queued in the recorder's reader
            publisher.publish(JointState(effort=[float(k)] * 8))
    finally:
        rclpy.try_shutdown(context=context)
    recorder.destroy_node()
    summary = json.loads((tmp_path / 'bag' / recorder_node.SUMMARY_FILE).read_text())
    measured = summary['topics']['/cdpr/' + names.CABLES_MEASURED]
    assert measured == {'type': 'sensor_msgs/msg/JointState', 'received': 25, 'written': 25}
    assert summary['lost'] == 0
    assert recorder.finish()['topics'] == summary['topics']     # closed once
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'bag']) as reader:
        assert sum(1 for _ in reader.messages()) == 25
    cell.destroy_node()


def test_receive_stamps_share_one_clock_reading_per_millisecond(tmp_path, monkeypatch):
    """The node clock is read at most once per STAMP_REFRESH_NS of wall time.

    The messages of one drain share that reading; a later drain reads the clock again.
    """
    import rclpy
    from rclpy.context import Context

    class CountingClock:
        reads = 0

        def now(self):
            CountingClock.reads += 1
            return type('Time', (), {'nanoseconds': 1000 * CountingClock.reads})()

    wall = [10**12]
    context = Context()
    rclpy.init(context=context)
    try:
        recorder = recorder_node.RecorderNode(str(tmp_path / 'bag'), context=context)
        recorder._clock = CountingClock()
        monkeypatch.setattr(recorder_node.time, 'monotonic_ns', lambda: wall[0])
        drain = [recorder._receive_time_ns() for _ in range(12)]
        wall[0] += recorder_node.STAMP_REFRESH_NS - 1
        drain.append(recorder._receive_time_ns())
        wall[0] += 1
        later = recorder._receive_time_ns()
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert drain == [1000] * 13 and later == 2000 and CountingClock.reads == 2


def test_a_dead_writer_process_is_reported_in_the_summary(tmp_path):
    """A dead writer process is reported in the summary.

    The recorder's bag writer process killed: the node logs it, raises nothing, keeps counting, and
    its summary names the error and the messages lost.
    """
    from cdpr_msgs_py import names
    from cdpr_msgs_py.qos import qos_for
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    context = Context()
    rclpy.init(context=context)
    try:
        recorder = recorder_node.RecorderNode(str(tmp_path / 'bag'), namespace='cdpr',
                                              context=context)
        recorder.writer._process.kill()
        recorder.writer._process.wait()
        cell = Node('fake_cell', namespace='cdpr', context=context)
        publisher = cell.create_publisher(JointState, names.CABLES_MEASURED,
                                          qos_for(names.CABLES_MEASURED))
        wait_for(lambda: publisher.get_subscription_count() > 0, 10, 'the recorder to match')
        for k in range(200):
            publisher.publish(JointState(effort=[float(k)] * 8))
        wait_for(lambda: _queued_taken(recorder) >= 200, 10, 'the recorder to take 200')
        recorder.destroy_node()
        cell.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    summary = json.loads((tmp_path / 'bag' / recorder_node.SUMMARY_FILE).read_text())
    measured = summary['topics']['/cdpr/' + names.CABLES_MEASURED]
    assert measured == {'type': 'sensor_msgs/msg/JointState', 'received': 200, 'written': 0}
    assert summary['lost'] == 200
    assert 'bag writer process exited with code -9' in summary['error']


def _queued_taken(recorder) -> int:
    """Take what the recorder's subscriptions hold; return the messages received so far."""
    recorder.take_queued()
    return recorder.total_received()


def test_tapped_topics_are_recorded_from_their_publishers(tmp_path):
    """Tapped topics are recorded from their publishers.

    A recorder composed with its publishers (composed_cell.tap_publisher) has no subscription on a
    tapped topic, records bytes and messages as published, and nothing a lifecycle publisher
    refused while inactive.
    """
    from cdpr_bringup.composed_cell import tap_publisher
    from cdpr_msgs_py import names
    from cdpr_msgs_py.qos import qos_for
    from geometry_msgs.msg import PoseStamped
    import rclpy
    from rclpy.context import Context
    from rclpy.lifecycle import LifecycleNode
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    context = Context()
    rclpy.init(context=context)
    try:
        recorder = recorder_node.RecorderNode(
            str(tmp_path / 'bag'), namespace='cdpr', context=context,
            tapped=(names.CABLES_MEASURED, names.PLATFORM_POSE))
        cell = LifecycleNode('fake_bridge', namespace='cdpr', context=context)
        cables = cell.create_publisher(JointState, names.CABLES_MEASURED,
                                       qos_for(names.CABLES_MEASURED))
        pose = cell.create_lifecycle_publisher(PoseStamped, names.PLATFORM_POSE,
                                               qos_for(names.PLATFORM_POSE))
        for publisher, topic in ((cables, names.CABLES_MEASURED), (pose, names.PLATFORM_POSE)):
            tap_publisher(publisher, recorder.tap(topic))
            assert publisher.get_subscription_count() == 0
        raws = [serialize_message(JointState(effort=[float(k)] * 8)) for k in range(5)]
        for raw in raws:
            cables.publish(raw)
        cables.publish(JointState(effort=[5.0] * 8))
        pose.publish(PoseStamped())     # inactive: refused, not recorded
        cell.trigger_configure()
        cell.trigger_activate()
        pose.publish(PoseStamped())
        with pytest.raises(ValueError, match='not a tapped topic'):
            recorder.tap(names.WINCH_JOINT_STATES)
        recorder.destroy_node()
        cell.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    summary = json.loads((tmp_path / 'bag' / recorder_node.SUMMARY_FILE).read_text())
    counts = summary['topics']
    assert counts['/cdpr/' + names.CABLES_MEASURED]['written'] == 6
    assert counts['/cdpr/' + names.PLATFORM_POSE]['written'] == 1
    assert summary['lost'] == 0
    bag = [(topic, bytes(raw)) for topic, _, _, raw in
           bag_io.open_bag(tmp_path / 'bag').raw_messages()]
    measured = [raw for topic, raw in bag if topic == '/cdpr/' + names.CABLES_MEASURED]
    assert measured[:5] == raws     # the bytes as published
    # the message serialised by the tap (CDR padding bytes are not deterministic)
    assert bag_io.joint_arrays(measured[5:]).effort.tolist() == [[5.0] * 8]
