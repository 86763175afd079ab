from cdpr_collision.arbiter_core import Arbiter, ArbiterParams
from cdpr_collision.monitor_core import MonitorState
from cdpr_msgs_py.managed_cables import ManagedCable
from cdpr_msgs_py.management import ManagementCommand
import numpy as np
import pytest

IDLE = MonitorState()
TAU_D = np.full(8, 20.0)      # desired tensions before management [N]
L_U = np.full(8, 3.2)
DT = 0.005


def managing(cable, severity='minor'):
    return MonitorState('managing', cable, cable, severity)


ENDED = MonitorState('ended', 8, 8, 'minor')


def _run(arbiter, pose, verdict_at, t0, t1, tau_m_at=None, tau_d_at=None, l_u_at=None):
    """Step the arbiter from t0 to t1 [s].

    By default the cables carry their desired tension, which is the command's ceiling where that is
    lower (the cable follows its command).
    """
    commands, events = [], []
    last = None
    for t in np.arange(t0, t1, DT):
        tau_d = TAU_D if tau_d_at is None else tau_d_at(t)
        if last is not None:
            tau_d = np.minimum(tau_d, last.tau_max)
        tau_m = tau_d if tau_m_at is None else tau_m_at(t)
        l_u = L_U if l_u_at is None else l_u_at(t, last)
        command, new = arbiter.step(t, verdict_at(t), tau_m, l_u, *pose, tau_d=tau_d)
        commands.append((t, command))
        events += new
        last = command
    return commands, events


def _at(commands, t):
    return min(commands, key=lambda item: abs(item[0] - t))[1]


def _payout_m(robot, command, cable=8):
    return -command.delta_q[cable - 1] * robot.drum_radius[cable - 1]


def test_idle_is_nominal_with_the_answered_stamp(robot, pose):
    command, events = Arbiter(robot).step(0.25, IDLE, TAU_D, L_U, *pose)
    assert events == [] and command.is_nominal(robot.tension_max)
    assert command.stamp_ns == 250_000_000


def test_strategy1_ceiling_starts_at_v_col_and_reaches_the_floor_after_its_ramp(robot, pose):
    arbiter = Arbiter(robot, ArbiterParams(management_time_s=0.3))
    commands, events = _run(arbiter, pose, lambda t: managing(8) if t >= 1.0 else IDLE, 0, 2)
    assert [e['event'] for e in events] == ['management_started']
    assert events[0]['strategy'] == 1 and events[0]['cable'] == 8
    start = _at(commands, 1.0)
    assert start.tau_max[7] == pytest.approx(20.0, abs=1e-6)      # v_col, not tau_max
    assert _at(commands, 1.15).tau_max[7] == pytest.approx(10.5, abs=0.2)
    end = _at(commands, 1.5)
    assert end.tau_max[7] == pytest.approx(1.0) and end.feedback_factor[7] == 1.0
    assert not end.delta_q.any()
    others = np.arange(8) != 7
    assert np.all(end.tau_max[others] == 100.0) and np.all(end.feedback_factor[others] == 1.0)
    ceilings = [c.tau_max[7] for t, c in commands if t >= 1.0]
    assert np.all(np.diff(ceilings) <= 1e-9)


def test_the_papers_strategy1_fades_the_joint_feedback(robot, pose):
    arbiter = Arbiter(robot, ArbiterParams(strategy1_feedback_factor=0.0))
    commands, _ = _run(arbiter, pose, lambda t: managing(8) if t >= 1.0 else IDLE, 0, 2)
    assert _at(commands, 1.15).feedback_factor[7] == pytest.approx(0.5, abs=0.05)
    assert _at(commands, 1.9).feedback_factor[7] == 0.0


def test_fixed_strategy2_pays_out_eq19_and_keeps_feedback(robot, pose):
    arbiter = Arbiter(robot, ArbiterParams(strategy2_payout='fixed', management_time_s=1.0))
    commands, events = _run(arbiter, pose,
                            lambda t: managing(8, 'severe') if t >= 1.0 else IDLE, 0, 3)
    assert events[0]['strategy'] == 2
    expected = -(1.5 * 20.0 * 3.2 / robot.es[7]) / robot.drum_radius[7]
    end = _at(commands, 2.5)
    assert end.delta_q[7] == pytest.approx(expected)
    assert end.feedback_factor[7] == 1.0 and end.tau_max[7] == pytest.approx(1.0)
    assert _at(commands, 1.5).delta_q[7] == pytest.approx(expected / 2, rel=0.02)


