"""``cdpr bench --only collision``: the collision cores' figures and the physics suite.

`run()` returns `cdpr_collision.benchmarks.run()` (monitor + arbiter step cost, synthetic
identification accuracy) and the figures measured on the simulated cell
(`cdpr_hw_bridge.physics.CraftSimulator`, the controller core and the collision cores
chained by `cell_core.run_cell_inprocess`, no DDS): `identification_suite` (with
`identification_accuracy_composite` / `identification_accuracy_max_dtau`,
`detection_delay_ms_p50`) and `nominal_alarms` (`false_alarms_nominal`,
`sensor_faults_nominal`). These run in fork-server worker processes: call them from a
script's `if __name__ == '__main__':` block (``python -m cdpr_bringup.bench_collision``).
"""

from concurrent.futures import ProcessPoolExecutor
import functools
import multiprocessing
from pathlib import Path

from cdpr_bringup.cell_core import run_cell_inprocess
from cdpr_collision import benchmarks
from cdpr_collision.monitor_core import CollisionMonitor, MonitorParams, PAPER_IDENTIFICATION
from cdpr_collision.sensor_health import SensorHealthParams
from cdpr_control.controller_core import ControllerCore
from cdpr_control.robot import load_robot
from cdpr_control.trajectory import Trajectory
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_msgs_py.paths import config_file, resolve_named
from cdpr_msgs_py.scenario import Contact, Scenario
import numpy as np
import yaml

ROBOT_FILE = config_file('cdpr_bringup', 'craft.yaml')
TRAJECTORY_FILE = resolve_named('trajectory', 'craft_8phase')
# Monitors compared on every simulated contact; the first is the default.
SUITE_VARIANTS = {
    'default': {},
    'composite': {'identification_method': 'composite'},
    'paper': PAPER_IDENTIFICATION,
}
CONTACT_LEAD_S = (0.6, 1.2)      # contact start after the (re)start of the trajectory [s]
CONTACT_FOLLOW_S = 0.7           # simulated time after the contact start [s]
MINOR_DEPTH_M = (0.04, 0.07)
SEVERE_DEPTH_M = (0.10, 0.18)


def _pool(workers: int) -> ProcessPoolExecutor:
    """Start worker processes by a fork server.

    Forking a multi-threaded caller, e.g. one with rclpy loaded, may deadlock.
    """
    return ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context('forkserver'))


def trajectory_from(robot, t0: float, trajectory_file=TRAJECTORY_FILE):
    """Return the 8-phase trajectory restarted at rest at its pose of time `t0` [s].

    Runs from that pose to the end of its phase (at least 1 s, else from the next waypoint)
    and on through the next phase, so a short run sees the platform moving anywhere along the
    60 s trajectory (the simulator starts at rest).
    """
    full = Trajectory.load(trajectory_file, robot)
    phases = yaml.safe_load(Path(trajectory_file).read_text())['phases']
    durations = [float(phase['duration_s']) for phase in phases]
    waypoints = [np.r_[phase['position_m'], phase['rpy_rad']] for phase in phases]
    ends = np.cumsum(durations)
    k = min(int(np.searchsorted(ends, t0, side='right')), len(phases) - 1)
    sample = full.sample(t0)
    if ends[k] - t0 >= 1.0:
        points = [np.r_[sample.position, sample.rpy], waypoints[k]]
        times = [ends[k] - t0]
    else:
        points, times = [waypoints[k]], []
    nxt = (k + 1) % len(phases)
    points.append(waypoints[nxt])
    times.append(durations[nxt])
    return Trajectory(points, times)


