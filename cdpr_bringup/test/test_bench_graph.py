"""The graph benchmark runs the real cell (short) and returns its figures."""

import pytest

from cdpr_bringup import bench_graph


@pytest.mark.graph
def test_graph_benchmark_returns_the_lockstep_figures():
    figures = bench_graph.run(duration_s=0.3)
    assert figures['lockstep_bench_duration_s'] == pytest.approx(0.3)
    assert figures['lockstep_wall_s'] > 0.3 / 100
    assert figures['lockstep_realtime_factor'] == pytest.approx(
        0.3 / figures['lockstep_wall_s'])