def _pushed(excess, t_from=1.0):
    """Measured tensions: cable 8 `excess` [N] above its desired tension from t_from."""
    def tau_m(t):
        tension = TAU_D.copy()
        if t >= t_from:
            tension[7] = excess(t) if callable(excess) else excess
        return tension
    return tau_m


def test_tracking_strategy2_pays_out_while_the_tension_stays_high(robot, pose):
    arbiter = Arbiter(robot)
    commands, _ = _run(arbiter, pose, lambda t: managing(8, 'severe') if t >= 1.0 else IDLE,
                       0, 1.6, tau_m_at=_pushed(40.0), l_u_at=lambda t, last: L_U)
    payouts = [_payout_m(robot, c) for _, c in commands]
    assert np.all(np.diff(payouts) >= 0.0)          # never winds back in while pushed
    assert _payout_m(robot, _at(commands, 1.0)) == 0.0
    assert _payout_m(robot, _at(commands, 1.5)) > 0.005


def test_tracking_pays_out_only_down_to_the_relieved_excess(robot, pose):
    params = ArbiterParams()

    def relieved_by_the_payout(t):
        return TAU_D     # the cable sits at its desired tension: nothing to relieve
    arbiter = Arbiter(robot, params)
    commands, _ = _run(arbiter, pose, lambda t: managing(8, 'severe'), 0, 1.0,
                       tau_m_at=_pushed(lambda t: 1.0 + params.relief_excess_n - 0.5, 0.0))
    assert _payout_m(robot, commands[-1][1]) == 0.0
    bounded = Arbiter(robot, ArbiterParams(strategy2_max_payout_m=0.002))
    commands, _ = _run(bounded, pose, lambda t: managing(8, 'severe'), 0, 2,
                       tau_m_at=_pushed(60.0, 0.0), l_u_at=lambda t, last: L_U
                       + np.where(np.arange(8) == 7, 1e-6 * t, 0.0))
    assert max(_payout_m(robot, c) for _, c in commands) == pytest.approx(0.002)


def _following_hand_l_u(robot):
    """Return encoder lengths: drum 8 lets out what the command pays out."""
    def l_u(t, last):
        out = L_U.copy()
        if last is not None:
            out[7] += _payout_m(robot, last)
        return out
    return l_u


def test_pay_out_stops_when_the_tension_no_longer_falls(robot, pose):
    """A hand that follows the cable: the drum lets cable out, the tension stays."""
    arbiter = Arbiter(robot)
    commands, events = _run(arbiter, pose, lambda t: managing(8, 'severe') if t >= 1.0
                            else IDLE, 0, 3, tau_m_at=_pushed(40.0),
                            l_u_at=_following_hand_l_u(robot))
    stopped = [e for e in events if e['event'] == 'payout_stopped']
    assert len(stopped) == 1 and stopped[0]['cable'] == 8
    held = _payout_m(robot, commands[-1][1])
    assert held == pytest.approx(stopped[0]['payout_m'], abs=1e-6) and held < 0.01
    # pushed harder: relieved again
    commands, events = _run(arbiter, pose, lambda t: managing(8, 'severe'), 3, 3.5,
                            tau_m_at=_pushed(50.0, 0.0), l_u_at=_following_hand_l_u(robot))
    assert _payout_m(robot, commands[-1][1]) > held


