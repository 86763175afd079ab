"""The ``cdpr`` command: one entry point for the cell, its recordings and its benchmarks.

Each subcommand lives in the module that owns it; that module's ``register(subparsers)`` adds
the subcommand and sets ``func=run`` where ``run(args) -> int`` returns the exit code.
"""

import argparse
import importlib
import sys

#: subcommand -> module that registers it (imported lazily so ``--help`` stays fast)
SUBCOMMANDS = {
    'sim': 'cdpr_bringup.cell',
    'analyze': 'cdpr_bringup.analyze',
    'replay': 'cdpr_bringup.replay_node',
    'record': 'cdpr_bringup.recorder_node',
    'view': 'cdpr_bringup.rerun_view',
    'figures': 'cdpr_bringup.figures',
    'bench': 'cdpr_bringup.bench',
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Return the parser; with ``only`` just that subcommand's module is imported."""
    parser = argparse.ArgumentParser(
        prog='cdpr', description='CDPR collision cell: simulate, record, replay, analyse, view.')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name, module in SUBCOMMANDS.items():
        if only is not None and name != only:
            subparsers.add_parser(name, help=f'see: cdpr {name} --help')
            continue
        importlib.import_module(module).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand; returns its exit code."""
    argv = sys.argv[1:] if argv is None else argv
    chosen = next((a for a in argv if not a.startswith('-')), None)
    parser = build_parser(chosen if chosen in SUBCOMMANDS else None)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
