"""Tests of the computed-torque joint PID: eq. (1) converges, eq. (2) as printed diverges."""

from cdpr_control.joint_control import JointController, JointGains
from cdpr_msgs_py.yaml_fields import ConfigError
import numpy as np
import pytest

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


def _random_inputs(seed):
    """Desired angles/rates/accelerations, measured angles/rates, tau_d, factor in [0, 1]."""
    rng = np.random.default_rng(seed)
    q_d, q_dot_d, q_ddot_d, q, q_dot = (rng.normal(scale=0.5, size=8) for _ in range(5))
    return q_d, q_dot_d, q_ddot_d, q, q_dot, rng.uniform(1.0, 40.0, 8), rng.uniform(0, 1, 8)


def test_zero_rate_gain_is_eq7(robot):
    """With kr = 0, Gamma = sat(r_d tau_d + k_fb Gamma_c) for any feedback factor."""
    controller = JointController(robot, JointGains(kr=0.0), DT)
    q_d, q_dot_d, q_ddot_d, q, q_dot, tau_d, factor = _random_inputs(3)
    command = controller.step(q_d, q_dot_d, q_ddot_d, q, q_dot, tau_d, factor)
    expected = np.clip(robot.drum_radius * tau_d + factor * command.gamma_c,
                       -robot.torque_limit, robot.torque_limit)
    np.testing.assert_allclose(command.torque, expected, rtol=0, atol=1e-12)


def test_following_term_only_acts_on_faded_cables(robot):
    q_d, q_dot_d, q_ddot_d, _, q_dot, tau_d, _ = _random_inputs(4)
    q = q_d                                       # on the angle: no output saturates
    factor = np.ones(8)
    factor[2], factor[5] = 0.0, 0.4
    following = JointController(robot, JointGains(kr=50.0), DT).step(
        q_d, q_dot_d, q_ddot_d, q, q_dot, tau_d, factor)
    paper = JointController(robot, JointGains(kr=0.0), DT).step(
        q_d, q_dot_d, q_ddot_d, q, q_dot, tau_d, factor)
    full = factor == 1.0
    assert not np.any(following.saturated | paper.saturated)
    np.testing.assert_array_equal(following.torque[full], paper.torque[full])
    friction = (robot.coulomb_friction * np.sign(q_dot_d) + robot.viscous_friction * q_dot_d)
    rate = robot.motor_inertia * 50.0 * (q_dot_d - q_dot) + friction
    np.testing.assert_allclose(following.torque[~full] - paper.torque[~full],
                               ((1.0 - factor) * rate)[~full], atol=1e-12)


def test_faded_drum_behind_the_payout_is_driven_out_one_paid_out_beyond_is_not(robot):
    """k_fb = 0: q above q_d (cable shorter than desired) adds I_m kr^2/4 (q_d - q) < 0."""
    controller = JointController(robot, JointGains(kr=100.0), DT)
    zeros = np.zeros(8)
    offsets = np.array([0.0, 0.01, -0.01, 0.02, -0.02, 0.0, 0.0, 0.0])
    command = controller.step(zeros, zeros, zeros, offsets, zeros, np.ones(8), zeros)
    on_angle = command.torque[0]
    expected = on_angle - robot.motor_inertia * 2500.0 * np.maximum(offsets, 0.0)
    np.testing.assert_allclose(command.torque, expected, atol=1e-12)


def test_faded_cable_follows_the_desired_rate_not_the_angle(robot):
    """k_fb = 0, trajectory paying out at 0.8 rad/s on a plant with the nominal friction.

    Eq. (7) alone leaves the drum where it is; the following term pays out at q_dot_d within
    0.2 s and does not pull back a drum paid out 0.3 rad beyond q_d (a hand's extra length).
    """
    q_dot_d = np.full(8, -0.8)
    tau = np.full(8, 1.0)
    zeros = np.zeros(8)
    rates, offsets = {}, {}
    for kr in (0.0, 100.0):
        controller = JointController(robot, JointGains(kr=kr), DT)
        q, q_dot = np.full(8, -0.3), np.zeros(8)
        history = []
        for k in range(300):
            q_d = q_dot_d * k * DT
            command = controller.step(q_d, q_dot_d, zeros, q, q_dot, tau, zeros)
            friction = (robot.coulomb_friction * np.sign(q_dot)
                        + robot.viscous_friction * q_dot)
            q_ddot = (command.torque - robot.drum_radius * tau - friction) / robot.motor_inertia
            q_dot = q_dot + DT * q_ddot
            q = q + DT * q_dot
            history.append(q_dot.copy())
        rates[kr], offsets[kr] = np.array(history), q - q_d
    np.testing.assert_allclose(rates[0.0][-1], 0.0, atol=1e-6)
    np.testing.assert_allclose(rates[100.0][200:], -0.8, atol=0.01)
    assert np.all(offsets[100.0] < -0.25)


@pytest.mark.parametrize('value', [-1.0, float('nan'), float('inf')])
def test_bad_rate_gain_is_refused(value):
    with pytest.raises(ConfigError, match=r'^gains\.kr: must be a finite number >= 0'):
        JointGains(kr=value)
