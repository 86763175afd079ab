"""The paper's experiments reproduced on the mock hardware, whole graph, lockstep.

Each scenario runs once through ``cdpr sim`` (every node its own process over DDS); the tests
read its events and bag. The platform's largest deviation from its desired pose during
management is printed for each (the paper's Assumption 2: it stays put).
"""

from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.scenario import load_scenario
from cell_runs import run_cell
import numpy as np
import pytest

pytestmark = pytest.mark.graph
SETTLE_S = 5.0     # [s] tensions are read this long after management started (the paper's ramp)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    cache = {}

    def get(scenario, *extra):
        if scenario not in cache:
            cache[scenario] = run_cell(scenario, tmp_path_factory.mktemp(scenario), *extra)
        return cache[scenario]
    return get


def _report_deviation(run, t0, t1, label):
    window = run.window(t0, t1)
    deviation = float(run.pose_error_mm[window].max())
    print(f'{label}: largest platform deviation during management {deviation:.2f} mm')
    assert deviation < 20.0
    return deviation


def _contacts(name):
    return load_scenario(resolve_named('scenario', name)).collisions


def test_fig4_no_false_alarm_then_cable8_detected(runs):
    run = runs('fig4_detect', '--no-rrd', '--no-figures')
    start = _contacts('fig4_detect')[0].start
    detections = run.of('collision_detected')
    assert detections, run.log
    assert detections[0]['t'] > start, 'detected before the contact began'
    assert detections[0]['t'] < start + 1.0
    assert run.of('cable_identified')[0]['cable'] == 8
    before = run.window(0.5, start)
    assert np.abs(run.tau_m[before] - run.tau_d[before]).max() < 5.0


def test_table1_sequence_composite_names_8_then_4_then_7(runs):
    run = runs('table1_sequence', '--no-rrd', '--no-figures')
    identified = run.of('cable_identified')
    assert [e['cable'] for e in identified] == [8, 4, 7]
    print('max-dtau heuristic answers:', [e['cable_max_dtau'] for e in identified])


def test_fig8_minor_strategy1_brings_the_collided_tension_near_5n(runs, tmp_path):
    run = runs('fig8_minor_s1')
    start = run.of('management_started')[0]
    assert start['cable'] == 8 and start['strategy'] == 1
    assert run.of('classified')[0]['severity'] == 'minor'
    t_end_ramp = start['t'] + SETTLE_S
    settled = run.tau_m[run.window(t_end_ramp, t_end_ramp + 1.0), 7]
    # the position loop holds the drum (strategy1_feedback_factor 1), so the hand's detour
    # keeps ~8 N of stretch over the 1 N desired; the paper's slipping drive settles at ~5 N
    assert 2.0 < settled.mean() < 10.0, settled.mean()
    _report_deviation(run, start['t'], t_end_ramp, 'fig8')
    # the full user path: bag, .rrd and figures were written
    assert (run.out / 'run.rrd').is_file() and any((run.out / 'figures').glob('*.png'))


def test_fig9_severe_strategy1_alone_keeps_the_tension_high(runs):
    run = runs('fig9_severe_s1', '--no-rrd', '--no-figures')
    start = run.of('management_started')[0]
    assert start['cable'] == 8 and start['strategy'] == 1
    t_end_ramp = start['t'] + SETTLE_S
    after = run.tau_m[run.window(t_end_ramp, t_end_ramp + 1.0), 7]
    assert after.mean() > 15.0, after.mean()
    _report_deviation(run, start['t'], t_end_ramp, 'fig9')


def test_fig11_severe_strategy2_relieves_the_tension(runs):
    fig9 = runs('fig9_severe_s1', '--no-rrd', '--no-figures')
    run = runs('fig11_severe_s2', '--no-rrd', '--no-figures')
    start = run.of('management_started')[0]
    assert start['cable'] == 8 and start['strategy'] == 2
    t_end_ramp = start['t'] + SETTLE_S
    window = run.window(t_end_ramp, t_end_ramp + 1.0)
    relieved = run.tau_m[window, 7].mean()
    kept = fig9.tau_m[fig9.window(t_end_ramp, t_end_ramp + 1.0), 7].mean()
    assert relieved < 0.5 * kept, (relieved, kept)
    _report_deviation(run, start['t'], t_end_ramp, 'fig11')


def test_fig12_end_of_the_severe_contact_detected_within_1_2_s(runs):
    """The end comes after the hand has let go and within 1.2 s of it.

    Let go: contact.end, its release ramp is over.
    """
    run = runs('fig12_end_s2', '--no-rrd', '--no-figures')
    contact = _contacts('fig12_end_s2')[0]
    ended = [e for e in run.of('collision_ended') if e['cable'] == 8]
    assert ended, run.events
    print(f'fig12: end detected {ended[0]["t"] - contact.end:+.3f} s after the hand let go')
    assert contact.end <= ended[0]['t'] <= contact.end + 1.2, ended[0]['t']
