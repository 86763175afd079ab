"""The graph benchmark runs the real cell (short), lockstep and real time, and returns figures."""

from cdpr_bringup import bench_graph
import pytest


@pytest.mark.graph
def test_graph_benchmark_returns_the_lockstep_and_real_time_figures():
    figures = bench_graph.run(duration_s=0.3, composed=False, probe_s=0.5)
    assert figures['lockstep_bench_duration_s'] == pytest.approx(0.3)
    assert figures['lockstep_wall_s'] > 0.3 / 100
    assert figures['lockstep_realtime_factor_with_startup'] == pytest.approx(
        0.3 / figures['lockstep_wall_s'])
    # the pace of the ticks: start-up and shutdown excluded, so faster than the whole run
    assert figures['lockstep_realtime_factor'] == pytest.approx(
        1.0 / figures['lockstep_wall_ms_per_tick'])
    assert figures['lockstep_realtime_factor'] > figures['lockstep_realtime_factor_with_startup']
    assert figures['lockstep_startup_shutdown_s'] > 0.0
    assert figures['graph_ticks'] == 300
    assert 0.0 <= figures['graph_fresh_command_ratio'] <= 1.0
    assert 0.0 < figures['graph_loop_latency_ms_p50'] <= figures['graph_loop_latency_ms_p99']
    assert 0.0 <= figures['graph_tick_lateness_ms_p50'] <= figures['graph_tick_lateness_ms_p99']
    assert figures['graph_skipped_ticks'] >= 0
    assert not any(name.startswith('composed_') for name in figures)
    assert 0.0 <= figures['probe_tick_lateness_ms_p50'] <= figures['probe_tick_lateness_ms_p99']
    assert 0.0 <= figures['probe_skipped_ratio'] < 1.0
