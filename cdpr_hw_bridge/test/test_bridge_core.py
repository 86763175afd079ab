"""Bridge core without rclpy; wall time is a scripted clock.

Tick scheduling per time mode and backend, watchdog, start gate, finish, held tensions, the
sim backend's cable-reading loss.
"""

from collections import deque
import subprocess
import sys
from typing import NamedTuple

from cdpr_hw_bridge.backends import build_simulator, SimBackend
from cdpr_hw_bridge.bridge_core import BridgeCore, Gate
from cdpr_hw_bridge.watchdog import HoldingLaw, SupervisorState
from cdpr_msgs_py.paths import config_file, resolve_named
import numpy as np
import pytest

MS = 1_000_000
TENSION = np.full(8, 20.0)
COMMAND = np.full(8, 1.5)


class Sample(NamedTuple):
    stamp_ns: int
    q: np.ndarray
    q_dot: np.ndarray
    tension_measured: np.ndarray


def sample(stamp_ns, tension=TENSION):
    return Sample(stamp_ns, np.full(8, 0.1), np.zeros(8), tension)


class Clock:
    """Scripted wall time [ns]."""

    def __init__(self):
        self.ns = 10_000 * MS

    def __call__(self):
        return self.ns

    def advance_ms(self, ms):
        self.ns += round(ms * MS)


class FakeBackend:
    """simulated: each submit produces the next tick at once; otherwise the test delivers."""

    name = 'fake'

    def __init__(self, simulated=True, lost=(), tensions=None):
        self.simulated = simulated
        self.lost = set(lost)
        self.tensions = tensions or {}
        self.queue = deque()
        self.latest = None
        self.submitted = []         # (answered stamp [ns], torque)
        self.state_requests = 0
        self.closed = False

    def start(self):
        if self.simulated:
            self.deliver(0)

    def deliver(self, stamp_ns):
        self.latest = sample(stamp_ns, self.tensions.get(stamp_ns, TENSION))
        self.queue.append(self.latest)

    def request_state(self):
        self.state_requests += 1
        if self.latest is not None:
            self.queue.append(self.latest)

    def submit(self, torque, answering_stamp_ns):
        self.submitted.append((answering_stamp_ns, np.array(torque)))
        if self.simulated:
            self.deliver(answering_stamp_ns + MS)

    def poll(self):
        return self.queue.popleft() if self.queue else None

    def cables_lost(self, stamp_ns):
        return stamp_ns in self.lost

    def counters(self):
        return {'sent': len(self.submitted)}

    def close(self):
        self.closed = True


class Outputs:
    """Records what the core hands to the node, in order."""

    def __init__(self):
        self.events = []
        self.measurements = []      # (stamp [ns], cables, clock, tension, held mask)

    def publish_measurement(self, s, held, cables, clock):
        self.events.append(('measurement', s.stamp_ns))
        self.measurements.append((s.stamp_ns, cables, clock, s.tension_measured.copy(),
                                  held.copy()))

    def publish_tension_status(self):
        self.events.append(('tension',))

    def deadline_missed(self, stamp_ns, last_tick):
        self.events.append(('miss', stamp_ns, last_tick))

    def run_finished(self, stamp_ns):
        self.events.append(('finished', stamp_ns))

    @property
    def stamps(self):
        return [m[0] for m in self.measurements]


def make(backend=None, start=True, **settings):
    """(core, backend, outputs, clock); started: activated and ticking."""
    backend = backend or FakeBackend()
    outputs, clock = Outputs(), Clock()
    holding = HoldingLaw(np.full(8, 0.05), np.full(8, 10.0), kp=50.0, kd=1.0)
    settings = {'lockstep': True, 'watchdog_ms': 10.0, 'duration_s': 0.0,
                'clock_period_ms': 10.0, 'lockstep_timeout_ms': 50.0, 'resend_ms': 20.0,
                'poll_ms': 0.5, 'gate_wait_s': 1.0, **settings}
    core = BridgeCore(backend, holding, outputs, clock=clock, **settings)
    if start:
        core.activate()
        core.start_ticking()
    return core, backend, outputs, clock


def holding_torque(core):
    current = core.current
    return core.supervisor.holding.torque(current.q, current.q_dot, current.tension_measured)


