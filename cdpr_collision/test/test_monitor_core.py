from cdpr_collision.monitor_core import CollisionMonitor, MonitorParams, PAPER_IDENTIFICATION
from cdpr_collision.sensor_health import SensorHealthParams
from cdpr_collision.synthetic import contact_residuals
from cdpr_msgs_py.managed_cables import ManagedCable
import numpy as np
import pytest

TAU_D = np.full(8, 15.0)
DT = 0.001
# the static synthetic contacts satisfy eq. (13) exactly, where the |g| ranking identifies them
# (paper's composite rule, detection tick, no baseline)
ABS = {'g_ranking': 'abs', **PAPER_IDENTIFICATION}
# these synthetic residuals step by more than any cable tension can move in one tick, which the
# sensor-health spike check would take for a faulty sensor: it is off wherever a contact steps
# in (a step of exactly the default bound, 10 N, falls on either side of it with the last bit
# of the solve, which differs between BLAS kernels: CPUs disagreed on a second collision)
STEPS = SensorHealthParams(sensor_spike_step_n=0.0)


def _contact(robot, pose, geometry, cable, rise=10.0):
    return contact_residuals(geometry, pose[0], robot.es, TAU_D, cable, 0.04, 0.5,
                             np.array([0.3, 1.0, 0.2]), rise, 0.0, np.random.default_rng(0))


def _run(monitor, geometry, schedule, t0, duration):
    """Step the monitor over [t0, t0 + duration) with dtau = schedule(t); collect events."""
    events, states = [], []
    for k in range(int(round(duration / DT))):
        t = t0 + k * DT
        out = monitor.step(t, TAU_D + schedule(t), TAU_D, geometry.unit)
        events += out.events
        states.append(out.state)
    return events, states


def test_quiet_input_stays_idle(geometry):
    monitor = CollisionMonitor(None, MonitorParams())
    events, states = _run(monitor, geometry, lambda t: np.full(8, 1.0), 0.0, 0.5)
    assert events == [] and {s.phase for s in states} == {'idle'}


def test_single_collision_life_cycle(robot, pose, geometry):
    contact = _contact(robot, pose, geometry, 7)
    monitor = CollisionMonitor(robot, MonitorParams(**ABS), STEPS)
    events, states = _run(monitor, geometry,
                          lambda t: contact if 1.0 <= t < 3.0 else np.zeros(8), 0.0, 10.0)
    names = [e['event'] for e in events]
    assert names == ['collision_detected', 'cable_identified', 'classified', 'collision_ended']
    detected, identified, classified, ended = events
    assert detected['t'] == pytest.approx(1.0) and identified['cable'] == 8
    severe = classified['f_eq'] > 10
    assert classified['severity'] == ('severe' if severe else 'minor')
    # minor at the end of the window; severe as soon as f_eq held above the threshold
    params = MonitorParams()
    assert classified['t'] == pytest.approx(identified['t'] + (
        params.severe_hold_s if severe else params.classification_window_s), abs=2e-3)
    # the contact's dtau vanishes at 3.0 s; the cable's low-passed dtau is quiet ~0.05 s later
    end = 3.0 + params.end_hold_s
    assert end <= ended['t'] <= end + 0.06
    k_end = round(ended['t'] / DT)
    phases = [s.phase for s in states]
    assert phases[999] == 'idle' and phases[1000] == 'detected' and phases[1300] == 'managing'
    assert phases[k_end] == 'ended' and phases[k_end + 1] == 'recovering'
    assert phases[-1] == 'idle'
    assert states[1300].cable == 8 and states[k_end + 1].t_ended == pytest.approx(ended['t'])


def test_minor_collision_is_reclassified_severe_later(robot, pose, geometry):
    weak = _contact(robot, pose, geometry, 3, rise=8.0)
    strong = _contact(robot, pose, geometry, 3, rise=40.0)
    monitor = CollisionMonitor(robot, MonitorParams(severe_threshold_n=10.0, **ABS), STEPS)
    f_weak = np.linalg.norm(geometry.unit[:, np.arange(8) != 3] @ weak[np.arange(8) != 3])
    f_strong = np.linalg.norm(geometry.unit[:, np.arange(8) != 3] @ strong[np.arange(8) != 3])
    assert f_weak < 10.0 < f_strong
    events, states = _run(monitor, geometry,
                          lambda t: weak if t < 1.0 else strong, 0.0, 1.5)
    classified = [e for e in events if e['event'] == 'classified']
    assert [(e['cable'], e['severity'], e.get('reclassified', False)) for e in classified] == [
        (4, 'minor', False), (4, 'severe', True)]
    assert states[-1].severity == 'severe'


