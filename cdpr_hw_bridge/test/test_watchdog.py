"""Command supervisor: admission reasons, watchdog trip, explicit resume, holding law."""

from cdpr_hw_bridge.watchdog import CommandSupervisor, HoldingLaw, SupervisorState
import numpy as np
import pytest

MS = 1_000_000
Q = np.linspace(0.1, 0.8, 8)
Q_DOT = np.zeros(8)
TENSION = np.full(8, 20.0)


def supervisor(lockstep=True, ticks=10):
    holding = HoldingLaw(np.full(8, 0.05), np.full(8, 10.0), kp=50.0, kd=1.0)
    return CommandSupervisor(holding, ticks, lockstep)


def test_holding_law_balances_tension_and_pulls_back():
    law = HoldingLaw(np.full(8, 0.05), np.full(8, 10.0), kp=50.0, kd=1.0)
    law.capture(Q)
    np.testing.assert_allclose(law.torque(Q, Q_DOT, TENSION), 0.05 * TENSION)
    unwound = law.torque(Q - 0.01, Q_DOT, TENSION)
    np.testing.assert_allclose(unwound, 0.05 * TENSION + 0.5)
    assert np.all(law.torque(Q - 1.0, Q_DOT, TENSION) == 10.0)


def test_waits_with_holding_law_then_runs_the_command():
    sup = supervisor()
    assert sup.state is SupervisorState.WAITING
    np.testing.assert_allclose(sup.torque_for_tick(Q, Q_DOT, TENSION), 0.05 * TENSION)
    command = np.full(8, 1.5)
    assert sup.admit(0, command, current_stamp_ns=0) is None
    assert sup.state is SupervisorState.RUNNING
    np.testing.assert_array_equal(sup.torque_for_tick(Q, Q_DOT, TENSION), command)


@pytest.mark.parametrize('stamp, torque, reason', [
    (1 * MS, np.ones(7), 'wrong_length'),
    (1 * MS, np.array([0, 0, np.nan, 0, 0, 0, 0, 0.0]), 'non_finite'),
    (1 * MS, np.array([0, -np.inf, 0, 0, 0, 0, 0, 0.0]), 'non_finite'),
    (0, np.ones(8), 'out_of_order'),
    (2 * MS, np.ones(8), 'future_stamp'),
])
def test_refusals_are_counted_by_reason_and_never_applied(stamp, torque, reason):
    sup = supervisor()
    assert sup.admit(0, np.zeros(8), 0) is None
    assert sup.admit(stamp, torque, current_stamp_ns=1 * MS) == reason
    assert sup.refused == {reason: 1}
    np.testing.assert_array_equal(sup.torque_for_tick(Q, Q_DOT, TENSION), np.zeros(8))


@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')
def test_finite_values_whose_sum_overflows_are_admitted():
    sup = supervisor()
    huge = np.full(8, 1e308)
    assert sup.admit(0, huge, current_stamp_ns=0) is None
    np.testing.assert_array_equal(sup.torque_for_tick(Q, Q_DOT, TENSION), huge)


def test_lockstep_refuses_a_late_answer_realtime_takes_it():
    lock, real = supervisor(lockstep=True), supervisor(lockstep=False)
    assert lock.admit(1 * MS, np.ones(8), current_stamp_ns=3 * MS) == 'late'
    assert real.admit(1 * MS, np.ones(8), current_stamp_ns=3 * MS) is None


def test_watchdog_trips_after_the_timeout_and_needs_resume():
    sup = supervisor(ticks=10)
    sup.admit(0, np.full(8, 2.0), 0)
    sup.torque_for_tick(Q, Q_DOT, TENSION)
    for _ in range(9):
        sup.torque_for_tick(Q, Q_DOT, TENSION)
        assert not sup.holding_position
    sup.torque_for_tick(Q, Q_DOT, TENSION)
    assert sup.state is SupervisorState.TRIPPED and sup.trips == 1
    assert 'no valid torque command' in sup.hold_reason
    assert sup.admit(11 * MS, np.full(8, 2.0), 11 * MS) == 'safe_hold'
    np.testing.assert_allclose(sup.torque_for_tick(Q, Q_DOT, TENSION), 0.05 * TENSION)
    ok, message = sup.resume()
    assert ok and sup.state is SupervisorState.WAITING, message
    assert sup.admit(12 * MS, np.full(8, 3.0), 12 * MS) is None
    np.testing.assert_array_equal(sup.torque_for_tick(Q, Q_DOT, TENSION), np.full(8, 3.0))
    assert sup.resume()[0] is False


def test_fresh_commands_keep_the_watchdog_quiet():
    sup = supervisor(ticks=2)
    for k in range(50):
        assert sup.admit(k * MS, np.ones(8), k * MS) is None
        sup.torque_for_tick(Q, Q_DOT, TENSION)
    assert sup.state is SupervisorState.RUNNING and sup.trips == 0


def test_requested_hold_holds_where_it_was_requested():
    sup = supervisor()
    sup.admit(0, np.ones(8), 0)
    sup.torque_for_tick(Q, Q_DOT, TENSION)
    sup.request_hold('controller lost its inputs')
    assert sup.state is SupervisorState.HOLD_REQUESTED and sup.trips == 0
    sup.torque_for_tick(Q, Q_DOT, TENSION)
    moved = sup.torque_for_tick(Q + 0.01, Q_DOT, TENSION)
    np.testing.assert_allclose(moved, 0.05 * TENSION - 50.0 * 0.01)


def test_bad_construction_is_refused():
    with pytest.raises(ValueError, match='watchdog_ticks'):
        supervisor(ticks=0)
    with pytest.raises(ValueError, match='hold gains'):
        HoldingLaw(np.ones(8), np.ones(8), kp=-1.0, kd=0.0)
