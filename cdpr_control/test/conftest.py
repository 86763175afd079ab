"""Shared fixtures: the nominal CRAFT robot from cdpr_bringup/config/craft.yaml."""

import os
import time
from pathlib import Path

import pytest

from cdpr_control.robot import load_robot

CRAFT_YAML = Path(__file__).resolve().parents[2] / 'cdpr_bringup' / 'config' / 'craft.yaml'


@pytest.fixture(scope='session')
def craft_yaml():
    """Path of the nominal CRAFT robot YAML."""
    return CRAFT_YAML


@pytest.fixture(scope='session')
def robot():
    """Nominal CRAFT robot."""
    return load_robot(CRAFT_YAML)


def spin_until(executor, condition, timeout_s: float = 10.0) -> bool:
    """Spin until `condition()` is true or the timeout [s] passes; return condition()."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    return condition()


@pytest.fixture
def ros_context():
    """A fresh rclpy Context on its own localhost-only domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    from cdpr_msgs_py.isolation import isolate_ros_environment
    domain_id = isolate_ros_environment(os.environ)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def spin():
    """The `spin_until(executor, condition, timeout_s)` helper."""
    return spin_until
