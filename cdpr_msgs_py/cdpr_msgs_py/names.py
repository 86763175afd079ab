"""Topic names, joint names and cable numbering of the CDPR collision cell.

The contract: docs/INTERFACES.md §1.2 (numbering), §2 (topics).

Topic names are relative: nodes run in the namespace ``cdpr`` by default, so
``winch/joint_states`` is seen as ``/cdpr/winch/joint_states``. Cables are numbered 1..8 where a
person reads (names, events, logs) and indexed 0..7 in arrays.
"""

import importlib
import operator
from typing import NamedTuple

DEFAULT_NAMESPACE = 'cdpr'

N_CABLES = 8
CABLE_NAMES = tuple(f'cable_{number}' for number in range(1, N_CABLES + 1))
WINCH_NAMES = tuple(f'winch_{number}' for number in range(1, N_CABLES + 1))

# --- topics (relative unless absolute by nature) ---
#: winch q [rad], q_dot [rad/s], applied torque [N m]; names winch_1..8; bridge, 1 kHz
WINCH_JOINT_STATES = 'winch/joint_states'
#: encoder cable length [m], length rate [m/s], measured tension tau_m [N]; bridge, 1 kHz
CABLES_MEASURED = 'cables/measured'
#: effort = 1.0 where that tick's cables/measured effort is a held value, else 0.0
#: (cdpr_msgs_py.held_readings); bridge, one per cables/measured, same stamp
CABLES_HELD = 'cables/held'
#: l_d [m], l_dot_d [m/s], tau_d [N]; controller, 1 kHz
CABLES_DESIRED = 'cables/desired'
#: effort = motor torque Gamma [N m], names winch_1..8, stamp = the measurement answered
TORQUE_COMMAND = 'winch/torque_command'
#: desired platform pose in world; controller, 1 kHz
DESIRED_POSE = 'platform/desired_pose'
#: desired platform twist [p_dot, omega] in world; controller, 1 kHz
DESIRED_TWIST = 'platform/desired_twist'
#: ground-truth platform pose in world (simulation only), 1 kHz
PLATFORM_POSE = 'platform/pose'
#: collision phase / cable / severity (DiagnosticArray), transient-local, on change + 10 Hz
COLLISION_STATE = 'collision/state'
#: labelled dtau, g, f_eq, stamp, verdict (Float64MultiArray), monitor, 1 kHz
COLLISION_RESIDUALS = 'collision/residuals'
#: per-cable delta_q [rad], feedback factor [0..1], tau_max [N]; arbiter, every tick
MANAGEMENT_COMMAND = 'management/command'
#: the cables under management (DiagnosticArray, cdpr_msgs_py.managed_cables); arbiter,
#: transient-local, on change: what a restarted monitor rebuilds its records from
MANAGED_CABLES = 'management/managed'
#: ground-truth human force on the cable [N] (simulation only), 1 kHz
SIM_CONTACT = 'sim/contact'
#: contact point of the hand in world [m] (simulation only), published only while in contact
SIM_CONTACT_POINT = 'sim/contact_point'
#: start-up handshake, not data (std_msgs/String: a node's name, latched per writer): the
#: node's stream writers are matched (cdpr_msgs_py.start_gate); not recorded
LOCKSTEP_READY = 'lockstep/ready'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
#: /diagnostics status of the bridge's held (non-finite) tension readings, for people (the
#: data is on CABLES_HELD), named '<namespace>/hw_bridge/tension_sensors'; keys stamp_ns (tick
#: of the last change), held_cables (space-separated 1..8), nonfinite_readings; published on
#: change and at 1 Hz
TENSION_SENSORS_STATUS = 'hw_bridge/tension_sensors'


def status_name(namespace: str, name: str) -> str:
    """/diagnostics status ``name`` of the cell in ``namespace``: 'cdpr/hw_bridge/...'."""
    return f'{namespace.strip("/")}/{name}'.lstrip('/')


class TopicSpec(NamedTuple):
    """A topic of the cell: relative (or absolute) name, ROS type string and QoS key."""

    name: str
    type: str  # noqa: A003 (public API name)
    qos: str


# QoS keys (profiles in cdpr_msgs_py.qos)
QOS_STREAM = 'stream'
QOS_COMMAND = 'command'
QOS_STATE = 'state'
QOS_DIAGNOSTICS = 'diagnostics'
QOS_CLOCK = 'clock'

