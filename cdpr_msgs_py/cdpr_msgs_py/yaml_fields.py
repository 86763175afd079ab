"""The one set of YAML field validators every loader of the repo uses.

Every error is a :class:`ConfigError` whose message starts with the dotted path of the field,
e.g. ``cables.4.exit: expected 3 numbers, got 2``. Values must be finite. Each ``get_*`` reads
``node[key]`` (``path`` is the dotted path of ``node``; '' at the top level) and each ``to_*``
validates a value already in hand (e.g. a list item) at ``path``.
"""

from collections.abc import Iterable, Mapping, Sequence
import difflib
import math
from pathlib import Path
import re

import numpy as np
import yaml


class ConfigError(ValueError):
    """A configuration value is missing, malformed or out of range.

    ``field`` is the dotted path ('' for the whole document) and ``problem`` the reason.
    """

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f'{field}: {problem}' if field else problem)


class _Required:
    def __repr__(self):
        return 'REQUIRED'


#: default meaning "the key must be present"
REQUIRED = _Required()

# YAML 1.1 (PyYAML) reads ``1e-3`` as a string; accept the YAML 1.2 float forms as numbers.
_FLOAT_PATTERN = re.compile(r"""^[-+]?(?:
    [0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
   |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
   |[0-9][0-9_]*[eE][-+]?[0-9]+
   |\.(?:inf|Inf|INF)
   |\.(?:nan|NaN|NAN))$""", re.X)


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that reads ``1e-3`` as a float and refuses duplicate keys."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, (str, int, float, bool)) and key in seen:
                mark = key_node.start_mark
                raise yaml.constructor.ConstructorError(
                    None, None,
                    f'duplicate key {key!r} (first at line {seen[key] + 1})', mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float', _FLOAT_PATTERN, list('-+0123456789.'))


def join_path(path: str, key) -> str:
    """Return the dotted path of ``key`` below ``path`` ('' is the top level)."""
    return f'{path}.{key}' if path else str(key)


def parse_yaml_text(text: str, source: str = '<string>'):
    """Parse YAML ``text``; a syntax error becomes ``source:line:column: ...``."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (SafeLoader subclass)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f'{source}:{mark.line + 1}:{mark.column + 1}' if mark else source
        problem = error.problem or error.context or 'invalid YAML'
        raise ConfigError('', f'{where}: YAML syntax error: {problem}') from None
    except yaml.YAMLError as error:
        raise ConfigError('', f'{source}: YAML error: {error}') from None


def load_yaml_mapping(path) -> dict:
    """Read the YAML file ``path`` whose top level must be a mapping.

    Missing files, YAML syntax errors (with line and column) and a non-mapping document raise
    :class:`ConfigError` naming the file.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise ConfigError('', f'{file}: no such file') from None
    except IsADirectoryError:
        raise ConfigError('', f'{file}: is a directory, expected a YAML file') from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError('', f'{file}: cannot read: {error}') from None
    data = parse_yaml_text(text, str(file))
    if data is None:
        raise ConfigError('', f'{file}: empty document, expected a mapping')
    if not isinstance(data, dict):
        raise ConfigError('', f'{file}: expected a mapping at the top level, '
                              f'got {_describe(data)}')
    return data


def _describe(value) -> str:
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return f'boolean {value}'.lower()
    if isinstance(value, Mapping):
        return 'a mapping'
    if isinstance(value, (list, tuple)):
        return f'a list of {len(value)}'
    return repr(value)


def _lookup(node, key, path: str, default):
    """Return (value, field path, found) of ``node[key]``."""
    if not isinstance(node, Mapping):
        raise ConfigError(path, f'expected a mapping, got {_describe(node)}')
    field = join_path(path, key)
    if key in node:
        return node[key], field, True
    if default is REQUIRED:
        raise ConfigError(field, 'required field is missing')
    return default, field, False


def reject_unknown_keys(node: Mapping, allowed: Iterable[str], path: str = '') -> None:
    """Refuse keys of ``node`` not in ``allowed``, suggesting the closest allowed key."""
    if not isinstance(node, Mapping):
        raise ConfigError(path, f'expected a mapping, got {_describe(node)}')
    allowed = list(allowed)
    for key in node:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"did you mean '{close[0]}'? " if close else ''
            raise ConfigError(join_path(path, key),
                              f'unknown key ({hint}allowed: {", ".join(allowed)})')


def to_mapping(value, path: str) -> dict:
    """Validate that ``value`` is a mapping."""
    if not isinstance(value, Mapping):
        raise ConfigError(path, f'expected a mapping, got {_describe(value)}')
    return value


def to_list(value, path: str, min_length: int = 0) -> list:
    """Validate that ``value`` is a list of at least ``min_length`` items."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(path, f'expected a list, got {_describe(value)}')
    if len(value) < min_length:
        raise ConfigError(path, f'expected at least {min_length} items, got {len(value)}')
    return list(value)


def _check_range(number, path: str,
                 min, max, min_exclusive, max_exclusive):  # noqa: A002 (public keyword names)
    if min is not None and number < min:
        raise ConfigError(path, f'must be >= {min}, got {number}')
    if max is not None and number > max:
        raise ConfigError(path, f'must be <= {max}, got {number}')
    if min_exclusive is not None and number <= min_exclusive:
        raise ConfigError(path, f'must be > {min_exclusive}, got {number}')
    if max_exclusive is not None and number >= max_exclusive:
        raise ConfigError(path, f'must be < {max_exclusive}, got {number}')


def to_number(value, path: str,
              min=None, max=None,  # noqa: A002 (public keyword names)
              min_exclusive=None, max_exclusive=None) -> float:
    """Validate a finite real number (int or float, not bool) within the bounds; as float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, f'expected a number, got {_describe(value)}')
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(path, f'expected a finite number, got {value}')
    _check_range(number, path, min, max, min_exclusive, max_exclusive)
    return number


