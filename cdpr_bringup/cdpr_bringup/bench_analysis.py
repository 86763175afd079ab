"""Offline-analysis benchmark on a synthetic 1 kHz bag, and the synthetic bag itself.

``synthesize_bag`` writes ``cables/measured``, ``cables/held``, ``cables/desired`` and
``platform/desired_pose`` for a platform swaying around the initial pose, with tau_d = 30 N
on every cable and, optionally, hand pushes on cables: each collided cable's tension rises
by ``force`` [N] (rise/fall ramps) along its real, pushed-aside direction (0.3 rad off u_cd),
and the other cables take up the opposite force (least norm): the signature of eq. (16)
(g(c) = 0) with |f_eq| = force; and, optionally, a reading the bridge holds (:class:`Hold`).
``run()`` times ``analyze.analyze_bag`` on a 60 s bag and returns the figures (the
``cdpr bench --only analysis`` group).
"""

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
import tempfile
import time

from cdpr_bringup import analyze, bag_io
from cdpr_collision.batch import run_offline
from cdpr_collision.monitor_core import CollisionMonitor
from cdpr_control.kinematics import cable_geometry, quaternion_from_rotation, rotation_rpy
from cdpr_control.robot import load_robot
from cdpr_msgs_py import held_readings, names
import numpy as np

TAU_D_N = 30.0
#: where synthesize_bag records the held readings: 'topic' (cables/held, as the cell records
#: them) or 'diagnostics' (only the bridge's tension_sensors status, as in bags recorded
#: before cables/held)
HELD_RECORDS = ('topic', 'diagnostics')


@dataclass(frozen=True)
class Push:
    """A synthetic hand push: cable 1..8, start and duration [s], peak force [N], ramp [s]."""

    cable: int = 8
    start_s: float = 2.0
    duration_s: float = 3.0
    force_n: float = 12.0
    rise_s: float = 0.2

    def profile(self, t: np.ndarray) -> np.ndarray:
        """Force [N] at times t [s] (trapezoid)."""
        up = np.clip((t - self.start_s) / self.rise_s, 0.0, 1.0)
        down = np.clip((self.start_s + self.duration_s - t) / self.rise_s, 0.0, 1.0)
        return self.force_n * np.minimum(up, down)


@dataclass(frozen=True)
class Hold:
    """A synthetic held reading.

    The dynamometer of cable 1..8 hands NaN over [start_s, start_s + duration_s) [s], so the bridge
    repeats its last finite reading, flagged held.
    """

    cable: int = 7
    start_s: float = 1.0
    duration_s: float = 0.5

    def mask(self, t: np.ndarray) -> np.ndarray:
        """(N, 8) bool: the readings held at times t (N,) [s]."""
        held = np.zeros((len(t), names.N_CABLES), dtype=bool)
        held[:, names.cable_index(self.cable)] = (t >= self.start_s) & (
            t < self.start_s + self.duration_s)
        return held


