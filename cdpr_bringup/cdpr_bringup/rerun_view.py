"""Rerun views of the cell (rerun-sdk 0.41): ``cdpr view [BAG] [--save FILE.rrd]``.

With a BAG the recording is converted (residuals recomputed as in ``cdpr analyze``) into a
rerun recording, saved to ``--save FILE.rrd`` (headless) or streamed to a spawned viewer.
Without a BAG the live graph is shown through the ``rerun_bridge`` node.

Blueprint: a 3D view of ``world`` (frame box, swivel pulleys at the exit points, cables from
anchor to leave point to exit point, the collided cable in red while the collision is
handled, the platform box, the simulated hand force as an arrow on the collided cable) and
time series of delta_tau per cable with the +-T_h lines, g(x), |f_eq| with its 10 N and 5 N
lines (and the hand force), tau_m against tau_d of the collided cable, and the management ramp
(tau_max [N], feedback factor [0..1], delta_q [rad]). Timeline ``sim_time`` [s].
"""

import sys

from cdpr_bringup import analyze, bag_io
from cdpr_control.kinematics import cable_geometry, quaternion_from_rotation
from cdpr_control.robot import load_robot
from cdpr_msgs_py import names
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

APPLICATION_ID = 'cdpr_collision_cell'
TIMELINE = 'sim_time'
DETECTION_THRESHOLD_N, END_THRESHOLD_N, SEVERE_THRESHOLD_N = 5.0, 5.0, 10.0
SCENE_RATE_HZ = 50.0
CABLE_COLOUR, COLLIDED_COLOUR = (170, 170, 170), (230, 40, 40)
HANDLED_PHASES = (analyze.PHASE_CODES['detected'], analyze.PHASE_CODES['managing'])


