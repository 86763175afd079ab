"""Names, numbering, the topic table and one QoS profile per stream."""

from cdpr_msgs_py import names, qos
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy


def test_cable_numbering_round_trip():
    assert [names.cable_number(i) for i in range(8)] == list(range(1, 9))
    assert [names.cable_index(n) for n in range(1, 9)] == list(range(8))
    assert names.cable_number(np.int64(7)) == 8
    assert names.CABLE_NAMES[3] == 'cable_4' and names.WINCH_NAMES[7] == 'winch_8'


@pytest.mark.parametrize('bad', [-1, 8, 2.0, True, '1'])
def test_cable_number_refuses_bad_index(bad):
    with pytest.raises((TypeError, ValueError), match='cable index'):
        names.cable_number(bad)


@pytest.mark.parametrize('bad', [0, 9, 1.0, False])
def test_cable_index_refuses_bad_number(bad):
    with pytest.raises((TypeError, ValueError), match='cable number'):
        names.cable_index(bad)


def test_topic_table_covers_design_topics_once():
    table = {spec.name: spec for spec in names.TOPICS}
    assert len(table) == len(names.TOPICS)
    for topic in (names.WINCH_JOINT_STATES, names.CABLES_MEASURED, names.CABLES_DESIRED,
                  names.TORQUE_COMMAND, names.DESIRED_POSE, names.DESIRED_TWIST,
                  names.PLATFORM_POSE, names.COLLISION_STATE, names.COLLISION_RESIDUALS,
                  names.MANAGEMENT_COMMAND, names.SIM_CONTACT, names.SIM_CONTACT_POINT,
                  names.DIAGNOSTICS, names.CLOCK):
        assert topic in table
    assert table[names.SIM_CONTACT_POINT].type == 'geometry_msgs/msg/PointStamped'
    for spec in names.TOPICS:
        assert spec.qos in qos.PROFILES
        assert names.message_class(spec.type).__name__ == spec.type.rsplit('/', 1)[1]


def test_full_names_and_lookup_in_any_namespace():
    assert names.full_name(names.CABLES_MEASURED) == '/cdpr/cables/measured'
    assert names.full_name(names.CABLES_MEASURED, 'cell2') == '/cell2/cables/measured'
    assert names.full_name(names.DIAGNOSTICS, 'cell2') == '/diagnostics'
    assert names.topic_spec('/cell2/winch/torque_command').type == names.JOINT_STATE
    with pytest.raises(KeyError, match='unknown topic'):
        names.topic_spec('/cdpr/diagnostics')


def test_profiles_per_stream():
    stream = qos.qos_for('/cdpr/cables/measured')
    assert stream.reliability == ReliabilityPolicy.RELIABLE
    assert stream.history == HistoryPolicy.KEEP_LAST and stream.depth == 1000
    assert stream.durability == DurabilityPolicy.VOLATILE
    command = qos.qos_for(names.MANAGEMENT_COMMAND)
    assert command.reliability == ReliabilityPolicy.RELIABLE and command.depth == 1000
    state = qos.qos_for(names.COLLISION_STATE)
    assert state.durability == DurabilityPolicy.TRANSIENT_LOCAL and state.depth == 1
    assert state.reliability == ReliabilityPolicy.RELIABLE
    diagnostics = qos.qos_for(names.DIAGNOSTICS)
    assert diagnostics.depth == 10 and diagnostics.reliability == ReliabilityPolicy.RELIABLE
    with pytest.raises(KeyError):
        qos.qos_for('nonsense')
    assert qos.stream_reader(latest_only=False) == stream
    latest = qos.stream_reader(latest_only=True)
    assert latest.depth == 1 and latest.reliability == ReliabilityPolicy.RELIABLE
