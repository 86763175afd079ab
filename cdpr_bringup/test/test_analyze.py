"""Offline analysis: synthetic bags in, events and summaries out; damaged / wrong bags."""

import argparse
import json

from cdpr_bringup import analyze, bench_analysis
from cdpr_control.robot import load_robot
import numpy as np
import pytest


@pytest.fixture(scope='module')
def robot():
    return load_robot(analyze.default_robot_file())


@pytest.fixture(scope='module')
def push_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp('bags') / 'push'
    bench_analysis.synthesize_bag(bag, 8.0, bench_analysis.Push(cable=8, force_n=12.0),
                                  noise_n=0.02)
    return bag


def args(bag, out, robot_yaml=analyze.default_robot_file()):
    return argparse.Namespace(bag=str(bag), robot=str(robot_yaml), out=str(out),
                              namespace='cdpr', progress=False)


def test_push_on_cable_8_is_found_classified_and_ended(push_bag, tmp_path, capsys):
    assert analyze.run(args(push_bag, tmp_path)) == analyze.EXIT_OK
    events = [json.loads(line) for line in (tmp_path / 'events.jsonl').read_text().splitlines()]
    kinds = [e['event'] for e in events]
    assert kinds[0] == 'collision_detected' and 2.0 < events[0]['t'] < 2.3
    report = json.loads((tmp_path / 'summary.json').read_text())
    assert report['ticks'] == 8000 and not report['damaged']
    [row] = report['collisions']
    assert row['cable'] == 8 and row['cable_max_dtau'] == 8 and row['severity'] == 'severe'
    assert 5.0 < row['t_ended'] < 7.0
    assert 'severe' in (tmp_path / 'summary.txt').read_text()
    assert 'collisions: 1' in capsys.readouterr().out
    residuals = np.load(tmp_path / 'residuals.npz')
    assert residuals['dtau'].shape == (8000, 8)
    assert np.linalg.norm(residuals['f_eq'], axis=1).max() == pytest.approx(12.0, abs=0.5)


def test_quiet_bag_gives_no_event(tmp_path, robot):
    bag = tmp_path / 'quiet'
    bench_analysis.synthesize_bag(bag, 2.0, None, robot)
    result = analyze.analyze_bag(bag, robot)
    assert result.events == [] and result.collisions == []
    assert (result.phase == 0).all()


def test_pairing_by_stamp_drops_unmatched_ticks(robot):
    t, tau_m, tau_d, p_d, rotation = bench_analysis.synthetic_ticks(robot, 0.01, None)
    stamps = np.round(t * 1e9).astype(np.int64)
    names = tuple(f'cable_{i}' for i in range(1, 9))
    empty = np.zeros((len(t), 0))
    measured = analyze.bag_io.JointArrays(stamps, names, empty, empty, tau_m)
    desired = analyze.bag_io.JointArrays(stamps[2:], names, empty, empty, tau_d[2:])
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    pose = analyze.bag_io.PoseArrays(stamps[::-1], p_d[::-1], quat)
    ticks = analyze.pair_ticks(measured, desired, pose)
    np.testing.assert_array_equal(ticks.t, t[2:])
    np.testing.assert_array_equal(ticks.p_d, p_d[2:])
    np.testing.assert_array_equal(ticks.tau_d, tau_d[2:])


