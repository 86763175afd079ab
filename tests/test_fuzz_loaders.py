"""Property-based fuzzing of every YAML loader with mutated versions of the shipped files.

A mutation drops a key, replaces a value by one of the wrong type / non-finite / wrong length,
or replaces the whole text by garbage. The loader must then either accept the document (some
mutations stay valid) or raise ``ConfigError`` whose message names a field (or, for the whole
document, the file) -- never any other exception.
"""

import math
from pathlib import Path

from cdpr_control.robot import load_robot
from cdpr_control.trajectory import Trajectory
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_msgs_py.paths import config_file, resolve_named
from cdpr_msgs_py.scenario import load_scenario
from cdpr_msgs_py.yaml_fields import ConfigError
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import pytest
import yaml

ROBOT = load_robot(resolve_named('robot', 'craft'))
ROOT = Path(__file__).resolve().parents[1]
HOLD_START = ROOT / 'cdpr_bringup' / 'scenarios' / 'trajectories' / 'hold_start.yaml'

#: (label, shipped file, loader) for every YAML loader of the repo
LOADERS = {
    'robot': (config_file('cdpr_bringup', 'craft.yaml'), load_robot),
    'scenario': (resolve_named('scenario', 'fig8_minor_s1'), load_scenario),
    'trajectory': (HOLD_START, lambda path: Trajectory.load(path, ROBOT)),
    'trajectory_8phase': (resolve_named('trajectory', 'craft_8phase'),
                          lambda path: Trajectory.load(path, ROBOT)),
    'hardware': (config_file('cdpr_hw_bridge', 'mock_hardware.yaml'), load_hardware),
}
FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

BAD_VALUES = st.one_of(
    st.sampled_from([None, '', 'garbage', True, [], {}, [1.0, 2.0], [[1.0], [2.0, 3.0]],
                     math.nan, math.inf, -math.inf, -1e300, 1e300, 0, -1, {'x': 1}]),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=10),
    st.text(max_size=12),
    st.integers(min_value=-10 ** 6, max_value=10 ** 6),
    st.floats(allow_nan=True, allow_infinity=True),
)


def _paths(node, prefix=()):
    """Every (path, value) inside a parsed YAML document (mappings and lists)."""
    items = (node.items() if isinstance(node, dict)
             else enumerate(node) if isinstance(node, list) else ())
    for key, value in items:
        yield prefix + (key,)
        yield from _paths(value, prefix + (key,))


def _mutate(doc, path, action, value):
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if action == 'drop':
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return doc


def _check_error(error: ConfigError, path: Path) -> None:
    message = str(error)
    assert message.strip(), 'empty error message'
    if error.field:
        assert message.startswith(f'{error.field}: '), message
    else:
        assert str(path) in message, f'whole-document error does not name the file: {message}'


def _load_or_config_error(loader, path: Path) -> None:
    try:
        loader(path)
    except ConfigError as error:
        _check_error(error, path)


@pytest.mark.parametrize('label', sorted(LOADERS))
def test_shipped_file_loads(label):
    path, loader = LOADERS[label]
    loader(path)


@pytest.mark.parametrize('label', sorted(LOADERS))
@FUZZ
@given(data=st.data())
def test_mutated_file_gives_config_error_naming_a_field(label, data, tmp_path):
    source, loader = LOADERS[label]
    doc = yaml.safe_load(source.read_text())
    paths = list(_paths(doc))
    path = data.draw(st.sampled_from(paths), label='path')
    action = data.draw(st.sampled_from(['drop', 'replace']), label='action')
    value = data.draw(BAD_VALUES, label='value') if action == 'replace' else None
    target = tmp_path / source.name
    target.write_text(yaml.safe_dump(_mutate(doc, path, action, value)))
    _load_or_config_error(loader, target)


@pytest.mark.parametrize('label', sorted(LOADERS))
@FUZZ
@given(text=st.one_of(
    st.text(max_size=200),
    st.binary(max_size=200).map(lambda b: b.decode('latin-1')),
    st.sampled_from(['- 1\n- 2\n', 'a: [1, 2\n', 'a: b: c\n', '{', '42', '~', 'x: 1\nx: 2\n',
                     '\t- bad', 'key: !!python/object:os.system ls\n'])))
def test_garbage_yaml_gives_config_error(label, text, tmp_path):
    source, loader = LOADERS[label]
    target = tmp_path / source.name
    target.write_text(text, encoding='utf-8', errors='surrogatepass')
    _load_or_config_error(loader, target)


@pytest.mark.parametrize('label', sorted(LOADERS))
@FUZZ
@given(cut=st.floats(min_value=0.0, max_value=1.0))
def test_truncated_file_gives_config_error(label, cut, tmp_path):
    source, loader = LOADERS[label]
    text = source.read_text()
    target = tmp_path / source.name
    target.write_text(text[:int(len(text) * cut)])
    _load_or_config_error(loader, target)


@pytest.mark.parametrize('label', sorted(set(LOADERS) - {'scenario'}))
def test_missing_file_and_directory_give_config_error(label, tmp_path):
    _source, loader = LOADERS[label]
    for path in (tmp_path / 'missing.yaml', tmp_path):
        with pytest.raises(ConfigError) as caught:
            loader(path)
        _check_error(caught.value, path)


def test_missing_scenario_names_the_kind(tmp_path):
    """load_scenario resolves names first: a missing path is the resolver's typed error."""
    for path in (tmp_path / 'missing.yaml', 'no_such_scenario', tmp_path):
        with pytest.raises((ConfigError, FileNotFoundError), match='^scenario: '):
            load_scenario(path)
