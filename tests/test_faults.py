"""Fault injection on the whole cell (real processes over DDS, lockstep).

A node is killed with SIGKILL mid-run and the rest of the cell must react as documented.

- controller killed -> hw_bridge trips its watchdog and reports safe hold (ERROR,
  state `tripped`) and nothing non-finite was ever published;
- monitor or arbiter killed -> the controller carries on (torque commands keep coming, the
  lockstep keeps ticking, each tick held after `management_timeout_ms`), reports WARN with
  `management_misses` on /diagnostics; restarted, the node resumes and the misses stop;
- arbiter or monitor restarted while a cable is managed -> it picks the management up from the
  live peer's latched topic: the cable stays relieved, no second management, the end and the
  recovery still come;
- 5 % of cables/measured dropped at the bridge -> the push is still detected, identified and
  managed (lockstep continues: the lost ticks cost the controller a management wait).
"""

import json
import time

from cdpr_msgs_py import names
from diagnostic_msgs.msg import DiagnosticStatus
from fault_utils import cell_specs, CellUnderTest, non_finite_in, stamp_ns
from geometry_msgs.msg import PoseStamped
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
CELL = ['hw_bridge', 'controller', 'monitor', 'arbiter']
LOCKSTEP_TIMEOUT_MS = 200.0    # bridge: a dead controller costs 200 ms wall per tick (a live one
#                               answers well within it, also on a loaded machine)
WATCHDOG_MS = 10.0             # bridge default: 10 ticks without a valid command
MANAGEMENT_TIMEOUT_MS = 20.0   # controller: wait per tick for a missing management command
INPUT_TIMEOUT_MS = 1000.0      # controller: wall time without joint states before it holds,
SAFE_HOLD_AFTER_MS = 10000.0   # ... and before it asks the bridge for safe hold (100 / 2000 ms by
#                               default: once, on a loaded machine, a starved controller asked
#                               for safe hold while a collision node was down; here the bridge's
#                               own watchdog is what the tests exercise)
NOMINAL_CEILING_8_N = 100.0   # robot tau_max of cable 8 [N]
RECOVERY_S = 2.0               # monitor and arbiter: shorter recovery, shorter test
LOSS_RATIO = 0.05              # the loss rate the core study supports fully (bench_loss.py)
STREAMS = {names.TORQUE_COMMAND: JointState, names.WINCH_JOINT_STATES: JointState,
           names.CABLES_MEASURED: JointState, names.CABLES_DESIRED: JointState,
           names.MANAGEMENT_COMMAND: JointState, names.DESIRED_POSE: PoseStamped,
           names.PLATFORM_POSE: PoseStamped, names.COLLISION_RESIDUALS: Float64MultiArray}


def _fault_cell(scenario: str, tmp_path, overrides: dict | None = None) -> CellUnderTest:
    """Return the cell of ``scenario`` with the fault tests' timing and per-node ``overrides``.

    The timing: LOCKSTEP_TIMEOUT_MS, WATCHDOG_MS, MANAGEMENT_TIMEOUT_MS, INPUT_TIMEOUT_MS,
    SAFE_HOLD_AFTER_MS.
    """
    timing = {'hw_bridge': {'lockstep_timeout_ms': LOCKSTEP_TIMEOUT_MS,
                            'watchdog_ms': WATCHDOG_MS},
              'controller': {'management_timeout_ms': MANAGEMENT_TIMEOUT_MS,
                             'input_timeout_ms': INPUT_TIMEOUT_MS,
                             'safe_hold_after_ms': SAFE_HOLD_AFTER_MS}}
    for node, values in (overrides or {}).items():
        timing[node] = {**timing.get(node, {}), **values}
    return CellUnderTest(cell_specs(scenario, tmp_path, timing), tmp_path)


@pytest.fixture
def cell(tmp_path):
    cell = _fault_cell('fault_hold', tmp_path)
    try:
        watcher = cell.start_and_activate(STREAMS)
        torque = cell.streams[names.TORQUE_COMMAND]
        mgmt = cell.streams[names.MANAGEMENT_COMMAND]
        watcher.wait_until(lambda: len(torque) >= 100 and len(mgmt) >= 50, 60,
                           '100 lockstep ticks with management', cell.group.check_alive)
        yield cell
    finally:
        cell.close()


