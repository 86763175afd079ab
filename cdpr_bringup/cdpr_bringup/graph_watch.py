"""Watch a running ROS graph from outside it: wait for nodes, collect topics, call services.

A ``GraphWatcher`` owns its own rclpy Context and node, so the cell runner and the whole-graph
tests can observe the graph without touching the default context. Every wait is a condition with
a timeout (never a bare sleep); while waiting it spins the watcher's executor and, when given, a
``check`` callable (e.g. ``ProcessGroup.check_alive``) that raises when a node died.
"""

from __future__ import annotations

import time
from typing import Any, Callable

from cdpr_msgs_py.node_runtime import make_executor
import rclpy
from rclpy.context import Context
from rclpy.qos import QoSProfile


class GraphTimeout(TimeoutError):
    """A condition on the graph did not hold within its timeout."""


class GraphWatcher:
    """An observer node in its own Context (domain from ROS_DOMAIN_ID)."""

    def __init__(self, name: str = 'cdpr_graph_watcher'):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        # drains every queued message per spin: the 1 kHz streams a runner or test watches
        self.executor = make_executor(context=self.context, take_all=True)
        self.executor.add_node(self.node)
        self._messages: dict[str, list[Any]] = {}
        self._subscriptions: dict[str, Any] = {}

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> GraphWatcher:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for up to ``seconds`` (returns early once something was ready)."""
        self.executor.spin_once(timeout_sec=seconds)

    def wait_until(self, predicate: Callable[[], bool], timeout: float,
                   what: str | Callable[[], str],
                   check: Callable[[], None] | None = None) -> None:
        """Spin until ``predicate()`` holds; raise GraphTimeout after ``timeout`` [s].

        GraphTimeout names ``what`` (a text, or a function giving it at the time of the timeout).
        """
        deadline = time.monotonic() + timeout
        while not predicate():
            if check is not None:
                check()
            if time.monotonic() > deadline:
                what = what() if callable(what) else what
                raise GraphTimeout(f'timed out after {timeout:.0f} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    def node_names(self) -> set[str]:
        """Fully qualified names of the nodes currently in the graph."""
        return {_qualified(ns, name) for name, ns in self.node.get_node_names_and_namespaces()}

    def wait_for_nodes(self, names: list[str], timeout: float = 30.0,
                       check: Callable[[], None] | None = None) -> None:
        """Wait until every fully qualified node name in ``names`` is in the graph."""
        wanted = set(names)
        self.wait_until(lambda: wanted <= self.node_names(), timeout,
                        lambda: f'nodes {sorted(wanted - self.node_names())}', check)

    def publisher_nodes(self, topic: str) -> set[str]:
        """Fully qualified names of the nodes publishing the absolute ``topic``."""
        return {_qualified(i.node_namespace, i.node_name)
                for i in self.node.get_publishers_info_by_topic(topic)}

    def subscriber_nodes(self, topic: str) -> set[str]:
        """Fully qualified names of the nodes subscribing the absolute ``topic``."""
        return {_qualified(i.node_namespace, i.node_name)
                for i in self.node.get_subscriptions_info_by_topic(topic)}

    def wait_for_streams(self, specs, timeout: float = 30.0,
                         check: Callable[[], None] | None = None) -> None:
        """Wait until every data stream endpoint of the cell nodes ``specs`` is in the graph.

        ``specs``: NodeSpec list, see cell_graph.STREAM_ENDPOINTS.
        """
        from cdpr_bringup.cell_graph import missing_endpoints

        def missing():
            return missing_endpoints(specs, self.publisher_nodes, self.subscriber_nodes)
        self.wait_until(lambda: not missing(), timeout,
                        lambda: f'stream endpoints {missing()}', check)

    def collect(self, topic: str, msg_type: type, qos: QoSProfile | int = 10,
                callback: Callable[[Any], None] | None = None) -> list[Any]:
        """Subscribe ``topic`` and return the list its messages are appended to."""
        store = self._messages.setdefault(topic, [])

        def on_message(msg: Any) -> None:
            store.append(msg)
            if callback is not None:
                callback(msg)

        self._subscriptions[topic] = self.node.create_subscription(msg_type, topic, on_message,
                                                                   qos)
        return store

    def wait_for_publishers(self, topics, timeout: float = 30.0,
                            check: Callable[[], None] | None = None) -> None:
        """Wait until the subscription of each collected topic has matched a publisher.

        Each topic in ``topics``, so that it sees the stream from its first message on.
        """
        subscriptions = [self._subscriptions[topic] for topic in topics]
        self.wait_until(lambda: all(s.get_publisher_count() > 0 for s in subscriptions),
                        timeout, f'publishers matched on {", ".join(topics)}', check)

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 10.0,
             check: Callable[[], None] | None = None) -> Any:
        """Call service ``name`` and return its response (GraphTimeout when it never answers)."""
        client = self.node.create_client(srv_type, name)
        try:
            self.wait_until(client.service_is_ready, timeout, f'service {name}', check)
            future = client.call_async(request)
            self.wait_until(future.done, timeout, f'the answer of {name}', check)
            return future.result()
        finally:
            self.node.destroy_client(client)


def _qualified(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'
