"""YAML field validators: every error names the dotted field path."""

import math

from cdpr_msgs_py import yaml_fields as yf
from cdpr_msgs_py.yaml_fields import ConfigError
from hypothesis import given
from hypothesis import strategies as st
import numpy as np
import pytest


def test_config_error_is_a_value_error_with_field_first():
    error = ConfigError('cables.4.exit', 'expected 3 numbers, got 2')
    assert isinstance(error, ValueError)
    assert str(error) == 'cables.4.exit: expected 3 numbers, got 2'
    assert error.field == 'cables.4.exit'


def test_vector_wrong_length_names_nested_field():
    document = yf.parse_yaml_text('cables:\n  - {exit: [0, 1, 2]}\n  - {exit: [0, 1]}\n')
    cables = yf.get_list(document, 'cables')
    assert np.array_equal(yf.get_vector(cables[0], 'exit', 'cables.0', 3), [0, 1, 2])
    with pytest.raises(ConfigError, match=r'^cables\.1\.exit: expected 3 numbers, got 2$'):
        yf.get_vector(cables[1], 'exit', 'cables.1', 3)


def test_vector_item_not_a_number_names_the_item():
    with pytest.raises(ConfigError, match=r'^a\.v\.1: expected a number'):
        yf.get_vector({'v': [1, 'x', 3]}, 'v', 'a', 3)


@pytest.mark.parametrize('value, match', [
    ('1.5', 'expected a number'),
    (True, 'expected a number'),
    (None, 'expected a number, got null'),
    (float('nan'), 'expected a finite number'),
    (float('inf'), 'expected a finite number'),
    (-1.0, 'must be >= 0'),
    (11, 'must be <= 10'),
])
def test_bad_numbers_are_refused(value, match):
    with pytest.raises(ConfigError, match=rf'^robot\.mass: {match}'):
        yf.get_number({'mass': value}, 'mass', 'robot', min=0, max=10)


def test_exclusive_bounds():
    with pytest.raises(ConfigError, match=r'^x: must be > 0'):
        yf.get_number({'x': 0}, 'x', min_exclusive=0)
    with pytest.raises(ConfigError, match=r'^x: must be < 1'):
        yf.get_number({'x': 1.0}, 'x', max_exclusive=1)
    assert yf.get_number({'x': 0.5}, 'x', min_exclusive=0, max_exclusive=1) == 0.5


def test_missing_and_default():
    with pytest.raises(ConfigError, match=r'^winch\.radius: required field is missing$'):
        yf.get_number({}, 'radius', 'winch')
    assert yf.get_number({}, 'radius', 'winch', default=0.02) == 0.02
    assert yf.get_vector({}, 'v', default=None) is None
    assert yf.get_str({}, 's', default='a') == 'a'


def test_node_not_a_mapping():
    with pytest.raises(ConfigError, match=r'^cables\.2: expected a mapping, got a list of 2'):
        yf.get_number([1, 2], 'x', 'cables.2')


def test_int_str_bool():
    assert yf.get_int({'n': 3}, 'n', min=1, max=8) == 3
    with pytest.raises(ConfigError, match=r'^n: expected an integer, got 3.0'):
        yf.get_int({'n': 3.0}, 'n')
    with pytest.raises(ConfigError, match=r'^n: must be <= 8, got 9'):
        yf.get_int({'n': 9}, 'n', max=8)
    with pytest.raises(ConfigError, match=r"^mode: expected one of auto, off, got 'on'"):
        yf.get_str({'mode': 'on'}, 'mode', choices=('auto', 'off'))
    with pytest.raises(ConfigError, match=r'^flag: expected true or false, got 1'):
        yf.get_bool({'flag': 1}, 'flag')
    assert yf.get_bool({'flag': False}, 'flag') is False


def test_matrix_shape():
    value = yf.get_matrix({'m': [[1, 2, 3], [4, 5, 6]]}, 'm', shape=(2, 3))
    assert value.shape == (2, 3)
    with pytest.raises(ConfigError, match=r'^m\.1: expected 3 numbers, got 2'):
        yf.get_matrix({'m': [[1, 2, 3], [4, 5]]}, 'm', shape=(2, 3))


def test_unknown_key_with_suggestion():
    with pytest.raises(ConfigError, match=r'^collisions\.0\.durration: unknown key '
                                          r"\(did you mean 'duration'\?"):
        yf.reject_unknown_keys({'durration': 1}, ('start', 'duration'), 'collisions.0')
    yf.reject_unknown_keys({'start': 1}, ('start', 'duration'))


def test_load_yaml_mapping_errors(tmp_path):
    missing = tmp_path / 'nope.yaml'
    with pytest.raises(ConfigError, match='nope.yaml: no such file'):
        yf.load_yaml_mapping(missing)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('a: 1\nb: [1, 2\nc: 3\n')
    with pytest.raises(ConfigError, match=r'broken\.yaml:\d+:\d+: YAML syntax error'):
        yf.load_yaml_mapping(broken)
    listing = tmp_path / 'list.yaml'
    listing.write_text('- 1\n- 2\n')
    with pytest.raises(ConfigError, match='expected a mapping at the top level'):
        yf.load_yaml_mapping(listing)
    duplicate = tmp_path / 'dup.yaml'
    duplicate.write_text('a: 1\nb: 2\na: 3\n')
    with pytest.raises(ConfigError, match=r"dup\.yaml:3:1: .*duplicate key 'a'"):
        yf.load_yaml_mapping(duplicate)
    empty = tmp_path / 'empty.yaml'
    empty.write_text('# nothing\n')
    with pytest.raises(ConfigError, match='empty document'):
        yf.load_yaml_mapping(empty)


def test_exponent_floats_are_numbers(tmp_path):
    file = tmp_path / 'f.yaml'
    file.write_text('a: 1e-3\nb: -2E+2\nc: 7\nd: 2.5\ne: "1e-3"\n')
    data = yf.load_yaml_mapping(file)
    assert data == {'a': 0.001, 'b': -200.0, 'c': 7, 'd': 2.5, 'e': '1e-3'}
    assert isinstance(data['c'], int)


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=3, max_size=3))
def test_vector_round_trip(values):
    assert np.array_equal(yf.to_vector(values, 'p', 3), np.array(values))


@given(st.floats())
def test_to_number_accepts_exactly_finite(value):
    if math.isfinite(value):
        assert yf.to_number(value, 'x') == value
    else:
        with pytest.raises(ConfigError, match='^x: expected a finite number'):
            yf.to_number(value, 'x')