def test_a_falling_excess_winds_the_payout_in_and_a_hand_still_there_stops_it(robot, pose):
    arbiter = Arbiter(robot)
    verdict = lambda t: managing(8, 'severe') if t >= 1.0 else IDLE     # noqa: E731
    commands, _ = _run(arbiter, pose, verdict, 0, 1.5, tau_m_at=_pushed(40.0),
                       l_u_at=lambda t, last: L_U)
    paid = _payout_m(robot, commands[-1][1])
    assert paid > 0.003
    # the hand lets go: the cable is slack
    commands, _ = _run(arbiter, pose, verdict, 1.5, 1.6, tau_m_at=_pushed(0.0, 0.0))
    assert _payout_m(robot, commands[-1][1]) < paid - 0.002
    # it was still there: the tension rises above the relieved level, the wind-in stops
    held = _payout_m(robot, commands[-1][1])
    commands, _ = _run(arbiter, pose, verdict, 1.6, 1.7, tau_m_at=_pushed(12.0, 0.0))
    assert _payout_m(robot, commands[-1][1]) >= held - 1e-9
    # gone: wound in to 0
    arbiter2 = Arbiter(robot)
    _run(arbiter2, pose, verdict, 0, 1.5, tau_m_at=_pushed(40.0), l_u_at=lambda t, lengths: L_U)
    commands, _ = _run(arbiter2, pose, verdict, 1.5, 3.0, tau_m_at=_pushed(0.0, 0.0))
    assert _payout_m(robot, commands[-1][1]) == 0.0


def test_a_cable_left_below_its_desired_tension_is_wound_in_fast(robot, pose):
    """A loose cable is wound in at the slack rate, at the taut rate near its desired tension.

    After the hand let go the platform rocks: the paid-out cable reads a few N, above the slack
    level but well below its desired tension; it is loose, so it is wound in at the slack rate, and
    at the taut rate once its tension is back near the desired one.
    """
    params = ArbiterParams()
    verdict = lambda t: managing(8, 'severe') if t >= 1.0 else IDLE     # noqa: E731

    def wound_in(after_letgo_n):
        arbiter = Arbiter(robot, params)
        _run(arbiter, pose, verdict, 0, 1.5, tau_m_at=_pushed(40.0), l_u_at=lambda t, lengths: L_U)
        tau_d = TAU_D.copy()
        tau_d[7] = 12.0
        tau_m = tau_d.copy()
        tau_m[7] = 40.0
        paid = []
        for t in np.arange(1.5, 1.7, DT):
            if t >= 1.55:
                tau_m[7] = after_letgo_n
            command, _ = arbiter.step(t, verdict(t), tau_m, L_U, *pose, tau_d=tau_d)
            paid.append(_payout_m(robot, command))
        return paid[int(0.1 / DT)] - paid[-1]     # over the last 0.1 s

    loose = wound_in(12.0 - params.probe_guard_n - 3.0)
    taut = wound_in(12.0 - 0.5 * params.probe_guard_n)
    assert loose == pytest.approx(0.1 * params.probe_slack_rate_m_s, rel=0.1)
    assert taut == pytest.approx(0.1 * params.probe_rate_m_s, rel=0.1)


def test_tracking_pay_out_ramps_back_to_zero_on_recovery(robot, pose):
    arbiter = Arbiter(robot)
    commands, events = _run(
        arbiter, pose, lambda t: managing(8, 'severe') if 1.0 <= t < 2.0 else ENDED, 0, 5,
        tau_m_at=_pushed(40.0), l_u_at=lambda t, last: L_U)
    assert _at(commands, 1.9).delta_q[7] < 0.0
    assert _at(commands, 4.9).is_nominal(robot.tension_max)
    assert events[-1]['event'] == 'recovered'


@pytest.mark.parametrize('field, value', [('strategy2_payout', 'sometimes'),
                                          ('strategy2_tracking_time_s', 0.0),
                                          ('strategy2_max_payout_m', -0.1),
                                          ('payout_check_m', 0.0),
                                          ('probe_rate_m_s', 0.0),
                                          ('strategy1_feedback_factor', 1.5)])
def test_bad_parameters_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        ArbiterParams(**{field: value})


def test_end_recovers_to_nominal(robot, pose):
    arbiter = Arbiter(robot)
    commands, events = _run(arbiter, pose, lambda t: managing(8) if t < 3.0 else ENDED,
                            1.0, 6.0)
    names = [e['event'] for e in events]
    assert names == ['management_started', 'recovered']
    assert events[1]['t'] == pytest.approx(5.0, abs=2 * DT)
    assert _at(commands, 4.0).tau_max[7] == pytest.approx(50.5, abs=1.0)
    assert _at(commands, 5.5).is_nominal(robot.tension_max)
    assert arbiter.managed == {}