def test_sequence_of_three_collisions(robot, pose, geometry):
    monitor = CollisionMonitor(robot, MonitorParams(**ABS), STEPS)
    contacts = {7: _contact(robot, pose, geometry, 7), 3: _contact(robot, pose, geometry, 3),
                6: _contact(robot, pose, geometry, 6)}
    schedule = {7: (1.0, 2.0), 3: (10.0, 11.0), 6: (20.0, 21.0)}

    def dtau(t):
        for cable, (start, stop) in schedule.items():
            if start <= t < stop:
                return contacts[cable]
        return np.zeros(8)
    events, _ = _run(monitor, geometry, dtau, 0.0, 30.0)
    identified = [e['cable'] for e in events if e['event'] == 'cable_identified']
    ended = [e['cable'] for e in events if e['event'] == 'collision_ended']
    assert identified == [8, 4, 7] and ended == [8, 4, 7]


def test_second_collision_on_another_cable_while_the_first_is_managed(robot, pose, geometry):
    monitor = CollisionMonitor(robot, MonitorParams(**ABS), STEPS)
    first = _contact(robot, pose, geometry, 7)
    second = _contact(robot, pose, geometry, 0)
    events, states = _run(monitor, geometry,
                          lambda t: first + (second if t >= 1.0 else 0.0), 0.0, 1.5)
    identified = [e['cable'] for e in events if e['event'] == 'cable_identified']
    assert identified == [8, 1]
    assert states[-1].cable == identified[1]


def test_identification_window_averages_before_answering(robot, pose, geometry):
    contact = _contact(robot, pose, geometry, 7)
    monitor = CollisionMonitor(robot, MonitorParams(**{**ABS, 'identification_window_s': 0.05}),
                               STEPS)
    events, states = _run(monitor, geometry, lambda t: contact if t >= 0.1 else np.zeros(8),
                          0.0, 0.3)
    detected, identified = events[0], events[1]
    assert identified['t'] - detected['t'] == pytest.approx(0.05, abs=1.5e-3)
    assert states[120].phase == 'detected' and states[120].cable == 0


@pytest.mark.parametrize('tau_m, tau_d', [(np.full(7, 1.0), np.zeros(8)),
                                          (np.ones(8), np.array([np.nan] + [1.0] * 7))])
def test_bad_input_is_refused(geometry, tau_m, tau_d):
    with pytest.raises(ValueError, match='tau_m'):
        CollisionMonitor().step(0.0, tau_m, tau_d, geometry.unit)


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match='classification_window_s'):
        MonitorParams(classification_window_s=-1.0)


def test_default_wrench_rule_identifies_each_cable(robot, pose, geometry):
    for cable in range(8):
        contact = _contact(robot, pose, geometry, cable)
        events, _ = _run(CollisionMonitor(robot, MonitorParams(), STEPS), geometry,
                         lambda t: contact if t >= 0.5 else np.zeros(8), 0.0, 0.6)
        identified = [e for e in events if e['event'] == 'cable_identified']
        assert [e['cable'] for e in identified] == [cable + 1]
        assert identified[0]['t'] == pytest.approx(0.54, abs=1.5e-3)     # 0.04 s window


def test_baseline_removes_a_collision_free_bias_before_identifying(robot, pose, geometry):
    bias = np.array([4.5, -4.0, 3.0, -2.0, 4.0, -4.5, 2.5, -3.5])    # model error, < T_h
    contact = _contact(robot, pose, geometry, 1)
    no_lead = {'identification_lead_s': 0.0}    # the mean is then the contact's own dtau
    params = {'without': MonitorParams(baseline_window_s=0.0, **no_lead),
              'with': MonitorParams(**no_lead)}
    found = {}
    for name, values in params.items():
        events, _ = _run(CollisionMonitor(robot, values, STEPS), geometry,
                         lambda t: bias + (contact if t >= 0.5 else 0.0), 0.0, 0.6)
        found[name] = [e for e in events if e['event'] == 'cable_identified'][0]
    assert found['with']['cable'] == 2
    np.testing.assert_allclose(found['with']['dtau'], contact, atol=1e-3)
    np.testing.assert_allclose(found['without']['dtau'], contact + bias, atol=1e-3)


