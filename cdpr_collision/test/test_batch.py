"""The offline driver gives exactly the monitor's per-tick events, states and residuals."""

from cdpr_collision.batch import g_values_batch, residuals, run_offline, WARM_UP_MARGIN_S
from cdpr_collision.identification import g_values
from cdpr_collision.monitor_core import CollisionMonitor, MonitorParams
from cdpr_collision.synthetic import contact_residuals
from cdpr_control.kinematics import cable_unit_vectors_batch, rotation_rpy
import numpy as np
import pytest

TAU_D_N = 15.0
DT_S = 0.001
# (cable 0-based, start [s], duration [s], rise of the pushed cable [N]); 4 and 7 overlap
CONTACTS = ((7, 1.0, 2.0, 12.0), (3, 6.0, 2.0, 25.0), (6, 6.6, 1.0, 10.0),
            (1, 13.0, 0.5, 8.0))


def _ticks(robot, geometry, pose, duration_s=16.0, noise_n=0.3, seed=0):
    """t, tau_m, tau_d, unit_d of a swaying platform with the CONTACTS (trapezoid ramps)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s / DT_S))) * DT_S
    positions = pose[0] + np.stack([0.05 * np.sin(0.5 * t), 0.03 * np.sin(0.3 * t),
                                    0.02 * np.sin(0.2 * t)], 1)
    rotations = np.broadcast_to(rotation_rpy(robot.initial_rpy), (len(t), 3, 3))
    tau_d = np.full((len(t), 8), TAU_D_N) + 2.0 * np.sin(t)[:, None]
    dtau = rng.normal(0.0, noise_n, tau_d.shape)
    for cable, start, duration, rise in CONTACTS:
        pattern = contact_residuals(geometry, pose[0], robot.es, np.full(8, TAU_D_N), cable,
                                    0.04, 0.5, np.array([0.3, 1.0, 0.2]), rise, 0.0, rng)
        ramp = np.clip(np.minimum(t - start, start + duration - t) / 0.1, 0.0, 1.0)
        dtau += ramp[:, None] * pattern
    return t, tau_d + dtau, tau_d, cable_unit_vectors_batch(robot, positions, rotations)


def states_per_tick(run, n):
    """Give a skipped tick the state of the last stepped tick before it."""
    last = np.searchsorted(run.stepped, np.arange(n), side='right') - 1
    return [run.states[i] for i in last]


def _every_tick(monitor, t, tau_m, tau_d, unit_d):
    outputs = [monitor.step(float(t[k]), tau_m[k], tau_d[k], unit_d[k]) for k in range(len(t))]
    return outputs, [e for out in outputs for e in out.events]


@pytest.fixture(scope='module')
def ticks(robot, geometry, pose):
    return _ticks(robot, geometry, pose)


@pytest.fixture(scope='module')
def noisy_ticks(robot, geometry, pose):
    """Sensor noise of 2 N: many isolated ticks above T_h = 5 N on quiet stretches."""
    return _ticks(robot, geometry, pose, noise_n=2.0, seed=3)


@pytest.fixture(scope='module')
def sensor_fault_ticks(ticks):
    """Return ticks on a tension swing of +-12 N with sensor faults on quiet stretches.

    Quiet ticks seconds apart differ by more than the spike bound; the faults are a spike down and
    a dropout.
    """
    t, tau_m, tau_d, unit_d = ticks
    swing = 12.0 * np.sin(0.5 * t)[:, None]
    tau_m, tau_d = tau_m + swing, tau_d + swing
    tau_m[4000, 2] -= 15.0
    tau_m[4500:4600, 5] = 0.1
    return t, tau_m, tau_d, unit_d


# secondary_fit_ratio 0: every overlapping contact of the data opens its own record, so the
# driver is exercised on overlapping collisions too (the default merges what the active
# collision explains)
PARAMS = {
    'paper': MonitorParams(secondary_fit_ratio=0.0),
    'default': MonitorParams(),
    'debounced': MonitorParams(detection_samples=3, identification_window_s=0.02,
                               end_hold_s=0.5, recovery_time_s=2.0, secondary_fit_ratio=0.0),
    'abs_ranking': MonitorParams(g_ranking='abs', secondary_holdoff_s=0.1,
                                 secondary_fit_ratio=0.0),
}


@pytest.mark.parametrize('data', ['ticks', 'noisy_ticks', 'sensor_fault_ticks'])
@pytest.mark.parametrize('params', sorted(PARAMS))
def test_offline_run_equals_stepping_every_tick(request, robot, data, params):
    t, tau_m, tau_d, unit_d = request.getfixturevalue(data)
    outputs, expected = _every_tick(CollisionMonitor(robot, PARAMS[params]), t, tau_m, tau_d,
                                    unit_d)
    identified = sum(e['event'] == 'cable_identified' for e in expected)
    assert identified >= (2 if params == 'default' else 3)
    faults = [(e['cable'], e['kind']) for e in expected if e['event'] == 'sensor_fault']
    if data == 'sensor_fault_ticks':
        assert faults == [(3, 'spike'), (6, 'dropout')]
    run = run_offline(CollisionMonitor(robot, PARAMS[params]), t, tau_m, tau_d, unit_d)
    assert run.events == expected
    assert states_per_tick(run, len(t)) == [out.state for out in outputs]
    for name in ('dtau', 'g', 'f_eq'):
        full = np.array([getattr(out, name) for out in outputs])
        np.testing.assert_allclose(getattr(run, name), full, rtol=0.0, atol=1e-12)
        np.testing.assert_array_equal(getattr(run, name)[run.stepped], full[run.stepped])
    if data == 'ticks':     # quiet until the first contact (less the history span): skipped
        warm_up_s = PARAMS[params].history_span_s + WARM_UP_MARGIN_S
        assert run.stepped[0] == 0 and t[run.stepped[1]] >= CONTACTS[0][1] - warm_up_s


def test_a_held_reading_on_a_quiet_stretch_is_stepped_as_every_tick(robot, ticks):
    """A held reading on a quiet stretch gives what stepping every tick gives.

    Cable 7 held (its last reading repeated, flagged) over 0.2 s of a quiet stretch: the same nan
    fault and re-admission as stepping every tick, though the check alone would pass the repeated
    readings as quiet.
    """
    t, tau_m, tau_d, unit_d = ticks
    tau_m = tau_m.copy()
    held = np.zeros(tau_m.shape, dtype=bool)
    held[4000:4200, 6] = True
    tau_m[4000:4200, 6] = tau_m[3999, 6]
    monitor = CollisionMonitor(robot)
    outputs = [monitor.step(float(t[k]), tau_m[k], tau_d[k], unit_d[k], held[k])
               for k in range(len(t))]
    expected = [e for out in outputs for e in out.events]
    faults = [(e['t'], e['cable'], e['kind']) for e in expected if e['event'] == 'sensor_fault']
    assert faults == [(pytest.approx(4.0), 7, 'nan')]
    assert any(e['event'] == 'sensor_recovered' and e['cable'] == 7 for e in expected)
    run = run_offline(CollisionMonitor(robot), t, tau_m, tau_d, unit_d, held=held)
    assert run.events == expected
    assert states_per_tick(run, len(t)) == [out.state for out in outputs]
    assert 4000 in run.stepped
    without = run_offline(CollisionMonitor(robot), t, tau_m, tau_d, unit_d)
    assert not any(e['event'] == 'sensor_fault' for e in without.events)
    with pytest.raises(ValueError, match=r'held: expected shape'):
        run_offline(CollisionMonitor(robot), t, tau_m, tau_d, unit_d, held=held[:, :7])


@pytest.mark.parametrize('split_s, phase', [(0.95, 'idle'), (6.7, 'detected')])
def test_a_run_carries_on_with_the_same_monitor(robot, ticks, split_s, phase):
    """A run split in two carries on with the same monitor.

    Split just before the first contact (its baseline spans both parts) or in the middle of two
    collisions (the static contact model drives cables far below 0 N: no slack guard, so the second
    one is detected).
    """
    t, tau_m, tau_d, unit_d = ticks
    params = MonitorParams(slack_guard_n=0.0)
    _, expected = _every_tick(CollisionMonitor(robot, params), t, tau_m, tau_d, unit_d)
    monitor = CollisionMonitor(robot, params)
    middle = int(np.searchsorted(t, split_s))
    first = run_offline(monitor, t[:middle], tau_m[:middle], tau_d[:middle], unit_d[:middle])
    assert monitor.state.phase == phase
    second = run_offline(monitor, t[middle:], tau_m[middle:], tau_d[middle:], unit_d[middle:])
    assert first.events + second.events == expected


def test_a_run_that_does_not_carry_on_skips_the_quiet_last_span(robot, ticks):
    """The last record still recovers when the run ends: nothing left to step for."""
    t, tau_m, tau_d, unit_d = ticks
    params = MonitorParams(recovery_time_s=5.0)
    outputs, expected = _every_tick(CollisionMonitor(robot, params), t, tau_m, tau_d, unit_d)
    run = run_offline(CollisionMonitor(robot, params), t, tau_m, tau_d, unit_d, carry_on=False)
    assert run.events == expected
    assert states_per_tick(run, len(t)) == [out.state for out in outputs]
    assert outputs[-1].state.phase == 'recovering'
    full = run_offline(CollisionMonitor(robot, params), t, tau_m, tau_d, unit_d)
    last_span = int(np.searchsorted(t, t[-1] - MonitorParams().history_span_s))
    assert full.stepped[-2] == len(t) - 2 and run.stepped[-1] == len(t) - 1
    assert not np.isin(np.arange(last_span, len(t) - 1), run.stepped).any()
    for name in ('dtau', 'g', 'f_eq'):
        np.testing.assert_allclose(getattr(run, name), getattr(full, name), rtol=0, atol=1e-12)


def test_vectorised_residuals_are_the_monitors_quiet_tick_outputs(ticks):
    t, tau_m, tau_d, unit_d = ticks
    dtau, g, f_eq = residuals(tau_m, tau_d, unit_d)
    for k in range(0, len(t), 997):
        np.testing.assert_array_equal(dtau[k], tau_m[k] - tau_d[k])
        np.testing.assert_allclose(g[k], g_values(unit_d[k], dtau[k]), rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(f_eq[k], unit_d[k] @ dtau[k], rtol=0.0, atol=1e-12)
    assert g_values_batch(unit_d[:0], dtau[:0]).shape == (0, 8)


def test_progress_reaches_the_end(robot, ticks):
    t, tau_m, tau_d, unit_d = ticks
    calls = []
    run_offline(CollisionMonitor(robot), t, tau_m, tau_d, unit_d, lambda *a: calls.append(a))
    assert calls[-1] == (len(t), len(t))
    assert [done for done, _ in calls] == sorted(done for done, _ in calls)


def test_bad_input_is_refused_naming_the_field(robot, ticks):
    t, tau_m, tau_d, unit_d = ticks
    monitor = CollisionMonitor(robot)
    broken = tau_m.copy()
    broken[500, 2] = np.nan                     # a quiet tick the driver would skip
    with pytest.raises(ValueError, match='tau_m: expected finite'):
        run_offline(monitor, t, broken, tau_d, unit_d)
    with pytest.raises(ValueError, match=r'unit_d: expected shape'):
        run_offline(monitor, t, tau_m, tau_d, unit_d[:, :2])
    with pytest.raises(ValueError, match=r't: expected shape'):
        run_offline(monitor, t[:-1], tau_m, tau_d, unit_d)
    with pytest.raises(ValueError, match=r't: expected strictly increasing'):
        run_offline(monitor, t[::-1], tau_m, tau_d, unit_d)
    empty = run_offline(monitor, t[:0], tau_m[:0], tau_d[:0], unit_d[:0])
    assert empty.events == [] and empty.stepped.size == 0