def test_infeasible_release_is_limited_to_floor_plus_margin(robot, pose):
    arbiter = Arbiter(robot)
    commands, events = _run(arbiter, pose, lambda t: managing(4), 0.0, 1.0)
    limited = [e for e in events if e['event'] == 'release_limited']
    assert len(limited) == 1 and limited[0]['cable'] == 4
    floor = limited[0]['tau_floor']
    assert floor == pytest.approx(limited[0]['least_feasible_n'] + 1.0)
    assert 3.0 < floor < 20.0
    assert min(c.tau_max[3] for _, c in commands) == pytest.approx(floor, abs=1e-3)


def test_the_uncollided_margin_raises_the_floor(robot, pose):
    floors = []
    for margin in (0.0, 4.0):
        arbiter = Arbiter(robot, ArbiterParams(uncollided_margin_n=margin))
        _, events = _run(arbiter, pose, lambda t: managing(4), 0.0, 0.5)
        floors.append([e for e in events if e['event'] == 'release_limited'][0]['tau_floor'])
    assert floors[1] > floors[0]


def test_escalation_when_strategy1_leaves_the_tension_high(robot, pose):
    arbiter = Arbiter(robot)
    _, events = _run(arbiter, pose, lambda t: managing(8), 0.0, 1.0,
                     tau_m_at=_pushed(30.0, 0.0), l_u_at=lambda t, last: L_U)
    escalated = [e for e in events if e['event'] == 'escalated']
    assert len(escalated) == 1 and escalated[0]['reason'] == 'no_tension_drop'
    assert escalated[0]['t'] == pytest.approx(0.4, abs=2 * DT)   # ramp 0.3 s, hold 0.1 s
    assert arbiter.managed == {8: ('managing', 2)}


def test_no_escalation_when_strategy1_relieved_the_cable(robot, pose):
    arbiter = Arbiter(robot)
    _, events = _run(arbiter, pose, lambda t: managing(8), 0.0, 1.0,
                     tau_m_at=_pushed(6.0, 0.0))
    assert 'escalated' not in [e['event'] for e in events]
    assert arbiter.managed == {8: ('managing', 1)}


def test_no_escalation_before_the_collision_is_classified(robot, pose):
    """Strategy 1 holds until the collision is classified, however high the tension stays.

    The monitor's name may still change to the diagonal partner until then.
    """
    arbiter = Arbiter(robot)
    _, events = _run(arbiter, pose, lambda t: managing(8, 'none' if t < 0.6 else 'minor'),
                     0.0, 1.0, tau_m_at=_pushed(30.0, 0.0), l_u_at=lambda t, last: L_U)
    escalated = [e for e in events if e['event'] == 'escalated']
    assert len(escalated) == 1 and escalated[0]['t'] == pytest.approx(0.7, abs=2 * DT)


def test_a_renamed_collision_moves_its_management_to_the_partner(robot, pose):
    """A renamed collision moves its management to the partner: no second management.

    Named 4 (Strategy 1, not classified), then renamed 8, its diagonal partner: the same management
    moves to 8 (`management_transferred`, its ceiling from its desired tension of then), 4
    recovers.
    """
    arbiter = Arbiter(robot)
    commands, events = _run(
        arbiter, pose, lambda t: MonitorState('detected', 4, 8) if t < 0.3 else managing(8),
        0.0, 3.0)
    events = [e for e in events if e['event'] != 'release_limited']
    kinds = [e['event'] for e in events]
    assert kinds == ['management_started', 'management_transferred', 'recovered']
    started, moved, recovered = events
    assert started['cable'] == 4
    assert (moved['cable'], moved['from_cable'], moved['strategy']) == (8, 4, 1)
    assert moved['t'] == pytest.approx(0.3, abs=DT) and recovered['cable'] == 4
    assert _at(commands, 0.3).tau_max[7] == pytest.approx(20.0, abs=1e-6)
    end = _at(commands, 2.9)
    assert end.tau_max[7] == pytest.approx(1.0) and end.tau_max[3] == 100.0
    assert arbiter.managed == {8: ('managing', 1)}


