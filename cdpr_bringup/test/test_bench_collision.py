"""The physics suite of ``cdpr bench --only collision``: restarted trajectory, small suite."""

from cdpr_bringup import bench_collision
from cdpr_control.robot import load_robot
from cdpr_control.trajectory import Trajectory
import numpy as np

ROBOT = load_robot(bench_collision.ROBOT_FILE)


def test_restarted_trajectory_starts_at_rest_on_the_full_trajectory():
    full = Trajectory.load(bench_collision.TRAJECTORY_FILE, ROBOT)
    for t0 in (0.0, 20.3, 44.0, 59.5):
        part = bench_collision.trajectory_from(ROBOT, t0)
        start = part.sample(0.0)
        assert not start.twist.any()
        if t0 < 59.0:
            np.testing.assert_allclose(start.position, full.sample(t0).position, atol=1e-12)


def test_small_physics_suite_identifies_and_detects_in_time():
    figures = bench_collision.identification_suite(contacts=16)
    assert figures['missed'] == 0 and figures['early_detections'] == 0
    assert figures['accuracy_default'] >= 0.9
    assert figures['accuracy_default_detected'] == figures['accuracy_default']   # none missed
    assert figures['detection_delay_ms_max'] <= 10.0
