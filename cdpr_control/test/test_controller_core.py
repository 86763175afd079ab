"""Tests of one control tick (ControllerCore) along the real trajectory."""

from cdpr_control import benchmarks
from cdpr_control.controller_core import ControllerCore, ControllerInputError
from cdpr_control.elastostatics import motor_angle, unstretched_length
from cdpr_control.joint_control import JointGains
from cdpr_control.kinematics import cable_geometry
from cdpr_control.tension import TdaStatus
from cdpr_control.trajectory import Trajectory
from cdpr_msgs_py.management import ManagementCommand
import numpy as np
import pytest

DT = 1e-3


@pytest.fixture(scope='module')
def trajectory(robot):
    return Trajectory.load('craft_8phase', robot)


def _follow(robot, trajectory, seconds, start=0.0):
    """Feed each tick the desired winch state of that tick (a perfect plant)."""
    reference = ControllerCore(robot, trajectory)
    core = ControllerCore(robot, trajectory)
    outputs = []
    for k in range(int(round(seconds / DT))):
        t = start + k * DT
        desired = reference.step(t, np.zeros(8), np.zeros(8))
        outputs.append(core.step(t, desired.q_d, desired.q_dot_d))
    return outputs


def test_outputs_are_consistent_along_the_trajectory(robot, trajectory):
    outputs = _follow(robot, trajectory, 1.0, start=10.0)
    q_d = np.array([o.q_d for o in outputs])
    q_dot_d = np.array([o.q_dot_d for o in outputs])
    np.testing.assert_allclose((q_d[2:] - q_d[:-2]) / (2 * DT), q_dot_d[1:-1], atol=1e-4)
    for index in range(100, len(outputs), 100):
        output = outputs[index]
        assert output.tda_flag == TdaStatus.OK
        assert not output.saturated.any()
        geometry = cable_geometry(robot, output.p_d, output.R_d)
        np.testing.assert_allclose(output.l_d, geometry.lengths)
        np.testing.assert_allclose(output.l_dot_d, -geometry.wrench.T @ output.twist_d)
        l_u = unstretched_length(output.l_d, output.tau_d, robot.es)
        np.testing.assert_allclose(output.q_d, motor_angle(l_u, robot))
        assert np.all(output.tau_d >= 1.0) and np.all(output.tau_d <= 100.0)
        # Perfect tracking: the PID adds only the inertia and friction feed-forward, eq. (3).
        q_ddot_d = (q_dot_d[index] - q_dot_d[index - 1]) / DT
        feed_forward = (robot.motor_inertia * q_ddot_d
                        + robot.coulomb_friction * np.sign(q_dot_d[index])
                        + robot.viscous_friction * q_dot_d[index])
        np.testing.assert_allclose(output.torque - robot.drum_radius * output.tau_d,
                                   feed_forward, atol=1e-5)


def test_management_command_is_applied(robot, trajectory):
    core = ControllerCore(robot, trajectory)
    nominal = core.step(20.0, np.zeros(8), np.zeros(8))
    delta_q = np.zeros(8)
    delta_q[7] = -0.3
    factor = np.ones(8)
    factor[7] = 0.0
    tau_max = np.full(8, 100.0)
    tau_max[7] = 2.0
    core = ControllerCore(robot, trajectory, JointGains(kr=0.0))      # the paper's eq. (7)
    managed = core.step(20.0, np.zeros(8), np.zeros(8),
                        ManagementCommand(20_000_000_000, delta_q, factor, tau_max))
    assert managed.tau_d[7] <= 2.0 + 1e-6
    assert managed.tda_flag == TdaStatus.OK
    np.testing.assert_allclose(managed.q_d[7] - nominal.q_d[7], -0.3, atol=0.05)
    assert managed.torque[7] == pytest.approx(robot.drum_radius[7] * managed.tau_d[7])


