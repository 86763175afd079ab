"""The whole safety chain on the whole graph: detect, identify, manage, end, recover.

``cdpr sim``: every node its own process over DDS, lockstep, management auto.

Each scenario runs once; the tests read its events and bag. A contact's hand has let go at
its `end` (its release ramp is over then).
"""

from pathlib import Path

from cdpr_bringup.bench_safety import relief_time
from cdpr_msgs_py.scenario import load_scenario
from cell_runs import run_cell
import pytest

pytestmark = pytest.mark.graph
SCENARIOS = Path(__file__).parent / 'scenarios'
PAYOUT_RAD = 1e-4       # [rad] a shift of q_d below minus this pays cable out


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    cache = {}

    def get(name):
        if name not in cache:
            path = SCENARIOS / f'{name}.yaml'
            cache[name] = (run_cell(str(path), tmp_path_factory.mktemp(name), '--no-rrd',
                                    '--no-figures'), load_scenario(path).collisions)
        return cache[name]
    return get


def _relieved_at(run, cable, t_from, t_until):
    """Return the whole-chain benchmark's relief time [s] of the cable's measured tension.

    `bench_safety.relief_time`, with its mean over the 0.5 s before t_from for tau_ref; None when
    never.
    """
    before = run.tau_m[run.window(t_from - 0.5, t_from), cable - 1].mean()
    return relief_time(run.tau_m[:, cable - 1] - before, run.t, t_from, t_until)


def _chain(run, contact):
    """Return the (detection, identification, management, end) events of one contact.

    Its cable's, from its start on.
    """
    def first(kind):
        matches = [e for e in run.of(kind) if e['t'] >= contact.start
                   and e.get('cable', contact.cable) == contact.cable]
        return matches[0] if matches else None
    detected = [e for e in run.of('collision_detected') if e['t'] >= contact.start]
    return detected[0] if detected else None, first('cable_identified'), \
        first('management_started'), first('collision_ended')


def _assert_ended_and_recovered(run, contact, ended, within_s):
    assert ended is not None, run.events
    assert contact.end <= ended['t'] <= contact.end + within_s, (ended['t'], contact.end)
    assert any(e['event'] == 'recovered' and e['cable'] == contact.cable
               and e['t'] > ended['t'] for e in run.events), run.events


def test_a_severe_rigid_push_is_relieved_within_1_s_ended_after_release_and_recovered(runs):
    run, (contact,) = runs('safety_severe_depth')
    detected, identified, started, ended = _chain(run, contact)
    assert detected and identified['cable'] == contact.cable and started, run.events
    assert [e['cable'] for e in run.of('management_started')] == [contact.cable]
    relieved = _relieved_at(run, contact.cable, detected['t'], contact.end)
    print(f'safety_severe_depth: relieved {relieved - detected["t"]:.3f} s after detection, '
          f'ended {ended["t"] - contact.end:+.3f} s after the hand let go')
    assert relieved - detected['t'] <= 1.0
    _assert_ended_and_recovered(run, contact, ended, 1.2)


def test_a_strong_force_driven_push_is_managed_once_and_ends_without_false_faults(runs):
    """A strong force-driven push is managed once and ends without false faults.

    A 20 N push that follows the cable: the platform leaves its pose by ~5 cm and cables of the
    other internal-force mode go slack, the release jolts every cable. Still one contact: no second
    detection, no sensor fault, the end after the hand let go.
    """
    run, (contact,) = runs('safety_force_push')
    detected, identified, started, ended = _chain(run, contact)
    assert detected and identified['cable'] == contact.cable, run.events
    assert [e['cable'] for e in run.of('management_started')] == [contact.cable]
    assert len(run.of('collision_detected')) == 1 and not run.of('sensor_fault'), run.events
    print(f'safety_force_push: ended {ended["t"] - contact.end:+.3f} s after the hand let go')
    _assert_ended_and_recovered(run, contact, ended, 2.0)


def test_a_second_contact_while_the_first_is_managed_is_detected_and_managed(runs):
    run, contacts = runs('safety_second_contact')
    assert [e['cable'] for e in run.of('cable_identified')] == [c.cable for c in contacts]
    assert [e['cable'] for e in run.of('management_started')] == [c.cable for c in contacts]
    second = contacts[1]
    assert contacts[0].start < run.of('collision_detected')[1]['t'] < second.end
    for contact in contacts:
        _, _, _, ended = _chain(run, contact)
        # the end waits for the whole wrench to be quiet: the later of the two hands
        _assert_ended_and_recovered(run, contact, ended, 1.5 + max(
            0.0, max(c.end for c in contacts) - contact.end))


def test_a_contact_beside_a_faulty_sensor_is_managed_and_the_fault_reported(runs):
    run, (contact,) = runs('safety_beside_fault')
    faults = run.of('sensor_fault')
    assert [(e['cable'], e['kind']) for e in faults] == [(5, 'stuck')]
    _, identified, started, ended = _chain(run, contact)
    assert [e['cable'] for e in run.of('cable_identified')] == [contact.cable]
    assert started and started['cable'] == contact.cable
    _assert_ended_and_recovered(run, contact, ended, 1.2)


def test_the_demos_slow_severe_push_is_renamed_and_paid_out_on_its_own_cable(runs):
    """Rename the demo's slow severe push on 8 from 4 and pay out 8 only.

    The push alone, at the demo's trajectory time: its residual rises over 5 s, so little
    stands above the baseline at the identification, which names 4 with low confidence. The
    pair check renames it 8 (`cable_renamed`), its management moves to 8
    (`management_transferred`, not a second `management_started`), no sensor fault.
    """
    run, (contact,) = runs('safety_slow_push')
    assert [e['cable'] for e in run.of('cable_identified')] == [4], run.events
    renamed = [(e['renamed_from'], e['cable']) for e in run.of('cable_renamed')]
    moved = [(e['from_cable'], e['cable']) for e in run.of('management_transferred')]
    assert renamed == moved == [(4, contact.cable)], run.events
    assert [e['cable'] for e in run.of('management_started')] == [4], run.events
    paid_out = {c + 1 for c in range(8) if run.delta_q[:, c].min() < -PAYOUT_RAD}
    assert paid_out == {contact.cable}, paid_out
    assert not run.of('sensor_fault'), run.events
