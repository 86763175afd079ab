"""Timing figures of the controller hot path (functions returning numbers, no asserts)."""

import time

import numpy as np

from cdpr_control.controller_core import ControllerCore
from cdpr_control.robot import load_robot
from cdpr_control.trajectory import Trajectory
from cdpr_msgs_py.paths import resolve_named


def run(stride: int = 1, robot_file='craft', trajectory='craft_8phase') -> dict:
    """Time ControllerCore.step along the 60 s trajectory (every `stride`-th 1 ms tick).

    The winch state fed back is the desired one of the previous tick (a perfect plant), so the
    figures are those of the nominal, collision-free run. Returns microseconds per step.
    """
    robot = load_robot(resolve_named('robot', robot_file))
    core = ControllerCore(robot, Trajectory.load(trajectory, robot))
    ticks = np.arange(0, int(round(core.trajectory.duration / core.dt)) + 1, stride)
    q = core.step(0.0, np.zeros(8), np.zeros(8)).q_d
    q_dot = np.zeros(8)
    core.reset()
    durations = np.empty(len(ticks))
    clock = time.perf_counter_ns
    for index, tick in enumerate(ticks):
        start = clock()
        output = core.step(tick * core.dt, q, q_dot)
        durations[index] = clock() - start
        q, q_dot = output.q_d, output.q_dot_d
    micros = durations / 1e3
    return {
        'controller_step_us_p50': float(np.percentile(micros, 50)),
        'controller_step_us_p99': float(np.percentile(micros, 99)),
        'controller_step_us_max': float(micros.max()),
        'controller_steps': int(len(ticks)),
    }


if __name__ == '__main__':
    print(run())
