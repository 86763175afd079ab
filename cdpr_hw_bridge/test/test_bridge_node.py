"""hw_bridge node tests, each with its own rclpy Context; every wait is on a condition."""

import json
import subprocess
import sys
import threading
import time

from cdpr_control.robot import load_robot
from cdpr_hw_bridge.bridge_node import FINISHED_QOS, HwBridgeNode
from cdpr_hw_bridge.watchdog import HoldingLaw
from cdpr_msgs_py import convert, names, qos
from cdpr_msgs_py.node_runtime import make_executor
from cdpr_msgs_py.paths import config_file
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

NS = 'cdpr'
TIMEOUT_S = 20.0
MS = 1_000_000


class ScriptedController(Node):
    """Answers every tick once with the holding law (pairs joint states and cables by stamp)."""

    def __init__(self, context, answer=lambda stamp_ns: True):
        super().__init__('scripted_controller', namespace=NS, context=context)
        robot = load_robot(config_file('cdpr_bringup', 'craft.yaml'))
        self.law = HoldingLaw(robot.drum_radius, robot.torque_limit, kp=20.0, kd=0.5)
        self.answer = answer
        self.joints, self.cables = {}, {}
        self.answered = -1
        self.pub = self.create_publisher(JointState, names.TORQUE_COMMAND, qos.STREAM)
        self.create_subscription(JointState, names.WINCH_JOINT_STATES, self._on_joints,
                                 qos.STREAM)
        self.create_subscription(JointState, names.CABLES_MEASURED, self._on_cables, qos.STREAM)

    def _on_joints(self, msg):
        stamp = convert.stamp_to_ns(msg.header.stamp)
        self.joints[stamp] = convert.joint_state_to_arrays(msg, names.WINCH_NAMES)
        self._maybe_answer(stamp)

    def _on_cables(self, msg):
        stamp = convert.stamp_to_ns(msg.header.stamp)
        self.cables[stamp] = convert.joint_state_to_arrays(msg, names.CABLE_NAMES)
        self._maybe_answer(stamp)

    def _maybe_answer(self, stamp):
        if stamp <= self.answered or stamp not in self.joints or stamp not in self.cables:
            return
        self.answered = stamp
        if self.answer(stamp):
            joints = self.joints[stamp]
            torque = self.law.torque(joints['position'], joints['velocity'],
                                     self.cables[stamp]['effort'])
            self.send(stamp, torque)

    def send(self, stamp, torque, joint_names=names.WINCH_NAMES):
        msg = JointState()
        convert.ns_to_stamp(stamp, msg.header.stamp)
        msg.name = list(joint_names)
        msg.effort = [float(x) for x in torque]
        self.pub.publish(msg)


class Probe(Node):
    """Listens to /diagnostics and ~/finished; calls the bridge's services."""

    def __init__(self, context):
        super().__init__('probe', namespace=NS, context=context)
        self.status = None
        self.finished = None
        self.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag,
                                 qos.DIAGNOSTICS)
        self.create_subscription(Bool, 'hw_bridge/finished', self._on_finished, FINISHED_QOS)
        self.trigger_clients = {name: self.create_client(Trigger, f'hw_bridge/{name}')
                                for name in ('resume', 'safe_hold')}

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name.endswith('hw_bridge'):
                self.status = status

    def _on_finished(self, msg):
        self.finished = msg.data

    def value(self, key):
        return {kv.key: kv.value for kv in self.status.values}.get(key)


class Graph:
    """One Context, an executor, the bridge, a controller and a probe."""

    def __init__(self, parameters, answer=lambda stamp_ns: True, controller=True):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = make_executor(context=self.context)  # what run_node spins
        overrides = [Parameter(k, value=v) for k, v in parameters.items()]
        self.bridge = HwBridgeNode(namespace=NS, context=self.context,
                                   parameter_overrides=overrides)
        self.probe = Probe(self.context)
        nodes = [self.bridge, self.probe]
        if controller:
            self.controller = ScriptedController(self.context, answer)
            nodes.append(self.controller)
        for node in nodes:
            self.executor.add_node(node)
        self.nodes = nodes

    def spin_until(self, predicate, timeout=TIMEOUT_S, what='condition'):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                pytest.fail(f'{what} not met within {timeout} s')
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, service):
        client = self.probe.trigger_clients[service]
        self.spin_until(lambda: client.service_is_ready(), what=f'{service} ready')
        future = client.call_async(Trigger.Request())
        self.spin_until(future.done, what=f'{service} answered')
        return future.result()

    def diag(self, predicate, what):
        self.spin_until(lambda: self.probe.status is not None and predicate(self.probe),
                        what=what)

    def close(self):
        if not self.context.ok():
            return
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def graph():
    made = []

    def make(parameters, **kwargs):
        made.append(Graph(parameters, **kwargs))
        return made[-1]

    yield make
    for g in made:
        g.close()