def test_identification_lead_averages_the_build_up_before_the_detection(robot, pose, geometry):
    contact = _contact(robot, pose, geometry, 4)
    level = np.clip((np.arange(700) * DT - 0.4) / 0.2, 0.0, 1.0)     # 0.2 s rise from 0.4 s
    schedule = lambda t: level[int(round(t / DT))] * contact     # noqa: E731
    events, _ = _run(CollisionMonitor(robot, MonitorParams(), STEPS), geometry, schedule,
                     0.0, 0.7)
    detected, identified = events[0], events[1]
    k = int(round(detected['t'] / DT))
    expected = level[k - 100:k + 41].mean() * contact    # [t_det - 0.1 s, t_det + 0.04 s]
    assert identified['t'] - detected['t'] == pytest.approx(0.04, abs=1.5e-3)
    np.testing.assert_allclose(identified['dtau'], expected, atol=1e-3)
    assert identified['cable'] == 5


def test_wrench_rule_needs_the_robot(geometry):
    monitor = CollisionMonitor(None, MonitorParams())
    with pytest.raises(ValueError, match='identification_method'):
        _run(monitor, geometry, lambda t: np.full(8, 6.0), 0.0, 0.1)


def test_reclassification_needs_the_force_to_hold(robot, pose, geometry):
    weak = _contact(robot, pose, geometry, 3, rise=8.0)
    strong = _contact(robot, pose, geometry, 3, rise=40.0)

    def spiky(t):           # one tick in 10 ms strong: noise, not a harder push
        return strong if t >= 1.0 and round(t * 1000) % 10 == 0 else weak
    events, _ = _run(CollisionMonitor(robot, MonitorParams(**ABS), STEPS), geometry, spiky,
                     0.0, 1.5)
    assert [e['severity'] for e in events if e['event'] == 'classified'] == ['minor']
    events, _ = _run(CollisionMonitor(robot, MonitorParams(**ABS), STEPS), geometry,
                     lambda t: spiky(t + 1.0), 0.0, 0.5)        # spikes in the window
    assert [e['severity'] for e in events if e['event'] == 'classified'] == ['minor']
    events, _ = _run(CollisionMonitor(robot, MonitorParams(**ABS), STEPS), geometry,
                     lambda t: strong if t >= 1.0 else weak, 0.0, 1.5)
    reclassified = [e for e in events if e.get('reclassified')]
    assert reclassified[0]['t'] == pytest.approx(1.05, abs=1.5e-3)


@pytest.mark.parametrize('field, value', [('identification_method', 'guess'),
                                          ('baseline_window_s', -0.1),
                                          ('severe_hold_s', -1.0)])
def test_bad_identification_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        MonitorParams(**{field: value})


def test_second_collision_detected_and_deepening_first_is_not(robot, pose, geometry):
    first = _contact(robot, pose, geometry, 7)
    second = _contact(robot, pose, geometry, 0)
    found = {}
    for name, later in (('second', first + second), ('deeper', 1.8 * first)):
        events, _ = _run(CollisionMonitor(robot, MonitorParams(), STEPS), geometry,
                         lambda t: first if t < 1.0 else later, 0.0, 1.3)
        found[name] = [e['cable'] for e in events if e['event'] == 'cable_identified']
        detections = [e for e in events if e['event'] == 'collision_detected']
        assert len(detections) == len(found[name])
    assert found == {'second': [8, 1], 'deeper': [8]}


def test_a_change_the_first_collision_fits_is_not_a_second_one(robot, pose, geometry):
    first = _contact(robot, pose, geometry, 7)
    eased = first + 9.6 * (np.eye(8)[3] - np.eye(8)[7])    # 8 eases, partner 4 takes it up
    found = {}
    for ratio in (0.0, 1.5):
        events, _ = _run(CollisionMonitor(robot, MonitorParams(secondary_fit_ratio=ratio), STEPS),
                         geometry, lambda t: first if t < 1.0 else eased, 0.0, 1.3)
        found[ratio] = [e['cable'] for e in events if e['event'] == 'cable_identified']
    assert found[1.5] == [8] and len(found[0.0]) == 2


def test_a_managed_hand_letting_go_is_not_a_second_collision(robot, pose, geometry):
    """A managed hand letting go is no second collision; a push on cable 1 as fast is.

    While cable 8 is managed its hand lets go over 0.3 s: the residuals fall back, cable 8's by 8
    N, but cable 2 overshoots past T_h (the distribution's disagreement with the hand's geometry
    goes).
    """
    first = _contact(robot, pose, geometry, 7)
    released = 0.2 * first + 8.0 * np.eye(8)[1]
    pushed = first + _contact(robot, pose, geometry, 0)
    found = {}
    for name, later in (('release', released), ('push', pushed)):
        monitor = CollisionMonitor(robot, MonitorParams(secondary_fit_ratio=0.0), STEPS)
        events, _ = _run(monitor, geometry, lambda t: first + min(max(t - 1.0, 0.0) / 0.3, 1.0)
                         * (later - first), 0.0, 1.8)
        found[name] = [e['cable'] for e in events if e['event'] == 'cable_identified']
    assert found == {'release': [8], 'push': [8, 1]}


