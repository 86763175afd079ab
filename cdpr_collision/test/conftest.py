"""Shared fixtures: the nominal CRAFT robot and its geometry at the initial pose."""

from pathlib import Path

from cdpr_control.kinematics import cable_geometry, rotation_rpy
from cdpr_control.robot import load_robot
import numpy as np
import pytest

ROBOT_FILE = Path(__file__).resolve().parents[2] / 'cdpr_bringup' / 'config' / 'craft.yaml'


@pytest.fixture(scope='session')
def robot():
    return load_robot(ROBOT_FILE)


@pytest.fixture(scope='session')
def pose(robot):
    return robot.initial_position.copy(), rotation_rpy(robot.initial_rpy)


@pytest.fixture(scope='session')
def geometry(robot, pose):
    return cable_geometry(robot, *pose)


@pytest.fixture
def rng():
    return np.random.default_rng(7)
