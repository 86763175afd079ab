"""Parameter declaration and validation on a real node in its own Context; run_node shutdown."""

import math
import os
import selectors
import signal
import subprocess
import sys
import textwrap

from cdpr_msgs_py.node_runtime import declare_parameters, ParameterSpec
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Int32

SPECS = (
    ParameterSpec('threshold', 5.0, 'detection threshold T_h on |dtau|', 'N', min=0.0, max=100.0),
    ParameterSpec('window', 10, 'end-detection window', 'ticks', min=1),
    ParameterSpec('mode', 'auto', 'management mode', choices=('auto', 'off', 'strategy1')),
    ParameterSpec('enabled', True, 'management enabled'),
    ParameterSpec('gains', [1.0, 2.0], 'PID gains', '1/s'),
    ParameterSpec('robot_file', '', 'robot YAML path', read_only=True),
)


def _node(context, overrides=()):
    return Node('param_test', context=context, parameter_overrides=list(overrides),
                start_parameter_services=False, enable_rosout=False)


def test_declared_with_descriptors_and_defaults(context):
    node = _node(context)
    values = declare_parameters(node, SPECS)
    assert values == {'threshold': 5.0, 'window': 10, 'mode': 'auto', 'enabled': True,
                      'gains': [1.0, 2.0], 'robot_file': ''}
    threshold = node.describe_parameter('threshold')
    assert threshold.type == ParameterType.PARAMETER_DOUBLE
    assert threshold.description.endswith('[N]')
    assert (threshold.floating_point_range[0].from_value,
            threshold.floating_point_range[0].to_value) == (0.0, 100.0)
    assert node.describe_parameter('window').integer_range[0].from_value == 1
    assert 'one of: auto, off, strategy1' in node.describe_parameter('mode').additional_constraints
    assert node.describe_parameter('gains').type == ParameterType.PARAMETER_DOUBLE_ARRAY
    node.destroy_node()


@pytest.mark.parametrize('parameter, reason', [
    (Parameter('threshold', value=200.0), 'out of range'),
    (Parameter('threshold', value=math.nan), ''),
    (Parameter('threshold', value=math.inf), ''),
    (Parameter('threshold', value=7), 'Wrong parameter type'),
    (Parameter('window', value=0), 'out of range'),
    (Parameter('mode', value='manual'), "mode: 'manual' is not one of auto, off, strategy1"),
    (Parameter('enabled', value='yes'), 'Wrong parameter type'),
    (Parameter('gains', value=[1.0, math.nan]), 'gains: [1.0, nan] is not finite'),
    (Parameter('robot_file', value='x.yaml'), 'read-only'),
])
def test_bad_values_are_refused_with_a_reason(context, parameter, reason):
    node = _node(context)
    applied = []
    declare_parameters(node, SPECS, on_change=lambda name, value: applied.append(name))
    before = node.get_parameter(parameter.name).value
    result, = node.set_parameters([parameter])
    assert not result.successful and reason in result.reason and result.reason
    assert node.get_parameter(parameter.name).value == before
    assert applied == []
    node.destroy_node()


def test_good_values_are_applied_through_the_callback(context):
    node = _node(context)
    applied = []
    declare_parameters(node, SPECS, on_change=lambda name, value: applied.append((name, value)))
    results = node.set_parameters([Parameter('threshold', value=7.5),
                                   Parameter('mode', value='off')])
    assert all(result.successful for result in results)
    assert applied == [('threshold', 7.5), ('mode', 'off')]
    assert node.get_parameter('threshold').value == 7.5
    node.destroy_node()


