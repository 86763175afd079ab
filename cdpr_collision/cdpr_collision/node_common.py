"""Shared pieces of the monitor and arbiter nodes: parameter table, bad-input counting, events."""

from dataclasses import dataclass

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult)

from cdpr_msgs_py.events import EventWriter

_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
          str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL}


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: default (its type is the parameter's), range, description."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    read_only: bool = False


def declare(node, specs, on_change) -> dict:
    """Declare `specs` on `node` with type, range and description; return {name: value}.

    Later changes are validated (type, range, choices) and, when all pass, `on_change(values)`
    is called with the complete new {name: value}; it may raise ValueError to refuse them.
    """
    by_name = {spec.name: spec for spec in specs}
    for spec in specs:
        descriptor = ParameterDescriptor(type=_TYPES[type(spec.default)],
                                         description=spec.description,
                                         read_only=spec.read_only)
        if spec.low is not None and isinstance(spec.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
        elif spec.low is not None and isinstance(spec.default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(spec.low),
                                                     to_value=int(spec.high), step=1)]
        if spec.choices:
            descriptor.additional_constraints = f'one of {", ".join(spec.choices)}'
        node.declare_parameter(spec.name, spec.default, descriptor)
    values = {spec.name: node.get_parameter(spec.name).value for spec in specs}
    for name, value in values.items():
        error = _check(by_name[name], value)
        if error:
            raise ValueError(error)

    def callback(parameters):
        new = dict(values)
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            error = _check(spec, parameter.value)
            if error:
                return SetParametersResult(successful=False, reason=error)
            new[parameter.name] = parameter.value
        try:
            on_change(new)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        values.update(new)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
    return values


def _check(spec: ParamSpec, value) -> str:
    if spec.choices and value not in spec.choices:
        return f'{spec.name}: expected one of {spec.choices}, got {value!r}'
    if spec.low is not None and not spec.low <= value <= spec.high:
        return f'{spec.name}: expected {spec.low}..{spec.high}, got {value!r}'
    return ''


class EventSink:
    """Appends events to `events_file` through EventWriter ('' = off) and logs them."""

    def __init__(self, node, path: str):
        self._logger = node.get_logger()
        self._writer = EventWriter(path) if path else None

    def write(self, events) -> None:
        for event in events:
            self._logger.info(f"event {event['event']} at t={event['t']:.3f}")
            if self._writer is not None:
                self._writer.write(event)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
