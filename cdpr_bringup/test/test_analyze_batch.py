"""The fast offline analysis equals the per-tick monitor; the indexed MCAP read equals rosbags."""

from pathlib import Path
import shutil

from cdpr_bringup import analyze, bag_io, bench_analysis
from cdpr_bringup.bench_analysis import Push
from cdpr_collision.batch import run_offline
from cdpr_collision.monitor_core import CollisionMonitor
from cdpr_control.kinematics import cable_geometry, cable_unit_vectors_batch
from cdpr_control.robot import load_robot
from cdpr_msgs_py import names
import numpy as np
import pytest

BRINGUP = Path(__file__).resolve().parents[1]
ROBOT = load_robot(analyze.default_robot_file())
TOPICS = [names.full_name(t) for t in analyze.INPUT_TOPICS]
# cable 8, then 3 with 6 overlapping it, then a short weak push on 1 (pattern of Table I)
PUSHES = (Push(cable=8, start_s=1.0, duration_s=2.0), Push(cable=3, start_s=5.0, force_n=20.0),
          Push(cable=6, start_s=5.6, duration_s=1.5, force_n=9.0),
          Push(cable=1, start_s=10.5, duration_s=0.6, force_n=8.0))


def _every_tick(ticks: analyze.Ticks):
    """Run the reference: cable_geometry and CollisionMonitor.step on every tick."""
    monitor = CollisionMonitor(ROBOT)
    outputs = [monitor.step(float(ticks.t[k]), ticks.tau_m[k], ticks.tau_d[k],
                            cable_geometry(ROBOT, ticks.p_d[k], ticks.rotation_d[k]).unit)
               for k in range(len(ticks.t))]
    return outputs, [e for out in outputs for e in out.events]


@pytest.fixture(scope='module')
def pushes_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp('pushes') / 'bag'
    bench_analysis.synthesize_bag(bag, 13.0, PUSHES, ROBOT, noise_n=0.3)
    return bag


def test_analysis_of_several_pushes_equals_the_per_tick_monitor(pushes_bag):
    analysis = analyze.analyze_bag(pushes_bag, ROBOT)
    outputs, expected = _every_tick(analysis.ticks)
    assert [e['cable'] for e in expected if e['event'] == 'cable_identified'][:2] == [8, 3]
    assert sum(e['event'] == 'collision_ended' for e in expected) >= 3
    assert analysis.events == expected
    phases = [analyze.PHASE_CODES[out.state.phase] for out in outputs]
    np.testing.assert_array_equal(analysis.phase, phases)
    for name in ('dtau', 'g', 'f_eq'):
        np.testing.assert_allclose(getattr(analysis, name),
                                   [getattr(out, name) for out in outputs], rtol=0, atol=1e-12)


def test_indexed_mcap_read_equals_the_generic_reader(pushes_bag):
    reader = bag_io.open_bag(pushes_bag)
    fast, damage = analyze.read_inputs_raw(reader, TOPICS)
    generic, _ = bag_io.read_topics_raw(reader, TOPICS)
    assert damage is None and fast == generic and len(fast[TOPICS[0]]) == 13000


def test_indexed_read_skips_other_topics(tmp_path, monkeypatch):
    bag = tmp_path / 'extras'
    bench_analysis.synthesize_bag(bag, 2.0, Push(cable=8, start_s=0.5), ROBOT, extras=True)
    reader = bag_io.open_bag(bag)
    assert len(reader.info.topics) == 6     # the inputs, cables/held and the two extras
    generic, _ = bag_io.read_topics_raw(reader, TOPICS)

    def refuse(*args):
        raise AssertionError('the generic reader was used')

    monkeypatch.setattr(bag_io, 'read_topics_raw', refuse)
    fast, damage = analyze.read_inputs_raw(reader, TOPICS)
    assert damage is None and fast == generic


def test_indexed_blocks_are_the_generic_readers_messages_stacked(pushes_bag):
    reader = bag_io.open_bag(pushes_bag)
    blocks, damage = analyze.read_inputs(reader, TOPICS)
    generic, _ = bag_io.read_topics_raw(reader, TOPICS)
    assert damage is None
    for topic in TOPICS:
        assert isinstance(blocks[topic], np.ndarray) and blocks[topic].dtype == np.uint8
        assert [bytes(row) for row in blocks[topic]] == generic[topic]


