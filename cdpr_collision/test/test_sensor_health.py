from cdpr_collision.monitor_core import CollisionMonitor, MonitorParams
from cdpr_collision.sensor_health import SensorHealth, SensorHealthParams
from cdpr_collision.synthetic import contact_residuals
import numpy as np
import pytest

DT = 1e-3
TAU_D = np.full(8, 15.0)
NOISE_N = 0.6       # the mock dynamometers' noise std
NOISY = SensorHealthParams(sensor_noise_std_n=NOISE_N)


def _run(health, readings, tau_d=TAU_D, held=None, managed=None, t0=0.0):
    """Feed readings (n, 8) [N]; return the events and the faulty masks (n, 8)."""
    events, masks = [], []
    for k, tau_m in enumerate(readings):
        faulty, new = health.update(t0 + k * DT, tau_m, tau_d, held, managed)
        events += new
        masks.append(np.zeros(8, dtype=bool) if faulty is None else faulty)
    return events, np.array(masks)


def _noisy(ticks, seed=0):
    return TAU_D + np.random.default_rng(seed).normal(0.0, NOISE_N, (ticks, 8))


def _kinds(events, name='sensor_fault'):
    return [(e['cable'], e['kind']) for e in events if e['event'] == name]


def test_nominal_noise_never_flags_a_fault():
    events, masks = _run(SensorHealth(NOISY), _noisy(60_000))     # 60 s at 1 kHz
    assert events == [] and not masks.any()


def test_spike_is_flagged_at_once_and_readmitted_after_the_hold():
    readings = _noisy(1500)
    readings[100, 2] += 40.0
    events, masks = _run(SensorHealth(NOISY), readings)
    assert _kinds(events) == [(3, 'spike')] and events[0]['t'] == pytest.approx(0.1)
    # the jump back at 0.101 s is a flag too; re-admitted once healthy (from 0.102 s) 0.5 s
    assert masks[100:602, 2].all() and not masks[602:, 2].any()
    assert _kinds(events, 'sensor_recovered') == [(3, 'spike')]
    assert events[1]['t'] == pytest.approx(0.602) and events[1]['duration'] == \
        pytest.approx(0.502)
    assert not np.delete(masks, 2, 1).any()


def test_a_jolt_that_moves_several_cables_is_no_spike():
    """A platform snapping back steps several tensions within a few ticks: mechanics, not a sensor.

    A spike-sized step within sensor_spike_company_s after another cable stepped by half the bound
    is no fault; the same step alone is one.
    """
    readings = _noisy(400)
    readings[100:, 2] -= 7.0                    # cable 3 jolted by 7 N ...
    readings[130:, 5] += 25.0                   # ... and cable 6 by 25 N 30 ms later
    readings[200:, 6] += 30.0                   # cable 7 70 ms after that: alone
    events, _ = _run(SensorHealth(NOISY), readings)
    assert _kinds(events) == [(7, 'spike')]
    alone = _run(SensorHealth(SensorHealthParams(sensor_noise_std_n=NOISE_N,
                                                 sensor_spike_company_s=0.0)), readings)[0]
    assert _kinds(alone) == [(6, 'spike'), (7, 'spike')]


def test_a_step_within_the_rate_bound_is_no_spike():
    readings = _noisy(300)
    readings[100:, 4] += 8.0            # below sensor_spike_step_n = 10 N
    assert _run(SensorHealth(NOISY), readings)[0] == []


def test_dropout_is_a_sudden_fall_a_cable_going_slack_is_no_fault():
    readings = _noisy(400)
    readings[100:200, 0] = 0.0                                   # amplifier lost
    readings[100:, 6] = np.linspace(15.0, -1.0, 300)             # goes slack: real tension
    readings[100:300, 3] = np.linspace(15.0, 2.0, 200)           # slackens to 2 N, then a
    readings[300:, 3] = 0.2 + 0.1 * np.sin(np.arange(100))       # 2 N step: still no fault
    events, _ = _run(SensorHealth(NOISY), readings)
    faults = [(e['cable'], e['kind'], round(e['t'], 3)) for e in events
              if e['event'] == 'sensor_fault']
    assert faults == [(1, 'dropout', 0.1)]


def test_low_reading_of_a_managed_or_lightly_loaded_cable_is_no_dropout():
    readings = _noisy(300)
    readings[100:, 0] = np.maximum(np.linspace(15.0, -5.0, 200), 0.0)   # slackens in 0.15 s
    managed = np.zeros(8, dtype=bool)
    managed[0] = True
    health = SensorHealth(SensorHealthParams())
    assert _run(health, readings, managed=managed)[0] == []
    low_tau_d = TAU_D.copy()
    low_tau_d[0] = 1.0                  # tau_min: a reading near 0 is plausible
    smooth = np.tile(low_tau_d, (300, 1))
    smooth[:, 0] = np.linspace(1.0, 0.2, 300)
    assert _run(SensorHealth(SensorHealthParams()), smooth, tau_d=low_tau_d)[0] == []


def test_stuck_reading_is_flagged_only_when_the_sensor_is_known_noisy():
    readings = _noisy(300)
    readings[100:, 5] = readings[99, 5]
    events, _ = _run(SensorHealth(NOISY), readings)
    assert _kinds(events) == [(6, 'stuck')] and events[0]['t'] == pytest.approx(0.15)
    assert _run(SensorHealth(SensorHealthParams()), readings)[0] == []   # noise unknown


