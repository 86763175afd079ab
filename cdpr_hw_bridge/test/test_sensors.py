"""Tests of the mock-hardware sensors (encoders, dynamometers)."""

import dataclasses

from cdpr_control.robot import load_robot
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_hw_bridge.physics import CraftSimulator
from cdpr_hw_bridge.sensors import DynamometerFaults, Dynamometers, Encoders
from cdpr_hw_bridge.tension_guard import TensionGuard
from cdpr_msgs_py.paths import config_file
from cdpr_msgs_py.scenario import Scenario, SensorFault
import numpy as np


def test_encoder_rate_follows_a_constant_speed():
    encoders = Encoders(131072, 250.0, 1e-3)
    encoders.reset(np.zeros(8))
    speed = np.linspace(-2.0, 2.0, 8)                 # [rad/s]
    for k in range(1, 200):
        angle, rate = encoders.read(speed * k * 1e-3)
    np.testing.assert_allclose(rate, speed, atol=0.05)
    np.testing.assert_allclose(angle, speed * 0.199, atol=2 * np.pi / 131072)


def test_encoder_quantisation_rounds_half_counts_like_np_round():
    encoders = Encoders(131072, 250.0, 1e-3)
    counts = np.random.default_rng(6).uniform(-3e5, 3e5, 2000)
    counts[:500] = np.floor(counts[:500]) + 0.5        # ties: half to even, as np.round
    angle = counts * encoders.resolution
    np.testing.assert_array_equal(encoders.quantise(angle),
                                  np.round(angle / encoders.resolution) * encoders.resolution)


def test_dynamometers_are_seeded_and_unbiased_without_bias():
    tension = np.full(8, 20.0)
    first = Dynamometers(np.random.default_rng(4), 0.6, 0.0)
    second = Dynamometers(np.random.default_rng(4), 0.6, 0.0)
    readings = np.array([first.read(tension) for _ in range(3000)])
    np.testing.assert_array_equal(readings[-1], [second.read(tension) for _ in range(3000)][-1])
    assert abs(readings.mean() - 20.0) < 0.05
    assert 0.55 < readings.std() < 0.65
    biased = Dynamometers(np.random.default_rng(4), 0.0, 1.0)
    offsets = biased.read(tension) - tension
    assert np.all(offsets != 0.0)
    np.testing.assert_array_equal(biased.read(tension) - tension, offsets)


def _fault(kind, cable=2, start=0.01, duration=0.01, **extra):
    return SensorFault(cable=cable, kind=kind, start=start, duration=duration, **extra)


def _readings(faults, ticks=30):
    """Faulted readings (ticks, 8) of a ramp reading 10 + tick [N] on every cable."""
    injector = DynamometerFaults(faults, dt=1e-3)
    return np.array([injector.apply(k, np.full(8, 10.0 + k)) for k in range(ticks)])


def test_dropout_reads_zero_in_its_window_only():
    out = _readings([_fault('dropout')])
    assert np.all(out[10:20, 1] == 0.0)
    assert np.all(out[:10, 1] == 10.0 + np.arange(10)) and out[20, 1] == 30.0
    assert np.all(out[:, 0] == 10.0 + np.arange(30))       # other cables untouched


def test_stuck_holds_the_last_value_before_the_fault_exactly():
    out = _readings([_fault('stuck')])
    assert np.all(out[10:20, 1] == 19.0) and out[20, 1] == 30.0


def test_spikes_alternate_in_sign_every_interval():
    out = _readings([_fault('spike', magnitude=25.0, interval=0.003)])
    offset = out[:, 1] - (10.0 + np.arange(30))
    assert np.flatnonzero(offset).tolist() == [10, 13, 16, 19]
    assert offset[[10, 13, 16, 19]].tolist() == [25.0, -25.0, 25.0, -25.0]


def test_nan_fault_hands_nan():
    out = _readings([_fault('nan', cable=8)])
    assert np.isnan(out[10:20, 7]).all() and np.isfinite(np.delete(out, np.s_[10:20], 0)).all()


def test_simulator_injects_the_scenario_faults_without_changing_the_other_readings():
    robot = load_robot(config_file('cdpr_bringup', 'craft.yaml'))
    hardware = load_hardware(config_file('cdpr_hw_bridge', 'mock_hardware.yaml'))
    base = Scenario(duration=1.0, seed=3, trajectory='craft_8phase')
    faulted = dataclasses.replace(base, sensor_faults=(_fault('dropout', cable=4, start=0.0),))
    runs = []
    for scenario in (base, faulted):
        sim = CraftSimulator(robot, hardware, scenario)
        hold = sim.applied
        runs.append([sim.reset().tension_measured]
                    + [sim.step(hold).tension_measured for _ in range(15)])
    clean, bad = np.array(runs[0]), np.array(runs[1])
    assert np.all(bad[:10, 3] == 0.0) and np.all(bad[10:, 3] == clean[10:, 3])
    assert np.array_equal(np.delete(bad, 3, 1), np.delete(clean, 3, 1))


def test_tension_guard_holds_the_last_finite_reading_and_reports_changes():
    guard = TensionGuard()
    first = np.arange(8.0) + 1.0
    out, changed = guard.clean(first)
    assert out is first and not changed
    reading = first + 1.0
    reading[[2, 5]] = [np.nan, np.inf]
    out, changed = guard.clean(reading)
    assert changed and guard.held_cables == [3, 6] and guard.nonfinite_readings == 2
    assert out[2] == first[2] and out[5] == first[5] and np.isfinite(out).all()
    out, changed = guard.clean(reading)
    assert not changed and out[2] == first[2] and guard.nonfinite_readings == 4
    out, changed = guard.clean(first)
    assert changed and guard.held_cables == [] and out is first


def test_tension_guard_reads_zero_before_any_finite_reading():
    out, changed = TensionGuard().clean(np.full(8, np.nan))
    assert changed and np.array_equal(out, np.zeros(8))
