"""The held-readings mask (`cables/held`): flags <-> mask, through the CDR the nodes use."""

from cdpr_msgs_py import held_readings
from cdpr_msgs_py.convert import JointStateCdr, stamp_to_ns
from cdpr_msgs_py.names import CABLE_NAMES
from hypothesis import given
from hypothesis.extra import numpy as hnp
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState


@given(hnp.arrays(bool, 8))
def test_mask_round_trips_through_the_serialised_joint_state(held):
    cdr = JointStateCdr(CABLE_NAMES, held_readings.FIELDS)
    raw = cdr.encode(1_234_000_000, effort=held_readings.to_flags(held))
    msg = deserialize_message(raw, JointState)
    assert stamp_to_ns(msg.header.stamp) == 1_234_000_000
    assert list(msg.name) == list(CABLE_NAMES)
    assert len(msg.position) == 0 and len(msg.velocity) == 0
    assert list(msg.effort) == [1.0 if h else 0.0 for h in held]
    stamp_ns, arrays = cdr.decode(raw, held_readings.FIELDS)
    assert stamp_ns == 1_234_000_000
    np.testing.assert_array_equal(held_readings.from_flags(arrays['effort']), held)


def test_flags_of_many_ticks_give_one_row_per_tick():
    held = np.zeros((3, 8), dtype=bool)
    held[1, 6] = True
    flags = held_readings.to_flags(held)
    assert flags.dtype == np.float64 and flags[1, 6] == held_readings.HELD
    np.testing.assert_array_equal(held_readings.from_flags(flags), held)


@pytest.mark.parametrize('value', [0.5, 2.0, -1.0, np.nan])
def test_a_value_other_than_1_or_0_is_refused_naming_the_cable(value):
    flags = np.zeros(8)
    flags[3] = value
    with pytest.raises(held_readings.HeldFlagError, match=r'effort\[3\] \(cable_4\)') as error:
        held_readings.from_flags(flags)
    assert error.value.field == 'effort'
    rows = np.zeros((2, 8))
    rows[1, 7] = value
    with pytest.raises(held_readings.HeldFlagError, match=r'flags\[1, 7\] \(cable_8\)'):
        held_readings.from_flags(rows, 'flags')


def test_another_width_is_refused():
    with pytest.raises(held_readings.HeldFlagError, match='expected 8 flags'):
        held_readings.from_flags(np.zeros(7))
    with pytest.raises(held_readings.HeldFlagError, match='expected 8 flags'):
        held_readings.from_flags(0.0)
