"""The one description of the simulated cell's node graph.

Both the cell runner (``cdpr sim``, no ROS install needed) and ``launch/cell.launch.py`` (for
users with ``ros2 launch``) build the graph from :func:`cell_nodes`, so the two can never run
different nodes or parameters.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_msgs_py import names
from cdpr_msgs_py.names import DEFAULT_NAMESPACE
from cdpr_msgs_py.paths import share_dir
import yaml

#: The per-tick data streams each cell executable publishes and subscribes (relative names),
#: plus the arbiter's latched `management/managed` (the monitor waits for it before its first
#: tick). The runner waits until the graph shows all of them, and the bridge's first tick until
#: every writer is matched (cdpr_msgs_py.start_gate), so no node misses the first ticks;
#: tests/test_stream_endpoints.py checks the table against the live graph.
STREAM_ENDPOINTS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    'hw_bridge': ((names.WINCH_JOINT_STATES, names.CABLES_MEASURED, names.CABLES_HELD,
                   names.PLATFORM_POSE, names.SIM_CONTACT, names.SIM_CONTACT_POINT),
                  (names.TORQUE_COMMAND,)),
    'controller': ((names.TORQUE_COMMAND, names.CABLES_DESIRED, names.DESIRED_POSE,
                    names.DESIRED_TWIST),
                   (names.WINCH_JOINT_STATES, names.CABLES_MEASURED, names.MANAGEMENT_COMMAND)),
    'monitor': ((names.COLLISION_RESIDUALS,),
                (names.CABLES_MEASURED, names.CABLES_DESIRED, names.DESIRED_POSE,
                 names.CABLES_HELD, names.MANAGEMENT_COMMAND, names.MANAGED_CABLES)),
    'arbiter': ((names.MANAGEMENT_COMMAND, names.MANAGED_CABLES),
                (names.CABLES_MEASURED, names.COLLISION_RESIDUALS, names.DESIRED_POSE)),
    'recorder': ((), tuple(spec.name for spec in names.TOPICS
                           if spec.qos in (names.QOS_STREAM, names.QOS_COMMAND)
                           or spec.name == names.MANAGED_CABLES)),
}

#: the bridge's loop figures of a run (``hw_bridge`` parameter ``stats_file``), in the out dir
BRIDGE_STATS_FILE = 'bridge_stats.json'


@dataclass(frozen=True)
class NodeSpec:
    """One node of the cell.

    Where it comes from, its arguments (before ``--ros-args``), its run-specific parameters, and
    the streams it takes from publishers in its own process instead of subscribing over DDS
    (``tapped``, composed nodes: :func:`local_taps`).
    """

    package: str
    executable: str
    name: str
    parameters: dict = field(default_factory=dict)
    arguments: tuple[str, ...] = ()
    tapped: tuple[str, ...] = ()

    @property
    def publishes(self) -> tuple[str, ...]:
        """Return the relative names of the data streams this node publishes.

        From STREAM_ENDPOINTS.
        """
        return STREAM_ENDPOINTS.get(self.executable, ((), ()))[0]

    @property
    def subscribes(self) -> tuple[str, ...]:
        """Return the relative names of the data streams this node subscribes.

        From STREAM_ENDPOINTS, less the tapped ones.
        """
        return tuple(topic for topic in STREAM_ENDPOINTS.get(self.executable, ((), ()))[1]
                     if topic not in self.tapped)


#: topics a late subscriber gets from the writer's history: they stay on DDS when composed
_LATCHED = {spec.name for spec in names.TOPICS if spec.qos == names.QOS_STATE}


def local_taps(member: str, group: Iterable[str]) -> tuple[str, ...]:
    """Return the streams a composed node takes straight from a process-mate's publisher.

    The streams the node ``member`` composed in one process with the nodes ``group`` (executables)
    takes from a process-mate instead of subscribing over DDS (cdpr_bringup.composed_cell): what it
    subscribes of what another member publishes. Latched topics stay on DDS (a late subscriber gets
    them from the writer's history), except for the recorder, which records what it is handed.
    """
    published = {topic for other in group if other != member
                 for topic in STREAM_ENDPOINTS.get(other, ((), ()))[0]}
    return tuple(topic for topic in STREAM_ENDPOINTS.get(member, ((), ()))[1]
                 if topic in published and (member == 'recorder' or topic not in _LATCHED))


def missing_endpoints(specs: list[NodeSpec], publishers, subscribers,
                      namespace: str = DEFAULT_NAMESPACE) -> list[str]:
    """Return what the graph still lacks of the cell's data streams.

    'node publishes|subscribes topic' for every endpoint of STREAM_ENDPOINTS not yet seen.
    ``publishers(topic)`` and ``subscribers(topic)`` give the fully qualified node names on an
    absolute topic.
    """
    missing = []
    for spec in specs:
        node = f'/{namespace}/{spec.name}'
        for verb, topics, seen in (('publishes', spec.publishes, publishers),
                                   ('subscribes', spec.subscribes, subscribers)):
            missing += [f'{node} {verb} {topic}' for topic in topics
                        if node not in seen(names.full_name(topic, namespace))]
    return missing


def default_params_file() -> Path:
    """Return the shipped parameter file (``cdpr_bringup/config/params.yaml``)."""
    return share_dir('cdpr_bringup') / 'config' / 'params.yaml'


def cell_nodes(scenario_file: Path, robot_file: Path, hardware_file: Path, out_dir: Path | None,
               time_mode: str = 'lockstep', management: str = 'auto',
               record: bool = True,
               groups: Mapping[str, tuple[str, ...]] | None = None) -> list[NodeSpec]:
    """Return the nodes of one cell run.

    ``out_dir`` receives events.jsonl, bag/ and the bridge's loop figures (None: nothing saved).
    ``groups`` (process name -> node names, e.g. ``composed_cell.GROUPS``): the processes the nodes
    are composed into, None for one process per node; each spec then has its :func:`local_taps`.

    The monitor is told the mock dynamometers' noise (``sensor_noise_std_n``): with noisy
    readings a bit-identical repeat means a stuck sensor.
    """
    events = str(out_dir / 'events.jsonl') if out_dir is not None else ''
    stats = str(out_dir / BRIDGE_STATS_FILE) if out_dir is not None else ''
    noise = load_hardware(hardware_file).dynamometer_noise_std_n
    sim_time = {'use_sim_time': True}
    latest_only = {'latest_only': time_mode == 'realtime'}
    nodes = [
        NodeSpec('cdpr_hw_bridge', 'hw_bridge', 'hw_bridge', {
            'backend': 'sim', 'autostart': False, 'time_mode': time_mode,
            'robot_file': str(robot_file),
            'hardware_file': str(hardware_file), 'scenario_file': str(scenario_file),
            'stats_file': stats}),
        NodeSpec('cdpr_control', 'controller', 'controller', {
            **sim_time, 'robot_file': str(robot_file), 'scenario_file': str(scenario_file),
            'wait_for_management': time_mode == 'lockstep', **latest_only}),
        NodeSpec('cdpr_collision', 'monitor', 'monitor', {
            **sim_time, **latest_only, 'robot_file': str(robot_file), 'events_file': events,
            'sensor_noise_std_n': float(noise)}),
        NodeSpec('cdpr_collision', 'arbiter', 'arbiter', {
            **sim_time, **latest_only, 'robot_file': str(robot_file), 'events_file': events,
            'mode': management}),
    ]
    if record and out_dir is not None:
        nodes.append(NodeSpec('cdpr_bringup', 'recorder', 'recorder', sim_time,
                              ('--output', str(out_dir / 'bag'))))
    present = {spec.name for spec in nodes}
    for members in (groups or {}).values():
        mates = [name for name in members if name in present]
        nodes = [replace(spec, tapped=local_taps(spec.name, mates)) if spec.name in mates
                 else spec for spec in nodes]
    for spec in nodes:
        spec.parameters.update(start_gate_parameters(spec, nodes))
    return nodes


def start_gate_parameters(spec: NodeSpec, nodes: list[NodeSpec]) -> dict[str, str]:
    """Return the start-gate parameters (cdpr_msgs_py.start_gate) of ``spec`` among ``nodes``.

    ``expected_subscribers`` of every node, and for the bridge ``expected_ready``, the other nodes
    whose writers it waits for.
    """
    gate = {'expected_subscribers': expected_subscribers(spec, nodes)}
    if spec.executable == 'hw_bridge':
        gate['expected_ready'] = ' '.join(
            other.name for other in nodes
            if other.executable != 'hw_bridge' and expected_subscribers(other, nodes))
    return gate


def expected_subscribers(publisher: NodeSpec, nodes: list[NodeSpec]) -> str:
    """Return 'topic=count ...' for each stream ``publisher`` publishes.

    The count: how many of ``nodes`` subscribe it (the start gate, parameter
    ``expected_subscribers``, cdpr_msgs_py.start_gate: the bridge's first tick waits for these
    matches of every node's writers).
    """
    counts = {topic: sum(topic in spec.subscribes for spec in nodes)
              for topic in publisher.publishes}
    return ' '.join(f'{topic}={count}' for topic, count in counts.items() if count)


def write_params_file(path: Path, nodes: list[NodeSpec], defaults: Path | None = None,
                      namespace: str = DEFAULT_NAMESPACE) -> Path:
    """Write one ``--params-file`` YAML: the shipped defaults overlaid with the run's values."""
    defaults = default_params_file() if defaults is None else defaults
    merged: dict = yaml.safe_load(defaults.read_text()) or {}
    for spec in nodes:
        key = f'/{namespace}/{spec.name}'
        block = merged.setdefault(key, {}).setdefault('ros__parameters', {})
        block.update(merged.get(f'/**/{spec.name}', {}).get('ros__parameters', {}))
        block.update(spec.parameters)
    for spec in nodes:
        merged.pop(f'/**/{spec.name}', None)
    path.write_text(yaml.safe_dump(merged, sort_keys=True))
    return path