def lockstep(duration=0.3, **extra):
    """Lockstep parameters; the long default timeout keeps a loaded machine miss-free."""
    return {'scenario_file': 'nominal', 'duration': duration, 'time_mode': 'lockstep',
            'lockstep_timeout_ms': 5000.0, **extra}


def record(g, last_stamp=300 * MS):
    """Run the graph to the end; return per-tick arrays (stamps, q, q_dot, torque, tension)."""
    c = g.controller
    g.spin_until(lambda: g.probe.finished and last_stamp in c.joints and last_stamp in c.cables,
                 what='bridge finished and the last tick received')
    stamps = sorted(g.controller.joints)
    joints, cables = g.controller.joints, g.controller.cables
    return {
        'stamp': np.array(stamps),
        'q': np.array([joints[s]['position'] for s in stamps]),
        'q_dot': np.array([joints[s]['velocity'] for s in stamps]),
        'torque': np.array([joints[s]['effort'] for s in stamps]),
        'tension': np.array([cables[s]['effort'] for s in stamps]),
        'length': np.array([cables[s]['position'] for s in stamps]),
    }


def test_lifecycle_transitions(graph):
    g = graph(lockstep(autostart=False), controller=False)
    bad = graph(lockstep(autostart=False, robot_file='/nonexistent/robot.yaml'),
                controller=False)
    assert bad.bridge.trigger_configure() == TransitionCallbackReturn.FAILURE
    heard = []
    g.probe.create_subscription(JointState, names.WINCH_JOINT_STATES,
                                lambda m: heard.append(convert.stamp_to_ns(m.header.stamp)),
                                qos.STREAM)
    assert g.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
    g.executor.spin_once(timeout_sec=0.05)
    assert heard == []
    assert g.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
    g.spin_until(lambda: len(heard) >= 2, what='tick 0 repeated while no controller answers')
    assert set(heard) == {0}
    assert g.bridge.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    assert g.bridge.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
    assert g.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert g.bridge.trigger_shutdown() == TransitionCallbackReturn.SUCCESS


def test_the_first_tick_waits_for_the_expected_subscribers(graph):
    bad = graph(lockstep(autostart=False, expected_subscribers='cables/measured=x'),
                controller=False)
    assert bad.bridge.trigger_configure() == TransitionCallbackReturn.FAILURE
    gate = 'cables/measured=1 platform/pose=1'
    g = graph(lockstep(autostart=False, expected_subscribers=gate), controller=False)
    assert g.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
    cables = []
    g.probe.create_subscription(JointState, names.CABLES_MEASURED, cables.append, qos.STREAM)
    assert g.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
    g.spin_until(lambda: g.bridge._pub_cables.get_subscription_count() >= 1,
                 what='cables/measured matched')
    for _ in range(20):                     # platform/pose has no subscriber yet: no tick
        g.executor.spin_once(timeout_sec=0.01)
    assert cables == []
    poses = []
    g.probe.create_subscription(PoseStamped, names.PLATFORM_POSE, poses.append, qos.STREAM)
    g.spin_until(lambda: cables and poses, what='tick 0 once every stream has its subscriber')
    assert convert.stamp_to_ns(cables[0].header.stamp) == 0


def test_an_impossible_change_state_request_is_refused_not_fatal(graph):
    g = graph(lockstep(), controller=False)
    client = g.probe.create_client(ChangeState, 'hw_bridge/change_state')
    g.spin_until(client.service_is_ready, what='change_state ready')
    request = ChangeState.Request()
    request.transition.id = Transition.TRANSITION_CONFIGURE
    future = client.call_async(request)
    g.spin_until(future.done, what='change_state answered')
    assert future.result().success is False
    assert g.bridge.trigger_deactivate() == TransitionCallbackReturn.SUCCESS


