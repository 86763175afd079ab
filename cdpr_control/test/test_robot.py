"""Tests of the robot YAML loader and RobotParams validation."""

from cdpr_control.robot import load_robot
from cdpr_msgs_py.yaml_fields import ConfigError
import numpy as np
import pytest
import yaml


def _write(tmp_path, craft_yaml, edit):
    doc = yaml.safe_load(craft_yaml.read_text())
    edit(doc)
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_craft_yaml_values(robot):
    assert robot.exit_points.shape == (8, 3) and robot.anchors.shape == (8, 3)
    np.testing.assert_allclose(robot.exit_points[3], [0.3653, 4.2519, 2.7846])
    np.testing.assert_allclose(robot.anchors[7], [-0.1097, -0.1727, 0.0911])
    assert robot.mass == 10.0
    np.testing.assert_allclose(robot.inertia, 0.01 * np.eye(3))
    np.testing.assert_allclose(robot.pulley_axis, np.tile([0, 0, -1.0], (8, 1)))
    np.testing.assert_allclose(robot.tension_min, 1.0)
    np.testing.assert_allclose(robot.tension_max, 100.0)
    np.testing.assert_allclose(robot.initial_rpy, [-0.025, -0.05, 0.032])
    assert robot.num_cables == 8
    with pytest.raises(ValueError):
        robot.exit_points[0, 0] = 1.0


@pytest.mark.parametrize('edit, message', [
    (lambda d: d['cables'][4].update(exit=[0.0, 1.0]), 'cables.4.exit: expected 3 numbers, got 2'),
    (lambda d: d['cables'].pop(8), 'cables.8: required field is missing'),
    (lambda d: d['cables'].update({9: d['cables'][1]}), 'cables.9: cables must be numbered'),
    (lambda d: d['platform'].update(mass_kg=0.0), 'platform.mass_kg: must be > 0'),
    (lambda d: d['platform'].update(inertia_kg_m2=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]),
     'platform.inertia_kg_m2: must be positive definite'),
    (lambda d: d.update(tension_min_n=200.0), 'tension_min_n: must be < tension_max'),
    (lambda d: d['winch'].update(drum_radius_m='big'),
     "winch.drum_radius_m: expected a number, got 'big'"),
    (lambda d: d['winch'].update(drum_radius=0.05), 'winch.drum_radius: unknown key'),
    (lambda d: d['pulley'].update(axis=[0, 0, 0]), 'pulley.axis: must be a non-zero vector'),
    (lambda d: d['pulley'].update(radius=-0.1), 'pulley.radius: must be >= 0'),
])
def test_bad_fields_are_named(tmp_path, craft_yaml, edit, message):
    with pytest.raises(ConfigError, match='^' + message.replace('(', r'\(')):
        load_robot(_write(tmp_path, craft_yaml, edit))


def test_replace_revalidates_and_keeps_original(robot):
    heavier = robot.replace(mass=12.0, es=robot.es * 1.1)
    assert heavier.mass == 12.0 and robot.mass == 10.0
    np.testing.assert_allclose(heavier.es, 4.4e4)
    with pytest.raises(ConfigError, match='^anchors: expected shape'):
        robot.replace(anchors=np.zeros((7, 3)))
    with pytest.raises(ConfigError, match='^drum_radius: values must be finite'):
        robot.replace(drum_radius=np.full(8, np.nan))
