"""Session-wide test isolation (every test run gets its own ROS domain, discovery on localhost)
and the node-test fixtures every package uses."""

import os
import time

import pytest


def pytest_configure(config):
    """Pick a ROS_DOMAIN_ID for this run so two runs on one machine never hear each other."""
    from cdpr_msgs_py.isolation import isolate_ros_environment
    isolate_ros_environment(os.environ)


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
