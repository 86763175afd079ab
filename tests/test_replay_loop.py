"""A bag replayed in loop into live monitor and arbiter processes.

At each loop the stamps and /clock jump back; the nodes reset and the second loop gives the same
events at the same bag times as the first, with no detection in the nominal stretch after the jump.
"""

import json
import subprocess
import sys
import time

from cdpr_bringup import bench_analysis
from cdpr_bringup.cell_graph import NodeSpec, write_params_file
from cdpr_bringup.graph_watch import GraphWatcher
from cdpr_bringup.processes import ProcessGroup
from cdpr_msgs_py import names, qos
from cdpr_msgs_py.collision_state import CollisionState
from cdpr_msgs_py.convert import NS_PER_S
from cdpr_msgs_py.paths import config_file
from cdpr_msgs_py.residuals import Residuals
from diagnostic_msgs.msg import DiagnosticArray
from fault_utils import NAMESPACE, node_argv
import pytest
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.graph, pytest.mark.timeout(90)]
BAG_S = 3.0
PUSH = bench_analysis.Push(cable=8, start_s=0.6, duration_s=0.8, force_n=12.0, rise_s=0.2)
# Replay is paced on the wall clock, not lockstep: at 1x on 2 loaded cores the Python nodes
# fall behind; a quarter of real time keeps the event times within a tick.
RATE = 0.25
NODES = ('monitor', 'arbiter')
TIME_TOLERANCE_S = 0.002     # should a sample still be lost, an event may move by a tick


