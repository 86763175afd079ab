"""The whole-chain benchmark draws the suite the README describes and scores what happened."""

from cdpr_bringup.bench_safety import (
    DT, HANDS, partner, safety_case, SafetyCase, score_case, summarise
)
from cdpr_msgs_py.scenario import Contact
import numpy as np
import pytest


def test_partners_are_the_diagonal_pairs():
    assert [partner(c) for c in range(1, 9)] == [5, 6, 7, 8, 1, 2, 3, 4]


def test_the_suite_covers_every_cable_hand_and_kind():
    cases = [safety_case(index, seed=3) for index in range(48)]
    firsts = [case.contacts[0] for case in cases]
    assert {(c.cable, c.hand) for c in firsts} == {(k, h) for k in range(1, 9) for h in HANDS}
    for contact, case in zip(firsts, cases):
        assert 0.1 <= contact.position <= 0.9
        assert 0.05 <= contact.rise and contact.rise + contact.release <= contact.duration <= 8.0
        if contact.hand == 'force':
            assert 3.0 <= contact.force <= 25.0 and case.target_excess_n[0] is None
        else:
            assert contact.depth > 0.0 and 8.0 <= case.target_excess_n[0] <= 60.0
        if contact.hand == 'compliant':
            assert 200.0 <= contact.stiffness <= 2000.0
            assert 10e3 <= contact.body_stiffness <= 150e3
    overlapping = [case for case in cases if len(case.contacts) == 2]
    for case in overlapping:    # the second starts while the first is on, on another cable
        first, second = case.contacts
        assert second.cable != first.cable and first.start < second.start < first.end
    assert overlapping and any(case.sensor_faults for case in cases)
    assert safety_case(5, seed=3).contacts[0] == firsts[5]      # seeded
    assert safety_case(5, seed=4).contacts[0] != firsts[5]


def _run(n, tension, hand_force, events=(), delta_q=None, error=None):
    return {'t': np.arange(n) * DT, 'tension_true': tension, 'hand_force': hand_force,
            'events': list(events), 'delta_q': np.zeros((n, 8)) if delta_q is None else delta_q,
            'position_error': np.zeros(n) if error is None else error}


@pytest.fixture
def case():
    contact = Contact(cable=8, start=1.0, duration=2.0, depth=0.05, force=None, position=0.5,
                      direction=np.array([1.0, 0.0, 0.0]), rise=0.1, release=0.1, hand='depth')
    return SafetyCase(0, 0.0, (contact,), (), (20.0,))


def _events(t_end):
    return [{'t': 1.05, 'event': 'collision_detected', 'cable_max_dtau': 8},
            {'t': 1.1, 'event': 'cable_identified', 'cable': 8},
            {'t': 1.1, 'event': 'management_started', 'cable': 8, 'strategy': 2},
            {'t': t_end, 'event': 'collision_ended', 'cable': 8},
            {'t': t_end + 2.0, 'event': 'recovered', 'cable': 8}]


def _three_runs(relieved_at):
    """Return three 6 s runs: the free one, the off one and the managed one.

    The free run at 20 N, the off run 25 N above it while the hand is on (1-3 s), the managed run
    as high until `relieved_at` [s], then back at the reference.
    """
    n = 6000
    t = np.arange(n) * DT
    free = np.full((n, 8), 20.0)
    on = (t >= 1.0) & (t < 3.0)
    off = free.copy()
    off[on, 7] += 25.0
    managed = free.copy()
    managed[on & (t < relieved_at), 7] += 25.0
    hand = np.zeros((n, 8))
    hand[on, 7] = 10.0
    return n, free, off, managed, hand


def test_a_clean_chain_is_scored_a_success(case):
    n, free, off, managed, hand = _three_runs(relieved_at=1.4)
    score, = score_case(case, _run(n, managed, hand, _events(3.5)), _run(n, off, hand),
                        _run(n, free, np.zeros((n, 8))))
    assert score['detected'] and score['cable_right'] and score['managements'] == 1
    assert score['relief_s'] == pytest.approx(1.4 - 1.05, abs=2e-3)
    assert score['end_lag_s'] == pytest.approx(0.5, abs=2e-3) and not score['premature_end']
    assert score['impulse_ratio'] == pytest.approx(0.4 / 2.0, abs=0.01)
    assert score['recovered'] and score['chain_success']
    figures = summarise([score], nominal_alarms=0)
    assert figures['chain_success_ratio'] == 1.0 and figures['false_alarms'] == 0


def test_a_chain_that_errs_is_scored_a_failure(case):
    n, free, off, managed, hand = _three_runs(relieved_at=9.0)
    events = _events(2.5) + [{'t': 5.0, 'event': 'collision_detected', 'cable_max_dtau': 2}]
    delta_q = np.zeros((n, 8))
    delta_q[2000:2500, 3] = -0.01       # cable 4 paid out, no hand on it
    score, = score_case(case, _run(n, managed, hand, events, delta_q), _run(n, off, hand),
                        _run(n, free, np.zeros((n, 8))))
    assert score['relief_s'] is None and score['premature_end']
    assert score['false_alarms'] == 1 and score['wrong_cable_payouts'] == 1
    assert not score['chain_success']
    figures = summarise([score], nominal_alarms=2)
    assert figures['false_alarms'] == 3 and figures['unrelieved_contacts'] == 1
    assert figures['relief_s_p50'] == np.inf
