"""Replay: the pacing plan, the real rosbag2 fixtures, bags it must refuse, a synthetic bag.

The synthetic bag is heard by a live subscriber.
"""

import argparse
import os
import subprocess
import sys
import time

from cdpr_bringup import bench_analysis, replay_node
import pytest


def test_plan_keeps_timing_rate_offset_and_loops():
    messages = [('/b', 2_000_000_000, b'2'), ('/a', 0, b'0'), ('/a', 1_000_000_000, b'1')]
    items = list(replay_node.ReplayPlan(messages, rate=2.0))
    assert [i.raw for i in items] == [b'0', b'1', b'2']
    assert [i.wall_s for i in items] == pytest.approx([0.0, 0.5, 1.0])
    items = list(replay_node.ReplayPlan(messages, start_offset_s=0.5, loops=2))
    assert [i.raw for i in items] == [b'1', b'2', b'1', b'2']
    assert [i.loop for i in items] == [0, 0, 1, 1]
    assert items[2].wall_s > items[1].wall_s and items[2].stamp_ns < items[1].stamp_ns


@pytest.mark.parametrize('kwargs, field', [({'rate': 0.0}, 'rate'),
                                           ({'start_offset_s': 5.0}, 'start_offset'),
                                           ({'loops': -1}, 'loop')])
def test_plan_rejects_bad_options(kwargs, field):
    with pytest.raises(ValueError, match=field):
        replay_node.ReplayPlan([('/a', 0, b'')], **kwargs)


def args(bag, **overrides):
    values = {'bag': str(bag), 'rate': 1000.0, 'start_offset': 0.0, 'loop': 1, 'topics': None,
              'wait_subscribers': 0.0}
    values.update(overrides)
    return argparse.Namespace(**values)


@pytest.fixture
def isolated(monkeypatch):
    from cdpr_msgs_py.isolation import isolate_ros_environment
    env = {}
    isolate_ros_environment(env)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    return env


@pytest.mark.parametrize('name, code, words', [
    ('sqlite3_talker_v4', 0, []),
    ('mcap_split_wbag', 0, []),
    ('mcap_cdr_test', 1, ['test_msgs/msg/BasicTypes cannot be imported', 'nothing to replay']),
    ('jazzy_mcap_topics_and_services', 1, ['BasicTypes_Event cannot be imported']),
])
def test_fixtures_replay_or_report_cleanly(isolated, capsys, rosbag2_fixtures, name, code, words):
    assert replay_node.run(args(rosbag2_fixtures / name)) == code
    err = capsys.readouterr().err
    for word in words:
        assert word in err


@pytest.mark.parametrize('bag, word', [('empty_bag', 'empty'),
                                       ('wrong_format_bag', 'wrong_format')])
def test_empty_and_non_cdr_bags_are_refused(isolated, capsys, request, bag, word):
    assert replay_node.run(args(request.getfixturevalue(bag))) == 1
    assert word in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_replayed_bag_reaches_a_live_subscriber_with_clock(isolated, tmp_path):
    from cdpr_msgs_py.qos import CLOCK
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    bag = tmp_path / 'syn'
    bench_analysis.synthesize_bag(bag, 0.5, None)
    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('listener', context=context)
        got, clocks = [], []
        node.create_subscription(JointState, '/cdpr/cables/measured',
                                 lambda m: got.append(m.effort[0]), QoSProfile(depth=5000))
        node.create_subscription(Clock, '/clock', lambda m: clocks.append(m.clock.sec), CLOCK)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        proc = subprocess.Popen(
            [sys.executable, '-m', 'cdpr_bringup.replay_node', str(bag), '--rate', '2',
             '--loop', '2', '--topics', '/cdpr/cables/measured', '--wait-subscribers', '20'],
            env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 40
        while len(got) < 1000 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        output, _ = proc.communicate(timeout=20)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert proc.returncode == 0, output
    assert len(got) == 1000
    assert len(clocks) > 0
    assert 'clock reset' in output
