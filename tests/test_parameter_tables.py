"""One source per parameter: the README tables equal the nodes' ParameterSpec lists.

The tables come from ``scripts/parameter_tables.py``; the specs take their defaults from the core
dataclasses they configure, and what a spec admits the core accepts. No node is started.
"""

import dataclasses
import importlib.util
from pathlib import Path
import re
import shutil
import subprocess
import sys

from cdpr_collision.arbiter_core import ArbiterParams
from cdpr_collision.monitor_core import MonitorParams
from cdpr_collision.sensor_health import SensorHealthParams
from cdpr_control.joint_control import JointGains
import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / 'scripts' / 'parameter_tables.py'
_loader = importlib.util.spec_from_file_location('parameter_tables', SCRIPT)
tables = importlib.util.module_from_spec(_loader)
_loader.loader.exec_module(tables)
FIX = f'run: .venv/bin/python {SCRIPT.relative_to(REPO)}'
#: node -> (core parameter dataclass, prefix of its fields' parameter names) it configures
CORES = {
    'controller': ((JointGains, 'gains.'),),
    'monitor': ((MonitorParams, ''), (SensorHealthParams, '')),
    'arbiter': ((ArbiterParams, ''),),
}


def _by_name(node: str) -> dict:
    return {spec.name: spec for spec in tables.specs(node)}


def _core_fields():
    return [(node, params_class, prefix, field)
            for node, cores in CORES.items() for params_class, prefix in cores
            for field in dataclasses.fields(params_class)]


def test_importing_the_spec_lists_needs_no_ros_graph():
    code = ('import sys; sys.path.insert(0, "scripts"); import parameter_tables as t, rclpy; '
            'count = sum(len(t.specs(node)) for node in t.NODES); '
            'assert not rclpy.ok(), "rclpy was initialised"; print(count)')
    run = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert int(run.stdout) > 50


def test_every_readme_table_equals_its_node_specs():
    assert tables.problems() == [], FIX


@pytest.mark.parametrize('node, params_class, prefix, field', _core_fields(),
                         ids=lambda value: getattr(value, 'name', str(value)))
def test_every_core_field_has_a_spec_with_its_default(node, params_class, prefix, field):
    spec = _by_name(node).get(prefix + field.name)
    assert spec is not None, f'{node}: {params_class.__name__}.{field.name} has no spec'
    assert type(spec.default) is type(field.default) and spec.default == field.default, (
        f'{node} {spec.name}: spec {spec.default!r}, core {field.default!r}')


@pytest.mark.parametrize('node, params_class, prefix, field', _core_fields(),
                         ids=lambda value: getattr(value, 'name', str(value)))
def test_the_bounds_and_choices_of_a_spec_pass_the_core_checks(node, params_class, prefix,
                                                               field):
    """Each alone, on the defaults.

    A value refused only together with another parameter's (the message names that one) is refused
    by the node (``node_common.core_check``).
    """
    spec = _by_name(node)[prefix + field.name]
    values = [type(spec.default)(bound) for bound in (spec.min, spec.max) if bound is not None]
    for value in values + list(spec.choices or ()):
        try:
            dataclasses.replace(params_class(), **{field.name: value})
        except ValueError as error:
            assert not re.match(rf'({re.escape(spec.name)}|{field.name}):', str(error)), (
                f'{node} {spec.name} = {value!r} is admitted by the spec but refused: {error}')


def test_the_monitor_excludes_a_cable_as_long_as_the_arbiter_recovers_it():
    assert (_by_name('monitor')['recovery_time_s'].default
            == _by_name('arbiter')['recovery_time_s'].default)


def _doc_value(text: str):
    text = text.strip().strip('`').replace('−', '-')
    if text in ("''", ''):
        return ''
    if text in ('true', 'false'):
        return text == 'true'
    try:
        return float(text)
    except ValueError:
        return text


def _interface_rows():
    """(nodes, names, defaults) of the rows of INTERFACES.md section 10."""
    text = (REPO / 'docs' / 'INTERFACES.md').read_text()
    section = text.split('\n## 10.', 1)[1].split('\n## ', 1)[0]
    for line in section.splitlines():
        cells = [cell.strip() for cell in re.split(r'(?<!\\)\|', line)[1:-1]]
        if len(cells) == 5 and cells[1].startswith('`'):
            yield ([node.strip() for node in cells[0].split(',')],
                   re.findall(r'`([^`]+)`', cells[1]), cells[2].split(' / '))


def test_the_interface_parameter_table_names_existing_parameters_with_their_defaults():
    wrong = []
    rows = list(_interface_rows())
    assert len(rows) > 20
    for nodes, names, defaults in rows:
        assert len(names) == len(defaults), (names, defaults)
        for node in nodes:
            specs = _by_name(node)
            for name, default in zip(names, defaults):
                spec = specs.get(name)
                documented = _doc_value(default)
                if spec is None:
                    wrong.append(f'{node} has no parameter {name}')
                elif (documented != spec.default if isinstance(spec.default, (bool, str))
                      else documented != float(spec.default)):
                    wrong.append(f'{node} {name}: INTERFACES.md {default}, spec {spec.default!r}')
    assert wrong == []


def test_the_script_finds_and_fixes_what_drifted(tmp_path):
    for _, _, readme in tables.NODES.values():
        (tmp_path / readme).parent.mkdir(exist_ok=True)
        shutil.copy(REPO / readme, tmp_path / readme)
    readme = tmp_path / 'cdpr_collision' / 'README.md'
    text = readme.read_text()
    threshold = next(line for line in text.splitlines()
                     if line.startswith('| `detection_threshold_n` |'))
    cells = threshold.split(' | ')
    cells[1] = drifted = repr(_by_name('monitor')['detection_threshold_n'].default + 1.0)
    text = text.replace(threshold, ' | '.join(cells)).replace('| `alpha` |', '| `beta` |')
    readme.write_text(text)
    found = tables.problems(tmp_path)
    assert any('monitor detection_threshold_n' in line and drifted in line for line in found)
    assert any('beta is no parameter of arbiter' in line for line in found)
    assert any('arbiter parameter alpha has no row' in line for line in found)
    assert tables.update(tmp_path) == ['cdpr_collision/README.md']
    assert tables.problems(tmp_path) == []
    assert threshold in readme.read_text()      # default restored, meaning kept
