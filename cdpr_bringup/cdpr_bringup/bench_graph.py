"""``cdpr bench --only graph``: whole-graph lockstep throughput of the simulated cell over DDS.

Runs the cell as a user would (``cdpr sim --scenario <nominal, cut to duration_s> --out <tmp>
--no-rrd --no-figures``: six processes in lockstep over Fast DDS) and times the subprocess.
The figure is sim seconds per wall second, start-up (imports, discovery, activation) and
shutdown included; the scenario is the nominal one (collision-free, seed 7), by default its
full 60 s (about 3 min of wall time on the loaded 2-core machine), cut to ``duration_s`` if
asked.
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.scenario import load_scenario

DEFAULT_DURATION_S = 60.0
TIMEOUT_FACTOR = 30.0       # wall s allowed per sim s before the run counts as hung


def run(duration_s: float = DEFAULT_DURATION_S) -> dict:
    """Return ``lockstep_realtime_factor`` (sim s / wall s) and the run's duration and wall time.

    Raises RuntimeError (with the runner's last output) when the run fails.
    """
    nominal = resolve_named('scenario', 'nominal')
    content = yaml.safe_load(Path(nominal).read_text())
    content['duration'] = min(float(duration_s), float(content['duration']))
    with tempfile.TemporaryDirectory(prefix='cdpr_bench_graph_') as tmp:
        scenario = Path(tmp) / 'bench_nominal.yaml'
        scenario.write_text(yaml.safe_dump(content))
        sim_s = load_scenario(scenario).duration
        command = [sys.executable, '-m', 'cdpr_bringup.cli', 'sim', '--scenario', str(scenario),
                   '--out', str(Path(tmp) / 'run'), '--no-rrd', '--no-figures']
        start = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True,
                              timeout=60.0 + TIMEOUT_FACTOR * sim_s)
        wall_s = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f'cdpr sim exited {done.returncode}: {done.stderr[-2000:]}')
    return {
        'lockstep_realtime_factor': sim_s / wall_s,
        'lockstep_bench_duration_s': sim_s,
        'lockstep_wall_s': wall_s,
        'lockstep_wall_ms_per_tick': wall_s / (sim_s * 1000.0) * 1000.0,
    }
