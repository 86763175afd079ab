"""Tests of the IGEM (elastic cable, winch angle)."""

from cdpr_control.elastostatics import (
    elastic_tension, motor_angle, stretched_length, unstretched_from_angle, unstretched_length
)
import numpy as np


def test_stretch_round_trip_and_tension(robot):
    length = np.linspace(3.0, 3.4, 8)
    tension = np.linspace(1.0, 100.0, 8)
    l_u = unstretched_length(length, tension, robot.es)
    assert np.all(l_u < length)
    np.testing.assert_allclose(stretched_length(l_u, tension, robot.es), length, rtol=1e-14)
    np.testing.assert_allclose(elastic_tension(length, l_u, robot.es), tension, rtol=1e-9)
    np.testing.assert_array_equal(elastic_tension(l_u - 0.01, l_u, robot.es), 0.0)


def test_winch_angle_winds_in_as_it_grows(robot):
    l_u = np.full(8, 3.2)
    q = motor_angle(l_u, robot)
    np.testing.assert_allclose(q, (6.0 - 3.2) / 0.05)
    np.testing.assert_allclose(unstretched_from_angle(q, robot), l_u, rtol=1e-14)
    assert np.all(unstretched_from_angle(q + 1.0, robot) < l_u)