def test_pairing_takes_the_held_readings_of_each_tick_by_stamp(robot):
    t, tau_m, tau_d, p_d, _ = bench_analysis.synthetic_ticks(robot, 0.01, None)
    stamps = np.round(t * 1e9).astype(np.int64)
    names = tuple(f'cable_{i}' for i in range(1, 9))
    empty = np.zeros((len(t), 0))
    measured = analyze.bag_io.JointArrays(stamps, names, empty, empty, tau_m)
    desired = analyze.bag_io.JointArrays(stamps, names, empty, empty, tau_d)
    pose = analyze.bag_io.PoseArrays(stamps, p_d, np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1)))
    flags = np.zeros((len(t), 8))
    flags[4:6, 6] = 1.0
    keep = np.arange(len(t)) != 3                  # the held mask of tick 3 was not recorded
    held = analyze.bag_io.JointArrays(stamps[keep][::-1], names, empty[keep], empty[keep],
                                      flags[keep][::-1])
    ticks = analyze.pair_ticks(measured, desired, pose, held)
    np.testing.assert_array_equal(ticks.t, t[keep])
    np.testing.assert_array_equal(ticks.held, flags[keep] == 1.0)
    bad = flags.copy()
    bad[2, 1] = 0.5
    with pytest.raises(analyze.AnalysisError, match=r'cables/held.effort\[2, 1\] \(cable_2\)'):
        analyze.pair_ticks(measured, desired, pose,
                           analyze.bag_io.JointArrays(stamps, names, empty, empty, bad))
    assert analyze.pair_ticks(measured, desired, pose).held is None


@pytest.mark.parametrize('held_record', bench_analysis.HELD_RECORDS)
def test_a_held_reading_is_a_nan_fault_from_the_bag_or_its_diagnostics(tmp_path, robot,
                                                                       held_record):
    """A held reading is a nan fault, from cables/held or from the bag's diagnostics.

    cables/held, or for a bag recorded before it the bridge's tension_sensors status: the same held
    ticks, the same nan fault on the first of them, the same events.
    """
    bag = tmp_path / held_record
    hold = bench_analysis.Hold(cable=7, start_s=1.0, duration_s=0.5)
    bench_analysis.synthesize_bag(bag, 3.0, None, robot, hold=hold, held_record=held_record)
    warnings = []
    analysis = analyze.analyze_bag(bag, robot, warn=warnings.append)
    assert warnings == []
    np.testing.assert_array_equal(analysis.ticks.held, hold.mask(analysis.ticks.t))
    faults = [(e['t'], e['cable'], e['kind']) for e in analysis.events
              if e['event'] == 'sensor_fault']
    assert faults == [(1.0, 7, 'nan')]
    assert [e['cable'] for e in analysis.events if e['event'] == 'sensor_recovered'] == [7]
    assert not analysis.collisions


def test_a_bag_without_held_readings_takes_none_as_held_and_says_so(tmp_path, robot):
    source = tmp_path / 'held'
    bench_analysis.synthesize_bag(source, 2.0, None, robot,
                                  hold=bench_analysis.Hold(start_s=0.5, duration_s=0.5))
    bag = tmp_path / 'inputs_only'
    _copy_with_bad_values(source, bag, ())
    warnings = []
    analysis = analyze.analyze_bag(bag, robot, warn=warnings.append)
    assert analysis.ticks.held is None and analysis.events == []
    assert any('no held readings recorded' in w for w in warnings)


def test_truncated_bag_exit_3_with_partial_analysis(push_bag, tmp_path):
    bag = tmp_path / 'cut'
    bag.mkdir()
    storage = next(push_bag.glob('*.mcap'))
    (bag / storage.name).write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])
    (bag / 'metadata.yaml').write_text((push_bag / 'metadata.yaml').read_text())
    out = tmp_path / 'out'
    assert analyze.run(args(bag, out)) == analyze.EXIT_DAMAGED
    report = json.loads((out / 'summary.json').read_text())
    assert report['damaged'] and 'truncated' in report['damage']
    assert 1000 < report['ticks'] < 8000
    assert not list(out.glob('.*tmp*'))


def test_bag_without_cdpr_topics_is_refused(chatter_bag, tmp_path, capsys):
    assert analyze.run(args(chatter_bag, tmp_path)) == analyze.EXIT_ERROR
    err = capsys.readouterr().err
    assert 'no message on /cdpr/cables/measured' in err and err.count('\n') == 1


@pytest.mark.parametrize('bag, word', [('empty_bag', 'empty'),
                                       ('wrong_format_bag', 'wrong_format')])
def test_bag_errors_are_one_line(tmp_path, capsys, request, bag, word):
    assert analyze.run(args(request.getfixturevalue(bag), tmp_path)) == analyze.EXIT_ERROR
    err = capsys.readouterr().err
    assert word in err and err.count('\n') == 1