def test_a_classified_or_non_partner_collision_is_a_second_management(robot, pose):
    """A verdict naming another cable can be a new management.

    It is when the first is classified, or the new cable is not its diagonal partner.
    """
    for first, second in (((4, 'minor'), 8), ((4, 'none'), 2)):
        arbiter = Arbiter(robot)
        _, events = _run(arbiter, pose, lambda t: MonitorState(
            'managing', first[0], first[0], first[1]) if t < 0.3 else managing(second),
            0.0, 0.5)
        assert [(e['event'], e['cable']) for e in events if e['event'] != 'release_limited'] \
            == [('management_started', first[0]), ('management_started', second)]


def test_severe_reclassification_switches_to_strategy2(robot, pose):
    arbiter = Arbiter(robot)
    commands, events = _run(arbiter, pose,
                            lambda t: managing(8, 'minor' if t < 0.2 else 'severe'), 0.0, 0.5,
                            tau_m_at=_pushed(40.0, 0.0), l_u_at=lambda t, last: L_U)
    assert [e['event'] for e in events] == ['management_started', 'escalated']
    assert events[1]['reason'] == 'severe' and events[1]['from_strategy'] == 1
    assert _at(commands, 0.45).delta_q[7] < 0.0


def test_second_cable_gets_its_own_state_machine(robot, pose):
    arbiter = Arbiter(robot)

    def tau_m(t):
        tension = TAU_D.copy()
        tension[1] = 40.0 if t >= 2.0 else 20.0
        tension[7] = 1.0 if t >= 0.3 else 20.0       # cable 8 follows its lowered ceiling
        return tension
    commands, events = _run(arbiter, pose,
                            lambda t: managing(8) if t < 2.0 else managing(2, 'severe'), 0, 3,
                            tau_m_at=tau_m, l_u_at=lambda t, last: L_U)
    started = [(e['cable'], e['strategy']) for e in events if e['event'] == 'management_started']
    assert started == [(8, 1), (2, 2)]
    end = _at(commands, 2.9)
    assert end.tau_max[7] == pytest.approx(1.0) and end.delta_q[1] < 0.0
    assert arbiter.managed == {8: ('managing', 1), 2: ('managing', 2)}


@pytest.mark.parametrize('mode, strategy', [('strategy1', 1), ('strategy2', 2)])
def test_forced_modes(robot, pose, mode, strategy):
    arbiter = Arbiter(robot, ArbiterParams(mode=mode))
    _, events = _run(arbiter, pose, lambda t: managing(8, 'severe' if mode == 'strategy1'
                                                       else 'minor'), 0.0, 1.0,
                     tau_m_at=_pushed(30.0, 0.0))
    assert events[0]['strategy'] == strategy
    assert 'escalated' not in [e['event'] for e in events]


def test_mode_off_and_disabled_stay_nominal(robot, pose):
    off = Arbiter(robot, ArbiterParams(mode='off'))
    commands, events = _run(off, pose, lambda t: managing(8, 'severe'), 0.0, 1.0)
    assert events == [] and all(c.is_nominal(robot.tension_max) for _, c in commands)
    arbiter = Arbiter(robot)
    _run(arbiter, pose, lambda t: managing(8), 0.0, 1.0)
    arbiter.set_enabled(False)
    command, _ = arbiter.step(1.0, managing(8), TAU_D, L_U, *pose)
    assert command.is_nominal(robot.tension_max) and arbiter.managed == {}


def test_bad_mode_is_refused():
    with pytest.raises(ValueError, match='mode'):
        ArbiterParams(mode='panic')


def test_every_command_passes_the_checked_constructor(robot, pose):
    arbiter = Arbiter(robot)
    commands, _ = _run(arbiter, pose, lambda t: managing(4, 'severe') if t < 1.0 else ENDED,
                       0.0, 4.0, tau_m_at=_pushed(40.0, 0.0), l_u_at=lambda t, last: L_U)
    for _, command in commands:
        checked = ManagementCommand(command.stamp_ns, command.delta_q, command.feedback_factor,
                                    command.tau_max)
        assert checked == command and not command.tau_max.flags.writeable


def test_monitor_going_idle_while_managing_recovers(robot, pose):
    arbiter = Arbiter(robot)
    _, events = _run(arbiter, pose, lambda t: managing(8) if t < 1.0 else IDLE, 0.0, 4.0)
    assert [e['event'] for e in events] == ['management_started', 'recovered']
    assert arbiter.managed == {}


