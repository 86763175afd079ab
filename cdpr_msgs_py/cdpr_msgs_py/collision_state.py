"""Collision phase / severity codes and the latched collision state (a DiagnosticArray).

On the wire (docs/INTERFACES.md §3.4): one DiagnosticStatus named ``cdpr/collision``, level
OK when idle and WARN otherwise, ``message`` = phase, key/values ``phase``, ``cable`` (1..8,
0 = none),
``cable_max_dtau`` (1..8, 0 = none), ``severity``, ``strategy`` (0 = none, 1, 2),
``f_eq_norm`` [N], ``t_detected``, ``t_ended``, ``t`` (seconds of trajectory time, '' when not
set), and (optional keys, for a restarted arbiter to resume from) the management command the
monitor last heard for ``cable``: ``tau_max`` [N], ``feedback_factor``, ``delta_q`` [rad] ('' when
unknown). Floats are written with ``repr`` so they round-trip exactly.
"""

from dataclasses import dataclass
from enum import IntEnum
import math

from cdpr_msgs_py.convert import (
    LayoutError, NonFiniteError, ns_to_stamp, OutOfRangeError, stamp_to_ns
)
from cdpr_msgs_py.names import N_CABLES
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

STATUS_NAME = 'cdpr/collision'
STRATEGIES = (0, 1, 2)
VALUE_KEYS = ('phase', 'cable', 'cable_max_dtau', 'severity', 'strategy', 'f_eq_norm',
              't_detected', 't_ended', 't')
#: optional keys: the last management command heard for ``cable`` (absent in older bags)
MANAGEMENT_KEYS = ('tau_max', 'feedback_factor', 'delta_q')


class _LabelledCode(IntEnum):
    """An enum with a stable integer code and a lower-case label."""

    @property
    def label(self) -> str:
        """Return the lower-case name used on the wire and in events."""
        return self.name.lower()

    @classmethod
    def parse(cls, value):
        """Return the member for a member, its integer code or its label."""
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            try:
                return cls[value.upper()]
            except KeyError:
                pass
        elif isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            try:
                return cls(value)
            except ValueError:
                pass
        labels = ', '.join(f'{member.label} ({member.value})' for member in cls)
        raise ValueError(f'{cls.__name__.lower()}: expected one of {labels}, got {value!r}')


class Phase(_LabelledCode):
    """Phase of the collision handling (stable codes)."""

    IDLE = 0
    DETECTED = 1
    MANAGING = 2
    ENDED = 3
    RECOVERING = 4


class Severity(_LabelledCode):
    """Severity from the equivalent force f_eq (stable codes)."""

    NONE = 0
    MINOR = 1
    SEVERE = 2


def check_cable(value, field: str, allow_none: bool = True) -> int:
    """Validate a cable number 1..8 (0 = none when ``allow_none``)."""
    low = 0 if allow_none else 1
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise OutOfRangeError(field, f'{field}: expected an integer {low}..{N_CABLES}, '
                                     f'got {value!r}')
    if not low <= value <= N_CABLES:
        raise OutOfRangeError(field, f'{field}: expected {low}..{N_CABLES}, got {value}')
    return int(value)