def _deflected(unit: np.ndarray, angle_rad: float = 0.3) -> np.ndarray:
    """Direction of a cable pushed aside by ``angle_rad`` (in the horizontal-ish plane)."""
    side = np.cross(unit, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    return np.cos(angle_rad) * unit + np.sin(angle_rad) * side


def _pushes(push: Push | Sequence[Push] | None) -> tuple[Push, ...]:
    if push is None:
        return ()
    return (push,) if isinstance(push, Push) else tuple(push)


def synthetic_ticks(robot, duration_s: float, push: Push | Sequence[Push] | None,
                    noise_n: float = 0.2, seed: int = 1):
    """Return t (N,) [s], tau_m, tau_d (N, 8) [N], p_d (N, 3) [m], R_d (N, 3, 3).

    ``push``: none, one or several pushes (overlapping ones add up); ``noise_n`` [N] is the
    standard deviation of the tension sensor noise.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s * 1000))) * 1e-3
    sway = np.stack([0.05 * np.sin(0.5 * t), 0.04 * np.sin(0.3 * t), 0.02 * np.sin(0.2 * t)], 1)
    p_d = robot.initial_position + sway
    rotation = rotation_rpy(robot.initial_rpy)
    tau_d = np.full((len(t), names.N_CABLES), TAU_D_N)
    tau_m = tau_d + rng.normal(0.0, noise_n, tau_d.shape)
    for one in _pushes(push):
        c = names.cable_index(one.cable)
        force = one.profile(t)
        for k in np.flatnonzero(force):
            unit = cable_geometry(robot, p_d[k], rotation).unit
            pushed = _deflected(unit[:, c])
            others = np.delete(np.arange(names.N_CABLES), c)
            share = np.linalg.pinv(unit[:, others]) @ (-pushed * force[k])
            tau_m[k, c] += force[k]
            tau_m[k, others] += share
    return t, tau_m, tau_d, p_d, np.broadcast_to(rotation, (len(t), 3, 3))


def synthesize_bag(path, duration_s: float = 8.0, push: Push | Sequence[Push] | None = Push(),
                   robot=None, storage: str = 'mcap', namespace: str = names.DEFAULT_NAMESPACE,
                   noise_n: float = 0.2, extras: bool = False, hold: Hold | None = None,
                   held_record: str = 'topic'):
    """Write a synthetic bag at ``path``; returns the ticks written (see synthetic_ticks).

    ``extras`` adds ``management/command`` (a Strategy-1-like 5 s ramp of the pushed cable's
    tau_max to tau_min and of its feedback factor to 0, from the push start) and
    ``sim/contact`` (the hand force), for the figures and the viewer (first push only).
    ``hold``: a reading held (repeated in ``cables/measured``), recorded as ``held_record``
    says (:data:`HELD_RECORDS`).
    """
    if held_record not in HELD_RECORDS:
        raise ValueError(f'held_record: expected one of {HELD_RECORDS}, got {held_record!r}')
    robot = robot or load_robot(analyze.default_robot_file())
    t, tau_m, tau_d, p_d, rotation = synthetic_ticks(robot, duration_s, push, noise_n)
    held = np.zeros(tau_m.shape, dtype=bool) if hold is None else hold.mask(t)
    for k, c in zip(*np.nonzero(held)):
        tau_m[k, c] = tau_m[k - 1, c] if k else 0.0     # the last finite reading (0 N first)
    ticks = t, tau_m, tau_d, p_d, rotation
    store = bag_io.typestore()
    types = store.types
    header = types['std_msgs/msg/Header']
    stamp_type = types['builtin_interfaces/msg/Time']
    joint_state, pose_type = types[names.JOINT_STATE], types[names.POSE_STAMPED]
    quat = quaternion_from_rotation(rotation[0])
    orientation = types['geometry_msgs/msg/Quaternion'](x=quat[0], y=quat[1], z=quat[2],
                                                        w=quat[3])
    topics = {key: names.full_name(key, namespace) for key in analyze.INPUT_TOPICS}
    held_topic = names.full_name(names.CABLES_HELD, namespace)
    flags = held_readings.to_flags(held)
    zeros = np.zeros(names.N_CABLES)
    with bag_io.BagWriter(path, storage=storage, custom_data={'source': 'synthetic'}) as bag:
        for key, msgtype in ((names.CABLES_MEASURED, names.JOINT_STATE),
                             (names.CABLES_DESIRED, names.JOINT_STATE),
                             (names.DESIRED_POSE, names.POSE_STAMPED)):
            bag.add_topic(topics[key], msgtype, bag_io.make_qos(depth=50))
        if held_record == 'topic':
            bag.add_topic(held_topic, names.JOINT_STATE, bag_io.make_qos(depth=50))
        else:
            status = _TensionStatus(bag, store, held, namespace)
        if extras:
            extra = _Extras(bag, store, robot, t, next(iter(_pushes(push)), None), namespace)
        for k, stamp_ns in enumerate(np.round(t * 1e9).astype(np.int64)):
            head = header(stamp=stamp_type(sec=int(stamp_ns // 1_000_000_000),
                                           nanosec=int(stamp_ns % 1_000_000_000)),
                          frame_id='world')
            for key, effort in ((names.CABLES_MEASURED, tau_m[k]),
                                (names.CABLES_DESIRED, tau_d[k])):
                msg = joint_state(header=head, name=list(names.CABLE_NAMES), position=zeros,
                                  velocity=zeros, effort=effort)
                bag.write(topics[key], stamp_ns, bag_io.serialize(msg, names.JOINT_STATE, store))
            if held_record == 'topic':
                msg = joint_state(header=head, name=list(names.CABLE_NAMES), position=zeros[:0],
                                  velocity=zeros[:0], effort=flags[k])
                bag.write(held_topic, stamp_ns, bag_io.serialize(msg, names.JOINT_STATE, store))
            else:
                status.write(k, stamp_ns, head)
            point = types['geometry_msgs/msg/Point'](x=p_d[k, 0], y=p_d[k, 1], z=p_d[k, 2])
            msg = pose_type(header=head, pose=types['geometry_msgs/msg/Pose'](
                position=point, orientation=orientation))
            bag.write(topics[names.DESIRED_POSE], stamp_ns,
                      bag_io.serialize(msg, names.POSE_STAMPED, store))
            if extras:
                extra.write(k, stamp_ns, head)
    return ticks


class _TensionStatus:
    """The bridge's ``tension_sensors`` /diagnostics status of ``synthesize_bag``'s held readings.

    For a bag recorded before cables/held: on every change and every second.
    """

    def __init__(self, bag, store, held: np.ndarray, namespace: str) -> None:
        self.bag, self.store, self.types = bag, store, store.types
        self.held = held
        self.name = names.status_name(namespace, names.TENSION_SENSORS_STATUS)
        self.change_ns = 0
        self.nonfinite = 0
        bag.add_topic(names.DIAGNOSTICS, names.DIAGNOSTIC_ARRAY, bag_io.make_qos(depth=10))

    def write(self, k: int, stamp_ns: int, head) -> None:
        held = self.held[k]
        self.nonfinite += int(held.sum())
        changed = k > 0 and not np.array_equal(held, self.held[k - 1])
        if changed:
            self.change_ns = stamp_ns
        if not changed and stamp_ns % 1_000_000_000:
            return
        types = self.types
        cables = ' '.join(str(names.cable_number(c)) for c in np.flatnonzero(held))
        values = [types['diagnostic_msgs/msg/KeyValue'](key=key, value=value) for key, value in (
            ('stamp_ns', str(self.change_ns)), ('held_cables', cables),
            ('nonfinite_readings', str(self.nonfinite)))]
        status = types['diagnostic_msgs/msg/DiagnosticStatus'](
            level=1 if cables else 0, name=self.name, message='', hardware_id='cdpr',
            values=values)
        msg = types[names.DIAGNOSTIC_ARRAY](header=head, status=[status])
        self.bag.write(names.DIAGNOSTICS, stamp_ns,
                       bag_io.serialize(msg, names.DIAGNOSTIC_ARRAY, self.store))


class _Extras:
    """Synthetic management command and hand force topics of ``synthesize_bag``."""

    def __init__(self, bag, store, robot, t, push: Push | None, namespace: str) -> None:
        self.bag, self.store, self.types = bag, store, store.types
        self.command_topic = names.full_name(names.MANAGEMENT_COMMAND, namespace)
        self.contact_topic = names.full_name(names.SIM_CONTACT, namespace)
        bag.add_topic(self.command_topic, names.JOINT_STATE, bag_io.make_qos(depth=50))
        bag.add_topic(self.contact_topic, names.WRENCH_STAMPED, bag_io.make_qos(depth=50))
        n = len(t)
        self.tau_max = np.tile(robot.tension_max, (n, 1))
        self.factor = np.ones((n, names.N_CABLES))
        self.force = np.zeros(n)
        if push is not None:
            c = names.cable_index(push.cable)
            ramp = np.clip((t - push.start_s) / 5.0, 0.0, 1.0)
            low = robot.tension_min[c]
            self.tau_max[:, c] = robot.tension_max[c] + (low - robot.tension_max[c]) * ramp
            self.factor[:, c] = 1.0 - ramp
            self.force = push.profile(t)

    def write(self, k: int, stamp_ns: int, head) -> None:
        types = self.types
        msg = types[names.JOINT_STATE](header=head, name=list(names.CABLE_NAMES),
                                       position=np.zeros(names.N_CABLES),
                                       velocity=self.factor[k], effort=self.tau_max[k])
        self.bag.write(self.command_topic, stamp_ns,
                       bag_io.serialize(msg, names.JOINT_STATE, self.store))
        vector = types['geometry_msgs/msg/Vector3']
        wrench = types['geometry_msgs/msg/Wrench'](force=vector(x=0.0, y=self.force[k], z=0.0),
                                                   torque=vector(x=0.0, y=0.0, z=0.0))
        msg = types[names.WRENCH_STAMPED](header=head, wrench=wrench)
        self.bag.write(self.contact_topic, stamp_ns,
                       bag_io.serialize(msg, names.WRENCH_STAMPED, self.store))


def _timed(function, *args):
    """Return (result, wall [s], CPU [s]) of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = function(*args)
    return result, time.perf_counter() - wall, time.process_time() - cpu


def run(duration_s: float = 60.0, repeats: int = 3) -> dict:
    """Time the offline analysis of a synthetic ``duration_s`` bag; returns the figures.

    ``offline_analysis_s`` is the best wall time of ``repeats`` full ``analyze_bag`` calls
    (open, read, decode, pair, batched IGM, offline monitor) and ``offline_analysis_cpu_s``
    the CPU time of that call (less sensitive to a loaded machine); ``cdpr analyze`` also
    writes its outputs (``write_outputs_s``, in ``analyze_command_realtime_factor``). The
    stage figures come from one more pass: ``bag_read_s`` the indexed read of the input topics
    and ``cables/held`` (``analyze.read_inputs``, bag opening excluded),
    ``igm_batch_per_tick_us`` the batched IGM, ``monitor_offline_s`` / ``monitor_stepped_ticks``
    ``run_offline`` as ``analyze`` runs it (residuals included); the per-tick figures are the
    cost of the former tick-by-tick loop, whose events ``same_events_as_per_tick`` compares.
    """
    robot = load_robot(analyze.default_robot_file())
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bench'
        synthesize_bag(bag, duration_s, Push(cable=8, start_s=min(10.0, duration_s / 4)), robot)
        best = min((_timed(analyze.analyze_bag, bag, robot) for _ in range(repeats)),
                   key=lambda timing: timing[1])
        analysis, total, total_cpu = best
        reader = bag_io.open_bag(bag)
        topics = [names.full_name(t) for t in (*analyze.INPUT_TOPICS, analyze.HELD_TOPIC)]
        _, read_s, _ = _timed(analyze.read_inputs, reader, topics)
        _, write_s, _ = _timed(analyze.write_outputs, analysis, str(bag), Path(tmp) / 'out')
    ticks = analysis.ticks
    n = len(ticks.t)
    unit, geometry_s, _ = _timed(analyze.unit_vectors, robot, ticks)
    offline, monitor_s, _ = _timed(lambda: run_offline(
        CollisionMonitor(robot), ticks.t, ticks.tau_m, ticks.tau_d, unit, carry_on=False))
    sample = range(0, n, max(1, n // 2000))
    _, per_tick_igm_s, _ = _timed(lambda: [cable_geometry(robot, ticks.p_d[k],
                                                          ticks.rotation_d[k]) for k in sample])
    monitor = CollisionMonitor(robot)
    outputs, per_tick_monitor_s, _ = _timed(lambda: [
        monitor.step(float(ticks.t[k]), ticks.tau_m[k], ticks.tau_d[k], unit[k])
        for k in range(n)])
    return {
        'bag_duration_s': duration_s,
        'ticks': n,
        'offline_analysis_s': round(total, 3),
        'offline_analysis_cpu_s': round(total_cpu, 3),
        'offline_analysis_realtime_factor': round(duration_s / total, 1),
        'offline_analysis_realtime_factor_cpu': round(duration_s / max(total_cpu, 1e-9), 1),
        'write_outputs_s': round(write_s, 3),
        'analyze_command_realtime_factor': round(duration_s / (total + write_s), 1),
        'bag_read_s': round(read_s, 3),
        'igm_batch_per_tick_us': round(geometry_s / n * 1e6, 3),
        'monitor_offline_s': round(monitor_s, 3),
        'monitor_stepped_ticks': int(len(offline.stepped)),
        'igm_per_tick_us': round(per_tick_igm_s / len(sample) * 1e6, 2),
        'monitor_step_per_tick_us': round(per_tick_monitor_s / n * 1e6, 2),
        'same_events_as_per_tick': offline.events == [e for out in outputs for e in out.events],
        'collisions_found': [row['cable'] for row in analysis.collisions],
    }


if __name__ == '__main__':
    print(run())
