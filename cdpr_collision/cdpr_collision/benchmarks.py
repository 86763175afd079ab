"""Benchmarks of cdpr_collision's cores: functions that return figures (no timed asserts).

`run()`: per-tick cost of one monitor + arbiter core step and the synthetic identification
accuracy. The figures on the physics simulator (identification suite, detection delay,
nominal alarms) need the simulated cell and live in `cdpr_bringup.bench_collision`, whose
`run()` is ``cdpr bench --only collision``.
"""

import time

from cdpr_collision.arbiter_core import Arbiter
from cdpr_collision.identification import g_values, identify, RANKINGS
from cdpr_collision.monitor_core import CollisionMonitor
from cdpr_collision.sensor_health import SensorHealthParams
from cdpr_collision.synthetic import contact_residuals
from cdpr_control.kinematics import cable_geometry, rotation_rpy
from cdpr_control.robot import load_robot
from cdpr_msgs_py.paths import resolve_named
import numpy as np


def _robot_and_geometry(robot_file='craft'):
    robot = load_robot(resolve_named('robot', robot_file))
    position, rotation = robot.initial_position, rotation_rpy(robot.initial_rpy)
    return robot, position, rotation, cable_geometry(robot, position, rotation)


def collision_step_us(ticks: int = 5000, seed: int = 0) -> dict:
    """Return the cost [us] of one monitor step + one arbiter step: idle and managing ticks.

    Idle ticks have noise only; managing ticks a synthetic contact on cable 8, Strategy 1 with its
    LP every 0.1 s.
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
        monitor = CollisionMonitor(robot, None, SensorHealthParams(sensor_noise_std_n=1.0))
        arbiter = Arbiter(robot)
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
    composite = dict.fromkeys(RANKINGS, 0)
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


def run() -> dict:
    """Run the step cost and the synthetic identification check.

    The step cost is `collision_step_us`; the identification check
    `identification_accuracy_synthetic`, noise-free and with 0.2 N noise.
    """
    figures = collision_step_us()
    for noise in (0.0, 0.2):
        for key, value in identification_accuracy_synthetic(noise_n=noise).items():
            figures[f'{key}_noise_{noise:g}n'] = value
    return figures


if __name__ == '__main__':
    for name, value in run().items():
        print(f'{name}: {value:.4g}')
