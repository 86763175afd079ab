"""Figures: PNGs from a synthetic bag and from a run directory, clean errors otherwise."""

import argparse
import json
import shutil

from cdpr_bringup import bench_analysis, figures
import pytest

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('fig') / 'bag'
    bench_analysis.synthesize_bag(path, 7.0, bench_analysis.Push(cable=8), noise_n=0.02,
                                  extras=True)
    return path


def args(source, out):
    return argparse.Namespace(source=str(source), out=str(out),
                              robot=str(figures.analyze.default_robot_file()), namespace='cdpr')


def test_figures_of_a_bag(bag, tmp_path, capsys):
    assert figures.run(args(bag, tmp_path)) == 0
    for name in figures.FIGURE_FILES:
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, name
    assert capsys.readouterr().out.count('.png') == len(figures.FIGURE_FILES)


def test_run_directory_events_are_used(bag, tmp_path):
    run_dir = tmp_path / 'run'
    run_dir.mkdir()
    shutil.copytree(bag, run_dir / 'bag')
    event = {'t': 2.1, 'event': 'cable_identified', 'cable': 3, 'cable_max_dtau': 3,
             'g': [0.0] * 8, 'dtau': [0.0] * 8}
    (run_dir / 'events.jsonl').write_text(json.dumps(event) + '\n')
    robot = figures.load_robot(figures.analyze.default_robot_file())
    data = figures.analyze.load_run(run_dir, robot)
    assert data.events == [event]
    assert figures.analyze.collided_cable(data) == 3
    assert data.management['tau_max'].shape == (7000, 8)
    assert data.contact['force'][:, 1].max() == pytest.approx(12.0)
    assert len(figures.make_figures(data, tmp_path / 'out')) == 5


def test_not_a_run(tmp_path, empty_bag, capsys):
    assert figures.run(args(tmp_path, tmp_path / 'out')) == 1
    assert 'neither a bag' in capsys.readouterr().err
    assert figures.run(args(empty_bag, tmp_path / 'out')) == 1
    assert 'empty' in capsys.readouterr().err