def _replay_into_collision_nodes(tmp_path, push, bag_s=BAG_S, rate=RATE):
    """Replay a synthetic bag twice into monitor + arbiter; return (events, diagnostics)."""
    bag = tmp_path / 'bag'
    bench_analysis.synthesize_bag(bag, bag_s, push)
    events_file = tmp_path / 'events.jsonl'
    common = {'use_sim_time': True, 'events_file': str(events_file),
              'robot_file': str(config_file('cdpr_bringup', 'craft.yaml'))}
    specs = [NodeSpec('cdpr_collision', name, name, dict(common)) for name in NODES]
    params = write_params_file(tmp_path / 'params.yaml', specs)
    diagnostics = {name: [] for name in NODES}
    with ProcessGroup(tmp_path / 'logs') as group, GraphWatcher('cdpr_replay_watcher') as watcher:
        for spec in specs:
            group.start(spec.name, node_argv(spec, params))

        def on_diagnostics(msg):
            for status in msg.status:
                name = status.name.strip('/').rsplit('/', 1)[-1]
                if name in diagnostics:
                    diagnostics[name].append({kv.key: kv.value for kv in status.values})

        watcher.collect('/diagnostics', DiagnosticArray, qos.DIAGNOSTICS, on_diagnostics)
        states = watcher.collect(f'/{NAMESPACE}/{names.COLLISION_STATE}', DiagnosticArray,
                                 qos.STATE)

        def last_t():
            return CollisionState.from_msg(states[-1]).t if states else None

        watcher.wait_for_nodes([f'/{NAMESPACE}/{n}' for n in NODES], 60, group.check_alive)
        residuals = f'/{NAMESPACE}/{names.COLLISION_RESIDUALS}'
        loop_ends = [0.0, 0.0]      # the newest residual stamp [s] in each loop

        def on_residuals(msg):
            t = Residuals.from_msg(msg).stamp_ns / NS_PER_S
            loop = 1 if loop_ends[1] or t < loop_ends[0] - 0.2 else 0
            loop_ends[loop] = max(loop_ends[loop], t)

        watcher.collect(residuals, Float64MultiArray, qos.STREAM, on_residuals)
        watcher.wait_until(lambda: watcher.node.count_subscribers(residuals) >= 1
                           and watcher.node.count_publishers(residuals) >= 1, 30,
                           'the arbiter subscribed to the monitor residuals', group.check_alive)
        replay = subprocess.Popen(
            [sys.executable, '-m', 'cdpr_bringup.replay_node', str(bag), '--loop', '2',
             '--rate', str(rate), '--wait-subscribers', '20'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            watcher.wait_until(lambda: replay.poll() is not None, 60, 'the replay to finish',
                               group.check_alive)
        finally:
            if replay.poll() is None:
                replay.kill()
        output = replay.communicate(timeout=10)[0]
        assert replay.returncode == 0, output
        assert 'clock reset' in output
        # A loaded node lags the replay: its sim-time timers (state 10 Hz, diagnostics 1 Hz)
        # follow the newest /clock, not the samples still queued. So wait for the residuals of
        # the second loop's end, then move /clock past the bag's end (as a replay carrying on
        # would) until both nodes have reported on the whole run.
        watcher.wait_until(lambda: loop_ends[1] > bag_s - 0.2, 30,
                           lambda: f'the monitor residuals at the end of the second loop '
                           f'(loop ends so far {loop_ends})', group.check_alive)
        reported = {name: len(diagnostics[name]) for name in NODES}
        clock = watcher.node.create_publisher(Clock, names.CLOCK, qos.CLOCK)
        after_end = Clock()
        after_end.clock.sec, after_end.clock.nanosec = divmod(int((bag_s + 1.1) * 1e9), 10**9)

        def reported_after_end():
            clock.publish(after_end)
            return all(len(diagnostics[name]) > reported[name] for name in NODES) \
                and (last_t() or 0.0) > bag_s - 0.2

        watcher.wait_until(reported_after_end, 20, lambda: (
            f'the nodes to report after the end (last state t {last_t()}, last diagnostics '
            f'{str({name: diagnostics[name][-1:] for name in NODES})})'), group.check_alive)
        group.check_alive(list(NODES))
    events = [json.loads(line) for line in events_file.read_text().splitlines()] \
        if events_file.exists() else []
    return events, diagnostics


def _loops(events):
    """Split events (in file order) at the backward jump of their times: [[loop 1], ...]."""
    loops = [[]]
    for event in events:
        if loops[-1] and event['t'] < loops[-1][-1]['t']:
            loops.append([])
        loops[-1].append(event)
    return loops


def _by_node(events, kinds):
    return [e for e in events if e['event'] in kinds]


MONITOR_EVENTS = ('collision_detected', 'cable_identified', 'classified', 'collision_ended')
ARBITER_EVENTS = ('management_started', 'release_limited', 'escalated', 'recovered')


def test_looped_collision_bag_gives_the_same_events_in_each_loop(tmp_path):
    started = time.monotonic()
    events, diagnostics = _replay_into_collision_nodes(tmp_path, PUSH)
    for kinds in (MONITOR_EVENTS, ARBITER_EVENTS):
        loops = _loops(_by_node(events, kinds))
        assert len(loops) == 2, [[(e['event'], e['t']) for e in loop] for loop in loops]
        first, second = loops
        assert [e['event'] for e in first] == [e['event'] for e in second]
        for one, two in zip(first, second):
            assert one.get('cable') == two.get('cable'), (one, two)
            assert abs(one['t'] - two['t']) <= TIME_TOLERANCE_S, (one, two)
    detections = [e for e in events if e['event'] == 'collision_detected']
    identified = [e for e in events if e['event'] == 'cable_identified']
    assert len(detections) == 2 and [e['cable'] for e in identified] == [8, 8]
    # nothing is detected in the nominal stretch before the push, in either loop
    assert all(PUSH.start_s <= e['t'] <= PUSH.start_s + PUSH.duration_s for e in detections)
    assert diagnostics['arbiter'] and diagnostics['arbiter'][-1]['time_jumps'] == '1'
    print(f'looped replay: {len(events)} events in {time.monotonic() - started:.1f} s wall, '
          f"monitor {diagnostics['monitor'][-1]}")


def test_looped_nominal_bag_detects_nothing(tmp_path):
    events, diagnostics = _replay_into_collision_nodes(tmp_path, None, bag_s=1.5, rate=0.5)
    assert events == []
    # Pairing goes on after the jump: were it stuck on the old stamps, every tick of the second
    # loop (1500) would be dropped. A loaded machine may still lose a few samples (not lockstep).
    assert int(diagnostics['monitor'][-1]['unpaired_dropped']) < 150
