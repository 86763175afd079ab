"""Benchmarks of cdpr_collision: functions that return figures (no timed asserts).

- `run()`: per-tick cost of one monitor + arbiter core step and the synthetic identification
  accuracy (always available);
- `identification_accuracy_composite` / `identification_accuracy_max_dtau`,
  `detection_delay_ms_p50`, `false_alarms_nominal`: on the physics simulator
  (`cdpr_hw_bridge.physics.CraftSimulator` through `cdpr_bringup.cell_core`), when installed.
"""

import functools
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from cdpr_collision.arbiter_core import Arbiter
from cdpr_collision.identification import RANKINGS, g_values, identify
from cdpr_collision.monitor_core import CollisionMonitor, MonitorParams
from cdpr_collision.synthetic import contact_residuals
from cdpr_control.kinematics import cable_geometry, rotation_rpy
from cdpr_control.robot import load_robot

ROBOT_FILE = Path(__file__).resolve().parents[2] / 'cdpr_bringup' / 'config' / 'craft.yaml'


def _robot_and_geometry(robot_file=ROBOT_FILE):
    robot = load_robot(robot_file)
    position, rotation = robot.initial_position, rotation_rpy(robot.initial_rpy)
    return robot, position, rotation, cable_geometry(robot, position, rotation)


def collision_step_us(ticks: int = 5000, seed: int = 0) -> dict:
    """Cost [us] of one monitor step + one arbiter step: idle ticks (noise only) and managing

    ticks (a synthetic contact on cable 8, Strategy 1 with its LP every 0.1 s).
    """
    robot, position, rotation, geometry = _robot_and_geometry()
    rng = np.random.default_rng(seed)
    tau_d = np.full(8, 15.0)
    noise = rng.normal(0.0, 1.0, (ticks, 8))
    push = contact_residuals(geometry, position, robot.es, tau_d, 7, 0.04, 0.5,
                             np.array([0.3, 1.0, 0.2]), 10.0, 0.0, rng)
    l_u = geometry.lengths.copy()
    unit = geometry.unit
    clock = time.perf_counter_ns
    figures = {}
    for label, offset in (('', np.zeros(8)), ('_managing', push)):
        monitor, arbiter = CollisionMonitor(robot), Arbiter(robot)
        costs = np.empty(ticks)
        for k in range(ticks):
            t = k * 1e-3
            tau_m = tau_d + offset + noise[k]
            start = clock()
            out = monitor.step(t, tau_m, tau_d, unit)
            arbiter.step(t, out.state, tau_m, l_u, position, rotation, k * 1_000_000)
            costs[k] = clock() - start
        figures[f'collision_step{label}_us_p50'] = float(np.percentile(costs, 50) / 1e3)
        figures[f'collision_step{label}_us_p99'] = float(np.percentile(costs, 99) / 1e3)
        figures[f'collision_step{label}_us_max'] = float(costs.max() / 1e3)
    return figures


def identification_accuracy_synthetic(trials: int = 400, noise_n: float = 0.0,
                                      seed: int = 1) -> dict:
    """Share of seeded synthetic contacts (U_r != U_d) identified right, both rules."""
    robot, position, _, geometry = _robot_and_geometry()
    rng = np.random.default_rng(seed)
    tau_d = np.full(8, 15.0)
    none = np.zeros(8, dtype=bool)
    composite = {ranking: 0 for ranking in RANKINGS}
    max_dtau = 0
    for _ in range(trials):
        cable = int(rng.integers(8))
        dtau = contact_residuals(geometry, position, robot.es, tau_d, cable,
                                 rng.uniform(0.02, 0.06), rng.uniform(0.2, 0.8),
                                 rng.normal(size=3), rng.uniform(6.0, 15.0), noise_n, rng)
        g = g_values(geometry.unit, dtau)
        for ranking in RANKINGS:
            composite[ranking] += identify(dtau, g, none, ranking).cable == cable
        max_dtau += int(np.argmax(dtau)) == cable
    figures = {f'synthetic_identification_composite_{ranking}': hits / trials
               for ranking, hits in composite.items()}
    figures['synthetic_identification_max_dtau'] = max_dtau / trials
    return figures


IDENTIFICATION_WINDOWS_S = (0.0, 0.02, 0.05, 0.1)


