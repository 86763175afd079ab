"""``cdpr bench --only safety``: the whole safety chain on randomised contacts.

Every case is run three times on the simulated cell (`cell_core.run_cell_inprocess`: the
physics and the controller, with the collision cores chained in the same process, lockstep,
no DDS), with the same seed: with the collision chain and `management: auto`, with
`management: off` (no chain: nothing commands the winches but the controller), and without
any contact (its tensions are tau_ref(t), the reference every excess is measured from). The
eight cases of a group (one per cable) start at the same point of the trajectory with the same
seed, so they share their contact-free run. Ground truth comes from the simulator: the true
tensions and each hand's true force on its cable. A hand is *on* while that force is at
least `HAND_ON_N`; it *lets go* at the last tick it is on.

Cases (`safety_case`, seeded per index): cables in turn; the three hand models in turn
(`depth`: a rigid obstacle, `force`: a constant push, `compliant`: a posture spring-damper in
series with the body's stiffness); position 0.1-0.9 along the cable, a random push direction;
rise 0.05-4 s (log-uniform), duration 1-8 s, release 0.05-0.5 s; the run starts anywhere
along the 60 s trajectory (`bench_collision.trajectory_from`), the contact 0.6-1.2 s later,
with the platform moving. Depth-driven and compliant hands are sized for an unmanaged excess
tension drawn log-uniform over 8-60 N (static stiffness model, `push_for_excess`; the run
measures the real one); force-driven hands push with 3-25 N. One case in ten adds a second
contact on another cable that starts during the first; one in ten a dynamometer fault on
another cable during the contact.

Each contact is scored (`score_case`): detected, named (cable and diagonal pair: the last
`cable_identified` or `cable_renamed`), relieved
(from `collision_detected` until the collided cable is within `RELIEF_BAND_N` above tau_ref
for `RELIEF_HOLD_S`: depth-driven and compliant hands with at least `RELIEF_MIN_EXCESS_N` of
unmanaged excess; a force-driven hand follows the cable, so its push sets the tension), its
managements, its end (after the hand let go, lag from then), recovered; per case the false
alarms, false sensor faults, pay-outs of cables no hand touched, slack ticks of untouched
cables and platform deviation, managed minus off. A contact whose unmanaged excess never
reaches T_h owes no detection: it is counted apart (`contacts_below_threshold`).
"""

import argparse
from dataclasses import dataclass
import functools
import math

from cdpr_bringup.bench_collision import _pool, ROBOT_FILE, trajectory_from
from cdpr_bringup.cell_core import run_cell_inprocess
from cdpr_collision.arbiter_core import Arbiter, ArbiterParams
from cdpr_collision.feasibility import held_stiffness
from cdpr_collision.monitor_core import CollisionMonitor, MonitorParams
from cdpr_collision.sensor_health import SensorHealthParams
from cdpr_control.controller_core import ControllerCore
from cdpr_control.dynamics import InverseDynamics
from cdpr_control.kinematics import cable_geometry
from cdpr_control.robot import load_robot
from cdpr_control.tension import TensionDistributor
from cdpr_hw_bridge.contact import contact_geometry, distance, hand_force_magnitude, push_normal
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_msgs_py.scenario import Contact, Scenario, SENSOR_FAULT_KINDS, SensorFault
import numpy as np