def test_no_second_detection_while_an_unmanaged_cable_hangs_slack(robot, pose, geometry):
    """No second detection while an unmanaged cable hangs slack.

    While cable 8 is managed, cable 3 goes slack (to 0 N against 15 N desired, over 0.1 s from 0.9
    s) until 1.5 s and a push on cable 1 begins at 1.2 s: with the guard off it is detected at
    once; with it, not while cable 8's record lives (the push is then part of every baseline: the
    guard's price).
    """
    first = _contact(robot, pose, geometry, 7)
    second = _contact(robot, pose, geometry, 0)

    def slack(t):
        share = min(max((t - 0.9) / 0.1, 0.0), 1.0) if t < 1.5 else 0.0
        return -share * TAU_D[2] * np.eye(8)[2]
    found = {}
    for guard in (0.0, MonitorParams().slack_guard_n):
        monitor = CollisionMonitor(robot, MonitorParams(slack_guard_n=guard), STEPS)
        events, _ = _run(monitor, geometry, lambda t: first + (second if t >= 1.2 else 0.0)
                         + slack(t), 0.0, 2.2)
        assert not [e for e in events if e['event'] == 'sensor_fault']
        found[guard] = [(e['cable'], round(e['t'], 3)) for e in events
                        if e['event'] == 'cable_identified']
    assert [c for c, _ in found[0.0]] == [8, 1] and found[0.0][1][1] < 1.3
    assert found[2.0] == found[0.0][:1]


def test_a_tension_lagging_a_falling_desired_one_is_not_a_second_collision(robot, pose,
                                                                           geometry):
    """A tension lagging a falling desired one is no second collision.

    While cable 8 is managed, tau_d of cable 2 falls by 20 N over 1 s (the distribution moving load
    as ceilings ramp) and its measured tension stays: dtau_2 climbs past T_h.
    """
    first = _contact(robot, pose, geometry, 7)
    found = {}
    for share in (0.0, 0.5):
        monitor = CollisionMonitor(robot, MonitorParams(desired_fall_share=share,
                                                        secondary_fit_ratio=0.0), STEPS)
        events = []
        for k in range(3000):
            t = k * DT
            fall = 20.0 * min(max(t - 1.0, 0.0), 1.0) * np.eye(8)[1]
            tau_d = TAU_D - fall
            dtau = first if t >= 0.5 else np.zeros(8)
            events += monitor.step(t, tau_d + dtau + fall, tau_d, geometry.unit).events
        found[share] = [e['cable'] for e in events if e['event'] == 'cable_identified']
    assert found[0.5] == [8] and len(found[0.0]) > 1


def _restarted(robot, geometry, contact, managed, t_restart):
    """Return a fresh monitor restored at ``t_restart`` [s] from ``managed``, run to 10 s."""
    monitor = CollisionMonitor(robot, MonitorParams(), STEPS)
    monitor.restore(t_restart, managed)
    return monitor, *_run(monitor, geometry,
                          lambda t: contact if 1.0 <= t < 3.0 else np.zeros(8), t_restart,
                          10.0 - t_restart)


def test_restored_managed_cable_is_not_detected_again_and_its_end_comes(robot, pose,
                                                                        geometry):
    contact = _contact(robot, pose, geometry, 7)
    fresh = CollisionMonitor(robot, MonitorParams(), STEPS)
    events, _ = _run(fresh, geometry, lambda t: contact if t < 3.0 else np.zeros(8), 2.0, 0.1)
    assert [e['event'] for e in events][:1] == ['collision_detected']   # without restore
    managed = [ManagedCable(8, 2, 'managing', 'severe', 1.04)]   # f_eq above 10 N
    _, events, states = _restarted(robot, geometry, contact, managed, 2.0)
    assert [e['event'] for e in events] == ['collision_ended']
    end = 3.0 + MonitorParams().end_hold_s    # the contact's dtau vanishes at 3.0 s
    assert events[0]['cable'] == 8 and events[0]['t'] == pytest.approx(end, abs=0.03)
    assert states[0].phase == 'managing' and states[0].cable == 8
    assert states[0].t_detected == pytest.approx(1.04)
    assert states[-1].phase == 'idle'


