"""Tests of the swivel-pulley IGM, wrench matrix and rotation helpers."""

from cdpr_control.kinematics import (
    angular_velocity_map, angular_velocity_map_rate, cable_geometry, cable_lengths_and_wrench,
    cable_unit_vectors_batch, quaternion_from_rotation, rotation_from_quaternion, rotation_rpy,
    rpy_from_rotation
)
import numpy as np
import pytest


def _pose(robot):
    return robot.initial_position.copy(), rotation_rpy(robot.initial_rpy)


def _skew_exp(omega):
    """Rotation matrix exp([omega]x) (Rodrigues)."""
    angle = np.linalg.norm(omega)
    if angle < 1e-15:
        return np.eye(3)
    k = omega / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def test_hand_worked_pulley_case(robot):
    """Exit at the origin, axis [0,0,-1], r = 0.5 m, anchor at (0.5, 0, -1) (platform b = 0).

    The pulley centre is C = (0.5, 0, 0); the anchor is 1 m = 2r straight below C, so the
    tangent from the anchor touches the pulley at 60 deg from the downward vertical: the leave
    point is at angle -30 deg from the horizontal e = +x, L = C + 0.5 (cos30, 0, -sin30) =
    (0.5 + 0.25 sqrt3, 0, -0.25). The cable enters at the origin going up, wraps over the top
    (180 deg) and 30 deg more: wrap = 7 pi / 6. Free segment sqrt(1 - 0.25) = sqrt3 / 2.
    Length = 0.5 * 7 pi / 6 + sqrt3 / 2; unit from anchor to L = (sin30, 0, cos30).
    """
    zeros = np.zeros((8, 3))
    single = robot.replace(
        exit_points=zeros, anchors=zeros, pulley_radius=np.full(8, 0.5),
        pulley_axis=np.tile([0.0, 0.0, -1.0], (8, 1)))
    geo = cable_geometry(single, np.array([0.5, 0.0, -1.0]), np.eye(3))
    np.testing.assert_allclose(geo.wrap_angles, 7 * np.pi / 6, atol=1e-12)
    np.testing.assert_allclose(geo.lengths, 7 * np.pi / 12 + np.sqrt(3) / 2, atol=1e-12)
    np.testing.assert_allclose(geo.leave_points[0], [0.5 + 0.25 * np.sqrt(3), 0, -0.25],
                               atol=1e-12)
    np.testing.assert_allclose(geo.unit[:, 0], [0.5, 0.0, np.sqrt(3) / 2], atol=1e-12)


def test_zero_radius_gives_point_anchors(robot):
    point = robot.replace(pulley_radius=np.zeros(8))
    p, rot = _pose(robot)
    geo = cable_geometry(point, p, rot)
    anchors = p + robot.anchors @ rot.T
    diff = robot.exit_points - anchors
    np.testing.assert_allclose(geo.lengths, np.linalg.norm(diff, axis=1), atol=1e-12)
    np.testing.assert_allclose(geo.unit, (diff / geo.lengths[:, None]).T, atol=1e-12)
    np.testing.assert_allclose(geo.leave_points, robot.exit_points, atol=1e-12)
    np.testing.assert_allclose(geo.anchors_world, anchors, atol=1e-12)


def test_initial_lengths_match_geometry_facts(robot):
    geo = cable_geometry(robot, *_pose(robot))
    assert np.all((geo.lengths > 3.0) & (geo.lengths < 3.4))
    np.testing.assert_allclose(np.linalg.norm(geo.unit, axis=0), 1.0, atol=1e-12)
    assert np.all((geo.wrap_angles > np.pi / 2) & (geo.wrap_angles < np.pi))


@pytest.mark.parametrize('seed', range(5))
def test_length_rates_equal_minus_wrench_transpose_twist(robot, seed):
    rng = np.random.default_rng(seed)
    p, rot = _pose(robot)
    p = p + rng.uniform(-0.2, 0.2, 3)
    rot = _skew_exp(rng.uniform(-0.1, 0.1, 3)) @ rot
    twist = rng.normal(size=6)
    geo = cable_geometry(robot, p, rot)
    h = 1e-6
    plus = cable_geometry(robot, p + h * twist[:3], _skew_exp(h * twist[3:]) @ rot)
    minus = cable_geometry(robot, p - h * twist[:3], _skew_exp(-h * twist[3:]) @ rot)
    rates = (plus.lengths - minus.lengths) / (2 * h)
    np.testing.assert_allclose(rates, -geo.wrench.T @ twist, atol=1e-7)


def test_wrench_matrix_sums_cable_forces_and_moments(robot):
    rng = np.random.default_rng(3)
    p, rot = _pose(robot)
    geo = cable_geometry(robot, p, rot)
    tensions = rng.uniform(1.0, 100.0, 8)
    force = (geo.unit * tensions).sum(axis=1)
    moment = sum(np.cross(geo.anchors_world[i] - p, tensions[i] * geo.unit[:, i])
                 for i in range(8))
    np.testing.assert_allclose(geo.wrench @ tensions, np.r_[force, moment], atol=1e-9)