JOINT_STATE = 'sensor_msgs/msg/JointState'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
POINT_STAMPED = 'geometry_msgs/msg/PointStamped'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'

#: every topic of the cell, once (recorder, replay and viewer iterate over it)
TOPICS = (
    TopicSpec(CLOCK, CLOCK_TYPE, QOS_CLOCK),
    TopicSpec(WINCH_JOINT_STATES, JOINT_STATE, QOS_STREAM),
    TopicSpec(CABLES_MEASURED, JOINT_STATE, QOS_STREAM),
    TopicSpec(CABLES_HELD, JOINT_STATE, QOS_STREAM),
    TopicSpec(CABLES_DESIRED, JOINT_STATE, QOS_STREAM),
    TopicSpec(TORQUE_COMMAND, JOINT_STATE, QOS_STREAM),
    TopicSpec(DESIRED_POSE, POSE_STAMPED, QOS_STREAM),
    TopicSpec(DESIRED_TWIST, TWIST_STAMPED, QOS_STREAM),
    TopicSpec(PLATFORM_POSE, POSE_STAMPED, QOS_STREAM),
    TopicSpec(COLLISION_RESIDUALS, FLOAT64_MULTI_ARRAY, QOS_STREAM),
    TopicSpec(COLLISION_STATE, DIAGNOSTIC_ARRAY, QOS_STATE),
    TopicSpec(MANAGEMENT_COMMAND, JOINT_STATE, QOS_COMMAND),
    TopicSpec(MANAGED_CABLES, DIAGNOSTIC_ARRAY, QOS_STATE),
    TopicSpec(SIM_CONTACT, WRENCH_STAMPED, QOS_STREAM),
    TopicSpec(SIM_CONTACT_POINT, POINT_STAMPED, QOS_STREAM),
    TopicSpec(DIAGNOSTICS, DIAGNOSTIC_ARRAY, QOS_DIAGNOSTICS),
)

_TOPICS_BY_NAME = {spec.name: spec for spec in TOPICS}


def full_name(topic: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Return the absolute name of ``topic`` in ``namespace`` (absolute names unchanged)."""
    if topic.startswith('/'):
        return topic
    namespace = namespace.strip('/')
    return f'/{namespace}/{topic}' if namespace else f'/{topic}'


def topic_spec(topic: str) -> TopicSpec:
    """Return the spec of ``topic``, given relative or absolute in any namespace."""
    spec = _TOPICS_BY_NAME.get(topic)
    if spec is not None:
        return spec
    for name, spec in _TOPICS_BY_NAME.items():
        if name.startswith('/'):
            continue
        if topic.endswith('/' + name):
            return spec
    known = ', '.join(_TOPICS_BY_NAME)
    raise KeyError(f'unknown topic {topic!r} (known: {known})')


def message_class(type_string: str):
    """Import and return the message class of ``'pkg/msg/Name'``."""
    try:
        package, kind, name = type_string.split('/')
    except ValueError:
        raise ValueError(f"type {type_string!r}: expected 'package/msg/Name'") from None
    if kind != 'msg':
        raise ValueError(f"type {type_string!r}: expected 'package/msg/Name'")
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _as_integer(value, what: str, valid: str) -> int:
    if isinstance(value, bool):
        raise TypeError(f'{what}: expected an integer {valid}, got {value!r}')
    try:
        return operator.index(value)
    except TypeError:
        raise TypeError(f'{what}: expected an integer {valid}, got {value!r}') from None


def cable_number(index: int) -> int:
    """Return the person-facing cable number 1..8 of the 0-based array ``index``."""
    index = _as_integer(index, 'cable index', f'0..{N_CABLES - 1}')
    if not 0 <= index < N_CABLES:
        raise ValueError(f'cable index: expected 0..{N_CABLES - 1}, got {index}')
    return index + 1


def cable_index(number: int) -> int:
    """Return the 0-based array index of the person-facing cable ``number`` 1..8."""
    number = _as_integer(number, 'cable number', f'1..{N_CABLES}')
    if not 1 <= number <= N_CABLES:
        raise ValueError(f'cable number: expected 1..{N_CABLES}, got {number}')
    return number - 1
