"""The messaging floor: the cell's lockstep pattern without computation, over real processes."""

from cdpr_bringup import bench_floor
from cdpr_bringup.cell_graph import STREAM_ENDPOINTS
from cdpr_msgs_py import names
import pytest

TICKS = 300


def test_payloads_keep_the_stamp_of_each_tick_and_the_size_of_the_cell_messages():
    from cdpr_msgs_py import convert

    payloads = bench_floor.payloads()
    per_tick = {topic for publishes, _ in STREAM_ENDPOINTS.values() for topic in publishes}
    assert set(payloads) == per_tick - set(bench_floor.EVENT_DRIVEN)
    for topic, payload in payloads.items():
        assert payload.stamp_ns(payload.at(12_345_000_000 + 7)) == 12_345_000_007, topic
    real = convert.JointStateCdr(names.CABLE_NAMES).encode(
        5, position=[1.0] * 8, velocity=[2.0] * 8, effort=[3.0] * 8)
    assert len(payloads[names.CABLES_MEASURED].at(5)) == len(real)


@pytest.mark.graph
def test_floor_runs_answer_every_tick_in_order_in_both_variants():
    figures = bench_floor.run(ticks=TICKS, recorders=('count', 'none'), with_cell=False)
    for prefix in ('', 'composed_', 'no_recorder_', 'composed_no_recorder_'):
        ms = figures[f'floor_{prefix}wall_ms_per_tick']
        assert ms > 0.0
        assert figures[f'floor_{prefix}lockstep_realtime_factor'] == pytest.approx(1.0 / ms)
    assert figures['floor_ticks'] == TICKS


@pytest.mark.graph
def test_every_tick_is_answered_in_order_and_recorded(tmp_path):
    result = bench_floor.run_floor(TICKS, composed=False, recorder='count', out=tmp_path)
    assert (result['answered'], result['out_of_order']) == (TICKS, [])
    recorded = result['recorded']
    # the run ends at the answer to the last tick: the last two of these may come as it stops
    after_the_answer = bench_floor.ANSWERED_AFTER_THE_END
    for topic in set(bench_floor.payloads()) - after_the_answer:
        assert recorded[topic] == TICKS, topic
    for topic in after_the_answer:
        assert TICKS - 2 <= recorded[topic] <= TICKS, topic
    assert recorded[names.CLOCK] == TICKS // 10 + 1     # every 10 ms and the last tick
