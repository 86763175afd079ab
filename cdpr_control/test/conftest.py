"""Shared fixtures: the nominal CRAFT robot from cdpr_bringup/config/craft.yaml."""

from pathlib import Path

from cdpr_control.robot import load_robot
import pytest

CRAFT_YAML = Path(__file__).resolve().parents[2] / 'cdpr_bringup' / 'config' / 'craft.yaml'


@pytest.fixture(scope='session')
def craft_yaml():
    """Path of the nominal CRAFT robot YAML."""
    return CRAFT_YAML


@pytest.fixture(scope='session')
def robot():
    """Nominal CRAFT robot."""
    return load_robot(CRAFT_YAML)
