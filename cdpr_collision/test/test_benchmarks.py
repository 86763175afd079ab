import math

import numpy as np

from cdpr_collision import benchmarks


def test_run_returns_finite_figures():
    figures = benchmarks.run(physics=False)  # the physics part has its own smaller test
    for key in ('collision_step_us_p50', 'collision_step_us_p99',
                'synthetic_identification_composite_abs_noise_0n',
                'synthetic_identification_max_dtau_noise_0n'):
        assert math.isfinite(figures[key]) and figures[key] > 0.0
    assert figures['collision_step_us_p99'] >= figures['collision_step_us_p50']


def test_restarted_trajectory_starts_at_rest_on_the_full_trajectory(robot):
    from cdpr_control.trajectory import Trajectory

    full = Trajectory.load(benchmarks.TRAJECTORY_FILE, robot)
    for t0 in (0.0, 20.3, 44.0, 59.5):
        part = benchmarks.trajectory_from(robot, t0)
        start = part.sample(0.0)
        assert not start.twist.any()
        if t0 < 59.0:
            np.testing.assert_allclose(start.position, full.sample(t0).position, atol=1e-12)


def test_small_physics_suite_identifies_and_detects_in_time():
    figures = benchmarks.identification_suite(contacts=16)
    assert figures['missed'] == 0 and figures['early_detections'] == 0
    assert figures['accuracy_default'] >= 0.9
    assert figures['accuracy_default_detected'] == figures['accuracy_default']   # none missed
    assert figures['detection_delay_ms_max'] <= 10.0
