"""Helpers of the fault-injection and two-host tests.

Start the cell's nodes as separate processes (so a test can kill and restart one), watch the graph,
read diagnostics, and find non-finite values in what was published.
"""

from __future__ import annotations

import array
import dataclasses
import math
import os
from pathlib import Path
import signal

from cdpr_bringup.cell_graph import cell_nodes, NodeSpec, write_params_file
from cdpr_bringup.graph_watch import GraphWatcher
from cdpr_bringup.processes import ProcessGroup, resolve_executable
from cdpr_msgs_py import qos
from cdpr_msgs_py.paths import config_file, resolve_named
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import numpy as np

NAMESPACE = 'cdpr'
SCENARIOS = Path(__file__).resolve().parent / 'scenarios'


def node_argv(spec: NodeSpec, params: Path, namespace: str = NAMESPACE) -> list[str]:
    """Command line of one cell node, as the cell runner builds it."""
    return [resolve_executable(spec.package, spec.executable), *spec.arguments, '--ros-args',
            '-r', f'__ns:=/{namespace}', '-r', f'__node:={spec.name}',
            '--params-file', str(params)]


def cell_specs(scenario: str, out: Path, overrides: dict[str, dict] | None = None,
               record: bool = False, groups=None) -> list[NodeSpec]:
    """Return the cell's nodes for ``scenario`` (a file in tests/scenarios or a shipped name).

    With per-node parameter ``overrides`` ({node name: {parameter: value}}), composed into
    ``groups`` (cell_graph.cell_nodes) or one process per node.
    """
    local = SCENARIOS / f'{scenario}.yaml'
    scenario_file = local if local.is_file() else resolve_named('scenario', scenario)
    specs = cell_nodes(scenario_file, config_file('cdpr_bringup', 'craft.yaml'),
                       config_file('cdpr_hw_bridge', 'mock_hardware.yaml'), out, record=record,
                       groups=groups)
    overrides = overrides or {}
    return [dataclasses.replace(s, parameters={**s.parameters, **overrides.get(s.name, {})})
            for s in specs]


def activate_bridge(watcher: GraphWatcher, specs: list[NodeSpec], check=None,
                    namespace: str = NAMESPACE, timeout: float = 30.0) -> None:
    """Wait until the data streams of ``specs`` are in the graph, then activate the hw_bridge.

    As the cell runner does: wait for the streams, then configure and activate the hw_bridge
    lifecycle node; raise when it refuses.
    """
    watcher.wait_for_streams(specs, timeout, check)
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        request = ChangeState.Request()
        request.transition.id = transition
        response = watcher.call(ChangeState, f'/{namespace}/hw_bridge/change_state', request,
                                timeout=timeout, check=check)
        assert response.success, f'hw_bridge refused lifecycle transition {transition}'


