"""Closed-loop tests of the in-process lockstep cell: physics + ControllerCore (+ management)."""

import dataclasses
from pathlib import Path

from cdpr_bringup.cell_core import run_cell_inprocess, ScriptedStrategy
from cdpr_control.robot import load_robot
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_msgs_py.management import ManagementCommand
from cdpr_msgs_py.scenario import load_scenario
import numpy as np
import pytest

BRINGUP = Path(__file__).resolve().parents[1]
ROBOT = load_robot(BRINGUP / 'config' / 'craft.yaml')
HARDWARE = load_hardware()
THRESHOLD_N = 5.0   # T_h, eq. (9)


def _scenario(name):
    return load_scenario(BRINGUP / 'scenarios' / f'{name}.yaml')


def _window_mean(run, series, cable, start, end):
    mask = (run['t'] >= start) & (run['t'] < end)
    return float(run[series][mask, cable - 1].mean())


@pytest.fixture(scope='module')
def nominal_run():
    return run_cell_inprocess(_scenario('nominal'), ROBOT, HARDWARE, duration=12.0)


def test_collision_free_run_stays_inside_the_threshold(nominal_run):
    dtau = nominal_run['tau_m'] - nominal_run['tau_d']
    assert np.abs(dtau).max() < 4.5                    # no false alarm at T_h = 5 N
    model_error = nominal_run['tension_true'] - nominal_run['tau_d']
    assert np.abs(model_error).max() < 2.0
    assert nominal_run['position_error'].max() < 1e-3
    assert nominal_run['rotation_error'].max() < 2e-3
    assert not nominal_run['contact_cable'].any()


def test_management_is_applied_two_ticks_later():
    marked = np.full(8, 90.0)

    def management(t, measurement, output):
        ceiling = marked if measurement.stamp_ns == 5_000_000 else ROBOT.tension_max
        return ManagementCommand(measurement.stamp_ns, np.zeros(8), np.ones(8), ceiling)

    run = run_cell_inprocess(_scenario('nominal'), ROBOT, HARDWARE, management=management,
                             duration=0.01)
    np.testing.assert_array_equal(run['tau_max'][7], marked)
    np.testing.assert_array_equal(run['tau_max'][6], ROBOT.tension_max)
    np.testing.assert_array_equal(run['tau_max'][8], ROBOT.tension_max)


def test_push_on_cable_8_is_detected():
    scenario = _scenario('fig4_detect')
    start = scenario.collisions[0].start
    scenario = dataclasses.replace(scenario, duration=start + 1.5)
    run = run_cell_inprocess(scenario, ROBOT, HARDWARE)
    dtau = run['tau_m'] - run['tau_d']
    pushed = (run['t'] > start) & (run['t'] < start + 1.5)
    assert dtau[pushed, 7].max() > 2.0 * THRESHOLD_N - 2.0
    crossing = run['t'][pushed][np.argmax(dtau[pushed, 7] > THRESHOLD_N)]
    assert start + 0.05 < crossing < start + 0.6        # the paper: 0.255 s after contact
    assert np.all(run['contact_cable'][run['t'] > start + 0.01] == 8)


def _managed(name, strategy):
    management = ScriptedStrategy(ROBOT, 8, None, strategy)
    run = run_cell_inprocess(_scenario(name), ROBOT, HARDWARE, management=management)
    assert management.t_start is not None and 2.0 < management.t_start < 4.0
    return run, management.t_start


def test_fig8_minor_push_strategy1_ends_near_5_n():
    run, t_start = _managed('fig8_minor_s1', 1)
    end_of_ramp = t_start + 5.0
    assert run['feedback_factor'][-1, 7] == 0.0
    assert run['tau_d'][-1, 7] == pytest.approx(ROBOT.tension_min[7], abs=1e-3)
    held = _window_mean(run, 'tau_m', 8, end_of_ramp + 1.5, end_of_ramp + 2.5)
    assert 4.0 < held < 7.5


@pytest.fixture(scope='module')
def severe_runs():
    return _managed('fig9_severe_s1', 1), _managed('fig11_severe_s2', 2)


def test_fig9_severe_push_strategy1_keeps_tension_high(severe_runs):
    (run, t_start), _ = severe_runs
    after = _window_mean(run, 'tau_m', 8, t_start + 6.0, t_start + 7.0)
    assert after > 15.0


def test_fig11_severe_push_strategy2_relieves_tension(severe_runs):
    (s1_run, s1_start), (s2_run, s2_start) = severe_runs
    assert s2_start == pytest.approx(s1_start, abs=0.05)
    after = _window_mean(s2_run, 'tension_true', 8, s2_start + 6.0, s2_start + 7.0)
    assert after < 5.0
    assert s2_run['delta_q'][-1, 7] < 0.0               # paid out (unwinding)
    assert s2_run['feedback_factor'][-1, 7] == 1.0      # position loop kept on
    hand = np.linalg.norm(s2_run['contact_force'], axis=1)
    late = s2_run['t'] > s2_start + 6.0
    assert hand[late].max() < np.linalg.norm(s1_run['contact_force'], axis=1)[late].max()


def test_scripted_strategy_refuses_bad_arguments():
    with pytest.raises(ValueError, match='cable'):
        ScriptedStrategy(ROBOT, 9, 1.0, 1)
    with pytest.raises(ValueError, match='strategy'):
        ScriptedStrategy(ROBOT, 8, 1.0, 3)
    with pytest.raises(ValueError, match='ramp_s'):
        ScriptedStrategy(ROBOT, 8, 1.0, 1, ramp_s=0.0)


def test_collision_cores_plug_into_the_lockstep_chain():
    monitor_core = pytest.importorskip('cdpr_collision.monitor_core')
    arbiter_core = pytest.importorskip('cdpr_collision.arbiter_core')
    scenario = _scenario('fig4_detect')
    start = scenario.collisions[0].start
    scenario = dataclasses.replace(scenario, duration=start + 0.6)
    run = run_cell_inprocess(
        scenario, ROBOT, HARDWARE, monitor=monitor_core.CollisionMonitor(ROBOT),
        arbiter=arbiter_core.Arbiter(ROBOT, arbiter_core.ArbiterParams(mode='off')))
    detections = [event['t'] for output in run['monitor'] for event in output.events
                  if event['event'] == 'collision_detected']
    assert detections and start < detections[0] < start + 0.6
    assert len(run['monitor']) == len(run['t'])
    with pytest.raises(ValueError, match='monitor'):
        run_cell_inprocess(scenario, ROBOT, HARDWARE, arbiter=arbiter_core.Arbiter(ROBOT))
