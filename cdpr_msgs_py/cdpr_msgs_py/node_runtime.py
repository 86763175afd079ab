"""Run nodes with the Jazzy spin / shutdown idiom, and declare validated parameters.

``run_node`` is what every console-script ``main`` calls; it spins :class:`LeanExecutor`
(``make_executor``), a SingleThreadedExecutor whose fast path runs ready subscriptions, timers,
services, clients and guard conditions straight from one reused wait set (no Task per callback,
no wait-set rebuild per spin: the 1 kHz cost of rclpy's generic loop). ``declare_parameters``
declares each
parameter with its type (from the default), a description with its unit and a range (or a list
of choices) in the ParameterDescriptor, rejects bad values in an on-set callback (wrong type and
range are refused by rclpy from the descriptor; non-finite numbers, bad choices and what the
node's core refuses by us) and hands accepted changes to the node through a post-set callback.
"""

import array
from collections import deque
from collections.abc import Callable, Iterable, Sequence
import ctypes
from dataclasses import dataclass
import inspect
import math
import sys
import threading
import time
from typing import Any

from cdpr_msgs_py.qos import SENSOR_QOS_CHOICES
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
)
import rclpy
from rclpy.executors import (
    ExternalShutdownException, SingleThreadedExecutor, timeout_sec_to_nsec, TimeoutObject
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.waitable import NumberOfEntities

_INT64_MIN, _INT64_MAX = -2 ** 63, 2 ** 63 - 1
#: entity kinds in the order their ready callbacks run (LeanExecutor)
_KINDS = ('guard_condition', 'subscription', 'timer', 'service', 'client')
_KINDS_BUT_SERVICES = tuple(kind for kind in _KINDS if kind != 'service')
#: take limit that drains a subscription's queue (any depth the cell uses)
_DRAIN = 1_000_000
#: functions scheduled with LeanExecutor.call_soon that run per spin at most; the rest wait for
#: the next spin, so timers, services and a signal are looked at between (a lockstep chain of
#: local deliveries could otherwise run on without end)
SOON_PER_SPIN = 64


class LeanExecutor(SingleThreadedExecutor):
    """A SingleThreadedExecutor with a lean fast path for the 1 kHz nodes of the cell.

    The entities of the nodes are gathered once (again whenever a node or an entity is added or
    removed: rclpy then calls :meth:`wake`) into one reused wait set; each spin re-adds the
    handles, waits, and calls the ready callbacks directly, synchronously, in this order: guard
    conditions, subscriptions, timers, services (the response is sent), client responses (the
    future is completed). Subscriptions go before timers so a real-time tick sees the command
    that arrived while it was due (composed cell: the torque answering the last tick).
    Coroutine callbacks, waitables and tasks (future done-callbacks, ``create_task``) go
    through rclpy's generic machinery, so they behave as in the base class.
    The waitables (in our nodes: the QoS-event handlers rclpy gives every publisher and
    subscription, e.g. 'incompatible QoS' warnings) join the wait set at most every
    ``waitable_period_s`` of wall time, and the services (parameter, lifecycle, type
    description: ~8 per node) at most every ``service_period_s`` (their status and requests
    stay queued until taken, so none is lost: they are handled that much later), because
    re-adding and polling them per spin cost more than the 1 kHz callbacks. A spin that finds
    nothing else ready waits with the services too, so an idle node answers at once. With
    ``take_all`` a ready subscription is drained (every queued message taken in one go; rclpy
    takes one per wait), which suits a recorder and a watcher. A node whose class sets
    ``executor_poll_period_s`` (an observer such as the recorder) is not waited on at all: its
    subscriptions are drained every that many seconds of wall time (and a blocking wait lasts
    at most until then), which takes them out of every 1 kHz wait set and batches their
    wake-ups. Callback groups are not consulted: one thread runs one callback at a time.
    :meth:`call_soon` runs a function right after the running callback has returned, before
    the next wait (the composed cell's local deliveries: no guard condition and spin per hop).
    """

    def __init__(self, *, context=None, waitable_period_s: float = 0.05,
                 service_period_s: float = 0.005, take_all: bool = False) -> None:
        super().__init__(context=context)
        self._take_limit = _DRAIN if take_all else 1
        self._stale = True
        self._wait_set = None
        self._waitable_period_ns = int(waitable_period_s * 1e9)
        self._service_period_ns = int(service_period_s * 1e9)
        self._next_waitables_ns = 0
        self._next_services_ns = 0
        self._next_poll_ns = 0
        self._soon = deque()        # functions call_soon scheduled, in order
        self._soon_budget = SOON_PER_SPIN
        self._calling_thread = None     # thread id while a callback of _call runs

    def wake(self) -> None:
        """Rebuild the wait set before the next wait: an entity or node was added or removed."""
        self._stale = True
        super().wake()

    def add_node(self, node: Node) -> bool:
        """Add ``node``; its entities join the wait set at the next spin."""
        self._stale = True
        return super().add_node(node)

    def remove_node(self, node: Node) -> None:
        """Remove ``node``; its entities leave the wait set at the next spin."""
        self._stale = True
        super().remove_node(node)

    def _rebuild(self) -> None:
        self._stale = False
        self._coroutine = {}        # callback -> is a coroutine function
        nodes = self.get_nodes()
        polled = [n for n in nodes if getattr(n, 'executor_poll_period_s', 0.0) > 0.0]
        self._polled = [s for n in polled for s in n.subscriptions]
        self._poll_period_ns = min(
            (int(n.executor_poll_period_s * 1e9) for n in polled), default=0)
        self._subscriptions = [s for n in nodes if n not in polled for s in n.subscriptions]
        self._timers = [t for n in nodes for t in n.timers]
        self._clients = [c for n in nodes for c in n.clients]
        self._services = [s for n in nodes for s in n.services]
        self._node_guards = [g for n in nodes for g in n.guards]
        self._waitables = [w for n in nodes for w in n.waitables]
        self._guards = self._node_guards + [self._guard, self._sigint_gc]
        count = NumberOfEntities(len(self._subscriptions), len(self._guards), len(self._timers),
                                 len(self._clients), len(self._services))
        for waitable in self._waitables:
            count += waitable.get_num_entities()
        self._wait_set = _rclpy.WaitSet(
            count.num_subscriptions, count.num_guard_conditions, count.num_timers,
            count.num_clients, count.num_services, count.num_events, self._context.handle)
        self._by_pointer = {
            kind: {entity.handle.pointer: entity for entity in entities}
            for kind, entities in (('subscription', self._subscriptions),
                                   ('timer', self._timers), ('client', self._clients),
                                   ('service', self._services),
                                   ('guard_condition', self._node_guards))}

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        self._soon_budget = SOON_PER_SPIN
        if self._soon:
            timeout_sec = 0.0       # what call_soon scheduled is due: look, do not block
        if self._tasks:
            super()._spin_once_impl(timeout_sec, wait_condition)
            self._cb_iter = None     # the next spin waits afresh (with the fast path if it can)
            with self._tasks_lock:
                self._tasks = [task for task in self._tasks if not task[0].done()]
            self._call(None)        # what call_soon scheduled, also while a task is pending
            return
        if self._stale:
            if not self._context.ok():
                raise ExternalShutdownException()
            self._rebuild()
        if isinstance(timeout_sec, TimeoutObject):
            timeout_sec = timeout_sec.timeout
        now_ns = time.monotonic_ns()
        if self._polled:
            if now_ns >= self._next_poll_ns:
                self._next_poll_ns = now_ns + self._poll_period_ns
                self._poll()
            until_poll_s = (self._next_poll_ns - now_ns) * 1e-9
            if timeout_sec is None or timeout_sec < 0 or timeout_sec > until_poll_s:
                timeout_sec = until_poll_s
        with_waitables = now_ns >= self._next_waitables_ns
        if with_waitables:
            self._next_waitables_ns = now_ns + self._waitable_period_ns
        wait_set = self._wait_set
        ready = None
        if now_ns < self._next_services_ns:
            # quick look without the services; wait with them only when nothing is ready
            self._fill(wait_set, False, with_waitables)
            wait_set.wait(0)
            ready = self._ready(wait_set, with_waitables)
        if ready is None:
            self._next_services_ns = now_ns + self._service_period_ns
            self._fill(wait_set, True, with_waitables)
            wait_set.wait(timeout_sec_to_nsec(timeout_sec))
            ready = self._ready(wait_set, with_waitables, services=True) or {}
        if self._is_shutdown:
            return
        ready_guards = ready.get('guard_condition', ())
        if not self._context.ok() or self._sigint_gc.handle.pointer in ready_guards:
            # rclpy shuts the context down from its signal thread after it triggered the
            # guard: waiting for that could block for ever, the signal alone means stop
            raise ExternalShutdownException()
        for waitable in ready.get('waitable', ()):
            self.create_task(waitable.execute, waitable.take_data())
        for kind in _KINDS:
            by_pointer = self._by_pointer[kind]
            for pointer in ready.get(kind, ()):
                entity = by_pointer.get(pointer)
                if entity is not None and not self._stale:
                    self._execute(kind, entity)
        if self._soon:
            self._call(None)

    def _poll(self) -> None:
        """Drain the subscriptions of the polled nodes (see the class docstring)."""
        for entity in self._polled:
            self._take(entity, _DRAIN)

    def _fill(self, wait_set, services: bool, waitables: bool) -> None:
        """Put the entities into the (cleared) wait set.

        Always subscriptions, timers, clients and guard conditions; the services and the waitables
        when asked.
        """
        wait_set.clear_entities()
        for entity in self._subscriptions:
            wait_set.add_subscription(entity.handle)
        for entity in self._timers:
            wait_set.add_timer(entity.handle)
        for entity in self._clients:
            wait_set.add_client(entity.handle)
        for entity in self._guards:
            wait_set.add_guard_condition(entity.handle)
        if services:
            for entity in self._services:
                wait_set.add_service(entity.handle)
        if waitables:
            for waitable in self._waitables:
                waitable.add_to_wait_set(wait_set)

    def _ready(self, wait_set, waitables: bool, services: bool = False) -> dict | None:
        """Return the ready handles after a wait, None when nothing is ready.

        The handles come as {kind: ready handle pointers (kind 'waitable': the ready waitables)}.
        """
        ready = {kind: wait_set.get_ready_entities(kind)
                 for kind in (_KINDS if services else _KINDS_BUT_SERVICES)}
        if waitables:
            ready['waitable'] = [w for w in self._waitables if w.is_ready(wait_set)]
        return ready if any(ready.values()) else None

    def _execute(self, kind: str, entity) -> None:
        """Run the callback of one ready entity (a destroyed one is skipped)."""
        handle = entity.handle
        if kind == 'subscription':
            self._take(entity, self._take_limit)
        elif kind == 'timer':
            if handle.is_timer_ready():
                handle.call_timer()
                self._call(entity.callback)
        elif kind == 'service':
            request, header = handle.service_take_request(entity.srv_type.Request)
            if header is not None:
                if inspect.iscoroutinefunction(entity.callback):
                    self.create_task(self._serve, entity, request, header)
                else:
                    response = entity.callback(request, entity.srv_type.Response())
                    entity.send_response(response, header)
        elif kind == 'client':
            header, response = handle.take_response(entity.srv_type.Response)
            if header is not None:
                try:
                    future = entity.get_pending_request(header.request_id.sequence_number)
                except KeyError:  # the request was cancelled
                    return
                future._set_executor(self)
                future.set_result(response)
        else:
            entity._executor_triggered = False
            self._call(entity.callback)

    def _take(self, subscription, limit: int) -> None:
        """Take up to ``limit`` queued messages of ``subscription`` and run its callback."""
        handle = subscription.handle
        message_only = subscription._callback_type is Subscription.CallbackType.MessageOnly
        for _ in range(limit):
            taken = handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                return
            if message_only:
                self._call(subscription.callback, taken[0])
            else:
                self._call(subscription.callback, *taken)

    def call_soon(self, function: Callable[[], None]) -> bool:
        """Run ``function()`` in this executor's thread once the callback running now has returned.

        It runs before the executor waits again (after the functions scheduled before it; at most
        :data:`SOON_PER_SPIN` per spin, the rest in the next spins). Return False, and schedule
        nothing, when no callback of this executor runs in the calling thread (a publish from a
        service, a task or another thread): the caller then wakes the executor its own way, e.g.
        with a guard condition.
        """
        if self._calling_thread != threading.get_ident():
            return False
        self._soon.append(function)
        return True

    def _call(self, callback, *args) -> None:
        """Run one callback (None: none), then the functions :meth:`call_soon` scheduled.

        They run while the spin's budget lasts.
        """
        if self._calling_thread is not None:       # within a callback: call_soon's functions
            self._run(callback, args)              # run when the outermost one has returned
            return
        self._calling_thread = threading.get_ident()
        try:
            self._run(callback, args)
            soon = self._soon
            while soon and self._soon_budget > 0:
                self._soon_budget -= 1
                soon.popleft()()
        finally:
            self._calling_thread = None

    def _run(self, callback, args) -> None:
        if callback is None:
            return
        coroutine = self._coroutine.get(callback)
        if coroutine is None:       # inspect's check costs more than most 1 kHz callbacks
            coroutine = self._coroutine[callback] = inspect.iscoroutinefunction(callback)
        if coroutine:
            self.create_task(callback, *args)
        else:
            callback(*args)

    @staticmethod
    async def _serve(service, request, header) -> None:
        response = await service.callback(request, service.srv_type.Response())
        service.send_response(response, header)


def make_executor(context=None, take_all: bool = False) -> LeanExecutor:
    """Return the executor ``run_node`` spins (tests spin their nodes in the same one)."""
    return LeanExecutor(context=context, take_all=take_all)


#: timer slack [ns] of a node process (Linux ``prctl(PR_SET_TIMERSLACK)``; the default 50 us
#: makes every timed wait sleep up to that much longer: a 1 kHz tick fires late by it, and a
#: zero-timeout look into an empty wait set costs ~85 us instead of ~25 on the dev machine)
TIMER_SLACK_NS = 1000
_PR_SET_TIMERSLACK = 29


def tighten_timer_slack(slack_ns: int = TIMER_SLACK_NS) -> bool:
    """Set the calling thread's timer slack; return False where that is not available (not Linux).

    Threads it starts later inherit it, so call it before ``rclpy.init``.
    """
    if not sys.platform.startswith('linux'):
        return False
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, slack_ns, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def run_node(node_factory: Callable[[], Node | Sequence[Node]], args=None) -> int:
    """Init rclpy, build the node(s), spin them in one :class:`LeanExecutor`, shut down.

    The timer slack is tightened first.

    SIGINT and SIGTERM both shut the context down through rclpy's signal handlers (installed
    for both here), which ends the spin cleanly: the exit code is then 0, also when the signal
    comes while the nodes are still being built: rclpy shuts the context down from its own
    thread, so any rcl call after the signal may fail on it, in the factory or after it (the
    executor is therefore made before the factory runs). The nodes are destroyed and rclpy
    shut down whatever happens. Returns the exit code.
    """
    tighten_timer_slack()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    executor = make_executor()      # before the factory: a signal can shut the context any time
    nodes = []
    try:
        made = node_factory()
        nodes = [made] if isinstance(made, Node) else list(made)
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # stopped during start-up: the signal shut the context down under an rcl call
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
    min: float | None = None  # noqa: A003 (public API name)
    max: float | None = None  # noqa: A003 (public API name)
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
    def type(self) -> int:  # noqa: A003 (public API name)
        """Return the rcl_interfaces ParameterType of the parameter."""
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
                       on_change: Callable[[str, Any], None] | None = None,
                       check: Callable[[dict], str | None] | None = None) -> dict:
    """Declare ``specs`` on ``node`` with validation; return {name: value at start-up}.

    Start-up overrides are validated too (a bad one raises rclpy's
    InvalidParameterValueException naming the reason). Later changes are refused with a
    reason when invalid; accepted ones are passed to ``on_change(name, value)``. ``check``
    gets the would-be {name: value} of every spec and returns why they are refused (the
    checks across parameters a core makes), or None.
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
        if check is not None:
            values = {name: node.get_parameter(name).value for name in by_name
                      if node.has_parameter(name)}
            values.update((p.name, p.value) for p in parameters if p.name in by_name)
            reason = check(values) if len(values) == len(by_name) else None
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


#: tolerance of the backward-time-jump guard (cdpr_msgs_py.time_jump) of the nodes that use one
TIME_JUMP_TOLERANCE = ParameterSpec(
    'time_jump_tolerance_s', 0.2, 'input stamps going back by more than this are a time jump '
    '(a bag replayed in loop): the node resets its state and carries on', 's', 0.001, 3600.0,
    read_only=True)

#: the lockstep start gate of a node's stream writers (``cdpr_msgs_py.start_gate``)
EXPECTED_SUBSCRIBERS = ParameterSpec(
    'expected_subscribers', '', "start gate: 'topic=count ...' (relative names of this node's "
    'streams): the matched subscriptions each must have before the first tick of the bridge '
    "('' = no wait; the cell runner and the launch file fill it in)", read_only=True)

#: reliability of the monitor's and arbiter's cables/platform stream subscriptions
SENSOR_QOS = ParameterSpec(
    'sensor_qos', 'reliable', 'reliability of the cables/platform stream subscriptions: '
    'best_effort only in real-time mode (lockstep needs reliable)',
    choices=SENSOR_QOS_CHOICES, read_only=True)

#: the 1 kHz readers' history in real time (``cdpr_msgs_py.qos.stream_reader``)
LATEST_ONLY = ParameterSpec(
    'latest_only', False, 'real time: 1 kHz subscriptions keep only the newest sample '
    '(KEEP_LAST 1), so a node that fell behind skips stale ticks; false (lockstep) = KEEP_LAST '
    '1000, nothing skipped', read_only=True)