class CellUnderTest:
    """The cell's nodes as child processes plus a GraphWatcher recording their streams."""

    def __init__(self, specs: list[NodeSpec], out: Path, env: dict[str, str] | None = None):
        self.specs = {s.name: s for s in specs}
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.params = write_params_file(out / 'params.yaml', specs)
        self.group = ProcessGroup(out / 'logs', env)
        self.watcher: GraphWatcher | None = None
        self.streams: dict[str, list] = {}
        self.diagnostics: dict[str, DiagnosticArray] = {}

    def start(self, names: list[str] | None = None) -> None:
        """Start the nodes ``names`` (default: all)."""
        for name in names or list(self.specs):
            self.group.start(name, node_argv(self.specs[name], self.params))

    def start_and_activate(self, topics: dict[str, type], timeout: float = 60.0) -> GraphWatcher:
        """Start every node, watch ``topics``, wait for the nodes and activate the bridge.

        ``topics``: see watch. As the cell runner does; returns the watcher.
        """
        self.start()
        watcher = self.watch(topics)
        watcher.wait_for_nodes([f'/{NAMESPACE}/{name}' for name in self.specs], timeout,
                               self.group.check_alive)
        self.wait_for_watched_streams(topics, timeout)
        activate_bridge(watcher, list(self.specs.values()), self.group.check_alive)
        return watcher

    def wait_for_watched_streams(self, topics, timeout: float = 60.0) -> None:
        """Wait until the watcher's subscription of each of ``topics`` has a matched publisher.

        Before the bridge starts, so none of their first ticks is missed.
        """
        self.watcher.wait_for_publishers([f'/{NAMESPACE}/{topic}' for topic in topics],
                                         timeout, self.group.check_alive)

    def watch(self, topics: dict[str, type]) -> GraphWatcher:
        """Open the watcher; record ``topics`` ({relative name: type}) and /diagnostics."""
        self.watcher = GraphWatcher('cdpr_fault_watcher')
        for topic, msg_type in topics.items():
            self.streams[topic] = self.watcher.collect(f'/{NAMESPACE}/{topic}', msg_type,
                                                       qos.STREAM)
        self.watcher.collect('/diagnostics', DiagnosticArray, qos.DIAGNOSTICS,
                             callback=self._on_diagnostics)
        return self.watcher

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.name.strip('/')] = status

    def status_values(self, name: str) -> dict[str, str]:
        """Key/values of the latest diagnostics status ``name`` ({} before the first)."""
        status = self.diagnostics.get(name)
        return {} if status is None else {kv.key: kv.value for kv in status.values}

    def kill(self, name: str) -> None:
        """SIGKILL node ``name`` and wait for it to be gone."""
        child = self.group.children[name]
        os.killpg(child.popen.pid, signal.SIGKILL)
        assert self.group.wait_exit(name, 10.0) is not None, f'{name} survived SIGKILL'

    def restart(self, name: str) -> None:
        """Start node ``name`` again (a new process with the same arguments)."""
        old = self.group.children.pop(name)
        old.log_file.close()
        self.group.children[f'{name}_killed'] = old
        self.group.start(name, node_argv(self.specs[name], self.params))

    def check_alive(self, names: list[str]) -> None:
        """Raise NodeDiedError when one of ``names`` exited."""
        self.group.check_alive(names)

    def close(self) -> None:
        """Close the watcher and stop every process."""
        if self.watcher is not None:
            self.watcher.close()
        self.group.stop(grace=5.0)


def stamp_ns(msg) -> int:
    """Integer nanoseconds of a stamped message's header."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def non_finite_fields(msg, prefix='') -> list[str]:
    """Dotted names of every float field of ``msg`` (recursively) holding NaN or inf."""
    bad = []
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        name = f'{prefix}{field}'
        if isinstance(value, float):
            if not math.isfinite(value):
                bad.append(name)
        elif isinstance(value, (array.array, np.ndarray, list, tuple)):
            for index, item in enumerate(value):
                if isinstance(item, float) and not math.isfinite(item):
                    bad.append(f'{name}[{index}]')
                elif hasattr(item, 'get_fields_and_field_types'):
                    bad += non_finite_fields(item, f'{name}[{index}].')
        elif hasattr(value, 'get_fields_and_field_types'):
            bad += non_finite_fields(value, f'{name}.')
    return bad


def non_finite_in(messages: list) -> list[str]:
    """'<index> <field>' for every NaN / inf float field in a list of messages."""
    return [f'{i} {field}' for i, msg in enumerate(messages) for field in non_finite_fields(msg)]


def drive(namespace: str = NAMESPACE, nodes: tuple[str, ...] = ('hw_bridge', 'controller',
                                                                'monitor', 'arbiter'),
          timeout: float = 120.0) -> None:
    """Wait for the cell's nodes, activate the bridge and return once it reports finished.

    Run as a process of its own, e.g. inside a network namespace.
    """
    from cdpr_hw_bridge.bridge_node import FINISHED_QOS
    from std_msgs.msg import Bool

    with GraphWatcher('cdpr_cell_driver') as watcher:
        finished = watcher.collect(f'/{namespace}/hw_bridge/finished', Bool, FINISHED_QOS)
        watcher.wait_for_nodes([f'/{namespace}/{n}' for n in nodes], timeout)
        # the cell's nodes run under their executable names
        activate_bridge(watcher, [NodeSpec('', n, n) for n in nodes], namespace=namespace,
                        timeout=timeout)
        watcher.wait_until(lambda: any(m.data for m in finished), timeout,
                           'hw_bridge finished')