def _contact_case(index: int, seed: int):
    """Seeded contact `index`: cables in turn, minor / severe in turn every 8 contacts."""
    rng = np.random.default_rng([seed, index])
    cable = index % 8 + 1
    severe = bool(index // 8 % 2)
    depth = rng.uniform(*(SEVERE_DEPTH_M if severe else MINOR_DEPTH_M))
    t0 = float(rng.uniform(0.0, 58.0))
    contact = Contact(cable=cable, start=float(rng.uniform(*CONTACT_LEAD_S)), duration=2.0,
                      depth=float(depth), force=None, position=float(rng.uniform(0.2, 0.8)),
                      direction=rng.normal(size=3), rise=float(rng.uniform(0.1, 0.4)))
    return t0, contact, severe


def _simulated_contact(index: int, seed: int) -> dict:
    """Simulate one seeded single-cable contact on the physics (management off).

    It is paired with the same run without contact.

    Returns the true cable, the contact start as trajectory time `t` and run time `start`
    [s], severe flag, the
    first `collision_detected` and `cable_identified` events per SUITE_VARIANTS monitor (None
    when none) and the detection delay [ms] of the default monitor after the true tension
    increment (true tension minus its collision-free value) crosses T_h (None: never).
    """
    robot = load_robot(ROBOT_FILE)
    hardware = load_hardware()
    t0, contact, severe = _contact_case(index, seed)
    run_seed = seed * 100_003 + index
    duration = contact.start + CONTACT_FOLLOW_S
    monitors = {name: CollisionMonitor(robot, MonitorParams(**fields))
                for name, fields in SUITE_VARIANTS.items()}
    found = {name: {} for name in monitors}

    def record(k, measurement, output, command):
        for name, monitor in monitors.items():
            for event in monitor.step(measurement.t, measurement.tension_measured,
                                      output.tau_d, output.unit_d).events:
                found[name].setdefault(event['event'], event)

    tensions = []
    for contacts, callback in (((contact,), record), ((), None)):
        scenario = Scenario(duration=duration, seed=run_seed, trajectory='craft_8phase',
                            collisions=contacts, management='off')
        controller = ControllerCore(robot, trajectory_from(robot, t0))
        out = run_cell_inprocess(scenario, robot, hardware, record=callback, seed=run_seed,
                                 controller=controller)
        tensions.append(out['tension_true'][:, contact.cable - 1])
    increment = tensions[0] - tensions[1]
    crossing = np.flatnonzero(increment > MonitorParams().detection_threshold_n)
    detected = found['default'].get('collision_detected')
    delay = (None if detected is None or not len(crossing)
             else (detected['t'] - out['t'][crossing[0]]) * 1e3)
    return {'cable': contact.cable, 't': t0 + contact.start, 'start': contact.start,
            'severe': severe,
            'detected': {n: f.get('collision_detected') for n, f in found.items()},
            'identified': {n: f.get('cable_identified') for n, f in found.items()},
            'delay_ms': delay}


@functools.lru_cache(maxsize=4)
def identification_suite(contacts: int = 200, seed: int = 0, workers: int = 2) -> dict:
    """Seeded single-cable contacts on the physics simulator, every SUITE_VARIANTS monitor.

    Contacts: cables in turn, minor (depth 0.04-0.07 m) and severe (0.10-0.18 m) in turn,
    along the whole 60 s trajectory (`trajectory_from`), positions 0.2-0.8, random push
    directions (the simulator keeps their part perpendicular to the cable), rise 0.1-0.4 s.
    Returns per variant the share identified right (`accuracy_<variant>`, undetected counts
    as wrong), the default's share among the detected ones (`accuracy_default_detected`: the
    contacts that never lift a residual above T_h are beyond any rule), the max-dtau
    heuristic at the detection tick (`accuracy_max_dtau`), the number never detected, the
    detection delay p50 / max [ms] after the true tension increment crosses T_h, and
    detections before the contact started (`early_detections`).
    """
    with _pool(workers) as pool:
        runs = list(pool.map(_simulated_contact, range(contacts), [seed] * contacts))
    figures = {'contacts': contacts}
    for name in SUITE_VARIANTS:
        hits = [r['identified'][name] is not None and r['identified'][name]['cable'] == r['cable']
                for r in runs]
        figures[f'accuracy_{name}'] = float(np.mean(hits))
        for severe, label in ((False, 'minor'), (True, 'severe')):
            subset = [h for h, r in zip(hits, runs) if r['severe'] == severe]
            figures[f'accuracy_{name}_{label}'] = float(np.mean(subset)) if subset else 0.0
    detected = [r['identified']['default'] is not None for r in runs]
    figures['accuracy_default_detected'] = float(
        np.mean([r['identified']['default']['cable'] == r['cable']
                 for r, seen in zip(runs, detected) if seen])) if any(detected) else 0.0
    paper = [r['identified']['paper'] for r in runs]
    figures['accuracy_max_dtau'] = float(np.mean(
        [e is not None and e['cable_max_dtau'] == r['cable'] for e, r in zip(paper, runs)]))
    figures['missed'] = sum(r['detected']['default'] is None for r in runs)
    figures['early_detections'] = sum(r['detected']['default'] is not None
                                      and r['detected']['default']['t'] <= r['start']
                                      for r in runs)
    delays = [r['delay_ms'] for r in runs if r['delay_ms'] is not None]
    figures['detection_delay_ms_p50'] = float(np.median(delays)) if delays else float('nan')
    figures['detection_delay_ms_max'] = float(np.max(delays)) if delays else float('nan')
    return figures


def identification_accuracy_composite(contacts: int = 200, seed: int = 0) -> float:
    """Share of seeded physics contacts the default identification method gets right."""
    return identification_suite(contacts, seed)['accuracy_default']


def identification_accuracy_max_dtau(contacts: int = 200, seed: int = 0) -> float:
    """Max-delta_tau heuristic accuracy at the detection tick on the physics."""
    return identification_suite(contacts, seed)['accuracy_max_dtau']


def detection_delay_ms_p50(contacts: int = 200, seed: int = 0) -> float:
    """Median delay [ms] from the true tension increment crossing T_h to detection."""
    return identification_suite(contacts, seed)['detection_delay_ms_p50']


def _nominal_alarms(seed: int, duration_s: float) -> tuple[int, int]:
    """(collision detections, sensor faults) of one contact-free run."""
    robot = load_robot(ROBOT_FILE)
    hardware = load_hardware()
    scenario = Scenario(duration=duration_s, seed=seed, trajectory='craft_8phase',
                        management='off')
    monitor = CollisionMonitor(robot, None, SensorHealthParams(
        sensor_noise_std_n=hardware.dynamometer_noise_std_n))
    out = run_cell_inprocess(scenario, robot, hardware, monitor=monitor, seed=seed)
    events = [e['event'] for o in out['monitor'] for e in o.events]
    return events.count('collision_detected'), events.count('sensor_fault')


def nominal_alarms(runs: int = 10, duration_s: float = 60.0, seed: int = 0,
                   workers: int = 2) -> dict:
    """Count collision detections and sensor faults of the cell's monitor over contact-free runs.

    Collision detections (`false_alarms_nominal`) and sensor faults (`sensor_faults_nominal`) over
    `runs` seeded contact-free runs of the trajectory.
    """
    with _pool(workers) as pool:
        counts = list(pool.map(_nominal_alarms, range(seed, seed + runs), [duration_s] * runs))
    return {'false_alarms_nominal': sum(c[0] for c in counts),
            'sensor_faults_nominal': sum(c[1] for c in counts)}


def false_alarms_nominal(runs: int = 10, duration_s: float = 60.0, seed: int = 0,
                         workers: int = 2) -> int:
    """Count detections of the default monitor over contact-free runs.

    Over `runs` seeded contact-free runs of the trajectory.
    """
    return nominal_alarms(runs, duration_s, seed, workers)['false_alarms_nominal']


def run() -> dict:
    """Return every figure of ``cdpr bench --only collision``.

    `cdpr_collision.benchmarks.run()` (step cost, the synthetic identification check) and the
    physics suite (200 contacts, 10 nominal 60 s runs; about 11 minutes on 2 cores).
    ``identification_accuracy_composite`` is the monitor's default identification (the wrench fit);
    ``identification_accuracy_paper_rule`` the paper's rule.
    """
    figures = benchmarks.run()
    suite = identification_suite(200)
    figures.update({
        'identification_contacts': suite['contacts'],
        'identification_accuracy_composite': suite['accuracy_default'],
        'identification_accuracy_detected': suite['accuracy_default_detected'],
        'identification_accuracy_paper_rule': suite['accuracy_paper'],
        'identification_accuracy_max_dtau': suite['accuracy_max_dtau'],
        'identification_missed': suite['missed'],
        'detection_delay_ms_p50': suite['detection_delay_ms_p50'],
        **nominal_alarms(),
    })
    return figures


if __name__ == '__main__':
    for name, value in run().items():
        print(f'{name}: {value:.4g}')