def test_the_core_does_not_import_rclpy():
    code = 'import sys, cdpr_hw_bridge.bridge_core; sys.exit("rclpy" in sys.modules)'
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


def test_lockstep_advances_exactly_one_tick_per_admitted_command():
    core, backend, outputs, clock = make()
    assert outputs.stamps == [0] and core.ticking
    for k in range(5):
        assert core.command(k * MS, COMMAND) is None
        assert outputs.stamps[-1] == (k + 1) * MS and len(backend.submitted) == k + 1
    assert core.command(5 * MS, COMMAND) is None
    assert core.command(5 * MS, COMMAND) == 'out_of_order'     # the same answer again
    assert core.command(3 * MS, COMMAND) == 'out_of_order'     # an answer back in time
    assert core.command(7 * MS, COMMAND) == 'future_stamp'
    assert outputs.stamps == [k * MS for k in range(7)] and len(backend.submitted) == 6
    clock.advance_ms(49.0)
    core.on_timer()                                 # within the lockstep timeout: nothing
    assert outputs.stamps[-1] == 6 * MS and core.deadline_misses == 0
    np.testing.assert_array_equal(backend.submitted[-1][1], COMMAND)


def test_a_stale_command_triggers_the_safe_hold_after_the_watchdog_time():
    """Real time: the last command is held for the watchdog's 10 ticks, then the holding law."""
    core, backend, outputs, clock = make(lockstep=False)
    assert core.command(0, COMMAND) is None         # answers tick 0: steps at once
    for _ in range(12):
        clock.advance_ms(1.0)
        core.on_timer()
    torques = [torque for _, torque in backend.submitted]
    assert [stamp for stamp, _ in backend.submitted] == [k * MS for k in range(12)]
    for torque in torques[:10]:
        np.testing.assert_array_equal(torque, COMMAND)
    np.testing.assert_allclose(torques[10], holding_torque(core))
    assert core.supervisor.state is SupervisorState.TRIPPED and core.supervisor.trips == 1
    level, message, values = core.status()
    assert level == 'ERROR' and 'no valid torque command for 10 ticks' in message
    assert values['state'] == 'tripped' and values['watchdog_trips'] == '1'
    assert core.command(12 * MS, COMMAND) == 'safe_hold'
    assert core.request_hold() == (True, 'safe hold (tripped)')     # a trip stays a trip
    assert core.supervisor.resume()[0]
    clock.advance_ms(1.0)
    core.on_timer()
    assert core.command(13 * MS, COMMAND) is None
    assert core.supervisor.state is SupervisorState.RUNNING


def test_lockstep_deadline_miss_holds_then_trips_the_watchdog():
    core, backend, outputs, clock = make(lockstep_timeout_ms=50.0, watchdog_ms=3.0)
    assert core.command(0, COMMAND) is None
    for k in range(1, 4):
        clock.advance_ms(50.0)
        core.on_timer()
        assert outputs.events[-2] == ('miss', k * MS, False)
        assert outputs.stamps[-1] == (k + 1) * MS
    assert core.deadline_misses == 3
    np.testing.assert_array_equal(backend.submitted[2][1], COMMAND)   # zero-order hold
    assert core.supervisor.state is SupervisorState.TRIPPED


def test_a_late_realtime_tick_advances_one_tick_and_counts_the_skipped_ones():
    """A wall-time jump (a timer call 5 ms late): sim time lags, it does not jump."""
    core, backend, outputs, clock = make(lockstep=False)
    clock.advance_ms(1.0)
    core.on_timer()
    assert outputs.stamps == [0, MS] and core.deadline_misses == 0
    clock.advance_ms(5.0)
    core.on_timer()
    assert outputs.stamps == [0, MS, 2 * MS] and core.deadline_misses == 4
    assert core.loop_stats.summary()['tick_lateness_ms_max'] == pytest.approx(4.0)


def test_the_start_gate_wait_counts_no_skipped_tick():
    """The real-time tick's lateness runs from the first tick, not from activate."""
    core, backend, outputs, clock = make(lockstep=False, start=False)
    core.activate()
    clock.advance_ms(250.0)                 # the start gate waits for the other nodes
    core.start_ticking()
    clock.advance_ms(1.0)
    core.on_timer()
    summary = core.loop_stats.summary()
    assert summary['skipped_ticks'] == 0
    assert summary['tick_lateness_ms_max'] == pytest.approx(0.0)