def check_strategy(value, field: str = 'strategy') -> int:
    """Validate a strategy code 0 (none), 1 or 2."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or value not in STRATEGIES:
        raise OutOfRangeError(field, f'{field}: expected 0, 1 or 2, got {value!r}')
    return int(value)


def _optional_number(value, field: str):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OutOfRangeError(field, f'{field}: expected a number or None, got {value!r}')
    if not math.isfinite(value):
        raise NonFiniteError(field, f'{field} is {value}')
    return float(value)


@dataclass(frozen=True)
class CollisionState:
    """The collision state of the cell at ``stamp_ns`` [ns]; times in seconds of trajectory."""

    stamp_ns: int
    phase: Phase = Phase.IDLE
    cable: int = 0
    cable_max_dtau: int = 0
    severity: Severity = Severity.NONE
    strategy: int = 0
    f_eq_norm: float = 0.0
    t_detected: float | None = None
    t_ended: float | None = None
    t: float | None = None
    tau_max: float | None = None
    feedback_factor: float | None = None
    delta_q: float | None = None

    def __post_init__(self):
        if isinstance(self.stamp_ns, bool) or not isinstance(self.stamp_ns, (int, np.integer)):
            raise TypeError(f'stamp_ns: expected integer nanoseconds, got {self.stamp_ns!r}')
        object.__setattr__(self, 'stamp_ns', int(self.stamp_ns))
        object.__setattr__(self, 'phase', Phase.parse(self.phase))
        object.__setattr__(self, 'severity', Severity.parse(self.severity))
        object.__setattr__(self, 'cable', check_cable(self.cable, 'cable'))
        object.__setattr__(self, 'cable_max_dtau',
                           check_cable(self.cable_max_dtau, 'cable_max_dtau'))
        object.__setattr__(self, 'strategy', check_strategy(self.strategy))
        norm = _optional_number(self.f_eq_norm, 'f_eq_norm')
        if norm is None or norm < 0.0:
            raise OutOfRangeError('f_eq_norm', f'f_eq_norm: expected >= 0 N, got {norm!r}')
        object.__setattr__(self, 'f_eq_norm', norm)
        for field in ('t_detected', 't_ended', 't', *MANAGEMENT_KEYS):
            object.__setattr__(self, field, _optional_number(getattr(self, field), field))
        known = [getattr(self, field) is not None for field in MANAGEMENT_KEYS]
        if any(known) and not all(known):
            raise OutOfRangeError('tau_max', 'tau_max, feedback_factor, delta_q: expected all '
                                             'three or none')
        if self.tau_max is not None and self.tau_max <= 0.0:
            raise OutOfRangeError('tau_max', f'tau_max: expected > 0 N, got {self.tau_max}')
        if self.feedback_factor is not None and not 0.0 <= self.feedback_factor <= 1.0:
            raise OutOfRangeError('feedback_factor', 'feedback_factor: expected in [0, 1], '
                                                     f'got {self.feedback_factor}')

    @property
    def management(self) -> tuple[float, float, float] | None:
        """(tau_max [N], feedback_factor, delta_q [rad]) last heard for ``cable``, or None."""
        if self.tau_max is None:
            return None
        return self.tau_max, self.feedback_factor, self.delta_q

    @property
    def level(self) -> bytes:
        """Diagnostic level: OK when idle, WARN in every other phase."""
        return DiagnosticStatus.OK if self.phase is Phase.IDLE else DiagnosticStatus.WARN

    def to_msg(self, msg: DiagnosticArray | None = None) -> DiagnosticArray:
        """Fill ``msg`` (a new DiagnosticArray if None) with this state."""
        msg = DiagnosticArray() if msg is None else msg
        ns_to_stamp(self.stamp_ns, msg.header.stamp)
        text = {
            'phase': self.phase.label,
            'cable': str(self.cable),
            'cable_max_dtau': str(self.cable_max_dtau),
            'severity': self.severity.label,
            'strategy': str(self.strategy),
            'f_eq_norm': repr(self.f_eq_norm),
            't_detected': '' if self.t_detected is None else repr(self.t_detected),
            't_ended': '' if self.t_ended is None else repr(self.t_ended),
            't': '' if self.t is None else repr(self.t),
            **{key: '' if getattr(self, key) is None else repr(getattr(self, key))
               for key in MANAGEMENT_KEYS},
        }
        status = DiagnosticStatus(level=self.level, name=STATUS_NAME, message=self.phase.label,
                                  values=[KeyValue(key=key, value=text[key])
                                          for key in VALUE_KEYS + MANAGEMENT_KEYS])
        msg.status = [status]
        return msg

    @classmethod
    def from_msg(cls, msg: DiagnosticArray) -> 'CollisionState':
        """Decode the ``cdpr/collision`` status of a DiagnosticArray (MessageError if bad)."""
        status = next((item for item in msg.status if item.name == STATUS_NAME), None)
        if status is None:
            raise LayoutError('status', f'status: no status named {STATUS_NAME!r}')
        values = {item.key: item.value for item in status.values}
        missing = [key for key in VALUE_KEYS if key not in values]
        if missing:
            raise LayoutError('values', f'values: missing key(s) {", ".join(missing)}')

        def parse(key, parser):
            try:
                return parser(values[key])
            except ValueError:
                raise OutOfRangeError(f'values.{key}', f'values.{key}: cannot read '
                                                       f'{values[key]!r}') from None

        def integer(text):
            return int(text) if text else 0

        def seconds(text):
            return float(text) if text else None

        management = {key: parse(key, seconds) for key in MANAGEMENT_KEYS if key in values}

        try:
            state = cls(stamp_to_ns(msg.header.stamp),
                        phase=parse('phase', Phase.parse),
                        cable=parse('cable', integer),
                        cable_max_dtau=parse('cable_max_dtau', integer),
                        severity=parse('severity', Severity.parse),
                        strategy=parse('strategy', integer),
                        f_eq_norm=parse('f_eq_norm', float),
                        t_detected=parse('t_detected', seconds),
                        t_ended=parse('t_ended', seconds),
                        t=parse('t', seconds), **management)
        except (NonFiniteError, OutOfRangeError) as error:
            if error.field.startswith('values.'):
                raise
            raise type(error)(f'values.{error.field}', f'values.{error}') from None
        if status.level != state.level:
            raise LayoutError('level', f'level: expected {state.level!r} for phase '
                                       f'{state.phase.label}, got {status.level!r}')
        if status.message != state.phase.label:
            raise LayoutError('message', f'message: expected {state.phase.label!r}, '
                                         f'got {status.message!r}')
        return state