def _simulated_contact(index: int, seed: int, windows) -> dict:
    """One seeded single-cable contact on the physics (management off).

    Returns the true cable, the contact start [s] and, per identification window, the
    `cable_identified` event of a monitor with that window (None when never detected).
    """
    from cdpr_bringup.cell_core import run_cell_inprocess
    from cdpr_hw_bridge.mock_hardware import load_hardware
    from cdpr_msgs_py.scenario import Contact, Scenario

    rng = np.random.default_rng([seed, index])
    robot = load_robot(ROBOT_FILE)
    cable = int(rng.integers(1, 9))
    start = float(rng.uniform(1.0, 4.0))
    angle = rng.uniform(0.0, 2.0 * np.pi)
    contact = Contact(cable=cable, start=start, duration=1.0,
                      depth=float(rng.uniform(0.04, 0.08)), force=None,
                      position=float(rng.uniform(0.3, 0.7)),
                      direction=np.array([np.cos(angle), np.sin(angle), rng.uniform(-0.3, 0.3)]),
                      rise=float(rng.uniform(0.15, 0.3)))
    scenario = Scenario(duration=start + 0.8, seed=seed + index, trajectory='craft_8phase',
                        collisions=(contact,), management='off')
    monitors = [CollisionMonitor(robot, MonitorParams(identification_window_s=w))
                for w in windows]
    found = [None] * len(windows)

    def record(k, measurement, output, command):
        for i, monitor in enumerate(monitors):
            if found[i] is None:
                for event in monitor.step(measurement.t, measurement.tension_measured,
                                          output.tau_d, output.unit_d).events:
                    if event['event'] == 'cable_identified':
                        found[i] = event

    run_cell_inprocess(scenario, robot, load_hardware(), record=record, seed=seed + index)
    return {'cable': cable, 'start': start, 'identified': found}


def _answer(event, rule: str) -> int:
    """Cable 1..8 a rule gives on an identification event's dtau and g (0 = not detected)."""
    if event is None:
        return 0
    if rule == 'max_dtau':
        return event['cable_max_dtau']
    none = np.zeros(8, dtype=bool)
    return identify(np.array(event['dtau']), np.array(event['g']), none, rule).cable + 1


@functools.lru_cache(maxsize=4)
def identification_suite(contacts: int = 200, seed: int = 0,
                         windows: tuple = IDENTIFICATION_WINDOWS_S, workers: int = 2) -> dict:
    """Seeded single-cable contacts on the physics simulator, every window at once.

    Returns the accuracy per identification window [s] of the composite rule (g ranked by
    abs(g) and by signed g) and of the max-dtau heuristic, the first-detection delay after
    contact start [ms] and how many contacts were never detected (counted as wrong).
    """
    with ProcessPoolExecutor(max_workers=workers) as pool:
        runs = list(pool.map(_simulated_contact, range(contacts), [seed] * contacts,
                             [windows] * contacts))
    figures = {'contacts': contacts}
    for i, window in enumerate(windows):
        for rule in RANKINGS + ('max_dtau',):
            hits = [_answer(r['identified'][i], rule) == r['cable'] for r in runs]
            name = 'max_dtau' if rule == 'max_dtau' else f'composite_{rule}'
            figures[f'{name}_window_{window:g}s'] = float(np.mean(hits))
    delays = [(r['identified'][0]['t'] - r['start']) * 1e3 for r in runs
              if r['identified'][0] is not None]
    figures['detection_delay_ms_p50'] = float(np.median(delays)) if delays else float('nan')
    figures['missed'] = contacts - len(delays)
    return figures


def identification_accuracy_composite(contacts: int = 200, seed: int = 0) -> float:
    """Composite rule accuracy at the detection tick (paper) on the physics."""
    return identification_suite(contacts, seed)['composite_abs_window_0s']


def identification_accuracy_max_dtau(contacts: int = 200, seed: int = 0) -> float:
    """Max-delta_tau heuristic accuracy at the detection tick on the physics."""
    return identification_suite(contacts, seed)['max_dtau_window_0s']


def detection_delay_ms_p50(contacts: int = 200, seed: int = 0) -> float:
    """Median delay [ms] from contact start to detection on the physics."""
    return identification_suite(contacts, seed)['detection_delay_ms_p50']


def false_alarms_nominal(duration_s: float = 60.0, seed: int = 0) -> int:
    """Detections during a contact-free run of `duration_s` of the trajectory."""
    from cdpr_bringup.cell_core import run_cell_inprocess
    from cdpr_hw_bridge.mock_hardware import load_hardware
    from cdpr_msgs_py.scenario import Scenario

    robot = load_robot(ROBOT_FILE)
    scenario = Scenario(duration=duration_s, seed=seed, trajectory='craft_8phase',
                        management='off')
    out = run_cell_inprocess(scenario, robot, load_hardware(), monitor=CollisionMonitor(robot),
                             seed=seed)
    return sum(e['event'] == 'collision_detected' for o in out['monitor'] for e in o.events)


def run() -> dict:
    """All figures that need no simulator."""
    figures = collision_step_us()
    for noise in (0.0, 0.2):
        for key, value in identification_accuracy_synthetic(noise_n=noise).items():
            figures[f'{key}_noise_{noise:g}n'] = value
    return figures


if __name__ == '__main__':
    for name, value in run().items():
        print(f'{name}: {value:.4g}')