def test_realtime_steps_at_once_on_an_answer_and_the_tick_only_publishes():
    core, backend, outputs, clock = make(lockstep=False)
    assert core.command(0, COMMAND) is None
    assert len(backend.submitted) == 1 and outputs.stamps == [0]    # stepped, not published
    clock.advance_ms(1.0)
    core.on_timer()
    assert len(backend.submitted) == 1 and outputs.stamps == [0, MS]
    assert core.loop_stats.summary()['fresh_ticks'] == 1


def test_lockstep_start_up_publishes_tick_0_again_until_answered():
    core, backend, outputs, clock = make()
    for _ in range(3):
        clock.advance_ms(99.0)
        core.on_timer()
        clock.advance_ms(1.0)
        core.on_timer()
    assert outputs.stamps == [0, 0, 0, 0] and backend.submitted == []
    assert core.deadline_misses == 0
    assert core.command(0, COMMAND) is None and outputs.stamps[-1] == MS


def test_udp_lockstep_resends_an_unanswered_torque():
    backend = FakeBackend(simulated=False)
    core, _, outputs, clock = make(backend=backend, resend_ms=20.0)
    assert outputs.stamps == []                     # nothing from the target yet
    clock.advance_ms(100.0)
    core.on_timer()
    assert backend.state_requests == 1
    backend.deliver(0)
    core.on_timer()
    assert outputs.stamps == [0]
    assert core.command(0, COMMAND) is None and len(backend.submitted) == 1
    clock.advance_ms(19.0)
    core.on_timer()
    assert len(backend.submitted) == 1
    clock.advance_ms(1.0)
    core.on_timer()
    assert backend.submitted[1][0] == 0 and core.target_timeouts == 1
    backend.deliver(MS)
    core.on_timer()
    assert outputs.stamps == [0, MS] and core.status()[2]['udp_sent'] == '2'


def test_udp_realtime_answers_every_streamed_measurement():
    backend = FakeBackend(simulated=False)
    core, _, outputs, clock = make(backend=backend, lockstep=False)
    for k in range(3):
        backend.deliver(k * MS)
    core.on_timer()
    assert outputs.stamps == [0, MS, 2 * MS]
    assert [stamp for stamp, _ in backend.submitted] == [0, MS, 2 * MS]
    assert not any(clock_due for _, _, clock_due, _, _ in outputs.measurements)   # no /clock


def test_the_run_finishes_with_the_answer_to_the_duration_tick():
    core, backend, outputs, clock = make(duration_s=0.003)
    for k in range(3):
        core.command(k * MS, COMMAND)
    assert outputs.stamps[-1] == 3 * MS and not core.finished
    assert core.command(3 * MS, COMMAND) is None
    assert core.finished and outputs.events[-1] == ('finished', 3 * MS)
    assert len(backend.submitted) == 3              # nothing stepped past the duration
    core.on_timer()
    assert outputs.stamps[-1] == 3 * MS
    assert core.request_hold() == (True, 'run finished: the bridge no longer drives the '
                                   'winches')
    assert core.supervisor.state is SupervisorState.RUNNING
    assert [m[2] for m in outputs.measurements] == [True, False, False, True]   # /clock


def test_the_run_finishes_a_lockstep_timeout_after_an_unanswered_last_tick():
    core, backend, outputs, clock = make(duration_s=0.001, lockstep_timeout_ms=50.0)
    core.command(0, COMMAND)
    clock.advance_ms(49.0)
    core.on_timer()
    assert not core.finished
    clock.advance_ms(1.0)
    core.on_timer()
    assert core.finished and core.deadline_misses == 1
    assert outputs.events[-2:] == [('miss', MS, True), ('finished', MS)]


