"""One QoS profile per stream of the cell (docs/INTERFACES.md §4, ARCHITECTURE §3).

Every 1 kHz stream is RELIABLE, KEEP_LAST 1000 (1 s of history), VOLATILE: nothing is lost in
lockstep, and a consumer that falls behind (the recorder or the monitor on a loaded machine, a
wall-clock paced replay) catches up instead of losing ticks (depth does not affect matching);
the management command is RELIABLE KEEP_LAST 1000; the collision state is latched (TRANSIENT_LOCAL,
depth 1) so a late subscriber sees the current state; /diagnostics is RELIABLE KEEP_LAST 10.
The /clock publisher is RELIABLE KEEP_LAST 1000, which the BEST_EFFORT clock subscription of
rclpy's time source accepts. In real time the 1 kHz *readers* of the cell keep only the newest
sample (:data:`STREAM_LATEST`, node parameter ``latest_only``): a consumer that fell behind
then skips stale ticks instead of working through a backlog (which held the loop latency at
tens of ms); writers keep 1 s, so a deep reader (the recorder) loses nothing.

`STREAM_BEST_EFFORT` (BEST_EFFORT, KEEP_LAST 5) is the option for a real-time-mode consumer
that tolerates lost ticks (monitor and arbiter `sensor_qos`): a best-effort reader matches the
reliable writers and is never retransmitted to. Lockstep needs RELIABLE: every lost sample
there costs a wait (a deadline miss) and makes a run differ from the next.
"""

from cdpr_msgs_py import names
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STREAM_DEPTH = 1000     # 1 s at 1 kHz


def _profile(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


#: 1 kHz measurement / command streams
STREAM = _profile(STREAM_DEPTH)
#: a 1 kHz stream read best-effort (real-time mode, loss-tolerant consumers)
STREAM_BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                                reliability=ReliabilityPolicy.BEST_EFFORT,
                                durability=DurabilityPolicy.VOLATILE)
SENSOR_QOS_CHOICES = ('reliable', 'best_effort')
#: 1 kHz reader in real time: only the newest sample (see the module docstring)
STREAM_LATEST = _profile(1)
#: the management command (arbiter -> controller), must not be silently dropped
COMMAND = _profile(STREAM_DEPTH)
#: latched collision state
STATE = _profile(1, DurabilityPolicy.TRANSIENT_LOCAL)
#: /diagnostics
DIAGNOSTICS = _profile(10)
#: /clock published by the bridge
CLOCK = _profile(STREAM_DEPTH)

PROFILES = {
    names.QOS_STREAM: STREAM,
    names.QOS_COMMAND: COMMAND,
    names.QOS_STATE: STATE,
    names.QOS_DIAGNOSTICS: DIAGNOSTICS,
    names.QOS_CLOCK: CLOCK,
}


def sensor_stream(choice: str, latest_only: bool = False) -> QoSProfile:
    """Return the monitor's / arbiter's profile of a 1 kHz sensor stream.

    ``choice`` 'best_effort', or 'reliable' (:data:`STREAM_LATEST` in real time with
    ``latest_only``, else :data:`STREAM`).
    """
    if choice not in SENSOR_QOS_CHOICES:
        raise ValueError(f'sensor_qos: expected one of {SENSOR_QOS_CHOICES}, got {choice!r}')
    if choice == 'best_effort':
        return STREAM_BEST_EFFORT
    return STREAM_LATEST if latest_only else STREAM


def stream_reader(latest_only: bool) -> QoSProfile:
    """Reader profile of a 1 kHz stream: :data:`STREAM_LATEST` in real time, else STREAM."""
    return STREAM_LATEST if latest_only else STREAM


def qos_for(topic_name: str) -> QoSProfile:
    """Return the profile of ``topic_name`` (relative, or absolute in any namespace).

    Raises KeyError for a topic not in :data:`cdpr_msgs_py.names.TOPICS`.
    """
    return PROFILES[names.topic_spec(topic_name).qos]