@pytest.mark.parametrize('field', ['tau_m', 'l_u', 'tau_d'])
def test_non_finite_input_is_refused_naming_the_field(robot, pose, field):
    values = {'tau_m': TAU_D.copy(), 'l_u': L_U.copy(), 'tau_d': TAU_D.copy()}
    values[field][3] = np.nan
    with pytest.raises(ValueError, match=field):
        Arbiter(robot).step(0.0, managing(8), values['tau_m'], values['l_u'], *pose,
                            tau_d=values['tau_d'])


@pytest.mark.parametrize('severity', ['minor', 'severe'])
def test_a_restarted_arbiter_resumes_without_raising_the_ceiling(robot, pose, severity):
    first = Arbiter(robot)
    pushed = _pushed(40.0 if severity == 'severe' else 24.0)
    before, _ = _run(first, pose, lambda t: managing(8, severity) if t >= 1.0 else IDLE, 0,
                     1.15, tau_m_at=pushed, l_u_at=lambda t, last: L_U)
    last = before[-1][1]
    strategy = 2 if severity == 'severe' else 1
    restarted = Arbiter(robot)
    restarted.resume(1.15, 8, 'managing', strategy, last.tau_max[7], last.feedback_factor[7],
                     last.delta_q[7], 24.0, L_U[7])
    after, events = _run(restarted, pose, lambda t: managing(8, severity), 1.15, 2.0,
                         tau_m_at=lambda t: np.where(np.arange(8) == 7, 24.0, TAU_D),
                         l_u_at=lambda t, last: L_U)
    assert 'management_started' not in [e['event'] for e in events]
    ceilings = [last.tau_max[7]] + [c.tau_max[7] for _, c in after]
    assert np.all(np.diff(ceilings) <= 1e-9)           # never back up towards nominal
    assert after[-1][1].tau_max[7] == pytest.approx(robot.tension_min[7])
    payout = [c.delta_q[7] for _, c in after]
    assert payout[0] == pytest.approx(last.delta_q[7], abs=1e-4)
    assert restarted.managed[8][0] == 'managing'


def test_a_restarted_arbiter_resumes_a_recovery_to_nominal(robot, pose):
    restarted = Arbiter(robot)
    restarted.resume(10.0, 8, 'recovering', 1, 30.0, 0.2, 0.0, 20.0, L_U[7])
    commands, events = _run(restarted, pose, lambda t: IDLE, 10.0, 13.0)
    assert commands[0][1].tau_max[7] == pytest.approx(30.0, abs=0.1)
    assert [e['event'] for e in events] == ['recovered']
    assert commands[-1][1].is_nominal(robot.tension_max)


def test_resume_of_an_idle_state_does_nothing(robot):
    arbiter = Arbiter(robot)
    arbiter.resume(1.0, 0, 'idle', 0, 100.0, 1.0, 0.0, 20.0, 3.2)
    assert arbiter.managed == {}


def test_managed_cables_carry_strategy_severity_and_times(robot, pose):
    arbiter = Arbiter(robot)

    def verdict(t):
        if t < 1.0:
            return IDLE
        if t < 1.2:
            return MonitorState('detected', 8, 8, 'none')
        return managing(8, 'severe' if t >= 2.0 else 'minor') if t < 3.0 else ENDED
    _run(arbiter, pose, verdict, 0.0, 1.1)
    assert arbiter.managed_cables() == (ManagedCable(8, 1, 'managing', 'none', 1.0),)
    _run(arbiter, pose, verdict, 1.1, 2.5)
    assert arbiter.managed_cables() == (ManagedCable(8, 2, 'managing', 'severe', 1.0),)
    _run(arbiter, pose, verdict, 2.5, 3.05)
    (item,) = arbiter.managed_cables()
    assert item.phase.label == 'recovering' and item.t_ended == pytest.approx(3.0, abs=DT)
    _run(arbiter, pose, verdict, 3.05, 6.0)
    assert arbiter.managed_cables() == ()


def test_a_resumed_recovery_keeps_its_end_time_and_severity(robot):
    arbiter = Arbiter(robot)
    arbiter.resume(10.0, 8, 'recovering', 2, 30.0, 0.2, -0.1, 20.0, L_U[7], 'severe', 9.5)
    assert arbiter.managed_cables() == (ManagedCable(8, 2, 'recovering', 'severe', 10.0, 9.5),)