def test_the_first_tick_waits_until_the_expected_nodes_are_ready(graph):
    """expected_ready: no tick before the named nodes said their own writers are matched."""
    from cdpr_msgs_py.start_gate import READY_QOS
    from std_msgs.msg import String
    bad = graph(lockstep(autostart=False, expected_ready='controller 2x'), controller=False)
    assert bad.bridge.trigger_configure() == TransitionCallbackReturn.FAILURE
    g = graph(lockstep(autostart=False, expected_ready='controller monitor'), controller=False)
    cables = []
    g.probe.create_subscription(JointState, names.CABLES_MEASURED, cables.append, qos.STREAM)
    ready = g.probe.create_publisher(String, names.LOCKSTEP_READY, READY_QOS)
    assert g.bridge.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert g.bridge.trigger_activate() == TransitionCallbackReturn.SUCCESS
    ready.publish(String(data='controller'))
    g.spin_until(lambda: 'controller' in g.bridge._ready.heard, what='controller heard')
    for _ in range(20):                     # the monitor has not said it is ready: no tick
        g.executor.spin_once(timeout_sec=0.01)
    assert cables == []
    ready.publish(String(data='monitor'))
    g.spin_until(lambda: cables, what='tick 0 once every expected node is ready')
    assert convert.stamp_to_ns(cables[0].header.stamp) == 0


def test_lockstep_runs_to_duration_and_is_deterministic_under_load(graph):
    g = graph(lockstep())
    first = record(g)
    g.diag(lambda p: p.value('finished') == 'true', 'finished on /diagnostics')
    assert g.probe.status.message == 'finished'
    assert g.probe.value('deadline_misses') == '0'
    assert g.probe.value('state') == 'running'
    assert float(g.probe.value('tick_rate_hz')) > 10.0
    response = g.call('safe_hold')
    assert response.success and 'finished' in response.message
    g.close()
    stop = threading.Event()

    def burn():
        while not stop.is_set():
            np.linalg.eigvals(np.random.default_rng(0).random((60, 60)))

    loader = threading.Thread(target=burn, daemon=True)
    loader.start()
    try:
        second = record(graph(lockstep()))
    finally:
        stop.set()
        loader.join()
    np.testing.assert_array_equal(first['stamp'], np.arange(0, 301) * MS)
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)
    assert np.all(np.isfinite(first['tension'])) and np.ptp(first['q']) > 0.0


def test_the_held_mask_goes_out_with_every_cables_measured_stamp(graph, tmp_path):
    """The held mask goes out with the stamp of every cables/measured tick it flags.

    A NaN reading of cable 7 over [0.1, 0.15) s: held (the last finite value again) and flagged
    on cables/held with the stamp of exactly those ticks; nothing else flagged.
    """
    scenario = tmp_path / 'nan.yaml'
    scenario.write_text('name: nan\nduration: 0.3\nseed: 7\ntrajectory: craft_8phase\n'
                        'collisions: []\nsensor_faults:\n'
                        '  - {cable: 7, kind: nan, start: 0.1, duration: 0.05}\n')
    g = graph(lockstep(scenario_file=str(scenario), expected_subscribers='cables/held=1'))
    flags = {}

    def on_held(msg):
        flags[convert.stamp_to_ns(msg.header.stamp)] = convert.joint_state_to_arrays(
            msg, names.CABLE_NAMES, ('effort',))['effort']
    g.probe.create_subscription(JointState, names.CABLES_HELD, on_held, qos.STREAM)
    run = record(g)
    g.spin_until(lambda: 300 * MS in flags, what='the held mask of the last tick')
    assert sorted(flags) == run['stamp'].tolist()
    held = np.array([flags[stamp] for stamp in run['stamp']])
    assert set(np.unique(held)) == {0.0, 1.0} and not held[:, :6].any() and not held[:, 7].any()
    held_ticks = np.flatnonzero(held[:, 6])
    np.testing.assert_array_equal(held_ticks, np.arange(held_ticks[0], held_ticks[0] + 50))
    assert held_ticks[0] == 100      # the tick stamped 0.1 s
    tension = run['tension'][:, 6]
    assert (tension[held_ticks] == tension[held_ticks[0] - 1]).all()


def test_clock_every_clock_period_and_on_the_last_tick(graph):
    from rosgraph_msgs.msg import Clock as ClockMsg
    g = graph(lockstep(duration=0.105, clock_period_ms=20.0))
    clocks = []
    g.probe.create_subscription(
        ClockMsg, names.CLOCK, lambda m: clocks.append(convert.stamp_to_ns(m.clock)), qos.CLOCK)
    g.spin_until(lambda: g.probe.finished and 105 * MS in clocks, what='last /clock')
    every_20_ms = {stamp * MS for stamp in (0, 20, 40, 60, 80, 100)}
    assert set(clocks) <= every_20_ms | {105 * MS}   # early ones may precede the match
    assert {60 * MS, 80 * MS, 100 * MS, 105 * MS} <= set(clocks)