def _only(*topics: str) -> dict[str, type]:
    """Return the STREAMS entries of ``topics``.

    A test that checks no stream for non-finite values watches only what it reads, so the watcher
    takes no CPU from the cell it waits on.
    """
    return {topic: STREAMS[topic] for topic in topics}


def _count(cell, topic):
    return len(cell.streams[topic])


def _assert_all_finite(cell):
    for topic in STREAMS:
        bad = non_finite_in(cell.streams[topic])
        assert not bad, f'{topic}: non-finite values published: {bad[:5]}'


def test_controller_killed_bridge_enters_safe_hold(cell):
    watcher = cell.watcher
    bridge = 'cdpr/hw_bridge'
    assert cell.status_values(bridge).get('watchdog_trips', '0') == '0'
    cell.kill('controller')
    killed_at = time.monotonic()
    last_command = stamp_ns(cell.streams[names.TORQUE_COMMAND][-1])
    # Watchdog: WATCHDOG_MS ticks, each LOCKSTEP_TIMEOUT_MS of wall without an answer; the
    # bridge reports at 1 Hz.
    bound_s = WATCHDOG_MS * LOCKSTEP_TIMEOUT_MS * 1e-3 + 1.0 + 2.0
    watcher.wait_until(lambda: cell.status_values(bridge).get('state') == 'tripped', 15,
                       'hw_bridge safe hold', lambda: cell.check_alive(['hw_bridge']))
    assert time.monotonic() - killed_at < bound_s + 5.0
    status = cell.diagnostics[bridge]
    values = cell.status_values(bridge)
    assert status.level == DiagnosticStatus.ERROR
    assert int(values['watchdog_trips']) == 1
    assert int(values['deadline_misses']) >= WATCHDOG_MS
    # The bridge keeps publishing measurements while it holds; they stay finite.
    ticks = _count(cell, names.WINCH_JOINT_STATES)
    watcher.wait_until(lambda: _count(cell, names.WINCH_JOINT_STATES) > ticks + 5, 10,
                       'measurements during safe hold', lambda: cell.check_alive(['hw_bridge']))
    assert stamp_ns(cell.streams[names.WINCH_JOINT_STATES][-1]) > last_command
    _assert_all_finite(cell)


@pytest.mark.parametrize('victim', ['arbiter', 'monitor'])
def test_collision_node_killed_controller_carries_on_then_resumes(cell, victim):
    watcher = cell.watcher
    controller = 'cdpr/controller'
    alive = [n for n in CELL if n != victim]
    cell.kill(victim)
    # Lockstep keeps ticking on held management commands. What was in flight lands first (an
    # arbiter that lagged works through its queued residuals): wait until the management
    # count has not moved over 200 torque commands.
    seen = {'management': -1, 'torque': 0}

    def settled() -> bool:
        management, torque = (_count(cell, names.MANAGEMENT_COMMAND),
                              _count(cell, names.TORQUE_COMMAND))
        if management != seen['management']:
            seen.update(management=management, torque=torque)
        return torque > seen['torque'] + 200
    watcher.wait_until(settled, 60, f'torque commands without the {victim}',
                       lambda: cell.check_alive(alive))
    killed_commands = seen['management']
    watcher.wait_until(
        lambda: int(cell.status_values(controller).get('management_misses', '0')) > 10, 10,
        'the controller reporting management misses', lambda: cell.check_alive(alive))
    assert cell.diagnostics[controller].level == DiagnosticStatus.WARN
    assert _count(cell, names.MANAGEMENT_COMMAND) == killed_commands
    assert cell.status_values('cdpr/hw_bridge').get('state') == 'running'

    cell.restart(victim)
    watcher.wait_for_nodes([f'/cdpr/{victim}'], 30, lambda: cell.check_alive(CELL))
    commands = _count(cell, names.MANAGEMENT_COMMAND)
    watcher.wait_until(lambda: _count(cell, names.MANAGEMENT_COMMAND) > commands + 100, 30,
                       f'management commands after restarting the {victim}',
                       lambda: cell.check_alive(CELL))
    # Resumed: ticks are paired with fresh commands again. Without the node every tick was a
    # miss; now (a loaded machine may still miss a few 20 ms waits) most ticks are not.
    misses = int(cell.status_values(controller)['management_misses'])
    torque = _count(cell, names.TORQUE_COMMAND)
    watcher.wait_until(lambda: _count(cell, names.TORQUE_COMMAND) > torque + 300, 30,
                       '300 more ticks after the restart', lambda: cell.check_alive(CELL))
    ticks = _count(cell, names.TORQUE_COMMAND) - torque
    before = cell.diagnostics[controller]
    watcher.wait_until(lambda: cell.diagnostics[controller] is not before, 5,
                       'a fresh controller diagnostics report', lambda: cell.check_alive(CELL))
    new_misses = int(cell.status_values(controller)['management_misses']) - misses
    print(f'{victim} restarted: {new_misses} management misses in about {ticks} ticks')
    assert new_misses < 0.25 * ticks, (new_misses, ticks)
    stamps = [stamp_ns(m) for m in cell.streams[names.MANAGEMENT_COMMAND][-50:]]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    _assert_all_finite(cell)


