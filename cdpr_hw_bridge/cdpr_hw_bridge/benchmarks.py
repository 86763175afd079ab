"""Benchmarks of the mock-hardware physics: figures returned, never asserted on time."""

import time

from cdpr_control.robot import load_robot
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_hw_bridge.physics import CraftSimulator
from cdpr_msgs_py.paths import resolve_named
import numpy as np


class _Scenario:
    """A scenario with one contact active for most of the benchmark (the costlier tick)."""

    class _Contact:
        cable, start, duration, depth, force = 8, 0.2, 1000.0, 0.05, None
        position, direction, rise = 0.5, (1.0, 1.0, 0.0), 0.1

    collisions = (_Contact(),)
    seed = 1


def run(ticks: int = 3000) -> dict:
    """Wall time of one 1 ms `CraftSimulator.step` (all substeps, sensors, contact) [us]."""
    robot = load_robot(resolve_named('robot', 'craft'))
    hardware = load_hardware()
    sim = CraftSimulator(robot, hardware, _Scenario())
    first = sim.reset()
    feedforward = robot.drum_radius * first.tension_true
    measurement = first
    durations = np.empty(ticks)
    for k in range(ticks):
        torque = feedforward + 90.0 * (first.q - measurement.q) - 2.0 * measurement.q_dot
        start = time.perf_counter()
        measurement = sim.step(torque)
        durations[k] = time.perf_counter() - start
    return {
        'sim_step_us_p50': float(np.percentile(durations, 50) * 1e6),
        'sim_step_us_p99': float(np.percentile(durations, 99) * 1e6),
        'sim_substeps': hardware.substeps,
        'sim_ticks': ticks,
    }


if __name__ == '__main__':
    print(run())