def to_int(value, path: str, min=None, max=None) -> int:  # noqa: A002 (public keyword names)
    """Validate an integer (not bool; 3.0 is refused) within [min, max]."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(path, f'expected an integer, got {_describe(value)}')
    _check_range(value, path, min, max, None, None)
    return int(value)


def to_str(value, path: str, choices: Sequence[str] | None = None,
           allow_empty: bool = False) -> str:
    """Validate a string, optionally one of ``choices``."""
    if not isinstance(value, str):
        raise ConfigError(path, f'expected a string, got {_describe(value)}')
    if choices is not None and value not in choices:
        raise ConfigError(path, f'expected one of {", ".join(choices)}, got {value!r}')
    if not allow_empty and not value:
        raise ConfigError(path, 'expected a non-empty string')
    return value


def to_bool(value, path: str) -> bool:
    """Validate a boolean (YAML true/false; 0/1 and strings are refused)."""
    if not isinstance(value, bool):
        raise ConfigError(path, f'expected true or false, got {_describe(value)}')
    return value


def to_vector(value, path: str, length: int | None = None,
              min=None, max=None) -> np.ndarray:  # noqa: A002 (public keyword names)
    """Validate a list of finite numbers (of ``length`` if given); as a float64 array."""
    if not isinstance(value, (list, tuple)):
        what = f'{length} numbers' if length is not None else 'a list of numbers'
        raise ConfigError(path, f'expected {what}, got {_describe(value)}')
    if length is not None and len(value) != length:
        raise ConfigError(path, f'expected {length} numbers, got {len(value)}')
    return np.array([to_number(item, join_path(path, index), min=min, max=max)
                     for index, item in enumerate(value)], dtype=np.float64)


def to_matrix(value, path: str, shape: tuple[int | None, int]) -> np.ndarray:
    """Validate a list of rows of finite numbers of ``shape`` (rows may be None: any)."""
    rows, columns = shape
    items = to_list(value, path)
    if rows is not None and len(items) != rows:
        raise ConfigError(path, f'expected {rows} rows, got {len(items)}')
    matrix = np.empty((len(items), columns), dtype=np.float64)
    for index, row in enumerate(items):
        matrix[index] = to_vector(row, join_path(path, index), columns)
    return matrix


def get_mapping(node: Mapping, key: str, path: str = '', default=REQUIRED):
    """Return ``node[key]`` validated as a mapping (``default`` when absent, if given)."""
    value, field, found = _lookup(node, key, path, default)
    return to_mapping(value, field) if found else value


def get_list(node: Mapping, key: str, path: str = '', default=REQUIRED, min_length: int = 0):
    """Return ``node[key]`` validated as a list (``default`` when absent, if given)."""
    value, field, found = _lookup(node, key, path, default)
    return to_list(value, field, min_length) if found else value


def get_number(node: Mapping, key: str, path: str = '',
               min=None, max=None,  # noqa: A002 (public keyword names)
               default=REQUIRED, min_exclusive=None, max_exclusive=None):
    """Return ``node[key]`` as a finite float in the bounds (``default`` when absent)."""
    value, field, found = _lookup(node, key, path, default)
    if not found:
        return value
    return to_number(value, field, min, max, min_exclusive, max_exclusive)


def get_int(node: Mapping, key: str, path: str = '',
            min=None, max=None, default=REQUIRED):  # noqa: A002 (public keyword names)
    """Return ``node[key]`` as an int in [min, max] (``default`` when absent)."""
    value, field, found = _lookup(node, key, path, default)
    return to_int(value, field, min, max) if found else value


def get_str(node: Mapping, key: str, path: str = '', choices: Sequence[str] | None = None,
            default=REQUIRED, allow_empty: bool = False):
    """Return ``node[key]`` as a string, one of ``choices`` if given (``default`` when absent)."""
    value, field, found = _lookup(node, key, path, default)
    return to_str(value, field, choices, allow_empty) if found else value


def get_bool(node: Mapping, key: str, path: str = '', default=REQUIRED):
    """Return ``node[key]`` as a bool (``default`` when absent)."""
    value, field, found = _lookup(node, key, path, default)
    return to_bool(value, field) if found else value


def get_vector(node: Mapping, key: str, path: str = '', length: int | None = None,
               default=REQUIRED, min=None, max=None):  # noqa: A002 (public keyword names)
    """Return ``node[key]`` as a float64 array of ``length`` finite numbers."""
    value, field, found = _lookup(node, key, path, default)
    if not found:
        return value if value is None else np.array(value, dtype=np.float64)
    return to_vector(value, field, length, min, max)


def get_matrix(node: Mapping, key: str, path: str = '', shape: tuple = (None, 3),
               default=REQUIRED):
    """Return ``node[key]`` as a float64 matrix of ``shape`` (list of rows)."""
    value, field, found = _lookup(node, key, path, default)
    if not found:
        return value if value is None else np.array(value, dtype=np.float64)
    return to_matrix(value, field, shape)