def test_restarted_arbiter_keeps_the_collided_cable_relieved(tmp_path):
    cell = _fault_cell('fault_push', tmp_path)
    nominal = NOMINAL_CEILING_8_N
    try:
        watcher = cell.start_and_activate(_only(names.MANAGEMENT_COMMAND, names.TORQUE_COMMAND))
        mgmt = cell.streams[names.MANAGEMENT_COMMAND]
        # managing: the ceiling of cable 8 lowered (10 N below nominal) 300 ticks ago, so the
        # monitor's 10 Hz state (sim time) carries the arbiter's command

        def managed_for(ticks):
            low = next((i for i, m in enumerate(mgmt) if m.effort[7] < nominal - 10.0), None)
            return low is not None and len(mgmt) > low + ticks
        watcher.wait_until(lambda: managed_for(300), 90, 'the ceiling of cable 8 lowered',
                           cell.group.check_alive)
        cell.kill('arbiter')
        before = len(mgmt)
        last_before = mgmt[-1].effort[7]
        torque = _count(cell, names.TORQUE_COMMAND)
        # the monitor's 10 Hz state (sim time) carries the last command heard
        watcher.wait_until(lambda: _count(cell, names.TORQUE_COMMAND) > torque + 150, 30,
                           'ticks without the arbiter', lambda: cell.check_alive(CELL[:3]))
        cell.restart('arbiter')
        watcher.wait_until(lambda: len(mgmt) > before + 300, 60,
                           'management commands after restarting the arbiter',
                           lambda: cell.check_alive(CELL))
    finally:
        cell.close()
    ceilings = [m.effort[7] for m in mgmt]
    first_low = next(i for i, c in enumerate(ceilings) if c < nominal - 1.0)
    after = ceilings[before:]
    print(f'ceiling of cable 8: {last_before:.2f} N at the kill, {after[0]:.2f} N on the first '
          f'command after the restart, {after[-1]:.2f} N {len(after)} commands later')
    assert max(ceilings[first_low:]) < nominal - 1.0, 'the ceiling went back up to nominal'
    assert after[0] <= last_before + 0.5, (after[0], last_before)
    assert all(b <= a + 1e-6 for a, b in zip(after, after[1:])), 'the ceiling rose again'
    events = [e['event'] for e in map(json.loads, (tmp_path / 'events.jsonl').read_text()
                                      .splitlines())]
    assert events.count('management_started') == 1, events