def test_start_up_overrides_are_validated(context):
    node = _node(context, [Parameter('threshold', value=12.0), Parameter('robot_file',
                                                                         value='r.yaml')])
    values = declare_parameters(node, SPECS)
    assert values['threshold'] == 12.0 and values['robot_file'] == 'r.yaml'
    node.destroy_node()
    bad_choice = _node(context, [Parameter('mode', value='bogus')])
    with pytest.raises(InvalidParameterValueException, match='not one of'):
        declare_parameters(bad_choice, SPECS)
    bad_choice.destroy_node()
    bad_range = _node(context, [Parameter('threshold', value=-1.0)])
    with pytest.raises(InvalidParameterValueException):
        declare_parameters(bad_range, SPECS)
    bad_range.destroy_node()
    bad_type = _node(context, [Parameter('threshold', value=3)])
    with pytest.raises(InvalidParameterTypeException):
        declare_parameters(bad_type, SPECS)
    bad_type.destroy_node()


def _threshold_within_window(values):
    if values['threshold'] > values['window']:
        return f"threshold: {values['threshold']} above window {values['window']}"
    return None


def test_the_check_across_parameters_refuses_what_it_names(context):
    node = _node(context)
    applied = []
    declare_parameters(node, SPECS, lambda name, value: applied.append(name),
                       check=_threshold_within_window)
    result, = node.set_parameters([Parameter('threshold', value=12.0)])
    assert not result.successful and result.reason == 'threshold: 12.0 above window 10'
    assert node.get_parameter('threshold').value == 5.0 and applied == []
    results = node.set_parameters_atomically([Parameter('window', value=20),
                                              Parameter('threshold', value=12.0)])
    assert results.successful and node.get_parameter('threshold').value == 12.0
    node.destroy_node()
    bad = _node(context, [Parameter('threshold', value=12.0)])
    with pytest.raises(InvalidParameterValueException, match='above window'):
        declare_parameters(bad, SPECS, check=_threshold_within_window)
    bad.destroy_node()


@pytest.mark.parametrize('kwargs, match', [
    ({'name': 'x', 'default': 5.0, 'description': '', 'min': 1.0, 'max': 0.0},
     'min 1.0 > max 0.0'),
    ({'name': 'x', 'default': 'a', 'description': '', 'min': 0.0}, 'a range needs a number'),
    ({'name': 'x', 'default': None, 'description': ''}, 'must be a bool, int, float, str'),
    ({'name': 'x', 'default': [1, 'a'], 'description': ''}, 'must be a bool'),
    ({'name': 'x', 'default': -1.0, 'description': '', 'min': 0.0}, 'default: x: -1.0 not in'),
    ({'name': 'x', 'default': 'b', 'description': '', 'choices': ('a',)}, 'default: x:'),
])
def test_bad_specs_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ParameterSpec(**kwargs)


RUNNER = textwrap.dedent("""
    import sys
    from rclpy.node import Node
    from cdpr_msgs_py.node_runtime import run_node

    def make():
        node = Node('run_node_test')
        def announce():
            timer.cancel()
            print('spinning', flush=True)
        timer = node.create_timer(0.01, announce)
        return node

    sys.exit(run_node(make))
""")


@pytest.mark.parametrize('signal_name', ['SIGTERM', 'SIGINT'])
def test_run_node_exits_cleanly_on_signal(signal_name):
    process = subprocess.Popen([sys.executable, '-c', RUNNER], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        selector = selectors.DefaultSelector()
        selector.register(process.stdout, selectors.EVENT_READ)
        assert selector.select(timeout=20), 'the node never started spinning'
        assert process.stdout.readline().strip() == 'spinning'
        process.send_signal(getattr(signal, signal_name))
        assert process.wait(timeout=20) == 0, process.stderr.read()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


# a node factory that takes a signal half-way through building its node. rclpy shuts the
# context down from its own thread, so the shutdown lands at some rcl call after the signal:
# 'in_factory' makes one more rcl call at once (it fails on the shut down context, or not yet),
# 'after_factory' first waits for the shutdown and returns, so the runner's own next rcl call
# is the first on the shut down context (the race that once failed CI; SIGTERM only: SIGINT
# also raises KeyboardInterrupt in the factory at once).
STOPPED_WHILE_STARTING = textwrap.dedent("""
    import os, signal, sys, time
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Bool
    from cdpr_msgs_py.node_runtime import run_node

    def make():
        node = Node('run_node_test')
        os.kill(os.getpid(), signal.SIGNAL_NAME)
        if 'WHEN' == 'after_factory':
            deadline = time.monotonic() + 20
            while rclpy.ok() and time.monotonic() < deadline:
                time.sleep(0.001)
            print('shut down' if not rclpy.ok() else 'still up', flush=True)
            return node
        node.create_publisher(Bool, 'after_the_signal', 1)
        print('built', flush=True)
        return node

    sys.exit(run_node(make))
""")


@pytest.mark.parametrize('signal_name, when', [
    ('SIGTERM', 'in_factory'), ('SIGINT', 'in_factory'), ('SIGTERM', 'after_factory')])
def test_run_node_exits_cleanly_on_a_signal_during_start_up(signal_name, when):
    script = STOPPED_WHILE_STARTING.replace('SIGNAL_NAME', signal_name).replace('WHEN', when)
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=60, env=dict(os.environ))
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr and 'Exception' not in result.stderr
    if when == 'after_factory':
        assert result.stdout.strip() == 'shut down'


