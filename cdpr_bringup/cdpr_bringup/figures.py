"""Paper-style figures of a run (``cdpr figures RUN_DIR_OR_BAG --out DIR``), matplotlib Agg.

PNGs analogous to the paper's figures: ``dtau.png`` (Figs. 4/9: delta_tau of all cables with
the +-T_h lines), ``g.png`` (Figs. 5/11: g(x) of all cables), ``tension_collided.png``
(Fig. 7: tau_m against tau_d of the collided cable), ``management.png`` (Figs. 8/12: the
management ramp of the collided cable: tau_max [N], feedback factor applied to the joint
corrector output [0..1], delta_q [rad]) and ``f_eq.png`` (Figs. 9/12: |f_eq| with the 5 N end
and 10 N severity lines, and the simulated hand force when recorded). Every plot marks the
events of ``events.jsonl`` with vertical lines. Time axis: seconds of sim time.
"""

from pathlib import Path
import sys

from cdpr_bringup import analyze, bag_io
from cdpr_control.robot import load_robot
from cdpr_msgs_py import names
import matplotlib
import numpy as np

matplotlib.use('Agg')
from matplotlib import pyplot  # noqa: E402, I100  (after choosing the headless backend)

DETECTION_THRESHOLD_N = 5.0
END_THRESHOLD_N = 5.0
SEVERE_THRESHOLD_N = 10.0
EVENT_COLOURS = {'collision_detected': 'tab:red', 'cable_identified': 'tab:orange',
                 'classified': 'tab:purple', 'management_started': 'tab:brown',
                 'collision_ended': 'tab:green', 'recovered': 'tab:blue'}
FIGURE_FILES = ('dtau.png', 'g.png', 'tension_collided.png', 'management.png', 'f_eq.png')


def _mark_events(axes, events) -> None:
    seen = set()
    for event in events:
        kind = event.get('event', '')
        colour = EVENT_COLOURS.get(kind)
        if colour is None or not isinstance(event.get('t'), (int, float)):
            continue
        label = kind.replace('_', ' ') if kind not in seen else None
        seen.add(kind)
        axes.axvline(event['t'], color=colour, linestyle=':', linewidth=1.0, label=label)


def _finish(fig, axes_list, path: Path, events) -> None:
    for axes in axes_list:
        _mark_events(axes, events)
        axes.grid(True, alpha=0.3)
        axes.legend(loc='upper right', fontsize=7, ncol=2)
    axes_list[-1].set_xlabel('time t [s]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot.close(fig)


def _per_cable(path: Path, t, values, title: str, ylabel: str, events, lines=()) -> None:
    fig, axes = pyplot.subplots(figsize=(10, 4.5))
    for i in range(values.shape[1]):
        axes.plot(t, values[:, i], linewidth=0.8, label=names.CABLE_NAMES[i])
    for level, text in lines:
        axes.axhline(level, color='k', linestyle='--', linewidth=0.8, label=text)
    axes.set_title(title)
    axes.set_ylabel(ylabel)
    _finish(fig, [axes], path, events)


def make_figures(data: analyze.RunData, out: Path) -> list[Path]:
    """Write the PNGs into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    result = data.analysis
    t, events = result.ticks.t, data.events
    cable = analyze.collided_cable(data)
    c = cable - 1 if cable else int(np.argmax(np.abs(result.dtau).max(axis=0)))
    label = f'cable {c + 1}' + ('' if cable else ' (largest |dtau|, no collision found)')
    paths = [out / name for name in FIGURE_FILES]

    _per_cable(paths[0], t, result.dtau, 'Tension error delta_tau = tau_m - tau_d',
               'delta_tau [N]', events,
               ((DETECTION_THRESHOLD_N, '+T_h'), (-DETECTION_THRESHOLD_N, '-T_h')))
    _per_cable(paths[1], t, result.g, 'Identification function g(x), eq. (16)', 'g [N]',
               events, ((0.0, 'ideal g = 0'),))

    fig, axes = pyplot.subplots(figsize=(10, 4.5))
    axes.plot(t, result.ticks.tau_m[:, c], linewidth=0.8, label=f'tau_m ({label})')
    axes.plot(t, result.ticks.tau_d[:, c], linewidth=0.8, label=f'tau_d ({label})')
    if data.management:
        axes.plot(data.management['t'], data.management['tau_max'][:, c], linewidth=0.8,
                  linestyle='-.', label='tau_max (management)')
    axes.set_title(f'Measured and desired tension of {label}')
    axes.set_ylabel('tension [N]')
    _finish(fig, [axes], paths[2], events)

    fig, rows = pyplot.subplots(3, 1, figsize=(10, 7), sharex=True)
    if data.management:
        m = data.management
        rows[0].plot(m['t'], m['tau_max'][:, c], label='tau_max')
        rows[1].plot(m['t'], m['factor'][:, c], label='feedback factor')
        rows[2].plot(m['t'], m['delta_q'][:, c], label='delta_q')
    else:
        for axes in rows:
            axes.text(0.5, 0.5, 'no management/command recorded', ha='center',
                      transform=axes.transAxes)
            axes.plot([], [], label='not recorded')
    rows[0].set_ylabel('tau_max [N]')
    rows[1].set_ylabel('joint feedback\nfactor [0..1]')
    rows[2].set_ylabel('delta_q [rad]')
    rows[0].set_title(f'Management of {label}: ramp of tau_max, corrector factor, pay-out')
    _finish(fig, list(rows), paths[3], events)

    fig, axes = pyplot.subplots(figsize=(10, 4.5))
    axes.plot(t, np.linalg.norm(result.f_eq, axis=1), linewidth=0.8, label='|f_eq|')
    if data.contact:
        axes.plot(data.contact['t'], np.linalg.norm(data.contact['force'], axis=1),
                  linewidth=0.8, label='|hand force| (simulation)')
    axes.axhline(SEVERE_THRESHOLD_N, color='k', linestyle='--', linewidth=0.8,
                 label='10 N severe')
    axes.axhline(END_THRESHOLD_N, color='grey', linestyle='--', linewidth=0.8, label='5 N end')
    axes.set_title('Equivalent force f_eq, eq. (17)')
    axes.set_ylabel('|f_eq| [N]')
    _finish(fig, [axes], paths[4], events)
    return paths


def register(subparsers) -> None:
    """Add the ``figures`` subcommand."""
    parser = subparsers.add_parser('figures', help='paper-style PNG figures of a run or bag',
                                   description=__doc__.split('\n\n')[0])
    parser.add_argument('source', metavar='RUN_DIR_OR_BAG')
    parser.add_argument('--out', required=True, help='output directory for the PNGs')
    parser.add_argument('--robot', default=None,
                        help='robot YAML (default: the package craft.yaml)')
    parser.add_argument('--namespace', default=names.DEFAULT_NAMESPACE)
    parser.set_defaults(func=run)


def run(args) -> int:
    """Run ``cdpr figures``; returns the exit code."""
    def warn(message):
        print(f'cdpr figures: warning: {message}', file=sys.stderr)

    try:
        robot = load_robot(args.robot or analyze.default_robot_file())
        data = analyze.load_run(args.source, robot, args.namespace, warn)
    except (bag_io.BagError, analyze.AnalysisError, OSError, ValueError) as err:
        print(f'cdpr figures: {err}', file=sys.stderr)
        return 1
    for path in make_figures(data, Path(args.out)):
        print(path)
    if data.analysis.damage:
        print(f'cdpr figures: {data.analysis.damage}', file=sys.stderr)
        return analyze.EXIT_DAMAGED
    return 0
