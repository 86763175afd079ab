"""Benchmarks of cdpr_collision: functions that return figures (no timed asserts).

- `run()`: per-tick cost of one monitor + arbiter core step and the synthetic identification
  accuracy (always available);
- `identification_accuracy_composite` / `identification_accuracy_max_dtau`,
  `detection_delay_ms_p50`, `false_alarms_nominal`: on the physics simulator
  (`cdpr_hw_bridge.physics.CraftSimulator` through `cdpr_bringup.cell_core`), when installed.
"""

import time
from pathlib import Path

import numpy as np

from cdpr_collision.arbiter_core import Arbiter
from cdpr_collision.identification import g_values, identify
from cdpr_collision.monitor_core import CollisionMonitor
from cdpr_collision.synthetic import contact_residuals
from cdpr_control.kinematics import cable_geometry, rotation_rpy
from cdpr_control.robot import load_robot

ROBOT_FILE = Path(__file__).resolve().parents[2] / 'cdpr_bringup' / 'config' / 'craft.yaml'


def _robot_and_geometry(robot_file=ROBOT_FILE):
    robot = load_robot(robot_file)
    position, rotation = robot.initial_position, rotation_rpy(robot.initial_rpy)
    return robot, position, rotation, cable_geometry(robot, position, rotation)


def collision_step_us(ticks: int = 5000, seed: int = 0) -> dict:
    """p50 / p99 [us] of one monitor step + one arbiter step on noisy idle ticks."""
    robot, position, rotation, geometry = _robot_and_geometry()
    monitor, arbiter = CollisionMonitor(robot), Arbiter(robot)
    rng = np.random.default_rng(seed)
    tau_d = np.full(8, 15.0)
    tau_m = tau_d + rng.normal(0.0, 1.0, (ticks, 8))
    l_u = geometry.lengths.copy()
    unit = geometry.unit
    costs = np.empty(ticks)
    clock = time.perf_counter_ns
    for k in range(ticks):
        t = k * 1e-3
        start = clock()
        out = monitor.step(t, tau_m[k], tau_d, unit)
        arbiter.step(t, out.state, tau_m[k], l_u, position, rotation, k * 1_000_000)
        costs[k] = clock() - start
    return {'collision_step_us_p50': float(np.percentile(costs, 50) / 1e3),
            'collision_step_us_p99': float(np.percentile(costs, 99) / 1e3)}


def identification_accuracy_synthetic(trials: int = 400, noise_n: float = 0.0,
                                      seed: int = 1) -> dict:
    """Share of seeded synthetic contacts (U_r != U_d) identified right, both rules."""
    robot, position, _, geometry = _robot_and_geometry()
    rng = np.random.default_rng(seed)
    tau_d = np.full(8, 15.0)
    none = np.zeros(8, dtype=bool)
    composite = max_dtau = 0
    for _ in range(trials):
        cable = int(rng.integers(8))
        dtau = contact_residuals(geometry, position, robot.es, tau_d, cable,
                                 rng.uniform(0.02, 0.06), rng.uniform(0.2, 0.8),
                                 rng.normal(size=3), rng.uniform(6.0, 15.0), noise_n, rng)
        result = identify(dtau, g_values(geometry.unit, dtau), none)
        composite += result.cable == cable
        max_dtau += result.cable_max_dtau == cable
    return {'synthetic_identification_composite': composite / trials,
            'synthetic_identification_max_dtau': max_dtau / trials}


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
