"""Offline analysis of a bag (docs/INTERFACES.md §9.3): rerun the collision monitor on its ticks.

``cdpr analyze BAG --robot FILE --out DIR`` reads ``cables/measured`` (tau_m [N]),
``cables/desired`` (tau_d [N]), ``platform/desired_pose`` (p_d [m], R_d, world) and
``cables/held`` (the bridge's held readings, ``cdpr_msgs_py.held_readings``), pairs them by
``header.stamp`` (a bag recorded before ``cables/held``: the held readings from the bridge's
``tension_sensors`` status in ``/diagnostics``; neither: none held), computes the desired
cable unit vectors U_d (all ticks at once), runs
``cdpr_collision.monitor_core.CollisionMonitor`` through ``cdpr_collision.batch.run_offline``
(the events of stepping it on every tick, stepping it only where it can change state) and
writes ``events.jsonl``, ``summary.json``, ``summary.txt`` and ``residuals.npz`` into DIR
(each atomically). Event times ``t`` [s] are the tick stamps (sim time since the run started).
An intact uncompressed MCAP bag is read through its message index, only the input topics.

Exit codes: 0 done, 1 unreadable / empty bag or missing topics, 2 usage, 3 the bag is damaged
(the analysis of what could be read is still written).
"""

from dataclasses import dataclass, field, replace
import io
import mmap
import os
from pathlib import Path
import sys

from cdpr_bringup import bag_io
from cdpr_collision.batch import run_offline
from cdpr_collision.monitor_core import CollisionMonitor
from cdpr_control.kinematics import cable_unit_vectors_batch
from cdpr_control.robot import load_robot
from cdpr_msgs_py import events, held_readings, names
from cdpr_msgs_py.paths import config_file
import numpy as np

EXIT_OK, EXIT_ERROR, EXIT_DAMAGED = 0, 1, 3
INPUT_TOPICS = (names.CABLES_MEASURED, names.CABLES_DESIRED, names.DESIRED_POSE)
#: paired with the inputs when the bag has it
HELD_TOPIC = names.CABLES_HELD
PHASE_CODES = {'idle': 0, 'detected': 1, 'managing': 2, 'ended': 3, 'recovering': 4}


def default_robot_file() -> Path:
    """Return the package's nominal robot YAML (``config/craft.yaml``)."""
    return config_file('cdpr_bringup', 'craft.yaml')


class AnalysisError(Exception):
    """The bag cannot be analysed (missing topic, no common tick); message says why."""


@dataclass
class Ticks:
    """Inputs paired by stamp.

    t (N,) [s], tau_m, tau_d (N, 8) [N], p_d (N, 3) [m], R_d (N, 3, 3), held (N, 8) bool (the
    readings of tau_m the bridge held; None: none).
    """

    t: np.ndarray
    tau_m: np.ndarray
    tau_d: np.ndarray
    p_d: np.ndarray
    rotation_d: np.ndarray
    held: np.ndarray | None = None


@dataclass
class Analysis:
    """Monitor output over all ticks: dtau, g (N, 8) [N], f_eq (N, 3) [N], phase codes (N,)."""

    ticks: Ticks
    dtau: np.ndarray
    g: np.ndarray
    f_eq: np.ndarray
    phase: np.ndarray
    events: list
    collisions: list = field(default_factory=list)
    damage: str = ''


