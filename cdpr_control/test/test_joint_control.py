"""Tests of the computed-torque joint PID: eq. (1) converges, eq. (2) as printed diverges."""

import numpy as np
import pytest

from cdpr_control.joint_control import JointController, JointGains
from cdpr_msgs_py.yaml_fields import ConfigError

DT = 1e-3


def _reference(t):
    """Smooth desired winch angle [rad], rate, acceleration."""
    return 2.0 * np.sin(t), 2.0 * np.cos(t), -2.0 * np.sin(t)


def _run_motor_plant(robot, gains, seconds=2.0, q0_offset=0.05, tension=20.0):
    """Winch I_m q_ddot = Gamma - r_d tau - f_s sign(q_dot) - f_v q_dot, tau = tau_d."""
    controller = JointController(robot, gains, DT)
    q = np.full(8, q0_offset)
    q_dot = np.zeros(8)
    tau = np.full(8, tension)
    errors = []
    for k in range(int(seconds / DT)):
        q_d, q_dot_d, q_ddot_d = (np.full(8, x) for x in _reference(k * DT))
        command = controller.step(q_d, q_dot_d, q_ddot_d, q, q_dot, tau, np.ones(8))
        friction = robot.coulomb_friction * np.sign(q_dot) + robot.viscous_friction * q_dot
        q_ddot = (command.torque - robot.drum_radius * tau - friction) / robot.motor_inertia
        q_dot = q_dot + DT * q_ddot          # semi-implicit Euler
        q = q + DT * q_dot
        errors.append(np.abs(q_d - q).max())
    return np.array(errors)


def test_eq1_form_converges_on_motor_plant(robot):
    errors = _run_motor_plant(robot, JointGains())
    assert errors[0] == pytest.approx(0.05, abs=1e-3)
    assert errors[-500:].max() < 1e-3


def test_printed_eq2_form_diverges_on_double_integrator():
    """Eq. (2) as printed: q_ddot = q_ddot_d + Kd (q_dot - q_dot_d) + Kp (q - q_d) + Ki int."""
    gains = JointGains()
    q, q_dot, integral = 0.01, 0.0, 0.0
    for _ in range(200):
        error = q - 0.0           # q_d = 0
        integral += error * DT
        q_ddot = gains.kd * q_dot + gains.kp * error + gains.ki * integral
        q_dot += DT * q_ddot
        q += DT * q_dot
    assert abs(q) > 1.0


def test_saturation_and_anti_windup(robot):
    controller = JointController(robot, JointGains(), DT)
    zeros = np.zeros(8)
    for _ in range(500):
        command = controller.step(np.full(8, 10.0), zeros, zeros, zeros, zeros, zeros,
                                  np.ones(8))
        assert np.all(command.saturated)
        np.testing.assert_allclose(command.torque, robot.torque_limit)
    # The integral did not wind up: once the error is gone the output is back in range.
    command = controller.step(zeros, zeros, zeros, zeros, zeros, zeros, np.ones(8))
    assert not np.any(command.saturated)


def test_feedback_factor_fades_pid_only(robot):
    controller = JointController(robot, JointGains(), DT)
    zeros = np.zeros(8)
    factor = np.ones(8)
    factor[7] = 0.0
    command = controller.step(np.full(8, 1e-3), zeros, zeros, zeros, zeros, np.full(8, 30.0),
                              factor)
    assert command.torque[7] == pytest.approx(robot.drum_radius[7] * 30.0)
    assert command.torque[0] > robot.drum_radius[0] * 30.0


def test_gains_are_validated():
    with pytest.raises(ConfigError, match=r'^gains\.kd: must be a finite number >= 0'):
        JointGains(kd=-1.0)
    gains = JointGains.critically_damped(10.0)
    assert (gains.kp, gains.kd, gains.ki) == (300.0, 30.0, 1000.0)