def test_infeasible_ceiling_is_flagged_not_nan(robot, trajectory):
    tau_max = np.full(8, 100.0)
    tau_max[3] = 1.0      # cable 4 cannot go below ~6 N near the initial pose
    command = ManagementCommand(0, np.zeros(8), np.ones(8), tau_max)
    output = ControllerCore(robot, trajectory).step(0.0, np.zeros(8), np.zeros(8), command)
    assert output.tda_flag == TdaStatus.RELAXED
    assert np.all(np.isfinite(output.torque))


@pytest.mark.parametrize('q, q_dot, message', [
    (np.zeros(7), np.zeros(8), r'^q: expected 8 values'),
    (np.full(8, np.nan), np.zeros(8), r'^q: values must be finite'),
    (np.zeros(8), np.r_[np.zeros(7), np.inf], r'^q_dot: values must be finite'),
])
def test_bad_inputs_are_refused(robot, trajectory, q, q_dot, message):
    with pytest.raises(ControllerInputError, match=message):
        ControllerCore(robot, trajectory).step(0.0, q, q_dot)


def test_benchmark_returns_figures():
    figures = benchmarks.run(stride=500)
    assert figures['controller_steps'] == 121
    assert figures['controller_step_us_p50_active_ceiling'] > 0.0
    assert 0.0 < figures['controller_step_us_p50'] <= figures['controller_step_us_p99']


def test_tension_step_does_not_kick_the_pid(robot, trajectory):
    """A ceiling dropped at once (tau_d step of ~15 N) does not kick the PID.

    It moves q_d (IGEM) and the PID answers with its proportional term only: the tension-rate
    term of q_dot_d is clamped (unclamped, Kd * l_u dtau / (ES r_d dt) would be ~40 N m).
    """
    reference = ControllerCore(robot, trajectory)
    core = ControllerCore(robot, trajectory)
    tau_max = np.full(8, 100.0)
    outputs = []
    for k in range(20):
        t = 5.0 + k * DT
        if k == 10:
            tau_max[7] = 2.0
        desired = reference.step(t, np.zeros(8), np.zeros(8))
        command = ManagementCommand(0, np.zeros(8), np.ones(8), tau_max.copy())
        outputs.append(core.step(t, desired.q_d, desired.q_dot_d, command))
    before, after = outputs[9], outputs[10]
    assert before.tau_d[7] - after.tau_d[7] > 10.0
    pid_change = after.gamma_c - before.gamma_c
    proportional = robot.motor_inertia * core.gains.kp * (after.q_d - before.q_d)
    np.testing.assert_allclose(pid_change, proportional, atol=0.3)
    assert not after.saturated.any()


def test_a_nominal_command_gives_the_numbers_of_none(robot, trajectory):
    """The nominal management command gives the numbers of mgmt=None.

    The nominal command (as the arbiter sends it, one decode shared by every tick) takes the
    default path: every output equals that of mgmt=None; a lowered ceiling then changes them.
    """
    from cdpr_msgs_py.management import ManagementCommandCdr

    cdr = ManagementCommandCdr()
    cores = [ControllerCore(robot, trajectory) for _ in range(2)]
    states = [(np.zeros(8), np.zeros(8)) for _ in cores]
    for tick in range(300):
        command = cdr.decode(cdr.encode(ManagementCommand.nominal(tick, robot.tension_max)))
        outputs = [core.step(tick * 1e-3, *state, mgmt)
                   for core, state, mgmt in zip(cores, states, (None, command))]
        for a, b in zip(*outputs):
            np.testing.assert_array_equal(a, b)
        states = [(out.q_d, out.q_dot_d) for out in outputs]
    lowered = np.array(robot.tension_max)
    lowered[7] = 5.0
    capped = cores[1].step(0.3, *states[1], ManagementCommand(0, np.zeros(8), np.ones(8),
                                                              lowered))
    assert capped.tau_d[7] <= 5.0 + 1e-6 < cores[0].step(0.3, *states[0]).tau_d[7]