def test_watchdog_trips_holds_and_resumes_only_on_request(graph):
    g = graph(lockstep(duration=5.0, lockstep_timeout_ms=25.0, watchdog_ms=10.0),
              answer=lambda stamp: not 50 * MS < stamp < 80 * MS)
    g.diag(lambda p: p.status.level == DiagnosticStatus.ERROR, 'watchdog trip on /diagnostics')
    assert g.probe.value('state') == 'tripped'
    assert g.probe.value('watchdog_trips') == '1'
    assert int(g.probe.value('deadline_misses')) >= 10
    g.spin_until(lambda: int(g.probe.value('refused_safe_hold') or 0) > 0,
                 what='commands refused while holding')
    tripped_at = g.controller.answered
    response = g.call('resume')
    assert response.success, response.message
    g.diag(lambda p: p.value('state') == 'running', 'running after resume')
    assert g.probe.status.level == DiagnosticStatus.OK
    assert g.controller.answered > tripped_at
    assert g.call('resume').success is False


def test_safe_hold_request_and_refused_commands_are_counted(graph):
    g = graph(lockstep(duration=5.0))
    g.spin_until(lambda: g.controller.answered >= 20 * MS, what='20 ticks')
    now = g.controller.answered
    g.controller.send(now, np.full(8, np.nan))
    g.controller.send(now, np.ones(7))
    g.controller.send(now, np.ones(8), names.CABLE_NAMES)
    g.controller.send(0, np.ones(8))
    g.controller.send(now + 10_000 * MS, np.ones(8))
    g.diag(lambda p: p.value('refused_unknown_name') == '1', 'refusals on /diagnostics')
    assert g.probe.value('refused_non_finite') == '1'
    assert g.probe.value('refused_wrong_length') == '1'
    assert int(g.probe.value('refused_out_of_order')) >= 1
    assert g.probe.value('refused_future_stamp') == '1'
    assert g.call('safe_hold').success
    g.diag(lambda p: p.value('state') == 'hold_requested', 'hold requested')
    assert g.probe.status.level == DiagnosticStatus.ERROR
    assert g.probe.value('watchdog_trips') == '0'
    assert g.call('resume').success
    g.diag(lambda p: p.value('state') == 'running', 'running after resume')


def test_realtime_holds_the_winches_until_a_command_arrives(graph):
    g = graph({'scenario_file': 'nominal', 'duration': 0.3, 'time_mode': 'realtime'},
              answer=lambda stamp: False)
    run = record(g)
    assert run['stamp'][-1] == 300 * MS and np.all(np.diff(run['stamp']) % MS == 0)
    assert np.max(np.abs(run['q'] - run['q'][0])) < 1e-3
    g.diag(lambda p: p.value('finished') == 'true', 'finished on /diagnostics')
    assert g.probe.value('state') == 'waiting' and g.probe.value('watchdog_trips') == '0'


def test_realtime_writes_its_loop_figures_to_the_stats_file(graph, tmp_path):
    stats_file = tmp_path / 'stats.json'
    g = graph({'scenario_file': 'nominal', 'duration': 0.3, 'time_mode': 'realtime',
               'stats_file': str(stats_file)})
    g.spin_until(lambda: g.probe.finished and stats_file.exists(), what='stats file on finish')
    g.diag(lambda p: p.value('finished') == 'true', 'finished on /diagnostics')
    assert g.probe.value('fresh_command_ratio') != ''
    stats = json.loads(stats_file.read_text())
    assert stats['time_mode'] == 'realtime' and stats['t'] == pytest.approx(0.3)
    assert stats['ticks'] == 300 and 0 < stats['commands_timed'] <= 301
    # how many ticks held a fresh command depends on the machine's load (none, once, with both
    # cores busy in CI): the figure is checked for what it is, the share of fresh ticks
    assert 0 <= stats['fresh_ticks'] <= stats['ticks']
    assert stats['fresh_command_ratio'] == pytest.approx(stats['fresh_ticks'] / stats['ticks'])
    assert 0.0 < stats['loop_latency_ms_p50'] <= stats['loop_latency_ms_p99']
    assert 0.0 <= stats['tick_lateness_ms_p50'] <= stats['tick_lateness_ms_max']


def test_finished_comes_with_the_answer_to_the_last_tick(graph):
    """A runner stops the cell on ``finished``: it must mean the chain answered the run."""
    last = 300 * MS
    g = graph(lockstep(), answer=lambda stamp_ns: stamp_ns != last)     # withhold the last
    g.spin_until(lambda: last in g.controller.joints and last in g.controller.cables,
                 what='the last tick published')
    for _ in range(30):
        g.executor.spin_once(timeout_sec=0.01)
    assert g.probe.finished is False            # published, not answered: not finished
    joints = g.controller.joints[last]
    g.controller.send(last, g.controller.law.torque(joints['position'], joints['velocity'],
                                                    g.controller.cables[last]['effort']))
    g.spin_until(lambda: g.probe.finished, what='finished once the last tick is answered')
    assert max(g.controller.joints) == last     # nothing stepped past the duration