# --- LeanExecutor: every entity kind runs, entities made while spinning join ---

def test_lean_executor_runs_subscriptions_timers_services_clients_and_tasks(context, spin_until):
    from cdpr_msgs_py.node_runtime import make_executor
    from std_msgs.msg import Int32
    from std_srvs.srv import SetBool

    node = Node('lean_test', context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    received, ticks, done = [], [], []
    node.create_subscription(Int32, 'numbers', lambda msg: received.append(msg.data), 10)
    publisher = node.create_publisher(Int32, 'numbers', 10)
    timer = node.create_timer(0.005, lambda: ticks.append(1))

    def serve(request, response):
        response.success, response.message = True, f'got {request.data}'
        return response

    node.create_service(SetBool, 'toggle', serve)
    client = node.create_client(SetBool, 'toggle')
    spin_until(executor, lambda: publisher.get_subscription_count() == 1, 'subscription match')
    for number in range(5):
        publisher.publish(Int32(data=number))
    spin_until(executor, lambda: len(received) == 5, 'five messages')
    assert received == [0, 1, 2, 3, 4]
    spin_until(executor, lambda: len(ticks) >= 3, 'three timer ticks')
    timer.cancel()
    spin_until(executor, client.service_is_ready, 'service discovery')
    future = client.call_async(SetBool.Request(data=True))
    future.add_done_callback(lambda f: done.append(f.result().message))  # runs as a task
    spin_until(executor, lambda: done, 'response and its done-callback')
    assert done == ['got True']

    async def coroutine_callback():
        done.append('coroutine')
    executor.create_task(coroutine_callback)
    spin_until(executor, lambda: done[-1] == 'coroutine', 'task')
    executor.shutdown()


def test_lean_executor_returns_on_timeout_and_on_context_shutdown(context):
    import time

    from cdpr_msgs_py.node_runtime import make_executor
    from rclpy.executors import ExternalShutdownException

    node = Node('lean_timeout', context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    start = time.monotonic()
    executor.spin_once(timeout_sec=0.05)
    assert time.monotonic() - start < 5.0
    rclpy.shutdown(context=context)
    with pytest.raises(ExternalShutdownException):
        executor.spin_once(timeout_sec=5.0)


def test_lean_executor_delivers_qos_events_to_their_handlers(context, spin_until):
    from cdpr_msgs_py.node_runtime import make_executor
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    node = Node('lean_events', context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    events = []
    node.create_subscription(
        Int32, 'mismatch', lambda msg: None,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
    node.create_publisher(Int32, 'mismatch',
                          QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    spin_until(executor, lambda: events, 'incompatible-QoS event')
    assert events[0].total_count >= 1


def test_lean_executor_take_all_drains_a_subscription_in_one_spin(context, spin_until):
    from cdpr_msgs_py.node_runtime import make_executor
    from std_msgs.msg import Int32

    node = Node('lean_take_all', context=context)
    executor = make_executor(context=context, take_all=True)
    executor.add_node(node)
    received = []
    node.create_subscription(Int32, 'burst', lambda msg: received.append(msg.data), 10)
    publisher = node.create_publisher(Int32, 'burst', 10)
    spin_until(executor, lambda: publisher.get_subscription_count() == 1, 'subscription match')
    for number in range(5):
        publisher.publish(Int32(data=number))
    spin_until(executor, lambda: received, 'the burst')
    assert received == [0, 1, 2, 3, 4]     # intra-process delivery: all queued at the first wait


class _Observer(Node):
    """A node the LeanExecutor polls instead of waiting on (like the recorder)."""

    def __init__(self, period_s: float, topic: str, **kwargs):
        self.executor_poll_period_s = period_s
        super().__init__('lean_observer', **kwargs)
        self.received = []
        self.create_subscription(Int32, topic, lambda msg: self.received.append(msg.data), 10)


def test_lean_executor_polls_an_observer_node_instead_of_waiting_on_it(context, spin_until):
    from cdpr_msgs_py.node_runtime import make_executor

    observer = _Observer(period_s=30.0, topic='observed', context=context)
    node = Node('lean_observed', context=context)
    executor = make_executor(context=context)
    executor.add_node(observer)
    executor.add_node(node)
    received = []
    node.create_subscription(Int32, 'observed', lambda msg: received.append(msg.data), 10)
    publisher = node.create_publisher(Int32, 'observed', 10)
    spin_until(executor, lambda: publisher.get_subscription_count() >= 2, 'subscription match')
    executor.spin_once(timeout_sec=0.0)     # the first spin polls: nothing yet
    for number in range(3):
        publisher.publish(Int32(data=number))
    spin_until(executor, lambda: len(received) == 3, 'the waited-on subscription')
    assert observer.received == []      # its next poll is 30 s away
    executor._next_poll_ns = 0          # as when the period has passed
    executor.spin_once(timeout_sec=0.0)
    assert observer.received == [0, 1, 2]   # drained in one go
    executor.shutdown()
    observer.destroy_node()
    node.destroy_node()


def test_lean_executor_blocking_spin_wakes_for_the_next_poll(context, spin_until):
    import time

    from cdpr_msgs_py.node_runtime import make_executor

    observer = _Observer(period_s=0.05, topic='polled', context=context)
    publisher = Node('lean_publisher', context=context).create_publisher(Int32, 'polled', 10)
    executor = make_executor(context=context)
    executor.add_node(observer)
    spin_until(executor, lambda: publisher.get_subscription_count() >= 1, 'subscription match')
    executor.spin_once(timeout_sec=0.0)     # a poll: nothing yet
    publisher.publish(Int32(data=7))
    start = time.monotonic()
    while not observer.received and time.monotonic() - start < 30.0:
        executor.spin_once(timeout_sec=30.0)    # nothing is waited on: only the poll wakes it
    assert observer.received == [7]
    assert time.monotonic() - start < 15.0      # not the 30 s timeout
    executor.shutdown()
    observer.destroy_node()


def test_lean_executor_runs_a_ready_subscription_before_a_ready_timer(context, spin_until):
    """A real-time tick (timer) must see the command that arrived before it fired."""
    import time

    from cdpr_msgs_py.node_runtime import make_executor
    from std_msgs.msg import Int32

    node = Node('lean_order', context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    order = []
    node.create_subscription(Int32, 'order', lambda msg: order.append('subscription'), 10)
    publisher = node.create_publisher(Int32, 'order', 10)
    spin_until(executor, lambda: publisher.get_subscription_count() == 1, 'subscription match')
    timer = node.create_timer(0.001, lambda: order.append('timer'))
    deadline = time.monotonic() + 1.0
    while timer.time_until_next_call() > 0:       # the timer is due: both ready at the wait
        assert time.monotonic() < deadline, 'timer never due'
    publisher.publish(Int32(data=1))
    spin_until(executor, lambda: 'subscription' in order, 'the message')
    assert order[0] == 'subscription'


def test_a_latest_only_reader_skips_a_backlog(context, spin_until):
    from cdpr_msgs_py import qos
    from cdpr_msgs_py.node_runtime import make_executor
    from std_msgs.msg import Int32

    node = Node('lean_latest', context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    received = []
    node.create_subscription(Int32, 'latest', lambda msg: received.append(msg.data),
                             qos.stream_reader(latest_only=True))
    publisher = node.create_publisher(Int32, 'latest', qos.STREAM)
    spin_until(executor, lambda: publisher.get_subscription_count() == 1, 'subscription match')
    for number in range(5):
        publisher.publish(Int32(data=number))
    spin_until(executor, lambda: 4 in received, 'the newest message')
    assert received == [4]


def test_lean_executor_serves_a_service_behind_a_busy_subscription(context, spin_until):
    """The lean executor serves a service behind a busy subscription.

    Services join the wait set every service_period_s only; a stream that keeps a subscription
    ready at every spin must not starve them.
    """
    import time

    from cdpr_msgs_py.node_runtime import LeanExecutor
    from std_msgs.msg import Int32
    from std_srvs.srv import SetBool

    node = Node('lean_busy', context=context)
    executor = LeanExecutor(context=context, service_period_s=0.02)
    executor.add_node(node)
    received, served = [], []
    node.create_subscription(Int32, 'busy', lambda msg: received.append(msg.data), 10)
    publisher = node.create_publisher(Int32, 'busy', 10)
    node.create_service(SetBool, 'busy_toggle',
                        lambda request, response: served.append(request.data) or response)
    client = node.create_client(SetBool, 'busy_toggle')
    spin_until(executor, lambda: publisher.get_subscription_count() == 1, 'subscription match')
    spin_until(executor, client.service_is_ready, 'service discovery')
    future = client.call_async(SetBool.Request(data=True))
    deadline = time.monotonic() + 10.0
    while not future.done():
        assert time.monotonic() < deadline, 'the service starved behind the subscription'
        publisher.publish(Int32(data=len(received)))     # ready at every spin
        executor.spin_once(timeout_sec=1.0)
    assert served == [True] and len(received) > 0


def test_lean_executor_blocking_spin_serves_a_request_at_once(context):
    """A spin that finds nothing ready waits with the services in the wait set."""
    import threading
    import time

    from cdpr_msgs_py.node_runtime import LeanExecutor
    from std_srvs.srv import SetBool

    server = Node('lean_server', context=context)
    executor = LeanExecutor(context=context, service_period_s=3600.0)
    executor.add_node(server)
    server.create_service(SetBool, 'idle_toggle', lambda request, response: response)
    executor.spin_once(timeout_sec=0)       # services polled now: next poll in an hour
    client_node = Node('lean_client', context=context)
    client = client_node.create_client(SetBool, 'idle_toggle')
    assert client.wait_for_service(timeout_sec=10.0)
    client_executor = LeanExecutor(context=context)
    client_executor.add_node(client_node)
    served = threading.Event()
    thread = threading.Thread(target=lambda: (executor.spin_once(timeout_sec=30.0),
                                              served.set()))
    thread.start()
    future = client.call_async(SetBool.Request(data=True))
    start = time.monotonic()
    while not future.done():
        assert time.monotonic() - start < 10.0, 'request not served by the blocking spin'
        client_executor.spin_once(timeout_sec=0.05)
    assert served.wait(10.0)
    thread.join(10.0)


def test_tighten_timer_slack_sets_the_threads_slack():
    """run_node's processes wait with 1 us of timer slack, not the kernel's 50 us."""
    import ctypes

    from cdpr_msgs_py.node_runtime import tighten_timer_slack, TIMER_SLACK_NS

    if not sys.platform.startswith('linux'):
        assert tighten_timer_slack() is False
        return
    pr_get_timerslack = 30
    libc = ctypes.CDLL(None)
    previous = libc.prctl(pr_get_timerslack, 0, 0, 0, 0)
    try:
        assert tighten_timer_slack(2000) is True
        assert libc.prctl(pr_get_timerslack, 0, 0, 0, 0) == 2000
        assert tighten_timer_slack() is True
        assert libc.prctl(pr_get_timerslack, 0, 0, 0, 0) == TIMER_SLACK_NS
    finally:
        libc.prctl(29, previous, 0, 0, 0)


def test_call_soon_runs_right_after_the_callback_in_order_before_the_next_wait(context):
    """A function scheduled in a callback runs right after it, in order, before the next wait.

    It runs once that callback has returned, in the same spin (no wait in between), after the
    ones scheduled before it, also when it was itself scheduled by one of them; outside a
    callback nothing is scheduled.
    """
    import threading

    from cdpr_msgs_py.node_runtime import make_executor

    node = Node('soon_order', context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    order = []

    def then(tag, more=None):
        def function():
            order.append(tag)
            if more is not None:
                assert executor.call_soon(more)
        return function

    def on_guard():
        assert executor.call_soon(then('first', more=then('nested')))
        assert executor.call_soon(then('second'))
        order.append('callback')

    guard = node.create_guard_condition(on_guard)
    assert executor.call_soon(then('outside')) is False
    other = []
    thread = threading.Thread(target=lambda: other.append(executor.call_soon(then('thread'))))
    thread.start()
    thread.join()
    assert other == [False]
    guard.trigger()
    executor.spin_once(timeout_sec=5.0)
    assert order == ['callback', 'first', 'second', 'nested']
    executor.shutdown()


def _endless_chain(context, name):
    """Start an endless call_soon chain on a LeanExecutor; return (node, executor, runs).

    The node's guard starts a call_soon chain that schedules itself for ever (a lockstep loop of
    local deliveries); returned after the first spin, which ran exactly SOON_PER_SPIN of it.
    """
    from cdpr_msgs_py.node_runtime import make_executor, SOON_PER_SPIN

    node = Node(name, context=context)
    executor = make_executor(context=context)
    executor.add_node(node)
    runs = []

    def again():
        runs.append(1)
        executor.call_soon(again)

    node.create_guard_condition(lambda: executor.call_soon(again)).trigger()
    executor.spin_once(timeout_sec=5.0)
    assert len(runs) == SOON_PER_SPIN
    return node, executor, runs


def test_call_soon_without_end_leaves_timers_and_guards_their_turn(context, spin_until):
    """An endless call_soon chain leaves timers and guards their turn.

    It runs at most SOON_PER_SPIN functions per spin; a timer and a guard condition still run.
    """
    from cdpr_msgs_py.node_runtime import SOON_PER_SPIN

    node, executor, runs = _endless_chain(context, 'soon_budget')
    ticks, guarded = [], []
    node.create_timer(0.002, lambda: ticks.append(1))
    other = node.create_guard_condition(lambda: guarded.append(1))
    other.trigger()
    spin_until(executor, lambda: len(ticks) >= 3 and guarded, 'the timer and the guard')
    assert len(runs) > 3 * SOON_PER_SPIN      # the chain went on meanwhile
    executor.shutdown()


def test_call_soon_functions_run_while_a_task_is_pending(context):
    """What call_soon scheduled runs while a task is pending.

    With a task pending (rclpy's generic path spins then), what call_soon scheduled still runs,
    and the spin does not block on it.
    """
    import time

    from cdpr_msgs_py.node_runtime import SOON_PER_SPIN
    from rclpy.task import Future

    node, executor, runs = _endless_chain(context, 'soon_task')
    never = Future()

    async def waiting():
        await never
    executor.create_task(waiting)
    start = time.monotonic()
    executor.spin_once(timeout_sec=30.0)
    assert time.monotonic() - start < 15.0       # did not wait out the timeout
    assert len(runs) == 2 * SOON_PER_SPIN
    never.cancel()
    executor.shutdown()
