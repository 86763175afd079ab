"""Tests of the inverse dynamic model eq. (4)."""

from cdpr_control.dynamics import InverseDynamics
from cdpr_control.kinematics import rotation_rpy
import numpy as np


def _newton_euler_about_com(robot, com_platform, rotation, twist, twist_rate):
    """Compute the reference: Newton-Euler at the CoM, moment moved to the platform origin."""
    com = rotation @ com_platform
    omega, omega_dot = twist[3:], twist_rate[3:]
    accel_com = twist_rate[:3] + np.cross(omega_dot, com) + np.cross(omega, np.cross(omega, com))
    force = robot.mass * accel_com - robot.mass * robot.gravity
    inertia = rotation @ robot.inertia @ rotation.T
    moment_com = inertia @ omega_dot + np.cross(omega, inertia @ omega)
    return np.r_[force, moment_com + np.cross(com, force)]


def test_static_hold_is_the_weight(robot):
    w_ext = InverseDynamics(robot).required_wrench(np.eye(3), np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(w_ext, [0, 0, 98.1, 0, 0, 0])


def test_matches_newton_euler_with_and_without_com_offset(robot):
    rng = np.random.default_rng(1)
    rotation = rotation_rpy([0.1, -0.2, 0.3])
    inertia = np.diag([0.02, 0.03, 0.04]) + 0.004
    for com in (np.zeros(3), np.array([0.02, -0.01, 0.05])):
        model = robot.replace(center_of_mass=com, inertia=inertia)
        twist, twist_rate = rng.normal(size=6), rng.normal(size=6)
        expected = _newton_euler_about_com(model, com, rotation, twist, twist_rate)
        got = InverseDynamics(model).required_wrench(rotation, twist, twist_rate)
        np.testing.assert_allclose(got, expected, atol=1e-12)
        external = rng.normal(size=6)
        np.testing.assert_allclose(
            InverseDynamics(model).required_wrench(rotation, twist, twist_rate, external),
            expected - external, atol=1e-12)


def test_isotropic_shortcut_matches_newton_euler(robot):
    rng = np.random.default_rng(2)
    rotation = rotation_rpy([0.2, 0.1, -0.4])
    twist, twist_rate = rng.normal(size=6), rng.normal(size=6)
    expected = _newton_euler_about_com(robot, np.zeros(3), rotation, twist, twist_rate)
    got = InverseDynamics(robot).required_wrench(rotation, twist, twist_rate)
    np.testing.assert_allclose(got, expected, atol=1e-12)
