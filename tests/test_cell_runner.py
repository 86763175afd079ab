"""The cell runner as a user meets it: --help, bad input, Ctrl-C and a node that dies."""

from pathlib import Path
import signal
import subprocess
import sys
import time

import psutil
import pytest

CDPR = str(Path(sys.executable).parent / 'cdpr')
SUBCOMMANDS = ['sim', 'analyze', 'replay', 'record', 'view', 'figures', 'bench']


@pytest.mark.parametrize('subcommand', [None, *SUBCOMMANDS])
def test_help_everywhere(subcommand):
    argv = [CDPR] + ([subcommand] if subcommand else []) + ['--help']
    result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    assert result.stdout.startswith('usage: cdpr')


def test_bad_scenario_field_is_named_and_nothing_starts(tmp_path):
    scenario = tmp_path / 'bad.yaml'
    scenario.write_text('duration: 5.0\nseed: 1\ntrajectory: craft_8phase\nmanagement: auto\n'
                        'collisions:\n  - {cable: 9, start: 1.0, duration: 1.0, depth: 0.05,\n'
                        '     position: 0.5, direction: [0, 1, 0], rise: 0.1}\n')
    result = subprocess.run([CDPR, 'sim', '--scenario', str(scenario), '--out',
                             str(tmp_path / 'out')], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'collisions.0.cable' in result.stderr
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('extra,named', [
    (['--hardware', '/nonexistent/mock.yaml'], '--hardware'),
    (['--robot', '/nonexistent/robot.yaml'], 'robot.yaml'),
])
def test_bad_file_is_named_before_anything_starts(tmp_path, extra, named):
    result = subprocess.run([CDPR, 'sim', '--scenario', 'fig4_detect', '--out',
                             str(tmp_path / 'out'), *extra],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert named in result.stderr and 'Traceback' not in result.stderr
    assert not (tmp_path / 'out').exists()


def _children_of_run(out: Path) -> list[psutil.Process]:
    """Return the processes whose command line mentions the run directory (the cell's nodes)."""
    found = []
    for proc in psutil.process_iter(['cmdline']):
        cmdline = proc.info['cmdline'] or []
        if any(str(out) in part for part in cmdline) and 'sim' not in cmdline[1:3]:
            found.append(proc)
    return found


def _start_run(out: Path) -> subprocess.Popen:
    runner = subprocess.Popen([CDPR, 'sim', '--scenario', 'nominal', '--out', str(out),
                               '--no-rrd', '--no-figures'],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while not (out / 'logs' / 'hw_bridge.log').exists() or \
            'configured' not in (out / 'logs' / 'hw_bridge.log').read_text():
        assert runner.poll() is None, runner.communicate()[1]
        assert time.monotonic() < deadline, 'the bridge was never configured'
        time.sleep(0.2)  # polling a file written by another process, not synchronising on time
    return runner


def _wait_gone(out: Path, timeout: float = 30.0) -> list[psutil.Process]:
    deadline = time.monotonic() + timeout
    while (left := _children_of_run(out)) and time.monotonic() < deadline:
        time.sleep(0.2)
    return left


@pytest.mark.graph
def test_ctrl_c_stops_every_node_and_leaves_no_orphan(tmp_path):
    out = tmp_path / 'run'
    runner = _start_run(out)
    runner.send_signal(signal.SIGINT)
    _, stderr = runner.communicate(timeout=60)
    assert runner.returncode == 130, stderr
    assert 'interrupted' in stderr
    assert _wait_gone(out) == []


@pytest.mark.graph
def test_a_node_that_dies_is_named_with_its_log_and_the_rest_stopped(tmp_path):
    out = tmp_path / 'run'
    runner = _start_run(out)
    victims = [p for p in _children_of_run(out) if '__node:=monitor' in ' '.join(p.cmdline())]
    assert victims, 'monitor process not found'
    victims[0].kill()
    _, stderr = runner.communicate(timeout=60)
    assert runner.returncode == 1
    assert "node 'monitor' exited" in stderr
    assert 'last log lines' in stderr
    assert _wait_gone(out) == []
