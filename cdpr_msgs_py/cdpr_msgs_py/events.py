"""Event output (docs/INTERFACES.md §7): one JSON object per line, plus atomic writes.

The events go to ``events.jsonl``.

Each event has ``t`` (seconds of trajectory time, >= 0), ``event`` (its kind), the fields its
kind requires (:data:`EVENT_FIELDS`) and any extra JSON fields. Cable numbers are 1..8. Fields
may be added, not renamed. Every file the project writes goes through :func:`atomic_write_text`
/ :func:`write_json_atomic` (temp file + os.replace) or, for events, :class:`EventWriter` (one
``write()`` per whole line on an O_APPEND descriptor, so a crash never leaves half a line and
two processes can share one file).
"""

import json
import math
import os
from pathlib import Path
import tempfile

from cdpr_msgs_py.names import N_CABLES
import numpy as np


class EventError(ValueError):
    """An event does not follow the schema; the message names the field."""


def _cable(value, field):
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= N_CABLES:
        raise EventError(f'{field}: expected a cable number 1..{N_CABLES}, got {value!r}')
    return value


def _number(value, field):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise EventError(f'{field}: expected a number, got {value!r}')
    if not math.isfinite(value):
        raise EventError(f'{field}: expected a finite number, got {value!r}')
    return value


def _non_negative(value, field):
    if _number(value, field) < 0:
        raise EventError(f'{field}: expected >= 0, got {value!r}')
    return value


def _vector8(value, field):
    if not isinstance(value, list) or len(value) != N_CABLES:
        got = f'{len(value)} values' if isinstance(value, list) else repr(value)
        raise EventError(f'{field}: expected a list of {N_CABLES} numbers, got {got}')
    for index, item in enumerate(value):
        _number(item, f'{field}[{index}]')
    return value


def _strategy(value, field):
    if isinstance(value, bool) or not isinstance(value, int) or value not in (1, 2):
        raise EventError(f'{field}: expected strategy 1 or 2, got {value!r}')
    return value


def _severity(value, field):
    if value not in ('minor', 'severe'):
        raise EventError(f"{field}: expected 'minor' or 'severe', got {value!r}")
    return value


def _text(value, field):
    if not isinstance(value, str) or not value:
        raise EventError(f'{field}: expected a non-empty string, got {value!r}')
    return value


#: required fields (and their checks) of each event kind
EVENT_FIELDS = {
    'collision_detected': {'cable_max_dtau': _cable, 'dtau_max': _number},
    'cable_identified': {'cable': _cable, 'g': _vector8, 'dtau': _vector8,
                         'cable_max_dtau': _cable},
    'cable_renamed': {'cable': _cable, 'renamed_from': _cable},
    'classified': {'cable': _cable, 'severity': _severity, 'f_eq': _non_negative},
    'management_started': {'cable': _cable, 'strategy': _strategy},
    'management_transferred': {'cable': _cable, 'from_cable': _cable},
    'release_limited': {'cable': _cable, 'tau_floor': _non_negative},
    'escalated': {'cable': _cable, 'from_strategy': _strategy, 'to_strategy': _strategy},
    'payout_stopped': {'cable': _cable, 'payout_m': _non_negative, 'excess_n': _number},
    'collision_ended': {'cable': _cable},
    'recovered': {'cable': _cable},
    'sensor_fault': {'cable': _cable, 'kind': _text},
    'sensor_recovered': {'cable': _cable, 'kind': _text, 'duration': _non_negative},
}
EVENT_KINDS = tuple(EVENT_FIELDS)


