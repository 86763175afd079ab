"""Every command line with bad arguments: non-zero exit, one clear error line, no half output.

No traceback; no half-written output: an --out directory is left absent or empty.
"""

from concurrent.futures import ThreadPoolExecutor
import os
from pathlib import Path
import subprocess
import sys

import pytest

BIN = Path(sys.executable).parent
ROBOT = str(Path(__file__).resolve().parents[1] / 'cdpr_bringup' / 'config' / 'craft.yaml')
OUT = '{out}'          # replaced by the case's own output directory
BAD_YAML = '{bad_yaml}'
NO_METADATA = '{no_metadata}'
BROKEN_METADATA = '{broken_metadata}'
WRONG_FORMAT = '{wrong_format}'
EMPTY_BAG = '{empty_bag}'

#: id -> argv (program first); {out} and the bad-input placeholders are filled per case
CASES = {
    'sim_unknown_scenario': ['cdpr', 'sim', '--scenario', 'no_such_scenario', '--out', OUT],
    'sim_garbage_scenario': ['cdpr', 'sim', '--scenario', BAD_YAML, '--out', OUT],
    'sim_missing_robot': ['cdpr', 'sim', '--scenario', 'nominal', '--robot', 'missing.yaml',
                          '--out', OUT],
    'sim_no_out': ['cdpr', 'sim', '--scenario', 'nominal'],
    'cell_unknown_scenario': ['cell', '--scenario', 'no_such_scenario', '--out', OUT],
    'analyze_missing_bag': ['cdpr', 'analyze', 'no_such_bag', '--robot', ROBOT, '--out', OUT],
    'analyze_wrong_format': ['cdpr', 'analyze', WRONG_FORMAT, '--robot', ROBOT, '--out', OUT],
    'analyze_empty_bag': ['cdpr', 'analyze', EMPTY_BAG, '--robot', ROBOT, '--out', OUT],
    'analyze_no_metadata': ['cdpr', 'analyze', NO_METADATA, '--robot', ROBOT, '--out', OUT],
    'analyze_broken_metadata': ['cdpr', 'analyze', BROKEN_METADATA, '--robot', ROBOT,
                                '--out', OUT],
    'analyze_garbage_robot': ['cdpr', 'analyze', EMPTY_BAG, '--robot', BAD_YAML, '--out', OUT],
    'replay_missing_bag': ['cdpr', 'replay', 'no_such_bag'],
    'replay_wrong_format': ['cdpr', 'replay', WRONG_FORMAT],
    'replay_rate_not_a_number': ['cdpr', 'replay', WRONG_FORMAT, '--rate', 'fast'],
    'record_duration_not_a_number': ['cdpr', 'record', '--duration', 'long', '-o', OUT],
    'record_duration_negative': ['cdpr', 'record', '--duration', '-1', '-o', OUT],
    'record_bad_storage': ['cdpr', 'record', '--storage', 'tape', '-o', OUT],
    'view_wrong_format': ['cdpr', 'view', WRONG_FORMAT, '--save', OUT + '/run.rrd'],
    'view_missing_bag': ['cdpr', 'view', 'no_such_bag', '--save', OUT + '/run.rrd'],
    'figures_wrong_format': ['cdpr', 'figures', WRONG_FORMAT, '--out', OUT],
    'figures_missing_source': ['cdpr', 'figures', 'no_such_run', '--out', OUT],
    'bench_unknown_group': ['cdpr', 'bench', '--only', 'bogus'],
    'unknown_subcommand': ['cdpr', 'simulate'],
    'mock_rt_target_port_not_a_number': ['mock_rt_target', '--port', 'abc'],
    'mock_rt_target_unknown_scenario': ['mock_rt_target', '--scenario', 'no_such_scenario'],
    'mock_rt_target_bad_probability': ['mock_rt_target', '--drop', '2'],
}


def _inputs(root: Path, empty_bag: Path, wrong_format_bag: Path) -> dict[str, str]:
    bad_yaml = root / 'bad.yaml'
    bad_yaml.write_text('duration: [1, 2\nseed: x\n')
    no_metadata = root / 'no_metadata_bag'
    no_metadata.mkdir()
    (no_metadata / 'data_0.db3').write_bytes(b'not a database')
    broken = root / 'broken_metadata_bag'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: [\n')
    return {'bad_yaml': str(bad_yaml), 'no_metadata': str(no_metadata),
            'broken_metadata': str(broken), 'empty_bag': str(empty_bag),
            'wrong_format': str(wrong_format_bag)}


def _run(case: str, root: Path, inputs: dict[str, str]):
    out = root / case / 'out'
    out.parent.mkdir()
    program, *rest = CASES[case]
    argv = [str(BIN / program)] + [a.format(out=out, **inputs) for a in rest]
    env = dict(os.environ, PYTHONWARNINGS='ignore')
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60, env=env,
                            cwd=root / case, stdin=subprocess.DEVNULL)
    return result, out


@pytest.fixture(scope='module')
def results(tmp_path_factory, empty_bag, wrong_format_bag):
    root = tmp_path_factory.mktemp('cli')
    inputs = _inputs(root, empty_bag, wrong_format_bag)
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {case: pool.submit(_run, case, root, inputs) for case in CASES}
        return {case: future.result() for case, future in futures.items()}


def _error_lines(stderr: str) -> list[str]:
    """Return the lines of ``stderr`` that report an error.

    Argparse usage lines and ROS log lines are not errors of the command line.
    """
    return [line for line in stderr.splitlines()
            if line.strip() and not line.startswith((' ', 'usage:', '['))]


@pytest.mark.parametrize('case', sorted(CASES))
def test_bad_arguments_fail_cleanly(results, case):
    result, out = results[case]
    program = CASES[case][0]
    assert result.returncode != 0, f'exit 0 on bad input\n{result.stderr}'
    assert 'Traceback' not in result.stderr, result.stderr
    errors = _error_lines(result.stderr)
    assert len(errors) == 1, f'expected one error line, got:\n{result.stderr}'
    prefix = 'cdpr' if program == 'cell' else program   # `cell` is `cdpr sim` under the hood
    assert errors[0].startswith(prefix), errors[0]
    assert not out.exists() or not any(out.iterdir()), \
        f'partial output left: {sorted(p.name for p in out.iterdir())}'