def test_messages_of_different_lengths_stay_a_list(tmp_path):
    store = bag_io.typestore()
    types = store.types
    bag = tmp_path / 'frames'
    with bag_io.BagWriter(bag) as writer:
        writer.add_topic(TOPICS[0], names.JOINT_STATE)
        for k, frame in enumerate(('world', 'w', 'world')):
            head = types['std_msgs/msg/Header'](
                stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=k), frame_id=frame)
            writer.write(TOPICS[0], k, bag_io.serialize(types[names.JOINT_STATE](
                header=head, name=list(names.CABLE_NAMES), position=np.zeros(8),
                velocity=np.zeros(8), effort=np.full(8, 30.0)), names.JOINT_STATE, store))
    storage = next(bag.glob('*.mcap'))
    raws = analyze._indexed_mcap_blocks(storage, TOPICS[:1])
    assert raws == analyze._indexed_mcap_raw(storage, TOPICS[:1])
    with pytest.raises(bag_io.BagError, match='one layout'):
        bag_io.joint_arrays(raws[TOPICS[0]], TOPICS[0])


@pytest.mark.parametrize('gaps', [[30] * 40 + [45] + [30] * 19, [30, 100, 45, 45, 30], [], [7],
                                  [30, 45] * 40])
def test_rows_copy_unevenly_spaced_messages(gaps):
    buffer = np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8)
    starts = np.cumsum([5] + gaps)
    expected = np.array([buffer[a:a + 20] for a in starts])
    np.testing.assert_array_equal(analyze._rows(buffer, starts, 20), expected)
    assert analyze._rows(buffer, starts[:0], 20).shape == (0, 20)
    with pytest.raises(ValueError, match='outside'):
        analyze._rows(buffer, starts + 4000, 20)
    with pytest.raises(ValueError, match='outside'):
        analyze._rows(buffer, starts - 10, 20)


def test_sqlite_and_damaged_bags_take_the_generic_reader(pushes_bag, tmp_path):
    bag = tmp_path / 'sqlite'
    bench_analysis.synthesize_bag(bag, 3.0, Push(cable=8, start_s=1.0), ROBOT, storage='sqlite3')
    assert analyze._mcap_file(bag_io.open_bag(bag)) is None
    assert [e['event'] for e in analyze.analyze_bag(bag, ROBOT).events][:2] == [
        'collision_detected', 'cable_identified']
    cut = tmp_path / 'cut'
    shutil.copytree(pushes_bag, cut)
    storage = next(cut.glob('*.mcap'))
    storage.write_bytes(storage.read_bytes()[:storage.stat().st_size // 2])
    with pytest.raises(analyze._NotIndexed):
        analyze._indexed_mcap_raw(storage, TOPICS)
    assert analyze.analyze_bag(cut, ROBOT).damage


def test_cell_run_offline_equals_the_per_tick_monitor():
    from cdpr_bringup.cell_core import run_cell_inprocess
    from cdpr_hw_bridge.mock_hardware import load_hardware
    from cdpr_msgs_py.scenario import load_scenario

    scenario = load_scenario(BRINGUP / 'scenarios' / 'table1_sequence.yaml')
    poses = {}

    def record(k, measurement, output, command):
        poses[k] = (output.p_d, output.R_d)

    run = run_cell_inprocess(scenario, ROBOT, load_hardware(), record=record, duration=4.0)
    ticks = analyze.Ticks(run['t'], run['tau_m'], run['tau_d'],
                          np.array([poses[k][0] for k in range(len(run['t']))]),
                          np.array([poses[k][1] for k in range(len(run['t']))]))
    _, expected = _every_tick(ticks)
    assert [e['cable'] for e in expected if e['event'] == 'cable_identified'] == [8]
    unit = cable_unit_vectors_batch(ROBOT, ticks.p_d, ticks.rotation_d)
    result = run_offline(CollisionMonitor(ROBOT), ticks.t, ticks.tau_m, ticks.tau_d, unit)
    assert result.events == expected
