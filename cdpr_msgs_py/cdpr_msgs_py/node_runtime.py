"""Run nodes with the Jazzy spin / shutdown idiom, and declare validated parameters.

``run_node`` is what every console-script ``main`` calls. ``declare_parameters`` declares each
parameter with its type (from the default), a description with its unit and a range (or a list
of choices) in the ParameterDescriptor, rejects bad values in an on-set callback (wrong type and
range are refused by rclpy from the descriptor; non-finite numbers and bad choices by us) and
hands accepted changes to the node through a post-set callback.
"""

import array
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

_INT64_MIN, _INT64_MAX = -2 ** 63, 2 ** 63 - 1


def run_node(node_factory: Callable[[], Node | Sequence[Node]], args=None) -> int:
    """Init rclpy, build the node(s), spin them in one SingleThreadedExecutor, shut down.

    SIGINT and SIGTERM both shut the context down through rclpy's signal handlers (installed
    for both here), which ends the spin cleanly: the exit code is then 0. The nodes are
    destroyed and rclpy shut down whatever happens. Returns the exit code.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    nodes = []
    try:
        made = node_factory()
        nodes = [made] if isinstance(made, Node) else list(made)
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: ``name``, ``default`` (fixes the type), ``description`` and ``unit``.

    ``min`` / ``max`` (inclusive, numbers only) or ``choices`` (strings / ints) restrict the
    value; ``read_only`` parameters can only be set at start-up (overrides / YAML).
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    read_only: bool = False

    def __post_init__(self):
        kind = _parameter_type(self.default, self.name)
        if (self.min is not None or self.max is not None) and kind not in (
                ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER):
            raise ValueError(f'{self.name}: a range needs a number default, got '
                             f'{self.default!r}')
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f'{self.name}: min {self.min} > max {self.max}')
        if self.choices is not None:
            object.__setattr__(self, 'choices', tuple(self.choices))
        reason = self.check(self.default)
        if reason is not None:
            raise ValueError(f'default: {reason}')

    @property
    def type(self) -> int:
        """The rcl_interfaces ParameterType of the parameter."""
        return _parameter_type(self.default, self.name)

    def descriptor(self) -> ParameterDescriptor:
        """Return the descriptor: type, description with unit, range / choices, read-only."""
        text = f'{self.description} [{self.unit}]' if self.unit else self.description
        descriptor = ParameterDescriptor(name=self.name, type=self.type, description=text,
                                         read_only=self.read_only)
        if self.choices is not None:
            descriptor.additional_constraints = 'one of: ' + ', '.join(map(str, self.choices))
        if self.type == ParameterType.PARAMETER_DOUBLE and (
                self.min is not None or self.max is not None):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if self.min is None else float(self.min),
                to_value=math.inf if self.max is None else float(self.max), step=0.0)]
        elif self.type == ParameterType.PARAMETER_INTEGER and (
                self.min is not None or self.max is not None):
            descriptor.integer_range = [IntegerRange(
                from_value=_INT64_MIN if self.min is None else int(self.min),
                to_value=_INT64_MAX if self.max is None else int(self.max), step=0)]
        return descriptor

    def check(self, value) -> str | None:
        """Return why ``value`` is refused (naming the parameter and unit), or None."""
        unit = f' {self.unit}' if self.unit else ''
        numbers = list(value) if isinstance(value, (list, tuple, array.array)) else [value]
        for number in numbers:
            if isinstance(number, float) and not math.isfinite(number):
                return f'{self.name}: {value!r} is not finite'
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.min is not None and value < self.min or \
                    self.max is not None and value > self.max:
                low = '-inf' if self.min is None else self.min
                high = 'inf' if self.max is None else self.max
                return f'{self.name}: {value!r}{unit} not in [{low}, {high}]'
        if self.choices is not None and value not in self.choices:
            return f'{self.name}: {value!r} is not one of {", ".join(map(str, self.choices))}'
        return None


_SCALAR_TYPES = ((bool, ParameterType.PARAMETER_BOOL), (int, ParameterType.PARAMETER_INTEGER),
                 (float, ParameterType.PARAMETER_DOUBLE), (str, ParameterType.PARAMETER_STRING))
_ARRAY_TYPES = {ParameterType.PARAMETER_BOOL: ParameterType.PARAMETER_BOOL_ARRAY,
                ParameterType.PARAMETER_INTEGER: ParameterType.PARAMETER_INTEGER_ARRAY,
                ParameterType.PARAMETER_DOUBLE: ParameterType.PARAMETER_DOUBLE_ARRAY,
                ParameterType.PARAMETER_STRING: ParameterType.PARAMETER_STRING_ARRAY}


def _scalar_type(value) -> int | None:
    for python_type, parameter_type in _SCALAR_TYPES:
        if type(value) is python_type:
            return parameter_type
    return None


def _parameter_type(value, name: str) -> int:
    scalar = _scalar_type(value)
    if scalar is not None:
        return scalar
    if isinstance(value, (list, tuple)) and value:
        kinds = {_scalar_type(item) for item in value}
        if len(kinds) == 1 and None not in kinds:
            return _ARRAY_TYPES[kinds.pop()]
    raise ValueError(f'{name}: default {value!r} must be a bool, int, float, str or a '
                     f'non-empty list of one of them')


def declare_parameters(node: Node, specs: Iterable[ParameterSpec],
                       on_change: Callable[[str, Any], None] | None = None) -> dict:
    """Declare ``specs`` on ``node`` with validation; return {name: value at start-up}.

    Start-up overrides are validated too (a bad one raises rclpy's
    InvalidParameterValueException naming the reason). Later changes are refused with a
    reason when invalid; accepted ones are passed to ``on_change(name, value)``.
    """
    by_name = {spec.name: spec for spec in specs}

    def validate(parameters) -> SetParametersResult:
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            reason = spec.check(parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(validate)
    declared = node.declare_parameters('', [
        (spec.name, spec.default, spec.descriptor()) for spec in by_name.values()])
    if on_change is not None:
        def apply(parameters) -> None:
            for parameter in parameters:
                if parameter.name in by_name:
                    on_change(parameter.name, parameter.value)

        node.add_post_set_parameters_callback(apply)
    return {parameter.name: parameter.value for parameter in declared}