def test_finished_comes_after_the_lockstep_timeout_without_an_answer(graph):
    last = 300 * MS
    g = graph(lockstep(lockstep_timeout_ms=200.0), answer=lambda stamp_ns: stamp_ns != last)
    g.spin_until(lambda: g.probe.finished, what='finished after the timeout')
    g.diag(lambda p: p.value('finished') == 'true', 'finished on /diagnostics')
    assert g.probe.value('deadline_misses') == '1'
    assert max(g.controller.joints) == last


def test_lockstep_times_every_answered_tick(graph, tmp_path):
    stats_file = tmp_path / 'stats.json'
    g = graph(lockstep(stats_file=str(stats_file)))
    record(g)
    g.spin_until(stats_file.exists, what='stats file on finish')
    stats = json.loads(stats_file.read_text())
    assert stats['time_mode'] == 'lockstep' and stats['ticks'] == 0
    # ticks 0..300: the answer to the last one is timed too (finished comes with it)
    assert stats['commands_timed'] == 301 and stats['loop_latency_ms_p50'] > 0.0


@pytest.fixture
def rt_target():
    """Start mock_rt_target in its own process; yield (process, port) per call."""
    started = []

    def start(*args):
        process = subprocess.Popen(
            [sys.executable, '-m', 'cdpr_hw_bridge.mock_rt_target', '--scenario', 'nominal',
             *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        started.append(process)
        line = process.stdout.readline()
        if 'listening on' not in line:
            process.kill()
            pytest.fail(f'mock_rt_target did not start: {line}{process.stderr.read()}')
        return process, int(line.split()[3].split(':')[1])

    yield start
    for process in started:
        process.terminate()
        process.wait(timeout=10)


def test_udp_lockstep_over_faulty_loopback_matches_the_in_process_sim(graph, rt_target):
    process, port = rt_target('--drop', '0.03', '--duplicate', '0.05', '--reorder', '0.03',
                              '--garbage', '0.05', '--fault-seed', '3')
    u = graph(lockstep(backend='udp', udp_target_port=port, udp_resend_ms=10.0,
                       udp_ground_truth=True))
    poses = []
    u.probe.create_subscription(PoseStamped, names.PLATFORM_POSE, poses.append, qos.STREAM)
    udp = record(u)
    u.spin_until(lambda: len(poses) >= 300, what='ground-truth poses from the target')
    u.diag(lambda p: p.value('finished') == 'true', 'finished on /diagnostics')
    counts = {kv.key: int(kv.value) for kv in u.probe.status.values
              if kv.key.startswith('udp_') or kv.key == 'target_timeouts'}
    u.close()
    sim = record(graph(lockstep()))
    np.testing.assert_array_equal(udp['stamp'], np.arange(0, 301) * MS)
    for key in sim:
        np.testing.assert_array_equal(udp[key], sim[key], err_msg=key)
    assert counts['udp_seq_lost'] > 0 and counts['udp_seq_duplicate'] > 0
    assert counts['udp_seq_reordered'] > 0 and counts['target_timeouts'] > 0
    assert sum(v for k, v in counts.items() if k.startswith('udp_refused_')) > 0
    process.terminate()
    summary = json.loads(process.communicate(timeout=10)[0].strip().splitlines()[-1])
    assert summary['injected_drop'] > 0 and summary['injected_reorder'] > 0
    assert summary['torques_applied'] == 300


def test_udp_realtime_streams_and_the_watchdog_trips_when_commands_stop(graph, rt_target):
    _, port = rt_target('--mode', 'realtime')
    g = graph({'backend': 'udp', 'time_mode': 'realtime', 'udp_target_port': port},
              answer=lambda stamp: stamp < 300 * MS)
    g.spin_until(lambda: g.controller.answered >= 200 * MS, what='200 ms of streamed ticks')
    g.diag(lambda p: p.value('state') == 'tripped', 'watchdog trip after the commands stop')
    assert g.probe.status.level == DiagnosticStatus.ERROR
    assert int(g.probe.value('udp_delivered')) > 300
    held = max(g.controller.joints)
    q = np.array([g.controller.joints[s]['position'] for s in sorted(g.controller.joints)
                  if s > held - 100 * MS])
    assert np.ptp(q, axis=0).max() < 1e-3, 'the holding law keeps the winches still'