HANDS = ('depth', 'force', 'compliant')
HAND_ON_N = 0.5                  # [N] a hand is on while its true force is at least this
RELIEF_BAND_N = 1.0              # [N] relieved: tension at most this above tau_ref ...
RELIEF_HOLD_S = 0.2              # [s] ... for this long
RELIEF_MIN_EXCESS_N = 10.0       # [N] relief and impulse are scored from this unmanaged excess
SLACK_MARGIN_N = 0.5             # [N] slack: a true tension below tau_min minus this
PAYOUT_EPS_RAD = 1e-4            # [rad] a delta_q below -this is a pay-out (5 um of cable)
EXCESS_N = (8.0, 60.0)           # unmanaged excess of depth-driven and compliant hands
FORCE_N = (3.0, 25.0)            # push of force-driven hands
RISE_S = (0.05, 4.0)
DURATION_S = (1.0, 8.0)
RELEASE_S = (0.05, 0.5)
LEAD_S = (0.6, 1.2)              # contact start after the (re)start of the trajectory
POSITION = (0.1, 0.9)
POSTURE_STIFFNESS_N_PER_M = (200.0, 2000.0)
POSTURE_DAMPING_N_S_PER_M = (10.0, 50.0)
BODY_STIFFNESS_N_PER_M = (10e3, 150e3)    # ISO/TS 15066 body regions, 10-150 N/mm
OVERLAP_SHARE = 0.1
FAULT_SHARE = 0.1
DEPTH_LIMIT_FRACTION = 0.4       # of the free cable length (the simulator stops at 0.45)
END_WAIT_S = 2.5                 # [s] the managed run goes on this long after the last
# contact, and the recovery time
OFF_TAIL_S = 1.0                 # [s] the unmanaged run goes on this long after the contacts
NOMINAL_RUNS, NOMINAL_DURATION_S = 10, 60.0
DT = 1e-3


def partner(cable: int) -> int:
    """Return the diagonal partner, 1..8, of a cable 1..8: 1-5, 2-6, 3-7, 4-8."""
    return (cable + 3) % 8 + 1


@dataclass(frozen=True)
class SafetyCase:
    """One randomised case: the trajectory restarted at `t0` [s] and what happens in it."""

    index: int
    t0: float
    contacts: tuple
    sensor_faults: tuple
    target_excess_n: tuple      # per contact: the drawn unmanaged excess [N] (None: force)


def _log_uniform(rng, low, high) -> float:
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


@functools.lru_cache(maxsize=1)
def _models():
    return load_robot(ROBOT_FILE), load_hardware()


def push_for_excess(robot, position, rotation, cable: int, fraction: float, direction,
                    excess_n: float) -> float:
    """Return the depth [m] at which a rigid push raises a cable's tension by `excess_n` [N].

    The push is on `cable` (1..8) at `fraction` of its length; static model: the cable's axial
    stiffness ES / l in series with the platform held by every cable
    (`feasibility.held_stiffness`).
    """
    geometry = cable_geometry(robot, position, rotation)
    c = cable - 1
    effective = held_stiffness(robot.es, geometry.lengths, geometry.wrench, c)
    anchor, leave = geometry.anchors_world[c], geometry.leave_points[c]
    normal = push_normal(anchor, leave, direction)
    low, high = 0.0, DEPTH_LIMIT_FRACTION * distance(anchor, leave)
    for _ in range(40):
        depth = 0.5 * (low + high)
        extra = contact_geometry(anchor, leave, fraction, normal, depth).extra_length
        low, high = (depth, high) if effective * extra < excess_n else (low, depth)
    return 0.5 * (low + high)


def _tension_at(robot, position, rotation, cable: int) -> float:
    """Desired tension [N] of `cable` (1..8) held at rest at the pose."""
    wrench = cable_geometry(robot, position, rotation).wrench
    w_ext = InverseDynamics(robot).required_wrench(rotation, np.zeros(6), np.zeros(6))
    return float(TensionDistributor(robot).distribute(wrench, w_ext).tensions[cable - 1])


def _draw_contact(rng, robot, trajectory, cable: int, hand: str, start: float):
    """Draw one contact on `cable` of `hand` model starting at `start` [s] of the run.

    Also its drawn unmanaged excess [N] (None for a force-driven hand).
    """
    position = float(rng.uniform(*POSITION))
    direction = rng.normal(size=3)
    rise = _log_uniform(rng, *RISE_S)
    release = float(rng.uniform(*RELEASE_S))
    duration = float(rng.uniform(min(max(DURATION_S[0], rise + release + 0.3), DURATION_S[1]),
                                 DURATION_S[1]))
    rise = min(rise, duration - release)
    fields = {'cable': cable, 'start': start, 'duration': duration, 'position': position,
              'direction': direction, 'rise': rise, 'release': release, 'hand': hand}
    if hand == 'force':
        fields.update(force=float(rng.uniform(*FORCE_N)), depth=None)
        return Contact(**fields), None
    excess = _log_uniform(rng, *EXCESS_N)
    sample = trajectory.sample(start)
    depth = push_for_excess(robot, sample.position, sample.rotation, cable, position,
                            direction, excess)
    if hand == 'compliant':
        stiffness = _log_uniform(rng, *POSTURE_STIFFNESS_N_PER_M)
        body = _log_uniform(rng, *BODY_STIFFNESS_N_PER_M)
        geometry = cable_geometry(robot, sample.position, sample.rotation)
        free = distance(geometry.anchors_world[cable - 1], geometry.leave_points[cable - 1])
        tension = _tension_at(robot, sample.position, sample.rotation, cable) + excess
        force = hand_force_magnitude(free, position, depth, tension)
        fields.update(stiffness=stiffness, body_stiffness=body,
                      damping=float(rng.uniform(*POSTURE_DAMPING_N_S_PER_M)))
        depth += force * (1.0 / stiffness + 1.0 / body)     # the posture behind the cable
    fields.update(depth=depth, force=None)
    return Contact(**fields), excess