def to_jsonable(value):
    """Return ``value`` with NumPy scalars / arrays and tuples turned into JSON types."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [to_jsonable(item) for item in value]
    if isinstance(value, dict):
        return {key: to_jsonable(item) for key, item in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value


def validate_event(event) -> dict:
    """Check ``event`` against the schema and return it; raise EventError naming the field."""
    if not isinstance(event, dict):
        raise EventError(f'expected a JSON object, got {type(event).__name__}')
    for key in ('t', 'event'):
        if key not in event:
            raise EventError(f'{key}: required field is missing')
    _non_negative(event['t'], 't')
    kind = event['event']
    if kind not in EVENT_FIELDS:
        raise EventError(f'event: unknown kind {kind!r} (known: {", ".join(EVENT_KINDS)})')
    for field, check in EVENT_FIELDS[kind].items():
        if field not in event:
            raise EventError(f'{field}: required by {kind} but missing')
        check(event[field], field)
    try:
        json.dumps(event, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise EventError(f'not serialisable as strict JSON: {error}') from None
    return event


def make_event(kind: str, t: float, /, **fields) -> dict:
    """Return the validated event ``{'t', 'event', required fields..., extra fields...}``.

    NumPy values are converted (arrays -> lists, scalars -> Python numbers).
    """
    if 'event' in fields:
        raise EventError('event: give the kind as the first argument, not as a field')
    event = {'t': to_jsonable(t), 'event': kind}
    event.update((key, to_jsonable(value)) for key, value in fields.items())
    return validate_event(event)


def event_line(event: dict) -> str:
    """Return the validated event as one compact JSON line (with the newline)."""
    return json.dumps(validate_event(event), allow_nan=False, separators=(', ', ': ')) + '\n'


class EventWriter:
    """Append events to a JSON-lines file, one whole line per ``os.write`` (O_APPEND).

    ``truncate=True`` empties the file first; by default events are appended, so several
    writers (e.g. monitor and arbiter) may share one file.
    """

    def __init__(self, path, truncate: bool = False):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | (os.O_TRUNC if truncate else 0)
        self._fd = os.open(self.path, flags, 0o644)
        self.count = 0

    def write(self, event: dict) -> dict:
        """Validate and append ``event`` (NumPy values converted); return it."""
        if self._fd is None:
            raise ValueError(f'{self.path}: event writer is closed')
        event = to_jsonable(event)
        data = event_line(event).encode('utf-8')
        written = os.write(self._fd, data)
        while written < len(data):  # only on a full disk or a signal; keeps the line whole
            written += os.write(self._fd, data[written:])
        self.count += 1
        return event

    def emit(self, kind: str, t: float, /, **fields) -> dict:
        """Make, validate and append an event; return it."""
        return self.write(make_event(kind, t, **fields))

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def _refuse_constant(name):
    raise ValueError(f'{name} is not allowed')


def read_events(path) -> list[dict]:
    """Read and validate a JSON-lines event file; errors read ``events.jsonl:12: ...``."""
    file = Path(path)
    events = []
    try:
        text = file.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise EventError(f'{file}: no such file') from None
    except UnicodeDecodeError as error:
        raise EventError(f'{file}: not UTF-8 text: {error}') from None
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            raise EventError(f'{file}:{number}: empty line')
        try:
            event = json.loads(line, parse_constant=_refuse_constant)
        except ValueError as error:
            raise EventError(f'{file}:{number}: invalid JSON: {error}') from None
        try:
            events.append(validate_event(event))
        except EventError as error:
            raise EventError(f'{file}:{number}: {error}') from None
    return events


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temp file in the same folder and os.replace."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=target.parent, prefix=f'.{target.name}.',
                                             suffix='.tmp')
    try:
        with os.fdopen(descriptor, 'wb') as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return target


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (temp file + os.replace)."""
    return atomic_write_bytes(path, text.encode('utf-8'))


def write_json_atomic(path, obj, indent: int | None = 2) -> Path:
    """Write ``obj`` as strict JSON (no NaN; NumPy values converted) to ``path`` atomically."""
    try:
        text = json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)
    except ValueError as error:
        raise ValueError(f'{path}: cannot write non-finite number as JSON: {error}') from None
    return atomic_write_text(path, text + '\n')