def test_the_start_gate_waits_then_times_out():
    core, backend, outputs, clock = make(start=False, gate_wait_s=1.0)
    core.activate()
    assert core.gate(False) is Gate.WAIT
    assert core.gate(True) is Gate.OPEN
    clock.advance_ms(999.0)
    assert core.gate(False) is Gate.WAIT
    clock.advance_ms(1.0)
    assert core.gate(False) is Gate.TIMED_OUT
    assert outputs.stamps == [] and not core.ticking
    core.start_ticking()
    assert outputs.stamps == [0] and core.ticking


def test_a_command_before_activation_is_not_taken_and_activate_forgets_the_run():
    core, backend, outputs, clock = make(start=False)
    assert not core.ticking
    core.activate()
    core.start_ticking()
    core.command(0, COMMAND)
    assert core.stop() and backend.closed and not core.stop()
    core.activate()
    assert core.supervisor.state is SupervisorState.WAITING
    assert core.current is None and core.ticks == 0 and not core.finished


def test_a_non_finite_tension_is_held_flagged_with_its_tick_and_announced():
    nan = TENSION.copy()
    nan[2] = np.nan
    core, backend, outputs, clock = make(backend=FakeBackend(tensions={MS: nan}))
    core.command(0, COMMAND)
    assert outputs.events[-2:] == [('tension',), ('measurement', MS)]
    np.testing.assert_array_equal(outputs.measurements[-1][3], TENSION)
    assert not outputs.measurements[0][4].any()
    assert outputs.measurements[-1][4].tolist() == [i == 2 for i in range(8)]
    level, message, values = core.tension_status()
    assert level == 'WARN' and values == {'stamp_ns': str(MS), 'held_cables': '3',
                                          'nonfinite_readings': '1'}
    core.command(MS, COMMAND)
    assert outputs.events[-2:] == [('tension',), ('measurement', 2 * MS)]
    assert core.tension_status()[0] == 'OK' and not outputs.measurements[-1][4].any()


def test_a_lost_cable_reading_is_not_published_and_counted():
    core, backend, outputs, clock = make(backend=FakeBackend(lost={MS}))
    core.command(0, COMMAND)
    core.command(MS, COMMAND)
    assert [m[1] for m in outputs.measurements] == [True, False, True]
    assert core.measured_dropped == 1 and core.status()[2]['measured_dropped'] == '1'


def test_a_parameter_change_of_the_lockstep_timeout_applies_at_once():
    core, backend, outputs, clock = make(lockstep_timeout_ms=1000.0)
    core.command(0, COMMAND)
    core.lockstep_timeout_ms = 5.0
    clock.advance_ms(5.0)
    core.on_timer()
    assert core.deadline_misses == 1


@pytest.fixture(scope='module')
def simulator():
    return build_simulator(str(config_file('cdpr_bringup', 'craft.yaml')), '',
                           str(resolve_named('scenario', 'nominal')), -1)[0]


def lost_ticks(simulator, ratio, seed, ticks=200):
    """Stamps [ns] of the ticks whose cable readings the sim backend loses."""
    backend = SimBackend(simulator, ratio, seed)
    backend.start()
    lost = []
    for k in range(ticks):
        stamp_ns = backend.poll().stamp_ns
        assert stamp_ns == k * MS
        if backend.cables_lost(stamp_ns):
            lost.append(stamp_ns)
        backend.submit(np.zeros(8), stamp_ns)
    return lost


def test_the_sim_backend_loses_the_configured_share_of_cable_readings(simulator):
    lost = lost_ticks(simulator, 0.2, seed=3)
    assert 20 <= len(lost) <= 60
    assert lost == lost_ticks(simulator, 0.2, seed=3)
    assert lost != lost_ticks(simulator, 0.2, seed=4)
    assert lost_ticks(simulator, 0.0, seed=3) == []
    with pytest.raises(ValueError, match='cables_loss_ratio'):
        SimBackend(simulator, 1.0)


def test_lockstep_in_safe_hold_answers_each_tick_with_the_holding_law():
    core, backend, outputs, clock = make()
    core.command(0, COMMAND)
    assert core.request_hold() == (True, 'safe hold (hold_requested)')
    assert core.command(MS, COMMAND) == 'safe_hold'
    assert outputs.stamps[-1] == 2 * MS
    np.testing.assert_allclose(backend.submitted[-1][1], 0.05 * TENSION)
    assert core.status()[0] == 'ERROR'