def _events(path):
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def test_restarted_monitor_rebuilds_the_managed_cable_and_the_end_still_comes(tmp_path):
    recovery = {'recovery_time_s': RECOVERY_S}
    cell = _fault_cell('fault_push_end', tmp_path, {'monitor': recovery, 'arbiter': recovery})
    nominal = NOMINAL_CEILING_8_N
    events_file = tmp_path / 'events.jsonl'
    try:
        watcher = cell.start_and_activate(_only(names.MANAGEMENT_COMMAND))
        mgmt = cell.streams[names.MANAGEMENT_COMMAND]
        # managing (the push lasts to 3.3 s): the ceiling of cable 8 on its way down
        watcher.wait_until(lambda: mgmt and mgmt[-1].effort[7] < nominal - 2.0, 60,
                           'the ceiling of cable 8 lowered', cell.group.check_alive)
        cell.kill('monitor')
        killed_at = stamp_ns(mgmt[-1])
        cell.restart('monitor')
        # the event file and the command stream arrive apart: wait for both
        watcher.wait_until(lambda: 'recovered' in [e['event'] for e in _events(events_file)]
                           and abs(mgmt[-1].effort[7] - nominal) < 1e-4, 60,
                           'recovered after restarting the monitor',
                           lambda: cell.check_alive(CELL))
        log = (tmp_path / 'logs' / 'monitor.log').read_text()
    finally:
        cell.close()
    events = _events(events_file)
    kinds = [e['event'] for e in events]
    # what a failure needs to be understood (the outcome depends on where the restart falls)
    story = '\n'.join([f'monitor killed at {killed_at * 1e-9:.3f} s; events:',
                       *(f"  {e['t']:.3f} {e['event']} cable={e.get('cable')}" for e in events),
                       'monitor log (end):', *log.splitlines()[-25:]])
    print(story)
    for kind in ('collision_detected', 'management_started', 'collision_ended', 'recovered'):
        assert kinds.count(kind) == 1, f'{kind} not once\n{story}'
    ended = next(e for e in events if e['event'] == 'collision_ended')
    assert ended['cable'] == 8 and ended['t'] > killed_at * 1e-9, story
    assert 'restored the records of the managed cables 8 (managing' in log, story
    managed = [(stamp_ns(m), m.effort[7]) for m in mgmt]
    first_low = next(i for i, (_, c) in enumerate(managed) if c < nominal - 1.0)
    until_end = [c for stamp, c in managed[first_low:] if stamp < ended['t'] * 1e9]
    assert all(b <= a + 1e-6 for a, b in zip(until_end, until_end[1:])), \
        'the ceiling rose before the end'
    assert max(c for _, c in managed) <= nominal and managed[-1][1] == pytest.approx(nominal)


def test_push_detected_identified_and_managed_with_lost_measurements(tmp_path):
    cell = _fault_cell('fault_push_end', tmp_path,
                       {'hw_bridge': {'drop_measured_ratio': LOSS_RATIO, 'drop_seed': 3}})
    events_file = tmp_path / 'events.jsonl'
    try:
        watcher = cell.start_and_activate(_only(names.CABLES_MEASURED, names.WINCH_JOINT_STATES))
        watcher.wait_until(lambda: 'classified' in [e['event'] for e in _events(events_file)],
                           40, 'the push classified', lambda: cell.check_alive(CELL))
        watcher.wait_until(lambda: int(cell.status_values('cdpr/hw_bridge').get(
            'measured_dropped', '0')) > 0, 10, 'the bridge reporting its drops',
            lambda: cell.check_alive(CELL))
        measured = len(cell.streams[names.CABLES_MEASURED])
        ticks = len(cell.streams[names.WINCH_JOINT_STATES])
    finally:
        cell.close()
    events = _events(events_file)
    kinds = [e['event'] for e in events]
    print(f'{1 - measured / ticks:.3f} of cables/measured lost over {ticks} ticks; {kinds}')
    assert 0.5 * LOSS_RATIO < 1 - measured / ticks < 2 * LOSS_RATIO
    # release_limited (the pose cannot hold cable 8 at 1 N there) may come before the start
    steps = [k for k in kinds if k != 'release_limited']
    assert steps[:3] == ['collision_detected', 'cable_identified', 'management_started'], kinds
    assert events[0]['t'] > 1.0 and events[1]['cable'] == 8 and events[2]['cable'] == 8