def blueprint() -> rrb.Blueprint:
    """Return the layout described in the module docstring."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin='/world', name='CDPR'),
            rrb.Vertical(
                rrb.TimeSeriesView(origin='/plots/dtau', name='delta_tau [N] with +-T_h'),
                rrb.TimeSeriesView(origin='/plots/g', name='g(x) [N]'),
                rrb.TimeSeriesView(origin='/plots/f_eq', name='|f_eq| [N] (10 N, 5 N)'),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin='/plots/tension', name='tau_m vs tau_d [N]'),
                rrb.TimeSeriesView(origin='/plots/management/tau_max', name='tau_max [N]'),
                rrb.TimeSeriesView(origin='/plots/management/factor',
                                   name='feedback factor [0..1]'),
                rrb.TimeSeriesView(origin='/plots/management/delta_q', name='delta_q [rad]'),
                rrb.TextLogView(origin='/events', name='events'),
            ),
            column_shares=[2, 2, 2]),
        collapse_panels=True)


def open_recording(save: str | None) -> rr.RecordingStream:
    """Return a recording saved to ``save`` (headless) or streamed to a spawned viewer."""
    recording = rr.RecordingStream(APPLICATION_ID)
    if save:
        recording.save(save, default_blueprint=blueprint())
    else:
        recording.spawn(default_blueprint=blueprint())
    return recording


def log_static_scene(recording: rr.RecordingStream, robot) -> None:
    """Frame box, pulleys (exit points) and series styles; logged once, static."""
    exits = np.asarray(robot.exit_points)
    low = np.minimum(exits.min(axis=0), 0.0)
    high = exits.max(axis=0)
    recording.log('world', rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    recording.log('world/frame', rr.Boxes3D(centers=[(low + high) / 2],
                                            half_sizes=[(high - low) / 2],
                                            colors=[(90, 90, 120)]), static=True)
    recording.log('world/pulleys', rr.Points3D(
        exits, radii=0.03, labels=[f'A{i}' for i in range(1, names.N_CABLES + 1)],
        colors=[(40, 90, 220)]), static=True)
    cable_labels = list(names.CABLE_NAMES)
    for path, labels in (('plots/dtau/cables', cable_labels), ('plots/g/cables', cable_labels)):
        recording.log(path, rr.SeriesLines(names=labels), static=True)
    for path, label, colour in (
            ('plots/dtau/plus_T_h', '+T_h', (0, 0, 0)),
            ('plots/dtau/minus_T_h', '-T_h', (0, 0, 0)),
            ('plots/f_eq/severe_10N', '10 N severe', (0, 0, 0)),
            ('plots/f_eq/end_5N', '5 N end', (128, 128, 128)),
            ('plots/f_eq/norm', '|f_eq|', (220, 60, 20)),
            ('plots/f_eq/hand_force', '|hand force| (sim)', (20, 150, 60)),
            ('plots/tension/tau_m', 'tau_m (collided cable)', (220, 60, 20)),
            ('plots/tension/tau_d', 'tau_d (collided cable)', (40, 90, 220))):
        recording.log(path, rr.SeriesLines(names=label, colors=[colour]), static=True)


def _series(recording, path: str, t: np.ndarray, values: np.ndarray) -> None:
    values = np.asarray(values, dtype=float)
    columns = rr.Scalars.columns(scalars=values.reshape(len(t), -1))
    if values.ndim == 2:
        columns = columns.partition([values.shape[1]] * len(t))
    rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)], columns=columns,
                    recording=recording)


def log_time_series(recording, data: analyze.RunData, cable: int) -> None:
    """All plots of a run, columnar; ``cable`` is the 0-based collided cable."""
    result = data.analysis
    t = result.ticks.t
    ones = np.ones(len(t))
    _series(recording, 'plots/dtau/cables', t, result.dtau)
    _series(recording, 'plots/dtau/plus_T_h', t, DETECTION_THRESHOLD_N * ones)
    _series(recording, 'plots/dtau/minus_T_h', t, -DETECTION_THRESHOLD_N * ones)
    _series(recording, 'plots/g/cables', t, result.g)
    _series(recording, 'plots/f_eq/norm', t, np.linalg.norm(result.f_eq, axis=1))
    _series(recording, 'plots/f_eq/severe_10N', t, SEVERE_THRESHOLD_N * ones)
    _series(recording, 'plots/f_eq/end_5N', t, END_THRESHOLD_N * ones)
    _series(recording, 'plots/tension/tau_m', t, result.ticks.tau_m[:, cable])
    _series(recording, 'plots/tension/tau_d', t, result.ticks.tau_d[:, cable])
    if data.contact:
        _series(recording, 'plots/f_eq/hand_force', data.contact['t'],
                np.linalg.norm(data.contact['force'], axis=1))
    if data.management:
        m = data.management
        for key in ('tau_max', 'factor', 'delta_q'):
            _series(recording, f'plots/management/{key}', m['t'], m[key][:, cable])
    for event in data.events:
        recording.set_time(TIMELINE, duration=float(event['t']))
        text = ', '.join(f'{k}={v}' for k, v in event.items()
                         if k not in ('t', 'event', 'g', 'dtau'))
        recording.log('events', rr.TextLog(f"{event['event']}: {text}"))


def log_scene_frame(recording, robot, position, rotation, quaternion, collided: int,
                    hand_force=None) -> None:
    """Cables and platform at one pose; ``collided`` 0-based cable or -1; hand force [N]."""
    geometry = cable_geometry(robot, position, rotation)
    strips = [np.stack([geometry.anchors_world[i], geometry.leave_points[i],
                        robot.exit_points[i]]) for i in range(names.N_CABLES)]
    colours = [COLLIDED_COLOUR if i == collided else CABLE_COLOUR
               for i in range(names.N_CABLES)]
    radii = [0.012 if i == collided else 0.005 for i in range(names.N_CABLES)]
    recording.log('world/cables', rr.LineStrips3D(strips, colors=colours, radii=radii,
                                                  labels=list(names.CABLE_NAMES)))
    half = np.abs(np.asarray(robot.anchors)).max(axis=0)
    recording.log('world/platform', rr.Boxes3D(centers=[position], half_sizes=[half],
                                               quaternions=[rr.Quaternion(xyzw=quaternion)],
                                               colors=[(230, 160, 30)]))
    if collided >= 0 and hand_force is not None and np.linalg.norm(hand_force) > 0.0:
        middle = 0.5 * (geometry.anchors_world[collided] + geometry.leave_points[collided])
        recording.log('world/hand_force', rr.Arrows3D(origins=[middle],
                                                      vectors=[0.02 * np.asarray(hand_force)],
                                                      colors=[(20, 150, 60)],
                                                      labels=['hand force (sim)']))
    else:
        recording.log('world/hand_force', rr.Clear(recursive=False))


def log_scene(recording, robot, data: analyze.RunData, cable: int,
              rate_hz: float = SCENE_RATE_HZ) -> int:
    """Log the 3D scene every 1/rate_hz [s] of sim time; return the number of frames."""
    ticks, phase = data.analysis.ticks, data.analysis.phase
    keep = np.unique(np.floor(ticks.t * rate_hz), return_index=True)[1]
    contact_t = data.contact['t'] if data.contact else None
    for k in keep:
        recording.set_time(TIMELINE, duration=float(ticks.t[k]))
        force = None
        if contact_t is not None and len(contact_t):
            j = min(np.searchsorted(contact_t, ticks.t[k]), len(contact_t) - 1)
            force = data.contact['force'][j]
        quaternion = quaternion_from_rotation(ticks.rotation_d[k])
        log_scene_frame(recording, robot, ticks.p_d[k], ticks.rotation_d[k], quaternion,
                        cable if phase[k] in HANDLED_PHASES else -1, force)
    return len(keep)


def convert_bag(source: str, save: str | None, robot, namespace: str,
                warn=None) -> analyze.RunData:
    """Write the rerun recording of a bag (or run directory); returns the loaded run."""
    data = analyze.load_run(source, robot, namespace, warn)
    recording = open_recording(save)
    cable = analyze.collided_cable(data)
    c = cable - 1 if cable else int(np.argmax(np.abs(data.analysis.dtau).max(axis=0)))
    log_static_scene(recording, robot)
    log_time_series(recording, data, c)
    log_scene(recording, robot, data, c)
    recording.flush()
    recording.disconnect()
    return data


def register(subparsers) -> None:
    """Add the ``view`` subcommand."""
    parser = subparsers.add_parser('view', help='rerun view of the live graph or of a bag',
                                   description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', nargs='?', default=None,
                        help='bag or run directory to convert (default: the live graph)')
    parser.add_argument('--save', metavar='FILE.rrd', default=None,
                        help='write a .rrd file instead of spawning the viewer')
    parser.add_argument('--robot', default=None,
                        help='robot YAML (default: the package craft.yaml)')
    parser.add_argument('--namespace', default=names.DEFAULT_NAMESPACE)
    parser.add_argument('--duration', type=float, default=None,
                        help='live mode: stop after this many seconds of wall time')
    parser.set_defaults(func=run)


def run(args) -> int:
    """Run ``cdpr view``; returns the exit code."""
    if args.save and not args.save.endswith('.rrd'):
        print(f'cdpr view: --save {args.save}: expected a .rrd file name', file=sys.stderr)
        return 2
    try:
        robot = load_robot(args.robot or analyze.default_robot_file())
    except Exception as err:  # the loader's typed ConfigError / OSError, as one line
        print(f'cdpr view: robot {args.robot}: {err}', file=sys.stderr)
        return 1
    if args.bag is None:
        from cdpr_bringup import rerun_bridge_node
        return rerun_bridge_node.bridge(robot, args.save, args.namespace, args.duration)
    try:
        data = convert_bag(args.bag, args.save, robot, args.namespace,
                           lambda m: print(f'cdpr view: warning: {m}', file=sys.stderr))
    except (bag_io.BagError, analyze.AnalysisError) as err:
        print(f'cdpr view: {err}', file=sys.stderr)
        return 1
    if data.analysis.damage:
        print(f'cdpr view: {data.analysis.damage}', file=sys.stderr)
        return analyze.EXIT_DAMAGED
    return 0