def test_nan_and_held_readings_are_flagged_as_nan():
    readings = _noisy(200)
    readings[50:60, 1] = np.nan
    held = np.zeros(8, dtype=bool)
    held[4] = True
    events, masks = _run(SensorHealth(NOISY), readings, held=held)
    assert sorted(_kinds(events)) == [(2, 'nan'), (5, 'nan')]
    assert masks[:, 4].all() and masks[50:, 1].all() and not masks[:50, 1].any()


def _faulty_readings():
    """Noisy readings with a spike down, a dropout, a stuck stretch and a fast rise."""
    readings = _noisy(3000, seed=5)
    readings[400, 2] -= 25.0
    readings[1200:1260, 5] = 0.1
    readings[2000:2100, 1] = readings[2000, 1]
    readings[2500:] += np.linspace(0.0, 40.0, 500)[:, None]
    return readings


@pytest.mark.parametrize('params', [SensorHealthParams(), NOISY,
                                    SensorHealthParams(sensor_spike_step_n=0.0),
                                    SensorHealthParams(sensor_dropout_threshold_n=0.0)])
def test_skipping_the_quiet_ticks_gives_the_same_faults_and_events(params):
    readings = _faulty_readings()
    expected, masks = _run(SensorHealth(params), readings)
    assert expected                     # the faults of the readings are found
    health = SensorHealth(params)
    quiet = health.quiet_ticks(readings)
    assert not quiet[0] and quiet.mean() > 0.9
    assert not quiet[400] and not quiet[1200]
    events, fed, last_skipped = [], [], None
    for k, tau_m in enumerate(readings):
        if quiet[k] and not health.faults:
            last_skipped = k
            continue
        if last_skipped is not None:
            health.skip_quiet(readings[last_skipped])
            last_skipped = None
        faulty, new = health.update(k * DT, tau_m, TAU_D)
        np.testing.assert_array_equal(np.zeros(8, dtype=bool) if faulty is None else faulty,
                                      masks[k])
        events += new
        fed.append(k)
    assert events == expected
    assert len(fed) < 0.75 * len(readings) and not np.delete(masks, fed, 0).any()


def test_quiet_ticks_follow_the_last_reading_fed():
    readings = _noisy(200)
    health = SensorHealth(NOISY)
    _run(health, readings[:100])
    assert health.quiet_ticks(readings[100:])[0]
    jump = readings[100:].copy()
    jump[0, 4] += 20.0
    assert not health.quiet_ticks(jump)[0] and health.quiet_ticks(jump)[2]
    assert health.quiet_ticks(readings[:0]).shape == (0,)


def test_skipping_needs_a_first_reading_and_no_faulty_cable():
    health = SensorHealth(NOISY)
    with pytest.raises(RuntimeError, match='skip_quiet'):
        health.skip_quiet(TAU_D)
    readings = _noisy(10)
    readings[5, 0] = np.nan
    _run(health, readings)
    with pytest.raises(RuntimeError, match='skip_quiet'):
        health.skip_quiet(TAU_D)


@pytest.mark.parametrize('field, value', [('sensor_spike_step_n', -1.0),
                                          ('sensor_readmit_hold_s', float('nan')),
                                          ('sensor_dropout_expected_n', 0.2)])
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SensorHealthParams(**{field: value})


# --- in the monitor --------------------------------------------------------------------------

def _monitor_run(monitor, geometry, readings):
    events = []
    outs = []
    for k, tau_m in enumerate(readings):
        out = monitor.step(k * DT, tau_m, TAU_D, geometry.unit)
        events += out.events
        outs.append(out)
    return events, outs


@pytest.mark.parametrize('kind', ['dropout', 'stuck', 'spike', 'nan'])
def test_a_faulty_sensor_is_never_a_collision(robot, geometry, kind):
    readings = _noisy(2200)
    if kind == 'dropout':
        readings[500:1500, 3] = 0.0
    elif kind == 'stuck':
        readings[500:1500, 3] = readings[499, 3]
    elif kind == 'spike':
        readings[500:1500:50, 3] += 40.0
    else:
        readings[500:1500, 3] = np.nan
    events, outs = _monitor_run(CollisionMonitor(robot, MonitorParams(), NOISY), geometry,
                                readings)
    assert [e['event'] for e in events] == ['sensor_fault', 'sensor_recovered']
    assert events[0]['kind'] == kind and {o.state.phase for o in outs} == {'idle'}
    assert all(np.isfinite(o.dtau).all() and o.dtau[3] == 0.0 for o in outs[550:1500])


def test_a_collision_on_a_healthy_cable_is_identified_while_another_sensor_is_stuck(
        robot, pose, geometry):
    contact = contact_residuals(geometry, pose[0], robot.es, TAU_D, 7, 0.04, 0.5,
                                np.array([0.3, 1.0, 0.2]), 12.0, 0.0,
                                np.random.default_rng(0))
    readings = _noisy(2500)
    rise = np.clip((np.arange(2500) * DT - 1.0) / 0.2, 0.0, 1.0)     # 0.2 s ramp from 1 s
    readings += rise[:, None] * contact
    readings[300:, 2] = readings[299, 2]        # cable 3 stuck from 0.3 s on
    events, _ = _monitor_run(CollisionMonitor(robot, MonitorParams(), NOISY), geometry,
                             readings)
    names = [e['event'] for e in events]
    assert names[0] == 'sensor_fault' and events[0]['cable'] == 3
    assert 'collision_detected' in names
    identified = [e for e in events if e['event'] == 'cable_identified']
    assert [e['cable'] for e in identified] == [8]
    assert identified[0]['dtau'][2] == 0.0      # the stuck cable carries no residual
