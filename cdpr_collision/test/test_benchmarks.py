import math

from cdpr_collision import benchmarks


def test_run_returns_finite_figures():
    figures = benchmarks.run()   # the physics suite: cdpr_bringup/test/test_bench_collision.py
    for key in ('collision_step_us_p50', 'collision_step_us_p99',
                'synthetic_identification_composite_abs_noise_0n',
                'synthetic_identification_max_dtau_noise_0n'):
        assert math.isfinite(figures[key]) and figures[key] > 0.0
    assert figures['collision_step_us_p99'] >= figures['collision_step_us_p50']