def test_rpy_round_trip_and_convention():
    rpy = np.array([0.3, -0.2, 1.1])
    rot = rotation_rpy(rpy)
    rx = rotation_rpy([0.3, 0, 0])
    ry = rotation_rpy([0, -0.2, 0])
    rz = rotation_rpy([0, 0, 1.1])
    np.testing.assert_allclose(rot, rz @ ry @ rx, atol=1e-15)
    np.testing.assert_allclose(rx[1:, 1:], [[np.cos(0.3), -np.sin(0.3)],
                                            [np.sin(0.3), np.cos(0.3)]], atol=1e-15)
    np.testing.assert_allclose(rpy_from_rotation(rot), rpy, atol=1e-12)
    np.testing.assert_allclose(rotation_from_quaternion(quaternion_from_rotation(rot)), rot,
                               atol=1e-12)


def test_angular_velocity_map_matches_rotation_derivative():
    rpy = np.array([0.1, -0.3, 0.7])
    rpy_dot = np.array([0.4, 0.2, -0.5])
    rpy_ddot = np.array([-0.3, 0.1, 0.6])
    h = 1e-6

    def omega_at(dt):
        angles = rpy + rpy_dot * dt + 0.5 * rpy_ddot * dt * dt
        rot_dot = (rotation_rpy(angles + h * (rpy_dot + rpy_ddot * dt))
                   - rotation_rpy(angles - h * (rpy_dot + rpy_ddot * dt))) / (2 * h)
        skew = rot_dot @ rotation_rpy(angles).T
        return np.array([skew[2, 1], skew[0, 2], skew[1, 0]])

    np.testing.assert_allclose(angular_velocity_map(rpy) @ rpy_dot, omega_at(0.0), atol=1e-8)
    omega_dot = (angular_velocity_map(rpy) @ rpy_ddot
                 + angular_velocity_map_rate(rpy, rpy_dot) @ rpy_dot)
    np.testing.assert_allclose(omega_dot, (omega_at(1e-4) - omega_at(-1e-4)) / 2e-4, atol=1e-5)


@pytest.mark.parametrize('radius_scale', [1.0, 0.0])
def test_batched_unit_vectors_equal_cable_geometry_per_pose(robot, radius_scale):
    model = robot.replace(pulley_radius=robot.pulley_radius * radius_scale)
    rng = np.random.default_rng(7)
    count = 2100                                  # more than two chunks of the batch
    positions = robot.initial_position + rng.uniform(-0.3, 0.3, (count, 3))
    rotations = np.array([rotation_rpy(rng.uniform(-0.3, 0.3, 3)) for _ in range(count)])
    batch = cable_unit_vectors_batch(model, positions, rotations)
    assert batch.shape == (count, 3, 8) and batch.flags['C_CONTIGUOUS']
    single = np.array([cable_geometry(model, p, rot).unit
                       for p, rot in zip(positions, rotations)])
    np.testing.assert_array_equal(batch, single)   # bit for bit: the offline analysis relies on it


@pytest.mark.parametrize('radius_scale', [1.0, 0.0])
def test_lengths_and_wrench_are_the_numbers_of_cable_geometry(robot, radius_scale):
    model = robot.replace(pulley_radius=robot.pulley_radius * radius_scale)
    rng = np.random.default_rng(11)
    for _ in range(20):
        p = robot.initial_position + rng.uniform(-0.3, 0.3, 3)
        rot = rotation_rpy(rng.uniform(-0.3, 0.3, 3))
        lengths, wrench = cable_lengths_and_wrench(model, p, rot)
        geo = cable_geometry(model, p, rot)
        np.testing.assert_array_equal(lengths, geo.lengths)
        np.testing.assert_array_equal(wrench, geo.wrench)


def test_batched_unit_vectors_accept_broadcast_rotation_and_refuse_bad_shapes(robot):
    p, rot = _pose(robot)
    positions = np.tile(p, (5, 1))
    batch = cable_unit_vectors_batch(robot, positions, np.broadcast_to(rot, (5, 3, 3)))
    np.testing.assert_allclose(batch[3], cable_geometry(robot, p, rot).unit, atol=1e-12)
    assert cable_unit_vectors_batch(robot, np.empty((0, 3)), np.empty((0, 3, 3))).shape == (
        0, 3, 8)
    with pytest.raises(ValueError, match='positions/rotations'):
        cable_unit_vectors_batch(robot, positions, np.tile(rot, (4, 1, 1)))


@pytest.mark.parametrize('radius_scale', [1.0, 0.0])
def test_cable_geometry_fields_solved_on_use_do_not_depend_on_the_order(robot, radius_scale):
    model = robot.replace(pulley_radius=robot.pulley_radius * radius_scale)
    fields = ('unit', 'lengths', 'wrench', 'anchors_world', 'leave_points', 'wrap_angles')
    rng = np.random.default_rng(13)
    for _ in range(10):
        p = robot.initial_position + rng.uniform(-0.3, 0.3, 3)
        rot = rotation_rpy(rng.uniform(-0.3, 0.3, 3))
        forward, backward = cable_geometry(model, p, rot), cable_geometry(model, p, rot)
        for field in reversed(fields):
            getattr(backward, field)
        for field in fields:
            assert getattr(forward, field).tobytes() == getattr(backward, field).tobytes()
        assert forward.wrench is forward.wrench and np.shares_memory(forward.unit, forward.wrench)
        # The eager formulas of the anchors, leave points and wrap angles:
        anchors = (rot @ model.anchors.T + p[:, None]).T
        np.testing.assert_array_equal(forward.anchors_world, anchors)
        leave = forward.leave_points
        np.testing.assert_allclose(model.pulley_radius * forward.wrap_angles
                                   + np.linalg.norm(anchors - leave, axis=1), forward.lengths,
                                   rtol=0, atol=1e-12)