def test_bad_robot_file(tmp_path, push_bag, capsys):
    bad = tmp_path / 'robot.yaml'
    bad.write_text('cables: 3\n')
    assert analyze.run(args(push_bag, tmp_path, bad)) == analyze.EXIT_ERROR
    assert 'robot' in capsys.readouterr().err


def test_progress_bar_reaches_100_percent():
    import io
    stream = io.StringIO()
    bar = analyze.ProgressBar(stream)
    for done in range(1, 201):
        bar(done, 200)
    assert stream.getvalue().endswith('100% 200/200 ticks\n')


def test_bench_returns_figures():
    figures = bench_analysis.run(duration_s=2.0)
    assert figures['ticks'] == 2000
    assert figures['offline_analysis_realtime_factor'] > 0


def _copy_with_bad_values(source, target, bad_ticks):
    """Copy the three input topics of bag `source` to `target` with bad values.

    NaN tensions on the measured tick `bad_ticks[0]` and a zero orientation on the desired pose of
    the others.
    """
    from cdpr_bringup import bag_io
    from cdpr_msgs_py import names

    store = bag_io.typestore()
    topics = {key: names.full_name(key) for key in analyze.INPUT_TOPICS}
    types = {topics[names.CABLES_MEASURED]: names.JOINT_STATE,
             topics[names.CABLES_DESIRED]: names.JOINT_STATE,
             topics[names.DESIRED_POSE]: names.POSE_STAMPED}
    reader = bag_io.open_bag(source)
    with bag_io.BagWriter(target) as bag:
        for topic, msgtype in types.items():
            bag.add_topic(topic, msgtype, bag_io.make_qos(depth=50))
        counts = dict.fromkeys(types, 0)
        for topic, _, stamp_ns, raw in reader.raw_messages(list(types)):
            k, counts[topic] = counts[topic], counts[topic] + 1
            if k in bad_ticks:
                msg = store.deserialize_cdr(raw, types[topic])
                if topic == topics[names.CABLES_MEASURED] and k == bad_ticks[0]:
                    effort = msg.effort.copy()
                    effort[3] = np.nan
                    msg.effort = effort
                elif topic == topics[names.DESIRED_POSE] and k != bad_ticks[0]:
                    orientation = msg.pose.orientation
                    orientation.x = orientation.y = orientation.z = orientation.w = 0.0
                raw = bag_io.serialize(msg, types[topic], store)
            bag.write(topic, stamp_ns, raw)


def test_non_finite_ticks_are_dropped_with_a_warning_and_the_rest_analysed(push_bag, tmp_path,
                                                                           robot):
    bag = tmp_path / 'bad_values'
    _copy_with_bad_values(push_bag, bag, (500, 700, 701))
    warnings = []
    analysis = analyze.analyze_bag(bag, robot, warn=warnings.append)
    assert any('3 ticks with non-finite values dropped' in w for w in warnings)
    assert len(analysis.ticks.t) == 8000 - 3
    assert np.isfinite(analysis.dtau).all() and np.isfinite(analysis.ticks.rotation_d).all()
    assert [row['cable'] for row in analysis.collisions] == [8]


def test_a_renamed_collision_is_one_row_under_its_new_name():
    events = [
        {'t': 2.08, 'event': 'collision_detected', 'cable_max_dtau': 8, 'dtau_max': 5.3},
        {'t': 2.12, 'event': 'cable_identified', 'cable': 4, 'cable_max_dtau': 8,
         'confidence': 'low'},
        {'t': 2.42, 'event': 'cable_renamed', 'cable': 8, 'renamed_from': 4},
        {'t': 2.42, 'event': 'classified', 'cable': 8, 'severity': 'minor', 'f_eq': 7.0},
        {'t': 7.27, 'event': 'collision_ended', 'cable': 8},
    ]
    [row] = analyze.collisions(events)
    assert (row['cable'], row['renamed_from'], row['severity']) == (8, 4, 'minor')
    assert row['t_identified'] == 2.12 and row['t_classified'] == 2.42
    assert row['t_ended'] == 7.27
