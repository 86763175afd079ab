"""The cables the arbiter manages, latched on `management/managed` (a DiagnosticArray).

DDS keeps a transient-local sample only in its writer, so a restarted monitor cannot read its
own last state back; it rebuilds its records from this one, latched by the live arbiter (on
change). On the wire (docs/INTERFACES.md §3.5): one DiagnosticStatus per managed cable, named
``cdpr/managed/cable_<n>``, level WARN, ``message`` = phase, key/values ``cable`` (1..8),
``strategy`` (1, 2), ``phase`` (``managing`` | ``recovering``), ``severity`` (``none`` until
classified, ``minor``, ``severe``), ``t_started`` (seconds of trajectory time the management
started, i.e. the identification tick) and ``t_ended`` (the end the arbiter heard, '' while
managing). No status: nothing managed. Floats are written with ``repr`` so they round-trip
exactly.
"""

from dataclasses import dataclass
import math

from cdpr_msgs_py.collision_state import check_cable, Phase, Severity
from cdpr_msgs_py.convert import (
    LayoutError, MessageError, NonFiniteError, ns_to_stamp, OutOfRangeError, stamp_to_ns
)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

STATUS_PREFIX = 'cdpr/managed/cable_'
VALUE_KEYS = ('cable', 'strategy', 'phase', 'severity', 't_started', 't_ended')
MANAGED_PHASES = (Phase.MANAGING, Phase.RECOVERING)


def _time(value, field: str, optional: bool) -> float | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OutOfRangeError(field, f'{field}: expected seconds, got {value!r}')
    if not math.isfinite(value):
        raise NonFiniteError(field, f'{field} is {value}')
    return float(value)


@dataclass(frozen=True)
class ManagedCable:
    """One managed cable (1..8): strategy 1 or 2, phase, severity, times [s] of trajectory."""

    cable: int
    strategy: int
    phase: Phase
    severity: Severity
    t_started: float
    t_ended: float | None = None

    def __post_init__(self):
        object.__setattr__(self, 'cable', check_cable(self.cable, 'cable', allow_none=False))
        if isinstance(self.strategy, bool) or self.strategy not in (1, 2):
            raise OutOfRangeError('strategy', f'strategy: expected 1 or 2, got '
                                              f'{self.strategy!r}')
        object.__setattr__(self, 'strategy', int(self.strategy))
        phase = Phase.parse(self.phase)
        if phase not in MANAGED_PHASES:
            raise OutOfRangeError('phase', f'phase: expected managing or recovering, got '
                                           f'{phase.label}')
        object.__setattr__(self, 'phase', phase)
        object.__setattr__(self, 'severity', Severity.parse(self.severity))
        object.__setattr__(self, 't_started', _time(self.t_started, 't_started', False))
        object.__setattr__(self, 't_ended', _time(self.t_ended, 't_ended', True))
        if (self.t_ended is None) != (phase is Phase.MANAGING):
            raise OutOfRangeError('t_ended', 't_ended: expected a time when recovering and '
                                             f"'' when managing, got {self.t_ended!r}")


def to_msg(stamp_ns: int, managed, msg: DiagnosticArray | None = None) -> DiagnosticArray:
    """Fill ``msg`` (a new DiagnosticArray if None) with ``managed`` (ManagedCable items)."""
    msg = DiagnosticArray() if msg is None else msg
    ns_to_stamp(stamp_ns, msg.header.stamp)
    msg.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.WARN, name=f'{STATUS_PREFIX}{item.cable}',
            message=item.phase.label,
            values=[KeyValue(key=key, value=value) for key, value in (
                ('cable', str(item.cable)), ('strategy', str(item.strategy)),
                ('phase', item.phase.label), ('severity', item.severity.label),
                ('t_started', repr(item.t_started)),
                ('t_ended', '' if item.t_ended is None else repr(item.t_ended)))])
        for item in managed]
    return msg


def from_msg(msg: DiagnosticArray) -> tuple[int, tuple[ManagedCable, ...]]:
    """(stamp [ns], managed cables) of a `management/managed` message (MessageError if bad)."""
    managed = []
    for index, status in enumerate(msg.status):
        where = f'status[{index}]'
        if not status.name.startswith(STATUS_PREFIX):
            raise LayoutError(f'{where}.name', f'{where}.name: expected {STATUS_PREFIX}<n>, '
                                               f'got {status.name!r}')
        values = {item.key: item.value for item in status.values}
        missing = [key for key in VALUE_KEYS if key not in values]
        if missing:
            raise LayoutError(f'{where}.values',
                              f'{where}.values: missing key(s) {", ".join(missing)}')
        try:
            item = ManagedCable(int(values['cable']), int(values['strategy']),
                                values['phase'], values['severity'],
                                float(values['t_started']),
                                float(values['t_ended']) if values['t_ended'] else None)
        except MessageError as error:
            raise type(error)(f'{where}.{error.field}', f'{where}.{error}') from None
        except ValueError as error:
            raise OutOfRangeError(f'{where}.values', f'{where}.values: {error}') from None
        if status.name != f'{STATUS_PREFIX}{item.cable}':
            raise LayoutError(f'{where}.name', f'{where}.name: expected '
                                               f'{STATUS_PREFIX}{item.cable}, got {status.name!r}')
        managed.append(item)
    cables = [item.cable for item in managed]
    if len(set(cables)) != len(cables):
        raise LayoutError('status', f'status: a cable listed twice in {cables}')
    return stamp_to_ns(msg.header.stamp), tuple(managed)
