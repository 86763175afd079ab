"""Keep the parameter tables of the package READMEs equal to the nodes' ParameterSpec lists.

A node's table follows the line ``<!-- parameters of NODE: scripts/parameter_tables.py -->``
in its package README: one row per spec, in the spec order, whose name, default, unit, range
and read-only cells are rendered from the spec; the meaning cell is the README's own text (a
new row starts with the spec's description). Run from the repo root:

    .venv/bin/python scripts/parameter_tables.py            # rewrite the stale tables
    .venv/bin/python scripts/parameter_tables.py --check    # list the differences, exit 1

Importing the node modules needs rclpy and the message packages, not a running ROS graph.
"""

import argparse
import importlib
from pathlib import Path
import re
import sys

REPO = Path(__file__).resolve().parents[1]
#: node -> (module, name of its ParameterSpec tuple, README holding its table)
NODES = {
    'controller': ('cdpr_control.controller_node', 'PARAMS', 'cdpr_control/README.md'),
    'hw_bridge': ('cdpr_hw_bridge.bridge_node', 'PARAMETERS', 'cdpr_hw_bridge/README.md'),
    'monitor': ('cdpr_collision.monitor_node', 'PARAMS', 'cdpr_collision/README.md'),
    'arbiter': ('cdpr_collision.arbiter_node', 'PARAMS', 'cdpr_collision/README.md'),
    'recorder': ('cdpr_bringup.recorder_node', 'PARAMS', 'cdpr_bringup/README.md'),
}
HEADER = ('| name | default | unit | range | read-only | meaning |\n'
          '|---|---|---|---|---|---|\n')
_MARKER = re.compile(r'^<!-- parameters of (\S+): scripts/parameter_tables\.py -->$',
                     re.MULTILINE)
_CELL_SPLIT = re.compile(r'(?<!\\)\|')
_NAME = re.compile(r'^`([^`]+)`$')


def specs(node: str) -> tuple:
    """Return the ParameterSpec tuple of ``node``."""
    module, attribute, _ = NODES[node]
    return getattr(importlib.import_module(module), attribute)


def value_text(value) -> str:
    """Return a default as the tables show it.

    `text` ('' when empty), true / false, numbers as Python writes them (5.0 is a double, 5 an
    integer).
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f'`{value}`' if value else "''"
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(value_text(item) for item in value) + ']'
    return repr(value)


def range_text(spec) -> str:
    """[min, max], >= min, <= max, or the choices."""
    if spec.choices is not None:
        return ', '.join(value_text(choice) for choice in spec.choices)
    low, high = (None if bound is None else _number(bound) for bound in (spec.min, spec.max))
    if low is not None and high is not None:
        return f'[{low}, {high}]'
    if low is not None:
        return f'>= {low}'
    return '' if high is None else f'<= {high}'


def _number(bound) -> str:
    """Return an integer as it is, a float shortest (1e8, 0.0001)."""
    if isinstance(bound, int):
        return str(bound)
    return re.sub(r'e\+?(-?)0*(\d)', r'e\1\2', f'{bound:g}')


def _escape(text: str) -> str:
    return re.sub(r'(?<!\\)\|', r'\\|', text)


def row(spec, meaning: str | None = None) -> str:
    """Return the table row of ``spec``; ``meaning`` defaults to the spec's description."""
    cells = (f'`{spec.name}`', value_text(spec.default), spec.unit, range_text(spec),
             'yes' if spec.read_only else '', meaning or _escape(spec.description))
    return '| ' + ' | '.join(cells) + ' |'


def find_table(text: str, node: str) -> tuple[int, int] | None:
    """(start, end) offsets in ``text`` of the table lines after the marker of ``node``."""
    for marker in _MARKER.finditer(text):
        if marker.group(1) == node:
            start = end = marker.end() + 1
            while text.startswith('|', end):
                end = text.find('\n', end) + 1 or len(text)
            return start, end
    return None


def table_rows(table: str) -> dict:
    """{name: cells} of a table's rows (header and separator left out)."""
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [cell.strip() for cell in _CELL_SPLIT.split(line.strip())[1:-1]]
        name = _NAME.match(cells[0]) if cells else None
        rows[name.group(1) if name else cells[0] if cells else line] = cells
    return rows


def render(node: str, table: str = '') -> str:
    """Return the table of ``node``, keeping the meanings of ``table`` (its present table)."""
    present = table_rows(table) if table else {}
    return HEADER + ''.join(
        row(spec, present[spec.name][-1] if len(present.get(spec.name, ())) == 6 else None)
        + '\n' for spec in specs(node))


def problems(root: Path = REPO) -> list[str]:
    """Return what differs between the READMEs under ``root`` and the specs, one line each."""
    found = []
    for node, (_, _, readme) in NODES.items():
        text = (root / readme).read_text()
        span = find_table(text, node)
        if span is None:
            found.append(f'{readme}: no parameter table of {node}')
            continue
        table, before = text[span[0]:span[1]], len(found)
        present, wanted = table_rows(table), table_rows(render(node, table))
        for name in present.keys() - wanted.keys():
            found.append(f'{readme}: {name} is no parameter of {node}')
        for name, cells in wanted.items():
            if name not in present:
                found.append(f'{readme}: {node} parameter {name} has no row')
            elif present[name][:5] != cells[:5]:
                found.append(f'{readme}: {node} {name}: README {present[name][1:5]}, '
                             f'spec {cells[1:5]}')
        if len(found) == before and table != render(node, table):
            found.append(f'{readme}: {node} table not in the spec order or layout')
    for readme in sorted({readme for _, _, readme in NODES.values()}):
        for marker in _MARKER.finditer((root / readme).read_text()):
            if NODES.get(marker.group(1), (None,) * 3)[2] != readme:
                found.append(f'{readme}: table of {marker.group(1)}, a node of another '
                             f'package or none')
    return found


def update(root: Path = REPO) -> list[str]:
    """Rewrite the stale tables of the READMEs under ``root``; return those written."""
    written = []
    for readme in sorted({readme for _, _, readme in NODES.values()}):
        path = root / readme
        text = original = path.read_text()
        for node in (node for node, entry in NODES.items() if entry[2] == readme):
            span = find_table(text, node)
            if span is None:
                raise SystemExit(f'{readme}: add the line "<!-- parameters of {node}: '
                                 f'scripts/parameter_tables.py -->" where its table goes')
            text = text[:span[0]] + render(node, text[span[0]:span[1]]) + text[span[1]:]
        if text != original:
            path.write_text(text)
            written.append(readme)
    return written


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='only list the differences (exit 1 if any)')
    args = parser.parse_args(argv)
    if args.check:
        found = problems()
        print('\n'.join(found) or 'parameter tables up to date')
        return 1 if found else 0
    for readme in update():
        print(f'updated {readme}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
