"""``cdpr bench --only graph``: whole-graph figures of the simulated cell over DDS.

Runs the cell as a user would (``cdpr sim --scenario <nominal, cut to duration_s> --out <tmp>
--no-rrd --no-figures``: one process per node over Fast DDS) on the nominal scenario
(collision-free, seed 7), by default its full 60 s, four times:

- **lockstep**: ``lockstep_realtime_factor`` = simulated s per wall s while the cell runs:
  1 ms / the bridge's ``answered_wall_ms_per_tick`` (wall time from the answer to tick 0 to the
  answer to the last tick, per tick); ``lockstep_realtime_factor_with_startup`` = sim s / wall
  s of the whole ``cdpr sim`` subprocess, and ``lockstep_startup_shutdown_s`` the wall s of
  it outside the ticks (imports, discovery, activation, stopping, closing the bag);
  ``lockstep_wall_ms_per_tick`` the bridge's figure itself;
- **real time** (``--realtime``): the bridge's loop figures from its ``bridge_stats.json``
  (``cdpr_hw_bridge.loop_stats``): ``graph_fresh_command_ratio`` (share of 1 ms ticks at which
  the held command answers the latest measurement), ``graph_loop_latency_ms_p50`` / ``_p99``
  (measurement publish -> torque command received at the bridge, wall time),
  ``graph_tick_lateness_ms_p50`` / ``_p99`` (how late the 1 ms timer fires) and
  ``graph_skipped_ticks`` (timer slots skipped because a tick came more than 1 ms late);
- the same two with ``--composed`` (bridge, controller, monitor, arbiter in one process on one
  executor): ``composed_lockstep_realtime_factor`` and ``composed_graph_*``;
- first, a bare 1 kHz timer on a ``LeanExecutor`` in the bench process, with nothing else to do
  (``probe_tick_lateness_ms_p50`` / ``_p99``, ``probe_skipped_ratio``): what the machine's load
  alone costs a real-time tick, the floor under the graph's figures.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from cdpr_bringup.cell_graph import BRIDGE_STATS_FILE
from cdpr_msgs_py.isolation import isolate_ros_environment
from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.scenario import load_scenario
import yaml

DEFAULT_DURATION_S = 60.0
PROBE_S = 5.0               # wall s of the bare-timer probe
TIMEOUT_FACTOR = 30.0       # wall s allowed per sim s before the run counts as hung
#: bridge_stats.json keys reported as ``graph_<key>`` / ``composed_graph_<key>``
LOOP_FIGURES = ('fresh_command_ratio', 'loop_latency_ms_p50', 'loop_latency_ms_p99',
                'tick_lateness_ms_p50', 'tick_lateness_ms_p99', 'skipped_ticks',
                'deadline_misses', 'ticks')


def run(duration_s: float = DEFAULT_DURATION_S, composed: bool = True,
        probe_s: float = PROBE_S) -> dict:
    """Return the figures above (``composed=False``: without the composed runs).

    Raises RuntimeError (with the runner's last output) when a run fails.
    """
    figures = timer_probe(probe_s)
    full_s = load_scenario(resolve_named('scenario', 'nominal')).duration
    with tempfile.TemporaryDirectory(prefix='cdpr_bench_graph_') as tmp:
        scenario = nominal_scenario(min(float(duration_s), full_s), Path(tmp))
        sim_s = load_scenario(scenario).duration
        variants = [('', ())] + ([('composed_', ('--composed',))] if composed else [])
        for prefix, extra in variants:
            wall_s, stats = run_cell(scenario, Path(tmp) / 'run', sim_s, extra)
            ms_per_tick = stats['answered_wall_ms_per_tick']
            if ms_per_tick <= 0.0:
                raise RuntimeError(f'cdpr sim {" ".join(extra)}: the bridge timed fewer than '
                                   'two answered ticks')
            figures[f'{prefix}lockstep_wall_ms_per_tick'] = ms_per_tick
            ticks_wall_s = ms_per_tick * sim_s
            figures[f'{prefix}lockstep_realtime_factor'] = sim_s / ticks_wall_s
            figures[f'{prefix}lockstep_realtime_factor_with_startup'] = sim_s / wall_s
            figures[f'{prefix}lockstep_startup_shutdown_s'] = wall_s - ticks_wall_s
            figures[f'{prefix}lockstep_wall_s'] = wall_s
            _, stats = run_cell(scenario, Path(tmp) / 'run', sim_s, (*extra, '--realtime'))
            for key in LOOP_FIGURES:
                figures[f'{prefix}graph_{key}'] = stats[key]
    figures['lockstep_bench_duration_s'] = sim_s
    return figures


def timer_probe(seconds: float) -> dict[str, float]:
    """Measure the lateness of a bare 1 kHz steady timer spun by a LeanExecutor.

    For ``seconds`` of wall time (own Context, own ROS domain): ``probe_tick_lateness_ms_p50`` /
    ``_p99`` and ``probe_skipped_ratio`` (skipped timer slots / slots).
    """
    from cdpr_hw_bridge.loop_stats import LoopStats
    from cdpr_msgs_py.node_runtime import make_executor
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.context import Context
    from rclpy.node import Node

    keys = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')
    saved = {key: os.environ.get(key) for key in keys}
    isolate_ros_environment(os.environ)     # read by rclpy.init; restored below
    context = Context()
    try:
        rclpy.init(context=context)
        node = Node('bench_timer_probe', context=context, enable_rosout=False,
                    start_parameter_services=False)
        executor = make_executor(context=context)
        executor.add_node(node)
        stats = LoopStats(1_000_000)
        stats.timer_started(time.monotonic_ns())
        node.create_timer(1e-3, lambda: stats.tick(time.monotonic_ns(), None, None),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    summary = stats.summary()
    slots = summary['ticks'] + summary['skipped_ticks']
    return {'probe_tick_lateness_ms_p50': summary['tick_lateness_ms_p50'],
            'probe_tick_lateness_ms_p99': summary['tick_lateness_ms_p99'],
            'probe_skipped_ratio': summary['skipped_ticks'] / slots if slots else -1.0}


def nominal_scenario(duration_s: float, directory: Path) -> Path:
    """Write the nominal scenario with ``duration`` [s] ``duration_s`` into ``directory``.

    Return its path.
    """
    content = yaml.safe_load(Path(resolve_named('scenario', 'nominal')).read_text())
    content['duration'] = duration_s
    path = directory / 'bench_nominal.yaml'
    path.write_text(yaml.safe_dump(content))
    return path


def run_cell(scenario: Path, out: Path, sim_s: float, extra: tuple[str, ...]):
    """Run ``cdpr sim`` once; return (wall s, the bridge's loop figures)."""
    command = [sys.executable, '-m', 'cdpr_bringup.cli', 'sim', '--scenario', str(scenario),
               '--out', str(out), '--no-rrd', '--no-figures', *extra]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True,
                          timeout=60.0 + TIMEOUT_FACTOR * sim_s)
    wall_s = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f'cdpr sim {" ".join(extra)} exited {done.returncode}: '
                           f'{done.stderr[-2000:]}')
    stats_path = out / BRIDGE_STATS_FILE
    if not stats_path.is_file():
        raise RuntimeError(f'cdpr sim {" ".join(extra)}: the bridge wrote no {stats_path.name}')
    return wall_s, json.loads(stats_path.read_text())
