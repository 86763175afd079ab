"""Tests of the eight-phase quintic trajectory."""

from cdpr_control.kinematics import rotation_rpy
from cdpr_control.trajectory import resolve_trajectory_path, Trajectory
from cdpr_msgs_py.yaml_fields import ConfigError
import numpy as np
import pytest
import yaml


@pytest.fixture(scope='module')
def trajectory(robot):
    return Trajectory.load('craft_8phase', robot)


def test_starts_and_ends_at_initial_pose_at_rest(robot, trajectory):
    assert trajectory.duration == pytest.approx(60.0)
    for t in (0.0, 60.0, 75.0, -1.0):
        sample = trajectory.sample(t)
        np.testing.assert_allclose(sample.position, robot.initial_position, atol=1e-12)
        np.testing.assert_allclose(sample.rotation, rotation_rpy(robot.initial_rpy), atol=1e-12)
        np.testing.assert_allclose(sample.twist, 0.0, atol=1e-12)
        np.testing.assert_allclose(sample.twist_rate, 0.0, atol=1e-12)


def test_phase_boundaries_are_at_rest_and_moves_are_small(robot, trajectory):
    for t in np.arange(7.5, 60.0, 7.5):
        sample = trajectory.sample(t)
        np.testing.assert_allclose(sample.twist, 0.0, atol=1e-12)
        np.testing.assert_allclose(sample.twist_rate, 0.0, atol=1e-12)
    offsets = [np.abs(trajectory.sample(t).position - robot.initial_position).max()
               for t in np.arange(0, 60, 0.5)]
    assert 0.2 < max(offsets) <= 0.31


@pytest.mark.parametrize('t', [1.3, 10.0, 20.7, 33.3, 47.1, 58.9])
def test_twist_and_rate_match_finite_differences(trajectory, t):
    h = 1e-5
    before, now, after = (trajectory.sample(t + d) for d in (-h, 0.0, h))
    np.testing.assert_allclose(now.twist[:3], (after.position - before.position) / (2 * h),
                               atol=1e-8)
    skew = (after.rotation - before.rotation) / (2 * h) @ now.rotation.T
    np.testing.assert_allclose(now.twist[3:], [skew[2, 1], skew[0, 2], skew[1, 0]], atol=1e-8)
    np.testing.assert_allclose(now.twist_rate, (after.twist - before.twist) / (2 * h),
                               atol=1e-6)


def test_loop_wraps(robot):
    looping = Trajectory.load('craft_8phase', robot, loop=True)
    np.testing.assert_allclose(looping.sample(61.3).position, looping.sample(1.3).position)


def _write(tmp_path, edit):
    doc = yaml.safe_load(resolve_trajectory_path('craft_8phase').read_text())
    edit(doc)
    path = tmp_path / 'trajectory.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_infeasible_waypoint_is_named(robot, tmp_path):
    def too_high(doc):
        doc['phases'][2]['position_m'] = [1.78, 2.23, 2.7]
    with pytest.raises(ConfigError, match=r'^phases\.2: waypoint not wrench-feasible'):
        Trajectory.load(_write(tmp_path, too_high), robot)


def test_infeasible_time_is_named(robot, tmp_path):
    def too_fast(doc):
        doc['phases'][0]['duration_s'] = 0.2
    with pytest.raises(ConfigError, match=r'^phases: not wrench-feasible .* at t = 0\.\d+ s'):
        Trajectory.load(_write(tmp_path, too_fast), robot)


@pytest.mark.parametrize('edit, message', [
    (lambda d: d['phases'][1].update(rpy_rad=[0, 0]), 'phases.1.rpy_rad: expected 3 numbers'),
    (lambda d: d['phases'][0].update(duration_s=0.0), 'phases.0.duration_s: must be > 0'),
    (lambda d: d.update(phases=[]), 'phases: expected at least 1 items'),
    (lambda d: d['start'].update(rpy=[0, 0, 0]), 'start.rpy: unknown key'),
])
def test_bad_fields_are_named(robot, tmp_path, edit, message):
    with pytest.raises(ConfigError, match='^' + message):
        Trajectory.load(_write(tmp_path, edit), robot)


def test_unknown_name_is_refused(robot):
    with pytest.raises(ConfigError, match="^trajectory: no trajectory named 'nope'.*available"):
        Trajectory.load('nope', robot)


def test_rotation_matches_rpy_convention(trajectory):
    for t in (3.1, 17.0, 29.9, 52.4):
        sample = trajectory.sample(t)
        np.testing.assert_allclose(sample.rotation, rotation_rpy(sample.rpy), atol=1e-14)
