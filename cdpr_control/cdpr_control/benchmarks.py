"""Timing figures of the controller hot path (functions returning numbers, no asserts)."""

import time

from cdpr_control.controller_core import ControllerCore
from cdpr_control.robot import load_robot
from cdpr_control.trajectory import Trajectory
from cdpr_msgs_py.management import ManagementCommand
from cdpr_msgs_py.paths import resolve_named
import numpy as np


def _time_steps(core, ticks, mgmt):
    """Microseconds of each ControllerCore.step over `ticks`, fed a perfect plant."""
    q = core.step(0.0, np.zeros(8), np.zeros(8), mgmt).q_d
    q_dot = np.zeros(8)
    core.reset()
    durations = np.empty(len(ticks))
    clock = time.perf_counter_ns
    for index, tick in enumerate(ticks):
        start = clock()
        output = core.step(tick * core.dt, q, q_dot, mgmt)
        durations[index] = clock() - start
        q, q_dot = output.q_d, output.q_dot_d
    return durations / 1e3


def run(stride: int = 1, robot_file='craft', trajectory='craft_8phase') -> dict:
    """Time ControllerCore.step along the 60 s trajectory (every `stride`-th 1 ms tick).

    The winch state fed back is the desired one of the previous tick (a perfect plant).
    `controller_step_us_*`: nominal run (tension distribution mostly lambda = 0);
    `*_active_ceiling`: cable 8 capped at 5 N all along (the OSQP QP solves every tick),
    every 10th sampled tick. Returns microseconds per step.
    """
    robot = load_robot(resolve_named('robot', robot_file))
    core = ControllerCore(robot, Trajectory.load(trajectory, robot))
    ticks = np.arange(0, int(round(core.trajectory.duration / core.dt)) + 1, stride)
    nominal = _time_steps(core, ticks, None)
    tau_max = np.array(robot.tension_max)
    tau_max[7] = 5.0
    capped = ManagementCommand(0, np.zeros(8), np.ones(8), tau_max)
    active = _time_steps(ControllerCore(robot, core.trajectory), ticks[::10], capped)
    return {
        'controller_step_us_p50': float(np.percentile(nominal, 50)),
        'controller_step_us_p99': float(np.percentile(nominal, 99)),
        'controller_step_us_max': float(nominal.max()),
        'controller_steps': int(len(ticks)),
        'controller_step_us_p50_active_ceiling': float(np.percentile(active, 50)),
        'controller_step_us_p99_active_ceiling': float(np.percentile(active, 99)),
    }


if __name__ == '__main__':
    print(run())
