"""The cell runner's table of data streams (cell_graph.STREAM_ENDPOINTS) against the live graph.

The runner waits for exactly these endpoints before the bridge ticks, so a stream a node uses but
the table lacks could lose its first ticks again.
"""

import os

from cdpr_bringup.cell_graph import missing_endpoints, NodeSpec, STREAM_ENDPOINTS
from cdpr_msgs_py import names
from cdpr_msgs_py.isolation import DOMAIN_ID_MAX, DOMAIN_ID_MIN
from fault_utils import cell_specs, CellUnderTest, NAMESPACE
import pytest

DATA_STREAMS = {names.full_name(spec.name) for spec in names.TOPICS
                if spec.qos in (names.QOS_STREAM, names.QOS_COMMAND)
                or spec.name == names.MANAGED_CABLES}


def test_missing_endpoints_names_node_verb_and_topic():
    specs = [NodeSpec('cdpr_collision', 'monitor', 'monitor'),
             NodeSpec('cdpr_hw_bridge', 'hw_bridge', 'hw_bridge')]
    seen_sub = {names.full_name(t): {'/cdpr/monitor'} for t in STREAM_ENDPOINTS['monitor'][1]}
    seen_pub = {names.full_name(t): {'/cdpr/hw_bridge'} for t in STREAM_ENDPOINTS['hw_bridge'][0]}
    seen_pub['/cdpr/collision/residuals'] = {'/cdpr/monitor'}
    seen_sub['/cdpr/winch/torque_command'] = {'/cdpr/monitor'}     # the wrong node

    def lookup(table):
        return lambda topic: table.get(topic, set())
    assert missing_endpoints(specs, lookup(seen_pub), lookup(seen_sub)) == \
        ['/cdpr/hw_bridge subscribes winch/torque_command']
    seen_sub['/cdpr/winch/torque_command'].add('/cdpr/hw_bridge')
    assert missing_endpoints(specs, lookup(seen_pub), lookup(seen_sub)) == []


def test_every_stream_writer_is_gated_before_the_first_tick(tmp_path):
    """Every stream writer is gated before the first tick.

    cell_nodes: each node's expected_subscribers counts the table's subscribers of its streams; the
    bridge waits for every other node that has some (cdpr_msgs_py.start_gate).
    """
    specs = cell_specs('fault_hold', tmp_path, record=True)
    ready = []
    for spec in specs:
        counts = {topic: sum(topic in other.subscribes for other in specs)
                  for topic in spec.publishes}
        expected = ' '.join(f'{topic}={n}' for topic, n in counts.items() if n)
        assert spec.parameters.get('expected_subscribers', '') == expected, spec.name
        if expected and spec.executable != 'hw_bridge':
            ready.append(spec.name)
    bridge = next(spec for spec in specs if spec.executable == 'hw_bridge')
    assert sorted(bridge.parameters['expected_ready'].split()) == sorted(ready)
    assert {'controller', 'monitor', 'arbiter'} <= set(ready)


def _expected_subscribers(spec) -> dict[str, str]:
    return dict(item.split('=') for item in spec.parameters['expected_subscribers'].split())


def test_the_composed_cell_keeps_only_the_latched_managed_cables_on_dds(tmp_path):
    """The composed cell keeps only the latched managed cables on DDS.

    ``cdpr sim --composed`` (composed_cell.GROUPS: one process): every node takes the streams of
    the others straight from their publishers; only the monitor still subscribes the arbiter's
    latched management/managed over DDS (a late subscriber gets the latch), so it is the one stream
    the start gate waits for.
    """
    from cdpr_bringup.composed_cell import GROUPS

    assert list(GROUPS.values()) == [('hw_bridge', 'controller', 'monitor', 'arbiter',
                                      'recorder')]
    specs = {spec.name: spec for spec in cell_specs('fault_hold', tmp_path, record=True,
                                                    groups=GROUPS)}
    for name, spec in specs.items():
        table_subscribes = STREAM_ENDPOINTS[spec.executable][1]
        kept = (names.MANAGED_CABLES,) if name == 'monitor' else ()
        assert spec.subscribes == kept, name
        assert spec.tapped == tuple(t for t in table_subscribes if t not in kept), name
        if name != 'arbiter':
            assert spec.parameters.get('expected_subscribers', '') == '', name
    assert _expected_subscribers(specs['arbiter']) == {names.MANAGED_CABLES: '1'}
    assert specs['hw_bridge'].parameters['expected_ready'] == 'arbiter'


