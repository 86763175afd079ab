from pathlib import Path

from cdpr_collision.feasibility import least_feasible_tension
from cdpr_collision.ramps import Ramp, smoothstep_quintic
import numpy as np
import pytest
import yaml

ROBOT_FILE = Path(__file__).resolve().parents[2] / 'cdpr_bringup' / 'config' / 'craft.yaml'


def test_quintic_ends_and_midpoint():
    assert smoothstep_quintic(-1.0) == 0.0 and smoothstep_quintic(2.0) == 1.0
    assert smoothstep_quintic(0.5) == pytest.approx(0.5)
    x = np.linspace(0.0, 1.0, 101)
    values = [smoothstep_quintic(v) for v in x]
    assert np.all(np.diff(values) >= 0.0)
    h = 1e-6
    assert (smoothstep_quintic(h) - smoothstep_quintic(0.0)) / h < 1e-6


def test_ramp_values():
    ramp = Ramp(100.0, 1.0, 2.0, 5.0)
    assert ramp.value(0.0) == 100.0 and ramp.value(7.0) == 1.0
    assert ramp.value(4.5) == pytest.approx(50.5)
    assert not ramp.done(6.9) and ramp.done(7.0)
    assert Ramp.hold(3.0).value(-5.0) == 3.0


def _point_anchor_wrench():
    """Return CRAFT at the initial pose with point anchors, from the numbers in craft.yaml.

    It is built here independently of the model.
    """
    data = yaml.safe_load(ROBOT_FILE.read_text())
    exits = np.array([data['cables'][i]['exit'] for i in range(1, 9)])
    anchors = np.array([data['cables'][i]['anchor'] for i in range(1, 9)])
    roll, pitch, yaw = data['initial_pose']['rpy_rad']
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    rotation = (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
                @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
                @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))
    arms = anchors @ rotation.T
    unit = exits - (np.array(data['initial_pose']['position_m']) + arms)
    unit /= np.linalg.norm(unit, axis=1)[:, None]
    return np.vstack([unit.T, np.cross(arms, unit).T])


def test_least_feasible_tensions_on_craft_at_the_initial_pose():
    wrench = _point_anchor_wrench()
    w_ext = np.array([0, 0, 10.0 * 9.81, 0, 0, 0])
    lower, upper = np.ones(8), np.full(8, 100.0)
    least = [least_feasible_tension(wrench, w_ext, c, lower, upper) for c in range(8)]
    np.testing.assert_allclose(least, [2.5, 1, 4.3, 6.0, 1, 1.6, 1, 1], atol=0.15)


def test_least_feasible_tension_rises_when_another_cable_is_capped():
    wrench = _point_anchor_wrench()
    w_ext = np.array([0, 0, 98.1, 0, 0, 0])
    lower, upper = np.ones(8), np.full(8, 100.0)
    free = least_feasible_tension(wrench, w_ext, 0, lower, upper)
    upper[7] = 1.0
    capped = least_feasible_tension(wrench, w_ext, 0, lower, upper)
    assert capped is None or capped > free


def test_infeasible_is_none():
    wrench = _point_anchor_wrench()
    w_ext = np.array([0, 0, 98.1, 0, 0, 0])
    assert least_feasible_tension(wrench, w_ext, 0, np.ones(8), np.full(8, 2.0)) is None


def test_model_path_point_anchors_gives_the_same_least_tensions(robot, pose):
    """Through the arbiter's own path: robot model W (pulley radius 0) and IDM w_ext."""
    from cdpr_control.dynamics import InverseDynamics
    from cdpr_control.kinematics import cable_geometry
    point = robot.replace(pulley_radius=np.zeros(8))
    wrench = cable_geometry(point, *pose).wrench
    w_ext = InverseDynamics(point).required_wrench(pose[1], np.zeros(6), np.zeros(6))
    least = [least_feasible_tension(wrench, w_ext, c, point.tension_min, point.tension_max)
             for c in range(8)]
    np.testing.assert_allclose(least, [2.5, 1, 4.3, 6.0, 1, 1.6, 1, 1], atol=0.15)


def test_vertex_solution_equals_a_general_lp_solver():
    from cdpr_collision.feasibility import _least_by_highs
    rng = np.random.default_rng(3)
    wrench = _point_anchor_wrench()
    checked = 0
    for _ in range(200):
        w_ext = np.array([0, 0, 98.1, 0, 0, 0]) + rng.normal(scale=5.0, size=6)
        lower = rng.uniform(0.5, 5.0, size=8)
        upper = rng.uniform(20.0, 100.0, size=8)
        upper[rng.integers(8)] = rng.uniform(1.0, 20.0)
        for cable in range(8):
            expected = _least_by_highs(wrench, w_ext, cable, lower, upper)
            found = least_feasible_tension(wrench, w_ext, cable, lower, upper)
            assert (found is None) == (expected is None)
            if expected is not None:
                assert found == pytest.approx(expected, abs=1e-6)
                checked += 1
    assert checked > 100
