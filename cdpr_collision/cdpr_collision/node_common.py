"""Shared pieces of the monitor and arbiter nodes.

The specs of the core parameters (defaults from the core), core parameters from node parameters
(and the core's refusal of them), and the events sink.
"""

import dataclasses

from cdpr_msgs_py.events import EventWriter
from cdpr_msgs_py.node_runtime import ParameterSpec
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def core_spec(defaults, name: str, *args, **kwargs) -> ParameterSpec:
    """Return the spec of the core parameter ``name`` with its default from ``defaults``.

    ``defaults`` is the core's parameter dataclass built without arguments: the default is written
    there only.
    """
    return ParameterSpec(name, getattr(defaults, name), *args, **kwargs)


def core_params(params_class, values: dict):
    """Build the core's parameter dataclass from the node's declared parameter ``values``.

    Every field of ``params_class`` is declared under the same name.
    """
    return params_class(**{f.name: values[f.name] for f in dataclasses.fields(params_class)})


def core_check(*params_classes):
    """Check would-be values for ``declare_parameters`` (a check across parameters).

    Return the ValueError text of the first of ``params_classes`` that refuses the would-be values,
    or None.
    """
    def check(values: dict) -> str | None:
        try:
            for params_class in params_classes:
                core_params(params_class, values)
        except ValueError as error:
            return str(error)
        return None

    return check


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


def publish_status(node, publisher, warn: bool, message: str, values: dict) -> None:
    """Publish one /diagnostics status named after ``node``: WARN when ``warn``, else OK."""
    status = DiagnosticStatus(
        level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
        name=node.get_fully_qualified_name(), message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(msg)
