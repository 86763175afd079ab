"""``cdpr sim`` / ``ros2 run cdpr_bringup cell``: run the simulated CRAFT cell for one scenario.

Every node runs as its own process (``cell_graph.cell_nodes``) in a ROS domain of its own with
discovery on localhost. The runner waits until all nodes are up and every data stream of
``cell_graph.STREAM_ENDPOINTS`` is in the graph (so no node misses the first ticks),
activates the hardware bridge (a lifecycle node), shows progress in simulated time, lets the
monitor and arbiter answer the last ticks, and stops everything cleanly at the end, on Ctrl-C,
or when a node dies (then it exits 1 and names the node with its last log lines).
The output directory receives ``events.jsonl``, ``bag/``, ``run.rrd``, ``figures/``, the
parameter file used and one log per node (``logs/``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import signal
import sys
import time

from cdpr_bringup.cell_graph import cell_nodes, write_params_file
from cdpr_bringup.processes import NodeDiedError, ProcessGroup, resolve_executable
from cdpr_msgs_py.events import atomic_write_text
from cdpr_msgs_py.isolation import isolate_ros_environment
from cdpr_msgs_py.paths import resolve_named, share_dir
from cdpr_msgs_py.scenario import load_scenario
from cdpr_msgs_py.yaml_fields import ConfigError
import yaml

NAMESPACE = 'cdpr'
#: outputs of a previous run in the same directory that a new run replaces
RUN_OUTPUTS = ('events.jsonl', 'bag', 'run.rrd', 'figures', 'logs', 'params.yaml',
               'scenario.yaml', 'summary.txt', 'bridge_stats.json')
STALL_TIMEOUT_S = 60.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sim`` subcommand."""
    parser = subparsers.add_parser(
        'sim', help='run the simulated cell for a scenario',
        description='Run the simulated CRAFT cell (mock hardware, controller, monitor, arbiter, '
                    'recorder) for one scenario; write events, bag, .rrd and figures to --out.')
    add_arguments(parser)
    parser.set_defaults(func=run)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by ``cdpr sim`` and the ``cell`` executable."""
    parser.add_argument('--scenario', required=True,
                        help='scenario name (e.g. demo, fig8_minor_s1) or path to a YAML file')
    parser.add_argument('--out', required=True, type=Path, help='output directory')
    parser.add_argument('--realtime', action='store_true',
                        help='tick at 1 kHz wall-clock instead of lockstep (default: lockstep)')
    parser.add_argument('--robot', default='craft', help='robot name or YAML (default: craft)')
    parser.add_argument('--hardware', default=None,
                        help='mock-hardware YAML (default: cdpr_hw_bridge config)')
    parser.add_argument('--composed', action='store_true',
                        help='run hw_bridge, controller and the recorder in one process and '
                             'monitor and arbiter in another, each on one executor '
                             '(cdpr_bringup.composed_cell)')
    parser.add_argument('--no-figures', action='store_true', help='skip figures/')
    parser.add_argument('--no-rrd', action='store_true', help='skip run.rrd')


def run(args: argparse.Namespace) -> int:
    """Run one scenario; return 0 on success, 1 when a node died, 2 on bad input, 130 on ^C."""
    try:
        scenario_path = resolve_named('scenario', args.scenario)
        scenario = load_scenario(scenario_path)
        robot_path = resolve_named('robot', args.robot)
        hardware_path = (Path(args.hardware) if args.hardware else
                         share_dir('cdpr_hw_bridge') / 'config' / 'mock_hardware.yaml')
        _validate_inputs(scenario, robot_path, hardware_path)
    except (ConfigError, FileNotFoundError, ValueError) as error:
        print(f'cdpr sim: {error}', file=sys.stderr)
        return 2
    out: Path = args.out
    _prepare_out_dir(out, scenario)
    env = dict(os.environ)
    domain = isolate_ros_environment(env)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    nodes = cell_nodes(out / 'scenario.yaml', robot_path, hardware_path, out,
                       time_mode='realtime' if args.realtime or scenario.realtime else 'lockstep',
                       management=scenario.management, groups=_groups(args.composed))
    params = write_params_file(out / 'params.yaml', nodes)
    print(f'cdpr sim: scenario {scenario_path.name} ({scenario.duration:.1f} s), '
          f'ROS_DOMAIN_ID={domain}, output {out}', file=sys.stderr)
    code = _run_graph(nodes, params, env, out, scenario.duration, args.composed)
    if code != 0:
        return code
    return _post_process(out, args)


def _validate_inputs(scenario, robot_path: Path, hardware_path: Path) -> None:
    """Load every file the nodes will load, so a bad one is named before anything starts."""
    from cdpr_control.robot import load_robot
    from cdpr_control.trajectory import Trajectory
    from cdpr_hw_bridge.mock_hardware import load_hardware

    robot = load_robot(robot_path)
    if not hardware_path.is_file():
        raise ConfigError('--hardware', f'no such file {hardware_path}')
    load_hardware(hardware_path)
    Trajectory.load(scenario.trajectory, robot)


def _prepare_out_dir(out: Path, scenario) -> None:
    """Empty the outputs of an earlier run in ``out``; write the scenario the nodes will read.

    Its trajectory path is resolved, so the copy does not depend on where it lies.
    """
    out.mkdir(parents=True, exist_ok=True)
    for name in RUN_OUTPUTS:
        target = out / name
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
    atomic_write_text(out / 'scenario.yaml',
                      yaml.safe_dump(scenario.to_mapping(), sort_keys=False))


def _groups(composed: bool):
    """Return the processes the cell nodes are composed into (None: one per node)."""
    if not composed:
        return None
    from cdpr_bringup.composed_cell import GROUPS
    return GROUPS


def _processes(nodes, params: Path, composed: bool) -> list[tuple[str, list[str]]]:
    """Return (process name, argv) of each process to start.

    One per node, or, ``composed``, one per group of ``composed_cell.GROUPS`` (the nodes of it this
    run has; the recorder's bag directory passed as ``--record``) and one per other node.
    """
    from cdpr_bringup.composed_cell import GROUPS, NODES

    ros_args = ['--ros-args', '-r', f'__ns:=/{NAMESPACE}', '--params-file', str(params)]
    by_name = {spec.name: spec for spec in nodes
               if composed and NODES.get(spec.name) == (spec.package, spec.executable)}
    processes = []
    for group, members in GROUPS.items():
        present = [name for name in members if name in by_name]
        if not present:
            continue
        record = (['--record', _option(by_name['recorder'].arguments, '--output')]
                  if 'recorder' in present else [])
        processes.append((group, [sys.executable, '-m', 'cdpr_bringup.composed_cell',
                                  '--nodes', ','.join(present), *record, *ros_args]))
    for spec in nodes:
        if spec.name in by_name:
            continue
        processes.append((spec.name, [resolve_executable(spec.package, spec.executable),
                                      *spec.arguments, *ros_args[:3], '-r',
                                      f'__node:={spec.name}', *ros_args[3:]]))
    return processes


def _option(arguments: tuple[str, ...], flag: str) -> str:
    """Return the value following ``flag`` in a command line."""
    return arguments[arguments.index(flag) + 1]


def _run_graph(nodes, params: Path, env: dict[str, str], out: Path, duration: float,
               composed: bool = False) -> int:
    from cdpr_bringup.graph_watch import GraphTimeout, GraphWatcher
    from cdpr_hw_bridge.bridge_node import FINISHED_QOS
    from cdpr_msgs_py import names, qos
    from diagnostic_msgs.msg import DiagnosticArray
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from std_msgs.msg import Bool

    group = ProcessGroup(out / 'logs', env)
    previous = {s: signal.signal(s, _raise_interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    latest = {'t': -1.0}
    try:
        for name, argv in _processes(nodes, params, composed):
            group.start(name, argv)
        with GraphWatcher('cdpr_cell_runner') as watcher:
            watcher.wait_for_nodes([f'/{NAMESPACE}/{s.name}' for s in nodes], timeout=60,
                                   check=group.check_alive)
            watcher.wait_for_streams(nodes, timeout=30, check=group.check_alive)
            # no 1 kHz stream (nor /clock) here: a subscriber in another process costs every
            # publish of it in the cell tens of microseconds
            watcher.collect(names.DIAGNOSTICS, DiagnosticArray, qos.DIAGNOSTICS,
                            callback=_bridge_time(latest, names.status_name(NAMESPACE,
                                                                            'hw_bridge')))
            finished = watcher.collect(f'/{NAMESPACE}/hw_bridge/finished', Bool, FINISHED_QOS)
            for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
                request = ChangeState.Request()
                request.transition.id = transition
                response = watcher.call(ChangeState, f'/{NAMESPACE}/hw_bridge/change_state',
                                        request, timeout=30, check=group.check_alive)
                if not response.success:
                    bridge = group.children.get('hw_bridge') or group.children['cell']
                    raise NodeDiedError('hw_bridge', -1, bridge.tail())
            _follow_progress(watcher, group, latest, finished, duration)
        return 0
    except NodeDiedError as error:
        print(f'\ncdpr sim: {error}', file=sys.stderr)
        return 1
    except GraphTimeout as error:
        print(f'\ncdpr sim: {error}; node logs are in {out / "logs"}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('\ncdpr sim: interrupted, stopping the cell', file=sys.stderr)
        return 130
    finally:
        # the recorder (composed: in 'cell') first: it drains while its publishers live
        codes = group.stop(first=('recorder', 'cell'))
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        bad = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT)}
        if bad:
            print(f'cdpr sim: nodes exited uncleanly: {bad}', file=sys.stderr)


def _follow_progress(watcher, group: ProcessGroup, latest: dict, finished: list,
                     duration: float) -> None:
    """Spin until the bridge's latched ``finished``; raise when a node dies or sim time stalls.

    The bridge publishes ``finished`` with the answer to its last tick (so the controller had the
    management command of two ticks before: the monitor and the arbiter have answered the run up to
    there); simulated time is ``latest['t']``, from the bridge's 1 Hz diagnostics.
    """
    last_t, last_change = -1.0, time.monotonic()
    interactive = sys.stderr.isatty()
    next_print = 0.0
    while not any(message.data for message in finished):
        watcher.spin_for(0.05)
        group.check_alive()
        now = time.monotonic()
        if latest['t'] > last_t:
            last_t, last_change = latest['t'], now
        elif now - last_change > STALL_TIMEOUT_S:
            from cdpr_bringup.graph_watch import GraphTimeout
            raise GraphTimeout(f'simulated time (stuck at {last_t:.3f} s)')
        if now >= next_print:
            _print_progress(max(last_t, 0.0), duration, interactive)
            next_print = now + (0.2 if interactive else 5.0)
    _print_progress(duration, duration, interactive)
    print(file=sys.stderr)


def _bridge_time(latest: dict, status_name: str):
    """Return a /diagnostics callback keeping the bridge's simulated time [s].

    It keeps it in ``latest['t']``.
    """
    def on_diagnostics(message) -> None:
        for status in message.status:
            if status.name == status_name:
                t = next((kv.value for kv in status.values if kv.key == 't'), '')
                if t:
                    latest['t'] = float(t)
    return on_diagnostics


def _print_progress(t: float, duration: float, interactive: bool) -> None:
    width = 40
    done = int(width * min(1.0, t / duration)) if duration > 0 else width
    bar = '#' * done + '-' * (width - done)
    end = '\r' if interactive else '\n'
    print(f'  [{bar}] {t:6.2f} / {duration:.2f} s sim time', end=end, file=sys.stderr,
          flush=True)


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _post_process(out: Path, args: argparse.Namespace) -> int:
    from cdpr_bringup.cli import main as cdpr
    from cdpr_msgs_py.events import read_events

    bag = out / 'bag'
    if not (bag / 'metadata.yaml').is_file():
        print(f'cdpr sim: the recorder wrote no bag in {bag}', file=sys.stderr)
        return 1
    if not args.no_rrd and cdpr(['view', str(bag), '--save', str(out / 'run.rrd')]) != 0:
        return 1
    if not args.no_figures and cdpr(['figures', str(out), '--out', str(out / 'figures')]) != 0:
        return 1
    events = read_events(out / 'events.jsonl') if (out / 'events.jsonl').exists() else []
    print(f'\ncdpr sim: done — {len(events)} events', file=sys.stderr)
    for event in events:
        fields = {k: v for k, v in event.items() if k not in ('t', 'event', 'g', 'dtau')}
        print(f'  t={event["t"]:8.3f} s  {event["event"]:20s} {fields}', file=sys.stderr)
    print(f'  events : {out / "events.jsonl"}\n'
          f'  bag    : {bag}   (ros2 bag info {bag})\n'
          f'  rerun  : {out / "run.rrd"}   (open with: .venv/bin/rerun {out / "run.rrd"})\n'
          f'  figures: {out / "figures"}', file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``ros2 run cdpr_bringup cell --scenario NAME --out DIR``."""
    parser = argparse.ArgumentParser(prog='cell', description=run.__doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