def group_start(group: int, seed: int) -> float:
    """Trajectory time [s] where the runs of case group `group` start."""
    return float(np.random.default_rng([seed, group, 1]).uniform(0.0, 56.0))


def safety_case(index: int, seed: int) -> SafetyCase:
    """Case `index` of the suite drawn from `seed` (see the module docstring)."""
    robot, _ = _models()
    rng = np.random.default_rng([seed, index])
    cable = index % 8 + 1
    hand = HANDS[index // 8 % 3]
    t0 = group_start(index // 8, seed)
    trajectory = trajectory_from(robot, t0)
    first, excess = _draw_contact(rng, robot, trajectory, cable, hand,
                                  float(rng.uniform(*LEAD_S)))
    contacts, excesses, faults = [first], [excess], []
    kind = rng.uniform()
    others = [c for c in range(1, 9) if c != cable]
    if kind < OVERLAP_SHARE:
        start = first.start + float(rng.uniform(0.3, max(0.31, 0.8 * first.duration)))
        second, excess = _draw_contact(rng, robot, trajectory, int(rng.choice(others)),
                                       HANDS[int(rng.integers(3))], start)
        contacts.append(second)
        excesses.append(excess)
    elif kind < OVERLAP_SHARE + FAULT_SHARE:
        fault_kind = str(rng.choice(SENSOR_FAULT_KINDS))
        extra = {'magnitude': float(rng.uniform(15.0, 40.0))} if fault_kind == 'spike' else {}
        faults.append(SensorFault(
            cable=int(rng.choice(others)), kind=fault_kind,
            start=max(0.5, first.start + float(rng.uniform(-0.5, 0.8 * first.duration))),
            duration=float(rng.uniform(0.3, 2.0)), **extra))
    return SafetyCase(index, t0, tuple(contacts), tuple(faults), tuple(excesses))


def _chain(robot, mode: str, hardware):
    monitor = CollisionMonitor(robot, MonitorParams(), SensorHealthParams(
        sensor_noise_std_n=hardware.dynamometer_noise_std_n))
    return monitor, Arbiter(robot, ArbiterParams(mode=mode))


def _run(case: SafetyCase, seed: int, duration: float, contacts: tuple, mode: str | None):
    """One run of the case with `contacts`: the chain in `mode`, or no chain (None)."""
    robot, hardware = _models()
    scenario = Scenario(duration=duration, seed=seed, trajectory='craft_8phase',
                        collisions=contacts, management=mode or 'off',
                        sensor_faults=case.sensor_faults if contacts else ())
    controller = ControllerCore(robot, trajectory_from(robot, case.t0))
    monitor = arbiter = None
    if mode is not None:
        monitor, arbiter = _chain(robot, mode, hardware)
    out = run_cell_inprocess(scenario, robot, hardware, monitor=monitor, arbiter=arbiter,
                             controller=controller)
    out.pop('monitor', None)
    return out


def run_group(group: int, seed: int, cases: int) -> list[dict]:
    """Run the cases of `group` and score their contacts (`score_case`).

    The cases: indices 8 group .. below `cases`.
    """
    indices = range(8 * group, min(8 * group + 8, cases))
    run_seed = seed * 100_003 + group
    runs = []
    for index in indices:
        case = safety_case(index, seed)
        last_end = max(contact.end for contact in case.contacts)
        managed = _run(case, run_seed, last_end + END_WAIT_S + ArbiterParams().recovery_time_s,
                       case.contacts, 'auto')
        off = _run(case, run_seed, last_end + OFF_TAIL_S, case.contacts, None)
        runs.append((case, managed, off))
    free = _run(runs[0][0], run_seed, max(len(r[1]['t']) for r in runs) * DT, (), None)
    return [score for case, managed, off in runs
            for score in score_case(case, managed, off, free)]


def _letgo(hand_force: np.ndarray, t: np.ndarray) -> tuple:
    """(first on, let go) [s] of one hand's force (n,) [N]; (None, None) when never on."""
    on = np.flatnonzero(hand_force >= HAND_ON_N)
    if not len(on):
        return None, None
    return float(t[on[0]]), float(t[on[-1]] + DT)


def relief_time(excess: np.ndarray, t: np.ndarray, t_from: float, t_until: float):
    """Return the first time [s] from `t_from` at which `excess` (n,) [N] stays relieved.

    Relieved: within RELIEF_BAND_N for RELIEF_HOLD_S, before `t_until`; None when never.
    """
    hold = int(round(RELIEF_HOLD_S / DT))
    inside = excess <= RELIEF_BAND_N
    start = int(np.searchsorted(t, t_from))
    stop = int(np.searchsorted(t, t_until))
    run = 0
    for k in range(start, min(stop + hold - 1, len(t))):
        run = run + 1 if inside[k] else 0
        if run >= hold:     # a hold that began while the hand was on
            return float(t[k - hold + 1])
    return None


def _attributed(events: list, contacts: list, kind: str) -> tuple[list, list]:
    """Split events of `kind` into (per contact lists, unattributed).

    An event belongs to the contact whose hand is on (or let go less than a second before), the one
    whose diagonal pair holds the event's cable when several are.
    """
    per_contact = [[] for _ in contacts]
    unattributed = []
    for event in events:
        if event['event'] != kind:
            continue
        t = event['t']
        near = [i for i, c in enumerate(contacts)
                if c['on'] is not None and c['start'] - 0.05 <= t <= c['letgo'] + 1.0]
        cable = event.get('cable')
        if len(near) > 1 and cable:
            paired = [i for i in near if cable in (contacts[i]['cable'],
                                                   partner(contacts[i]['cable']))]
            near = paired or near
        if near:
            per_contact[near[0]].append(event)
        else:
            unattributed.append(event)
    return per_contact, unattributed


def score_case(case: SafetyCase, managed: dict, off: dict, free: dict) -> list[dict]:
    """Per-contact scores of one case from its managed, off and contact-free runs."""
    robot, _ = _models()
    tau_min = float(np.min(robot.tension_min))
    t, t_off = managed['t'], off['t']
    reference = free['tension_true'][:len(t)]
    n_off = len(t_off)
    events = managed['events']
    contacts = []
    for contact, target in zip(case.contacts, case.target_excess_n):
        c = contact.cable - 1
        on, letgo = _letgo(managed['hand_force'][:, c], t)
        window = (t >= contact.start) & (t < contact.end)
        window_off = window[:n_off]
        excess_off = off['tension_true'][:, c] - reference[:n_off, c]
        contacts.append({
            'index': case.index, 'cable': contact.cable, 'hand': contact.hand,
            'start': contact.start, 'end': contact.end, 'on': on, 'letgo': letgo,
            'target_excess_n': target, 'overlapping': len(case.contacts) > 1,
            'beside_fault': bool(case.sensor_faults),
            'excess_off_n': float(excess_off[window_off].max()) if window_off.any() else 0.0,
        })
    detections, false_alarms = _attributed(events, contacts, 'collision_detected')
    identified, _ = _attributed(events, contacts, 'cable_identified')
    renamed, _ = _attributed(events, contacts, 'cable_renamed')
    managements, _ = _attributed(events, contacts, 'management_started')
    touched = {contact.cable for contact in case.contacts}
    faulty = {fault.cable for fault in case.sensor_faults}
    false_faults = [e for e in events if e['event'] == 'sensor_fault' and e['cable'] not in faulty]
    wrong_payouts = [x + 1 for x in range(8) if x + 1 not in touched
                     and managed['delta_q'][:, x].min() < -PAYOUT_EPS_RAD]
    untouched = [x for x in range(8) if x + 1 not in touched]
    slack_managed = int((managed['tension_true'][:, untouched]
                         < tau_min - SLACK_MARGIN_N).any(axis=1).sum())
    slack_off = int((off['tension_true'][:, untouched]
                     < tau_min - SLACK_MARGIN_N).any(axis=1).sum())
    case_fields = {
        'false_alarms': len(false_alarms),
        'false_sensor_faults': len(false_faults), 'wrong_cable_payouts': len(wrong_payouts),
        'slack_ticks_added': slack_managed - slack_off,
    }
    for i, (contact, score) in enumerate(zip(case.contacts, contacts)):
        c = contact.cable - 1
        span = (t >= contact.start) & (t < contact.end + OFF_TAIL_S)
        span_off = span[:n_off]
        score['deviation_added_mm'] = 1e3 * float(
            managed['position_error'][span].max() - off['position_error'][span_off].max())
        hand_on = managed['hand_force'][:, c] >= HAND_ON_N
        score['collided_slack_s'] = DT * float(
            (hand_on & (managed['tension_true'][:, c] < tau_min - SLACK_MARGIN_N)).sum())
        score['owed'] = score['on'] is not None and score['excess_off_n'] > \
            MonitorParams().detection_threshold_n
        score['detected'] = bool(detections[i])
        score['t_detected'] = detections[i][0]['t'] if detections[i] else None
        names = [e['cable'] for e in sorted(identified[i] + renamed[i], key=lambda e: e['t'])]
        score['named'] = names[-1] if names else None
        score['cable_right'] = score['named'] == contact.cable
        score['pair_right'] = score['named'] in (contact.cable, partner(contact.cable))
        score['managements'] = len(managements[i])
        ends = [e for e in events if e['event'] == 'collision_ended'
                and score['t_detected'] is not None and e['t'] > score['t_detected']
                and e['cable'] in (contact.cable, partner(contact.cable), score['named'])]
        end = ends[0]['t'] if ends else None
        score['t_end'] = end
        # an end before the hand let go for good (it was on then, or is on again later)
        score['premature_end'] = bool(end is not None and end < score['letgo'])
        score['end_lag_s'] = None if end is None or score['letgo'] is None \
            else end - score['letgo']
        score['recovered'] = any(e['event'] == 'recovered' and end is not None
                                 and e['t'] > end for e in events)
        scored = contact.hand != 'force' and score['excess_off_n'] >= RELIEF_MIN_EXCESS_N
        score['relief_scored'] = scored and score['owed']
        excess = managed['tension_true'][:, c] - reference[:, c]
        score['relief_s'] = None
        if score['relief_scored'] and score['t_detected'] is not None:
            relieved = relief_time(excess, t, score['t_detected'], score['letgo'])
            score['relief_s'] = None if relieved is None else relieved - score['t_detected']
        window = (t >= contact.start) & (t < contact.end)
        impulse_off = float(np.maximum(off['tension_true'][window[:n_off], c]
                                       - reference[:n_off][window[:n_off], c], 0.0).sum())
        impulse = float(np.maximum(excess[window], 0.0).sum())
        score['impulse_ratio'] = impulse / impulse_off if impulse_off > 0.0 else None
        score.update(case_fields)
        score['chain_success'] = bool(
            score['detected'] and score['cable_right'] and score['managements'] == 1
            and end is not None and not score['premature_end'] and score['recovered']
            and (not score['relief_scored'] or score['relief_s'] is not None)
            and not case_fields['false_alarms'] and not case_fields['false_sensor_faults']
            and not case_fields['wrong_cable_payouts'])
    return contacts


def _nominal_chain(seed: int) -> int:
    """Count detections of the chain (management auto) over one contact-free 60 s run."""
    robot, hardware = _models()
    scenario = Scenario(duration=NOMINAL_DURATION_S, seed=seed, trajectory='craft_8phase')
    monitor, arbiter = _chain(robot, 'auto', hardware)
    out = run_cell_inprocess(scenario, robot, hardware, monitor=monitor, arbiter=arbiter,
                             seed=seed)
    return sum(e['event'] == 'collision_detected' for e in out['events'])


def _percentile(values, q) -> float:
    """Return the q-th percentile, the sample at or above it (a None counts as never: inf)."""
    values = [math.inf if v is None else v for v in values]
    return float(np.percentile(values, q, method='higher')) if values else float('nan')


def summarise(scores: list[dict], nominal_alarms: int) -> dict:
    """Return the suite's figures from contact scores.

    The JSON keys of ``cdpr bench --only safety``.
    """
    owed = [s for s in scores if s['owed']]
    relief = [s for s in owed if s['relief_scored']]
    by_case = {s['index']: s for s in scores}.values()
    ends = [s for s in owed if s['end_lag_s'] is not None]
    figures = {
        'safety_contacts': len(scores),
        'contacts_below_threshold': len(scores) - len(owed),
        'chain_success_ratio': float(np.mean([s['chain_success'] for s in owed])),
        'relief_contacts': len(relief),
        'unrelieved_contacts': sum(s['relief_s'] is None for s in relief),
        'relief_s_p50': _percentile([s['relief_s'] for s in relief], 50),
        'relief_s_p90': _percentile([s['relief_s'] for s in relief], 90),
        'excess_impulse_ratio_p50': _percentile(
            [s['impulse_ratio'] for s in relief if s['impulse_ratio'] is not None], 50),
        'collided_slack_s_p90': _percentile([s['collided_slack_s'] for s in owed], 90),
        'platform_deviation_added_mm_p90': _percentile(
            [s['deviation_added_mm'] for s in owed], 90),
        'slack_ticks_added_max': max(s['slack_ticks_added'] for s in by_case),
        'false_sensor_faults': sum(s['false_sensor_faults'] for s in by_case),
        'false_alarms': sum(s['false_alarms'] for s in by_case) + nominal_alarms,
        'false_alarms_nominal_runs': nominal_alarms,
        'premature_ends': sum(s['premature_end'] for s in owed),
        'missing_ends': sum(s['t_end'] is None for s in owed),
        'end_lag_s_p90': _percentile([s['end_lag_s'] for s in ends], 90),
        'managements_per_contact_max': max(s['managements'] for s in owed),
        'pair_identification_accuracy': float(np.mean([s['pair_right'] for s in owed])),
        'cable_identification_accuracy': float(np.mean([s['cable_right'] for s in owed])),
        'wrong_cable_payouts': sum(s['wrong_cable_payouts'] for s in by_case),
    }
    for hand in HANDS:
        subset = [s['chain_success'] for s in owed if s['hand'] == hand]
        figures[f'chain_success_ratio_{hand}'] = float(np.mean(subset)) if subset else math.nan
    return figures


def suite(cases: int = 400, seed: int = 0, workers: int = 2, nominal_runs: int = NOMINAL_RUNS):
    """Return (figures, per-contact scores) of the safety suite.

    Over `cases` seeded cases and `nominal_runs` contact-free runs of the chain.
    """
    groups = range(math.ceil(cases / 8))
    with _pool(workers) as pool:
        scores = [s for group in pool.map(run_group, groups, [seed] * len(groups),
                                          [cases] * len(groups)) for s in group]
        alarms = sum(pool.map(_nominal_chain, range(seed, seed + nominal_runs)))
    return summarise(scores, alarms), scores


def run() -> dict:
    """Every figure of ``cdpr bench --only safety`` (400 cases of seed 0)."""
    return suite()[0]


def main(argv=None) -> int:
    """``python -m cdpr_bringup.bench_safety [--cases N] [--seed S] [--scores FILE]``."""
    import json
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', type=int, default=400)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--nominal-runs', type=int, default=NOMINAL_RUNS)
    parser.add_argument('--scores', help='write every contact score to this JSON file')
    args = parser.parse_args(argv)
    figures, scores = suite(args.cases, args.seed, nominal_runs=args.nominal_runs)
    for name, value in figures.items():
        print(f'{name}: {value:.4g}' if isinstance(value, float) else f'{name}: {value}')
    if args.scores:
        with open(args.scores, 'w', encoding='utf-8') as stream:
            json.dump(scores, stream, indent=1)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