def rotations_from_quaternions(quat: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of (N, 4) quaternions (x, y, z, w), normalised here.

    A zero or non-finite quaternion gives a NaN matrix: `finite_mask` drops that tick.
    """
    norm = np.linalg.norm(quat, axis=1)
    bad = ~(norm > 0.0)        # zero or NaN (an inf norm divides to NaN below)
    if bad.any():
        norm = np.where(bad, np.nan, norm)
    x, y, z, w = np.ascontiguousarray((quat / norm[:, None]).T)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, xw, yw, zw = x * y, x * z, y * z, x * w, y * w, z * w
    rotation = np.empty((len(quat), 3, 3))
    rotation[:, 0, 0] = 1 - 2 * (yy + zz)
    rotation[:, 0, 1] = 2 * (xy - zw)
    rotation[:, 0, 2] = 2 * (xz + yw)
    rotation[:, 1, 0] = 2 * (xy + zw)
    rotation[:, 1, 1] = 1 - 2 * (xx + zz)
    rotation[:, 1, 2] = 2 * (yz - xw)
    rotation[:, 2, 0] = 2 * (xz - yw)
    rotation[:, 2, 1] = 2 * (yz + xw)
    rotation[:, 2, 2] = 1 - 2 * (xx + yy)
    return rotation


def _first_of_each(stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Return the sorted distinct stamps and the index of the first message of each.

    None: every message, in order: the usual increasing stamps with no repeat.
    """
    if (stamps[1:] > stamps[:-1]).all():
        return stamps, None
    unique, index = np.unique(stamps, return_index=True)
    return unique, index


def pair_ticks(measured: bag_io.JointArrays, desired: bag_io.JointArrays,
               pose: bag_io.PoseArrays, held: bag_io.JointArrays | None = None) -> Ticks:
    """Keep the stamps present on every stream (first message of a repeated stamp).

    The streams: the three inputs and, when given, the held readings (effort flags of cables/held).
    """
    streams = (measured, desired, pose) + (() if held is None else (held,))
    firsts = [_first_of_each(a.stamps_ns) for a in streams]
    first_stamps = firsts[0][0]
    if all(np.array_equal(first_stamps, stamps) for stamps, _ in firsts[1:]):
        common = first_stamps
        pick = [index for _, index in firsts]
    else:
        common = first_stamps
        for stamps, _ in firsts[1:]:
            common = np.intersect1d(common, stamps, assume_unique=True)
        pick = [np.searchsorted(stamps, common) if index is None
                else index[np.searchsorted(stamps, common)] for stamps, index in firsts]
    if common.size == 0:
        raise AnalysisError('no tick stamp is common to cables/measured, cables/desired, '
                            'platform/desired_pose' + ('' if held is None else
                                                       ' and cables/held'))

    def take(values, index):
        return values if index is None else values[index]

    tau_m = take(measured.effort, pick[0])
    tau_d = take(desired.effort, pick[1])
    for label, value in (('cables/measured.effort', tau_m), ('cables/desired.effort', tau_d)):
        if value.shape[1] != names.N_CABLES:
            raise AnalysisError(f'{label}: expected {names.N_CABLES} tensions, '
                                f'got {value.shape[1]}')
    p_d = take(pose.position, pick[2])
    mask = None
    if held is not None:
        try:
            mask = held_readings.from_flags(take(held.effort, pick[3]), 'cables/held.effort')
        except held_readings.HeldFlagError as error:
            raise AnalysisError(str(error)) from None
    return Ticks(common * 1e-9, tau_m, tau_d, p_d,
                 rotations_from_quaternions(take(pose.quaternion, pick[2])), mask)


def held_from_diagnostics(reader: bag_io.BagReader, t: np.ndarray,
                          namespace: str = names.DEFAULT_NAMESPACE, warn=None
                          ) -> np.ndarray | None:
    """Return (N, 8) bool held readings at the ticks t (N,) [s] from the bag's /diagnostics.

    They come from the bridge's ``tension_sensors`` statuses in the bag's /diagnostics (each from
    the tick of its ``stamp_ns`` on), or None when the bag has none.

    Only for bags recorded before ``cables/held``, whose held readings travelled there; the
    cell reads the mask from ``cables/held`` alone. A malformed status is skipped (warned).
    """
    if names.DIAGNOSTICS not in reader.info.topics:
        return None
    status_name = names.status_name(namespace, names.TENSION_SENSORS_STATUS)
    changes: dict[int, list[int]] = {}      # stamp_ns -> held cable indices from there on
    try:
        for _, _, _, msg in reader.messages([names.DIAGNOSTICS]):
            for status in msg.status:
                if status.name != status_name:
                    continue
                values = {kv.key: kv.value for kv in status.values}
                try:
                    changes[int(values['stamp_ns'])] = [
                        names.cable_index(int(cable)) for cable in values['held_cables'].split()]
                except (KeyError, ValueError) as error:
                    if warn:
                        warn(f'{reader.path}: {status_name} status skipped: {error!r}')
    except bag_io.BagCorruptError:
        pass            # what lies before the damage is used; the inputs' read reports it
    if not changes:
        return None
    stamps = np.array(sorted(changes), dtype=np.int64)
    rows = np.zeros((len(stamps), names.N_CABLES), dtype=bool)
    for row, stamp in enumerate(stamps.tolist()):
        rows[row, changes[stamp]] = True
    # stamp_ns * 1e-9 as the ticks' t: equal stamps give equal times
    change = np.searchsorted(stamps * 1e-9, t, side='right') - 1
    return rows[np.maximum(change, 0)] & (change >= 0)[:, None]


def unit_vectors(robot, ticks: Ticks) -> np.ndarray:
    """(N, 3, 8) desired cable unit vectors (world), the IGM vectorised over the ticks."""
    return cable_unit_vectors_batch(robot, ticks.p_d, ticks.rotation_d)


def finite_mask(ticks: Ticks) -> np.ndarray:
    """Ticks whose inputs are all finite (NaN / inf ticks are dropped, never passed on)."""
    fields = (ticks.tau_m, ticks.tau_d, ticks.p_d, ticks.rotation_d)
    if all(np.isfinite(values).all() for values in fields):     # the usual case
        return np.ones(len(ticks.t), dtype=bool)
    return (np.isfinite(ticks.tau_m).all(1) & np.isfinite(ticks.tau_d).all(1)
            & np.isfinite(ticks.p_d).all(1) & np.isfinite(ticks.rotation_d).all((1, 2)))


def run_monitor(robot, ticks: Ticks, progress=None) -> Analysis:
    """Run the monitor over every tick; ``progress(done, total)`` is called now and then."""
    unit = unit_vectors(robot, ticks)
    result = run_offline(CollisionMonitor(robot), ticks.t, ticks.tau_m, ticks.tau_d, unit,
                         progress, carry_on=False, held=ticks.held)
    codes = np.array([PHASE_CODES.get(s.phase, -1) for s in result.states], dtype=np.int8)
    # a tick the driver skipped has the state of the last stepped tick before it
    phase = codes[np.searchsorted(result.stepped, np.arange(len(ticks.t)), side='right') - 1]
    return Analysis(ticks, result.dtau, result.g, result.f_eq, phase, result.events,
                    collisions(result.events))


def collisions(event_list: list) -> list[dict]:
    """One row per identified collision, from the monitor's events."""
    rows: list[dict] = []
    detected = None
    for event in event_list:
        kind = event['event']
        if kind == 'collision_detected':
            detected = event
        elif kind == 'cable_identified':
            rows.append({
                'cable': event['cable'], 'cable_max_dtau': event.get('cable_max_dtau'),
                'confidence': event.get('confidence', ''), 'severity': 'unknown',
                'f_eq_n': None, 'dtau_max_n': detected.get('dtau_max') if detected else None,
                't_detected': detected['t'] if detected else event['t'],
                't_identified': event['t'], 't_classified': None, 't_ended': None})
            detected = None
        elif kind == 'cable_renamed':
            row = next((r for r in reversed(rows) if r['cable'] == event['renamed_from']), None)
            if row is not None:
                row['renamed_from'], row['cable'] = row['cable'], event['cable']
        elif kind in ('classified', 'collision_ended'):    # reclassified: a field of classified
            row = next((r for r in reversed(rows) if r['cable'] == event.get('cable')), None)
            if row is None:
                continue
            if kind == 'collision_ended':
                row['t_ended'] = event['t']
            else:
                row['severity'] = event['severity']
                row['f_eq_n'] = event.get('f_eq')
                row['t_classified'] = row['t_classified'] or event['t']
    return rows


_MCAP_MAGIC = b'\x89MCAP0\r\n'
_MCAP_MESSAGE_HEADER = 9 + 22      # opcode, length, channel, sequence, log and publish times


class _NotIndexed(Exception):
    """The MCAP file is not one the indexed fast path reads (the generic reader is used)."""


def _mcap_file(reader: bag_io.BagReader) -> Path | None:
    """Return the bag's only MCAP storage file when the bag is intact, else None.

    Intact: metadata present.
    """
    path = reader.path
    if reader.info.storage != 'mcap' or reader.info.notes:
        return None
    if path.is_file():
        return path
    files = list(path.glob('*.mcap'))
    return files[0] if len(files) == 1 else None


def _indexed_mcap_spans(path: Path, topics: list[str]
                        ) -> tuple[mmap.mmap, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Return the mapped MCAP file and, per topic, where its CDR messages lie.

    Starts and stops (N,) [byte], in bag order, from an intact, uncompressed MCAP file.

    Uses each chunk's message index (MCAP spec: chunk 0x06, message index 0x07, channel 0x04,
    message 0x05) instead of visiting every record; raises :class:`_NotIndexed` on anything
    else (compressed chunks, missing index, truncation), which the generic reader handles.
    """
    with open(path, 'rb') as file:      # mapped: only the pages of the records read are loaded
        data = mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ)
    end = len(data) - len(_MCAP_MAGIC)
    if data[:8] != _MCAP_MAGIC or data[end:] != _MCAP_MAGIC:
        raise _NotIndexed('no MCAP magic at both ends')
    channels: dict[int, str] = {}
    chunks: list[tuple[int, list[tuple[int, np.ndarray]]]] = []   # records start, indexes
    pos = 8
    while pos < end:
        opcode, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], 'little')
        body = pos + 9
        if body + length > end:
            raise _NotIndexed(f'record at byte {pos} runs past the end')
        if opcode == 0x04:
            size = int.from_bytes(data[body + 4:body + 8], 'little')
            topic = data[body + 8:body + 8 + size].decode()
            size_encoding = int.from_bytes(data[body + 8 + size:body + 12 + size], 'little')
            if data[body + 12 + size:body + 12 + size + size_encoding] != b'cdr':
                raise _NotIndexed(f'channel {topic!r} is not CDR')
            channels[int.from_bytes(data[body:body + 2], 'little')] = topic
        elif opcode == 0x06:
            size = int.from_bytes(data[body + 28:body + 32], 'little')
            if size:
                raise _NotIndexed('compressed chunk')
            chunks.append((body + 32 + 8, []))
        elif opcode == 0x07 and chunks:
            count = int.from_bytes(data[body + 2:body + 6], 'little') // 16
            entries = np.frombuffer(data, '<u8', 2 * count, body + 6).reshape(count, 2)
            chunks[-1][1].append((int.from_bytes(data[body:body + 2], 'little'), entries))
        elif opcode == 0x02:
            break
        pos = body + length
    wanted = {cid: topic for cid, topic in channels.items() if topic in topics}
    if set(wanted.values()) != set(topics) or any(not index for _, index in chunks):
        raise _NotIndexed('a topic has no channel or a chunk no message index')
    spans: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for topic in topics:
        ids = [cid for cid, name in wanted.items() if name == topic]
        entries = [(start + e[:, 1].astype(np.int64), e[:, 0]) for start, index in chunks
                   for cid, e in index if cid in ids]
        offsets = np.concatenate([o for o, _ in entries]) if entries else np.zeros(0, np.int64)
        log_times = np.concatenate([t for _, t in entries]) if entries else np.zeros(0, '<u8')
        offsets = offsets[np.argsort(log_times, kind='stable')]
        if offsets.size and offsets.max() + _MCAP_MESSAGE_HEADER > end:
            raise _NotIndexed(f'{topic}: message index points past the messages')
        records = _rows(data, offsets, 9)           # opcode, record length
        if (records[:, 0] != 0x05).any():
            raise _NotIndexed(f'{topic}: message index points at other records')
        lengths = records[:, 1:].view('<u8')[:, 0]
        starts = offsets + _MCAP_MESSAGE_HEADER
        stops = offsets + 9 + lengths.astype(np.int64)
        if stops.size and (stops.max() > end or (stops < starts).any()):
            raise _NotIndexed(f'{topic}: a message runs past its record')
        spans[topic] = starts, stops
    return data, spans


def _indexed_mcap_raw(path: Path, topics: list[str]) -> dict[str, list[bytes]]:
    """Return raw CDR messages of ``topics`` (lists of bytes) from an intact MCAP file.

    The file uncompressed; in bag order (see :func:`_indexed_mcap_spans`).
    """
    data, spans = _indexed_mcap_spans(path, topics)
    return {topic: [data[a:b] for a, b in zip(starts.tolist(), stops.tolist())]
            for topic, (starts, stops) in spans.items()}


def _indexed_mcap_blocks(path: Path, topics: list[str]) -> dict[str, bag_io.RawMessages]:
    """Return messages as :func:`_indexed_mcap_raw` does, equally long ones as one array.

    A topic whose N messages are all L bytes long (the usual case) comes as one (N, L) uint8 array,
    copied without a bytes object per message.
    """
    data, spans = _indexed_mcap_spans(path, topics)
    out: dict[str, bag_io.RawMessages] = {}
    for topic, (starts, stops) in spans.items():
        sizes = stops - starts
        if sizes.size and (sizes == sizes[0]).all():
            out[topic] = _rows(data, starts, int(sizes[0]))
        else:
            out[topic] = [data[a:b] for a, b in zip(starts.tolist(), stops.tolist())]
    return out


def _rows(data, starts: np.ndarray, size: int) -> np.ndarray:
    """Return an (N, size) uint8 copy of the ``size`` bytes at each of ``starts`` (N,) in ``data``.

    ``data`` is any buffer; a row out of it raises ValueError.

    Copied run by run where the rows lie equally spaced (a chunk of a bag written tick by
    tick: one strided view per chunk), else row by row (a recorder that writes the topics in
    the order they arrive).
    """
    view = memoryview(data).cast('B')
    if not len(starts):
        return np.empty((0, size), np.uint8)
    if starts.min() < 0 or starts.max() + size > len(view):
        raise ValueError(f'rows of {size} bytes: a row lies outside the {len(view)} bytes')
    gaps = np.diff(starts)
    runs = np.flatnonzero(gaps[1:] != gaps[:-1]) + 1
    if len(runs) > len(starts) // 8:
        return np.frombuffer(b''.join([view[a:a + size] for a in starts.tolist()]),
                             np.uint8).reshape(len(starts), size)
    out = np.empty((len(starts), size), np.uint8)
    bounds = np.concatenate(([0], runs, [len(starts)])).tolist()
    for first, stop in zip(bounds[:-1], bounds[1:]):
        stride = int(gaps[first]) if stop - first > 1 else size
        out[first:stop] = np.ndarray((stop - first, size), np.uint8, buffer=data,
                                     offset=int(starts[first]), strides=(stride, 1))
    return out


def read_inputs_raw(reader: bag_io.BagReader, topics: list[str]
                    ) -> tuple[dict[str, list[bytes]], bag_io.BagCorruptError | None]:
    """Raw messages of ``topics`` and the damage, if any (as ``bag_io.read_topics_raw``).

    An intact uncompressed MCAP bag is read through its message index (about 10x faster
    than record by record); anything else goes through ``bag_io.read_topics_raw``.
    """
    return _read_inputs(reader, topics, _indexed_mcap_raw)


def read_inputs(reader: bag_io.BagReader, topics: list[str]
                ) -> tuple[dict[str, bag_io.RawMessages], bag_io.BagCorruptError | None]:
    """Read the inputs as :func:`read_inputs_raw` does, equally long messages as one array.

    From an intact uncompressed MCAP bag each topic's equally long messages come as one (N, L)
    uint8 array (``bag_io.RawMessages``), what ``bag_io.joint_arrays`` / ``pose_arrays`` decode
    fastest.
    """
    return _read_inputs(reader, topics, _indexed_mcap_blocks)


def _read_inputs(reader, topics, indexed_read):
    path = _mcap_file(reader)
    if path is not None:
        try:
            raws = indexed_read(path, topics)
        except (_NotIndexed, ValueError, OSError):
            raws = None
        # the file holds every message the bag's index counts on these topics
        if raws is not None and all(len(raws[t]) == reader.info.counts.get(t) for t in topics):
            return raws, None
    return bag_io.read_topics_raw(reader, topics)


def analyze_bag(bag: str | os.PathLike, robot, namespace: str = names.DEFAULT_NAMESPACE,
                progress=None, warn=None) -> Analysis:
    """Read the input topics of ``bag`` (and its held readings) and run the monitor over them.

    A damaged bag is analysed up to the damage; ``Analysis.damage`` then says what happened.
    Raises ``bag_io.BagError`` (unreadable / empty) or :class:`AnalysisError`.
    """
    reader = bag_io.open_bag(bag, warn=warn)
    topics = [names.full_name(t, namespace) for t in INPUT_TOPICS]
    held_topic = names.full_name(HELD_TOPIC, namespace)
    recorded = [held_topic] if held_topic in reader.info.topics else []
    raws, damage = read_inputs(reader, topics + recorded)
    missing = [t for t in topics if len(raws[t]) == 0]
    if missing:
        found = ', '.join(sorted(reader.info.topics)) or 'none'
        prefix = f'{damage}; ' if damage else ''
        raise AnalysisError(f'{prefix}{Path(bag)}: no message on {", ".join(missing)} '
                            f'(topics in the bag: {found})')
    measured = bag_io.joint_arrays(raws[topics[0]], topics[0])
    desired = bag_io.joint_arrays(raws[topics[1]], topics[1])
    pose = bag_io.pose_arrays(raws[topics[2]], topics[2])
    held = bag_io.joint_arrays(raws[held_topic], held_topic) \
        if recorded and len(raws[held_topic]) else None
    ticks = pair_ticks(measured, desired, pose, held)
    if held is None:
        ticks.held = held_from_diagnostics(reader, ticks.t, namespace, warn)
        if ticks.held is None and warn:
            warn(f'{Path(bag)}: no held readings recorded (neither {held_topic} nor the '
                 "bridge's tension_sensors status): no reading is taken as held")
    keep = finite_mask(ticks)
    if not keep.all():
        if warn:
            warn(f'{Path(bag)}: {int((~keep).sum())} ticks with non-finite values dropped')
        ticks = replace(ticks, **{f: None if getattr(ticks, f) is None else
                                  getattr(ticks, f)[keep] for f in
                                  ('t', 'tau_m', 'tau_d', 'p_d', 'rotation_d', 'held')})
    analysis = run_monitor(robot, ticks, progress)
    analysis.damage = str(damage) if damage else ''
    return analysis


def summary(analysis: Analysis, bag: str) -> dict:
    """Machine-readable summary of an analysis."""
    t = analysis.ticks.t
    return {
        'bag': str(bag), 'ticks': int(len(t)),
        't_start_s': float(t[0]), 't_end_s': float(t[-1]),
        'max_abs_dtau_n': float(np.abs(analysis.dtau).max()),
        'max_f_eq_n': float(np.linalg.norm(analysis.f_eq, axis=1).max()),
        'collisions': analysis.collisions, 'events': len(analysis.events),
        'damaged': bool(analysis.damage), 'damage': analysis.damage,
    }


def summary_text(report: dict) -> str:
    """Human-readable summary table."""
    lines = [f"bag: {report['bag']}",
             f"ticks: {report['ticks']} ({report['t_start_s']:.3f} s .. "
             f"{report['t_end_s']:.3f} s)",
             f"max |dtau|: {report['max_abs_dtau_n']:.2f} N   max |f_eq|: "
             f"{report['max_f_eq_n']:.2f} N"]
    if report['damaged']:
        lines.append(f"DAMAGED BAG, analysed up to the damage: {report['damage']}")
    header = (f"{'#':>2} {'cable':>5} {'max-dtau':>8} {'severity':>8} {'f_eq [N]':>8} "
              f"{'detected [s]':>12} {'classified [s]':>14} {'ended [s]':>10}")
    lines += ['', f"collisions: {len(report['collisions'])}", header]

    def cell(value, width, fmt='.3f'):
        return f'{value:>{width}{fmt}}' if isinstance(value, (int, float)) else f'{"-":>{width}}'

    for number, row in enumerate(report['collisions'], start=1):
        lines.append(f"{number:>2} {row['cable']:>5} {cell(row['cable_max_dtau'], 8, 'd')} "
                     f"{row['severity']:>8} {cell(row['f_eq_n'], 8, '.2f')} "
                     f"{cell(row['t_detected'], 12)} {cell(row['t_classified'], 14)} "
                     f"{cell(row['t_ended'], 10)}")
    return '\n'.join(lines) + '\n'


def write_outputs(analysis: Analysis, bag: str, out: Path) -> dict:
    """Write events.jsonl, summary.json, summary.txt and residuals.npz into ``out``."""
    report = summary(analysis, bag)
    events.atomic_write_text(out / 'events.jsonl',
                             ''.join(events.event_line(event) for event in analysis.events))
    events.write_json_atomic(out / 'summary.json', report)
    events.atomic_write_text(out / 'summary.txt', summary_text(report))
    buffer = io.BytesIO()
    # uncompressed: zlib takes about twice the whole analysis for a 30 % smaller file
    np.savez(buffer, t=analysis.ticks.t, dtau=analysis.dtau, g=analysis.g,
             f_eq=analysis.f_eq, phase=analysis.phase, tau_m=analysis.ticks.tau_m,
             tau_d=analysis.ticks.tau_d)
    events.atomic_write_bytes(out / 'residuals.npz', buffer.getvalue())
    return report


class ProgressBar:
    """A one-line progress bar on a stream (stderr)."""

    def __init__(self, stream=sys.stderr, width: int = 40) -> None:
        self.stream, self.width, self._last = stream, width, -1

    def __call__(self, done: int, total: int) -> None:
        percent = 100 * done // total
        if percent == self._last:
            return
        self._last = percent
        filled = self.width * done // total
        self.stream.write(f"\ranalyze [{'#' * filled}{'.' * (self.width - filled)}] "
                          f'{percent:3d}% {done}/{total} ticks')
        if done == total:
            self.stream.write('\n')
        self.stream.flush()


def register(subparsers) -> None:
    """Add the ``analyze`` subcommand."""
    parser = subparsers.add_parser('analyze', help='rerun detection offline on a bag',
                                   description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', help='rosbag2 directory (or .mcap / .db3 file)')
    parser.add_argument('--robot', required=True, help='robot YAML (e.g. config/craft.yaml)')
    parser.add_argument('--out', required=True, help='output directory')
    parser.add_argument('--namespace', default=names.DEFAULT_NAMESPACE,
                        help='namespace of the recorded topics (default: %(default)s)')
    parser.add_argument('--progress', action='store_true',
                        help='show the progress bar even when stderr is not a terminal')
    parser.set_defaults(func=run)


def run(args) -> int:
    """Run ``cdpr analyze``; returns the exit code."""
    def warn(message):
        print(f'cdpr analyze: warning: {message}', file=sys.stderr)

    try:
        robot = load_robot(args.robot)
    except Exception as err:  # the loader's typed ConfigError / OSError, reported as one line
        print(f'cdpr analyze: robot {args.robot}: {err}', file=sys.stderr)
        return EXIT_ERROR
    progress = ProgressBar() if (args.progress or sys.stderr.isatty()) else None
    try:
        analysis = analyze_bag(args.bag, robot, args.namespace, progress, warn)
    except (bag_io.BagError, AnalysisError) as err:
        print(f'cdpr analyze: {err}', file=sys.stderr)
        return EXIT_ERROR
    report = write_outputs(analysis, args.bag, Path(args.out))
    sys.stdout.write(summary_text(report))
    if analysis.damage:
        print(f'cdpr analyze: {analysis.damage}', file=sys.stderr)
        return EXIT_DAMAGED
    return EXIT_OK


@dataclass
class RunData:
    """Everything the figures and the viewer show, as arrays (t in [s] of sim time).

    ``management``: t (M,), delta_q (M, 8) [rad], factor (M, 8) [0..1], tau_max (M, 8) [N];
    ``contact``: t (K,), force (K, 3) [N] of the simulated hand; empty arrays when not recorded.
    """

    analysis: Analysis
    events: list
    management: dict
    contact: dict
    source: str


def find_bag(path: Path) -> Path | None:
    """``path`` itself when it is a bag, else the first bag directory inside it."""
    if (path / 'metadata.yaml').exists() or path.suffix in ('.mcap', '.db3'):
        return path
    return next((p.parent for p in sorted(path.glob('*/metadata.yaml'))), None)


def _optional_arrays(reader, namespace: str) -> tuple[dict, dict]:
    topics = [names.full_name(names.MANAGEMENT_COMMAND, namespace),
              names.full_name(names.SIM_CONTACT, namespace)]
    raws, _ = bag_io.read_topics_raw(reader, [t for t in topics if t in reader.info.topics])
    management, contact = {}, {}
    if raws.get(topics[0]):
        cmd = bag_io.joint_arrays(raws[topics[0]], topics[0])
        management = {'t': cmd.stamps_ns * 1e-9, 'delta_q': cmd.position,
                      'factor': cmd.velocity, 'tau_max': cmd.effort}
    if raws.get(topics[1]):
        contact = bag_io.wrench_arrays(raws[topics[1]], topics[1])
    return management, contact


def load_run(path: str | os.PathLike, robot, namespace: str = names.DEFAULT_NAMESPACE,
             warn=None) -> RunData:
    """Load a bag or a run directory (a bag inside, ``events.jsonl`` beside it).

    The residuals are recomputed from the bag by :func:`analyze_bag`; the run's own
    ``events.jsonl`` (when present) is preferred to the recomputed events.
    """
    path = Path(path)
    bag = find_bag(path)
    if bag is None:
        raise AnalysisError(f'{path}: neither a bag nor a run directory holding one')
    analysis = analyze_bag(bag, robot, namespace, warn=warn)
    run_events = analysis.events
    events_file = path / 'events.jsonl'
    if bag != path and events_file.exists():
        try:
            run_events = events.read_events(events_file)
        except events.EventError as err:
            raise AnalysisError(str(err)) from None
    management, contact = _optional_arrays(bag_io.open_bag(bag, warn=warn), namespace)
    return RunData(analysis, run_events, management, contact, str(path))


def collided_cable(data: RunData) -> int:
    """Cable 1..8 of the first identified collision, 0 when none."""
    rows = collisions(data.events) or data.analysis.collisions
    return rows[0]['cable'] if rows else 0
