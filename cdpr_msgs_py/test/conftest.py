"""Shared fixtures of the cdpr_msgs_py tests: an rclpy Context, a bounded spin."""

import time

import pytest
import rclpy
from rclpy.context import Context


@pytest.fixture
def context():
    """Yield an initialised rclpy Context of the test's own, shut down after it."""
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def spin_until():
    """Provide a helper that spins an executor until a predicate holds.

    Call it as ``spin_until(executor, predicate, what, timeout=10.0)``: it spins until the
    predicate holds, failing the test naming ``what`` after ``timeout`` [s].
    """
    def spin(executor, predicate, what, timeout=10.0):
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, f'{what} not within {timeout} s'
            executor.spin_once(timeout_sec=0.01)
    return spin
