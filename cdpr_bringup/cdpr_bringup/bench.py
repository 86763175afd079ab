"""``cdpr bench``: run benchmark groups and write one JSON object of named figures.

Each group is a ``run() -> dict[str, float]`` function in the package that owns the code it
measures, or in this one when it needs the simulated cell (``bench_collision``: the
cdpr_collision core figures plus the physics suite; ``bench_loss``) or the bag reader too
(``bench_codecs``); this module only
dispatches, prints and writes. Figures are measurements, never asserts: see the README for
the figures and the command that produced them.
"""

import argparse
import importlib
import platform
import sys
import time

from cdpr_msgs_py.events import write_json_atomic

#: group -> module with ``run() -> dict``
GROUPS = {
    'controller': 'cdpr_control.benchmarks',
    'sim': 'cdpr_hw_bridge.benchmarks',
    'collision': 'cdpr_bringup.bench_collision',
    'loss': 'cdpr_bringup.bench_loss',
    'analysis': 'cdpr_bringup.bench_analysis',
    'graph': 'cdpr_bringup.bench_graph',
    'floor': 'cdpr_bringup.bench_floor',
    'safety': 'cdpr_bringup.bench_safety',
    'codecs': 'cdpr_bringup.bench_codecs',
}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``bench`` subcommand."""
    parser = subparsers.add_parser(
        'bench', help='run benchmarks and write their figures as JSON',
        description='Run benchmark groups; print each figure and write them all to --out.')
    parser.add_argument('--only', action='append', choices=sorted(GROUPS), metavar='GROUP',
                        help=f'run only this group (repeatable; one of {", ".join(GROUPS)})')
    parser.add_argument('--out', default='bench.json',
                        help='JSON file to write (default: %(default)s)')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the chosen groups; exit 1 when a group fails (its error is printed and recorded)."""
    groups = args.only or list(GROUPS)
    figures: dict[str, object] = {
        'machine': {'python': platform.python_version(), 'processor': platform.machine(),
                    'cpus': _cpu_count()},
    }
    failed = []
    for group in groups:
        start = time.perf_counter()
        print(f'bench {group} ...', file=sys.stderr, flush=True)
        try:
            results = importlib.import_module(GROUPS[group]).run()
        except Exception as error:  # a failing group is reported; the others still run
            failed.append(group)
            figures[f'{group}_error'] = f'{type(error).__name__}: {error}'
            print(f'bench {group} FAILED: {type(error).__name__}: {error}', file=sys.stderr)
            continue
        for name, value in results.items():
            figures[name] = value
            print(f'{name} = {value}')
        print(f'bench {group} took {time.perf_counter() - start:.1f} s', file=sys.stderr)
    write_json_atomic(args.out, figures)
    print(f'wrote {args.out}', file=sys.stderr)
    return 1 if failed else 0


def _cpu_count() -> int:
    import os
    return len(os.sched_getaffinity(0))
