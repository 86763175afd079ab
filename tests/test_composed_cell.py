"""``cdpr sim --composed``: the cell nodes in one process give the same lockstep run."""

from pathlib import Path

from cell_runs import run_cell
import numpy as np
import pytest

SCENARIO = str(Path(__file__).parent / 'scenarios' / 'composed_short.yaml')
#: events and ticks compared up to here [s]: the whole 3 s run (the runner lets the monitor and
#: arbiter answer the last ticks before it stops the cell)
COMPARED_UNTIL_S = 3.0


@pytest.mark.graph
def test_the_composed_cell_writes_the_events_of_the_multi_process_cell(tmp_path):
    composed = run_cell(SCENARIO, tmp_path / 'composed', '--composed', '--no-rrd',
                        '--no-figures', timeout=120)
    separate = run_cell(SCENARIO, tmp_path / 'separate', '--no-rrd', '--no-figures',
                        timeout=120)
    # one process (composed_cell.GROUPS): bridge, controller, monitor, arbiter and recorder
    assert sorted(p.name for p in (tmp_path / 'composed' / 'logs').iterdir()) == ['cell.log']
    log = (tmp_path / 'composed' / 'logs' / 'cell.log').read_text()
    assert 'written' in log and 'rosout' not in log     # the recorder's summary, logged cleanly
    early = [[e for e in run.events if e['t'] < COMPARED_UNTIL_S] for run in (composed, separate)]
    kinds = [event['event'] for event in early[0]]
    assert 'collision_detected' in kinds and 'management_started' in kinds
    assert 'collision_ended' in kinds
    assert early[0] == early[1]
    # compare the ticks both bags hold (a recorder more than 1 s behind would miss some)
    common = np.intersect1d(composed.t, separate.t)
    common = common[common < COMPARED_UNTIL_S]
    assert common.size > 0.5 * COMPARED_UNTIL_S * 1000
    rows = [np.searchsorted(run.t, common) for run in (composed, separate)]
    for name in ('tau_m', 'tau_d', 'tau_max'):
        np.testing.assert_array_equal(getattr(composed, name)[rows[0]],
                                      getattr(separate, name)[rows[1]], err_msg=name)
    assert composed.t[-1] == pytest.approx(3.0, abs=0.1)
    # the start gate (cdpr_msgs_py.start_gate): every stream, the arbiter's and the
    # controller's too, has tick 0 in the bag (each stream's writer matched before it)
    assert composed.t[0] == 0.0 and separate.t[0] == 0.0
    assert (tmp_path / 'composed' / 'bridge_stats.json').is_file()


@pytest.mark.parametrize('arguments, named', [
    (['--nodes', 'hw_bridge,planner'], "unknown ['planner']"),
    (['--nodes', 'controller,recorder'], 'the recorder needs --record'),
])
def test_a_bad_composition_is_named_before_anything_starts(arguments, named):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, '-m', 'cdpr_bringup.composed_cell', *arguments],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and named in done.stderr