def test_composed_nodes_are_gated_without_the_streams_of_their_process_mates(tmp_path):
    """Composed nodes are gated without the streams of their process-mates.

    Composed in two processes, each node takes the streams a process-mate publishes straight from
    its publisher: it is not counted as their subscriber, and still as the subscriber of the other
    process's streams. Latched topics stay on DDS.
    """
    groups = {'cell': ('hw_bridge', 'controller', 'recorder'),
              'collision': ('monitor', 'arbiter')}
    specs = {spec.name: spec for spec in cell_specs('fault_hold', tmp_path, record=True,
                                                    groups=groups)}
    own = set(STREAM_ENDPOINTS['hw_bridge'][0]) | set(STREAM_ENDPOINTS['controller'][0])
    recorder = specs['recorder']
    assert set(recorder.tapped) == own & set(STREAM_ENDPOINTS['recorder'][1])
    assert names.CABLES_MEASURED in recorder.tapped and names.TORQUE_COMMAND in recorder.tapped
    assert set(recorder.subscribes) == set(STREAM_ENDPOINTS['recorder'][1]) - own
    assert names.COLLISION_RESIDUALS in recorder.subscribes
    assert specs['hw_bridge'].tapped == (names.TORQUE_COMMAND,)
    assert specs['controller'].tapped == (names.WINCH_JOINT_STATES, names.CABLES_MEASURED)
    assert specs['controller'].subscribes == (names.MANAGEMENT_COMMAND,)
    assert specs['arbiter'].tapped == (names.COLLISION_RESIDUALS,)
    # the arbiter's latched management/managed stays a DDS subscription of the monitor
    assert specs['monitor'].tapped == (names.MANAGEMENT_COMMAND,)
    assert names.MANAGED_CABLES in specs['monitor'].subscribes

    bridge = _expected_subscribers(specs['hw_bridge'])
    assert bridge[names.CABLES_MEASURED] == '2'   # monitor, arbiter (not controller, recorder)
    assert names.WINCH_JOINT_STATES not in bridge and names.PLATFORM_POSE not in bridge
    controller = _expected_subscribers(specs['controller'])
    assert controller[names.DESIRED_POSE] == '2'     # monitor, arbiter
    assert names.TORQUE_COMMAND not in controller
    arbiter = _expected_subscribers(specs['arbiter'])
    assert arbiter[names.MANAGEMENT_COMMAND] == '2'    # controller, recorder (not the monitor)
    assert arbiter[names.MANAGED_CABLES] == '2'        # monitor, recorder
    assert _expected_subscribers(specs['monitor'])[names.COLLISION_RESIDUALS] == '1'


@pytest.mark.graph
def test_every_node_has_exactly_the_streams_of_the_table(tmp_path, monkeypatch):
    # a domain of its own: the graph is read by node name, and in-process nodes of earlier
    # tests of this run (a bridge node test's hw_bridge) may still be in the run's domain
    session_domain = int(os.environ['ROS_DOMAIN_ID'])
    monkeypatch.setenv('ROS_DOMAIN_ID', str(DOMAIN_ID_MIN + (session_domain - DOMAIN_ID_MIN + 50)
                                            % (DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1)))
    specs = cell_specs('fault_hold', tmp_path, record=True)
    cell = CellUnderTest(specs, tmp_path)
    try:
        cell.start()
        watcher = cell.watch({})
        watcher.wait_for_nodes([f'/{NAMESPACE}/{s.name}' for s in specs], 60,
                               cell.group.check_alive)
        watcher.wait_for_streams(specs, 30, cell.group.check_alive)
        graph = watcher.node
        for spec in specs:
            published = {topic for topic, _ in graph.get_publisher_names_and_types_by_node(
                spec.name, f'/{NAMESPACE}')} & DATA_STREAMS
            subscribed = {topic for topic, _ in graph.get_subscriber_names_and_types_by_node(
                spec.name, f'/{NAMESPACE}')} & DATA_STREAMS
            table_pub, table_sub = STREAM_ENDPOINTS[spec.executable]
            assert published == {names.full_name(t) for t in table_pub}, spec.name
            assert subscribed == {names.full_name(t) for t in table_sub}, spec.name
    finally:
        cell.close()
