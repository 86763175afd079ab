"""Detection and identification against lost sensor messages, on cores + physics.

Each seeded contact of `bench_collision._contact_case` runs once on the physics simulator
(management off) and its ticks (t, tau_m, tau_d, unit_d) are kept. For every loss rate p the
ticks are fed to a fresh default `CollisionMonitor`, except the lost ones: `cables/measured`
and `cables/desired` are each lost with probability p (seeded, independently), and a tick
missing either is never paired, so the monitor skips it — what the node does with a sample
lost on a best-effort stream. A contact counts as detected when `collision_detected` comes
after the contact start, as identified when the first `cable_identified` names its cable.
``cdpr bench --only loss`` (or ``python -m cdpr_bringup.bench_loss``) prints the table.
"""

from cdpr_bringup.bench_collision import (
    _contact_case, _pool, CONTACT_FOLLOW_S, ROBOT_FILE, trajectory_from
)
from cdpr_bringup.cell_core import run_cell_inprocess
from cdpr_collision.monitor_core import CollisionMonitor
from cdpr_control.controller_core import ControllerCore
from cdpr_control.robot import load_robot
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_msgs_py.scenario import Scenario
import numpy as np

LOSS_RATES = (0.0, 0.01, 0.05, 0.10, 0.20, 0.50)


def recorded_contact(index: int, seed: int = 0) -> dict:
    """Return the ticks of seeded contact ``index`` on the physics.

    Cable, start [s], t (N,), tau_m, tau_d (N, 8) [N], unit_d (N, 3, 8).
    """
    robot = load_robot(ROBOT_FILE)
    t0, contact, _ = _contact_case(index, seed)
    run_seed = seed * 100_003 + index
    ticks = []

    def record(k, measurement, output, command):
        ticks.append((measurement.t, measurement.tension_measured.copy(), output.tau_d.copy(),
                      output.unit_d.copy()))

    scenario = Scenario(duration=contact.start + CONTACT_FOLLOW_S, seed=run_seed,
                        trajectory='craft_8phase', collisions=(contact,), management='off')
    run_cell_inprocess(scenario, robot, load_hardware(), record=record, seed=run_seed,
                       controller=ControllerCore(robot, trajectory_from(robot, t0)))
    t, tau_m, tau_d, unit_d = (np.array(column) for column in zip(*ticks))
    return {'cable': contact.cable, 'start': contact.start, 't': t, 'tau_m': tau_m,
            'tau_d': tau_d, 'unit_d': unit_d}


def outcome(run: dict, loss: float, seed: int = 0, robot=None) -> tuple[bool, bool]:
    """Return (detected, identified right) for ``run`` with lost messages.

    Measured/desired lost at rate ``loss``.
    """
    rng = np.random.default_rng([seed, int(round(loss * 1e6)), run['cable']])
    n = len(run['t'])
    kept = (rng.random(n) >= loss) & (rng.random(n) >= loss)
    monitor = CollisionMonitor(robot or load_robot(ROBOT_FILE))
    detected = identified = None
    for k in np.flatnonzero(kept):
        for event in monitor.step(run['t'][k], run['tau_m'][k], run['tau_d'][k],
                                  run['unit_d'][k]).events:
            if event['event'] == 'collision_detected' and detected is None:
                detected = event
            elif event['event'] == 'cable_identified' and identified is None:
                identified = event
    hit = detected is not None and detected['t'] > run['start']
    return hit, hit and identified is not None and identified['cable'] == run['cable']


def study(contacts: int = 24, rates=LOSS_RATES, seed: int = 0, workers: int = 2) -> dict:
    """Return detection and identification rates per loss rate.

    Over ``contacts`` seeded contacts.
    """
    with _pool(workers) as pool:
        runs = list(pool.map(recorded_contact, range(contacts), [seed] * contacts))
    robot = load_robot(ROBOT_FILE)
    figures = {'loss_contacts': contacts}
    for rate in rates:
        results = [outcome(run, rate, seed, robot) for run in runs]
        label = f'{rate * 100:g}pct'
        figures[f'loss_{label}_detection_rate'] = float(np.mean([d for d, _ in results]))
        figures[f'loss_{label}_identification_rate'] = float(np.mean([i for _, i in results]))
    return figures


def run() -> dict:
    """Run the ``loss`` group of ``cdpr bench``."""
    return study()


def print_table(figures: dict, rates=LOSS_RATES) -> None:
    """Print the study as a table: loss rate, detection rate, identification rate."""
    print(f"{'lost measured/desired':>22} | detected | identified  ({figures['loss_contacts']} "
          'contacts)')
    for rate in rates:
        label = f'{rate * 100:g}pct'
        print(f'{rate * 100:21g}% | {figures[f"loss_{label}_detection_rate"]:8.3f} | '
              f'{figures[f"loss_{label}_identification_rate"]:10.3f}')


if __name__ == '__main__':
    print_table(study())