def test_restored_recovering_cable_stays_excluded_until_its_recovery_is_over(robot, pose,
                                                                             geometry):
    contact = _contact(robot, pose, geometry, 7)
    managed = [ManagedCable(8, 2, 'recovering', 'severe', 1.04, 2.5)]
    _, events, states = _restarted(robot, geometry, contact, managed, 2.6)
    assert events == []
    assert states[0].phase == 'recovering' and states[0].severity == 'severe'
    phases = [s.phase for s in states]
    retired = 2.5 + MonitorParams().recovery_time_s      # t_ended + recovery_time_s
    assert phases[int(round((retired - 2.6) / DT)) - 2] == 'recovering'
    assert phases[int(round((retired - 2.6) / DT)) + 2] == 'idle'


def test_restore_of_an_unclassified_cable_classifies_it_after_the_window(robot, pose,
                                                                         geometry):
    contact = _contact(robot, pose, geometry, 7)
    managed = [ManagedCable(8, 1, 'managing', 'none', 1.04)]
    _, events, states = _restarted(robot, geometry, contact, managed, 1.1)
    assert states[0].phase == 'detected'
    assert [e['event'] for e in events] == ['classified', 'collision_ended']
    # this contact's f_eq is above 10 N: severe once held for severe_hold_s
    assert events[0]['severity'] == 'severe'
    assert events[0]['t'] == pytest.approx(1.1 + MonitorParams().severe_hold_s)


def _pair_run(robot, pose, geometry, share_8, after, **params):
    """Return the events of a push whose pattern mixes 8 and its partner 4 at first.

    Its first 0.3 s mixes the patterns of 8 and 4 (share_8 of 8's), then it is the pattern of
    `after` (0-based) until 3 s.
    """
    pushes = {c: _contact(robot, pose, geometry, c) for c in (3, 7)}
    mix = share_8 * pushes[7] + (1.0 - share_8) * pushes[3]
    monitor = CollisionMonitor(robot, MonitorParams(**params), STEPS)
    events, _ = _run(monitor, geometry, lambda t: mix if 1.0 <= t < 1.3
                     else pushes[after] if 1.3 <= t < 3.0 else np.zeros(8), 0.0, 4.0)
    return [e for e in events if e['event'] != 'classified' or not e.get('reclassified')]


@pytest.mark.parametrize('after, named', [(7, 8), (3, 4)])
def test_an_unsure_name_is_checked_against_its_partner_before_it_is_classified(
        robot, pose, geometry, after, named):
    """An unsure name is checked against its partner before it is classified.

    Named 4 on a pattern halfway between 4 and 8 (confidence low): pair_check_s later the evidence
    of then names the cable; renamed to 8 when it is 8's pattern, kept when 4's.
    """
    events = _pair_run(robot, pose, geometry, 0.5, after)
    identified = events[1]
    assert identified['event'] == 'cable_identified' and identified['cable'] == 4
    assert identified['confidence'] == 'low'
    check = identified['t'] + MonitorParams().pair_check_s
    renamed = [e for e in events if e['event'] == 'cable_renamed']
    assert renamed == ([] if named == 4 else [renamed[0]])
    if renamed:
        assert (renamed[0]['cable'], renamed[0]['renamed_from']) == (8, 4)
        assert renamed[0]['t'] == pytest.approx(check)
    classified, ended = events[-2:]
    assert classified['event'] == 'classified' and classified['cable'] == named
    assert classified['t'] == pytest.approx(check)      # not after classification_window_s
    assert ended['event'] == 'collision_ended' and ended['cable'] == named


def test_a_sure_name_is_not_checked_and_the_check_can_be_off(robot, pose, geometry):
    """A sure name is not checked, and the check can be off.

    Confidence high (a pattern mostly 4's): classified after classification_window_s, no rename
    though the pattern turns 8's; the same for medium (a pattern 0.4 of 8's); pair_check_s 0: the
    same for a low one.
    """
    window = MonitorParams().classification_window_s
    for share_8, params in ((0.3, {}), (0.4, {}), (0.5, {'pair_check_s': 0.0})):
        events = _pair_run(robot, pose, geometry, share_8, 7, **params)
        assert [e['event'] for e in events] == [
            'collision_detected', 'cable_identified', 'classified', 'collision_ended']
        assert {e['cable'] for e in events[1:]} == {4}
        assert events[2]['t'] == pytest.approx(events[1]['t'] + window)
