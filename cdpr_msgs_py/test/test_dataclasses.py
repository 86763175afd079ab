"""ManagementCommand, Residuals and CollisionState: round trips and typed errors on bad input."""

import math

from cdpr_msgs_py import convert as cv
from cdpr_msgs_py.collision_state import CollisionState, Phase, Severity
from cdpr_msgs_py.management import ManagementCommand, ManagementCommandCdr
from cdpr_msgs_py.names import CABLE_NAMES
from cdpr_msgs_py.residuals import DATA_LENGTH, LAYOUT, Residuals, ResidualsCdr
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
stamps = st.integers(min_value=0, max_value=(2 ** 31 - 1) * cv.NS_PER_S)
vector8 = hnp.arrays(np.float64, 8, elements=finite)
factors = hnp.arrays(np.float64, 8, elements=st.floats(0.0, 1.0))
ceilings = hnp.arrays(np.float64, 8, elements=st.floats(1e-3, 1e4))
optional_seconds = st.none() | st.floats(0.0, 1e4)


@given(stamps, vector8, factors, ceilings)
def test_management_round_trip(ns, delta_q, factor, tau_max):
    command = ManagementCommand(ns, delta_q, factor, tau_max)
    msg = command.to_msg()
    assert list(msg.name) == list(CABLE_NAMES)
    back = ManagementCommand.from_msg(msg)
    assert back == command
    assert not back.tau_max.flags.writeable
    cdr = ManagementCommandCdr()
    raw = cdr.encode(command)
    assert ManagementCommand.from_msg(deserialize_message(raw, type(msg))) == command
    decoded = cdr.decode(raw)
    assert decoded == command and not decoded.feedback_factor.flags.writeable


def test_management_nominal():
    command = ManagementCommand.nominal(10, 250.0)
    assert command.is_nominal(250.0)
    assert np.array_equal(command.delta_q, np.zeros(8))
    assert np.array_equal(command.feedback_factor, np.ones(8))
    assert np.array_equal(command.tau_max, np.full(8, 250.0))
    per_cable = ManagementCommand.nominal(10, np.arange(1.0, 9.0))
    assert per_cable.tau_max[7] == 8.0 and not per_cable.is_nominal(250.0)


def test_management_arrays_are_copied_and_read_only():
    tau_max = np.full(8, 100.0)
    command = ManagementCommand.nominal(0, tau_max)
    tau_max[0] = 1.0
    assert command.tau_max[0] == 100.0
    with pytest.raises(ValueError):
        command.delta_q[0] = 1.0


@pytest.mark.parametrize('change, error, match', [
    (lambda m: m.velocity.__setitem__(2, 1.5), cv.OutOfRangeError,
     r'^velocity\[2\] \(cable_3\): feedback factor 1.5 not in \[0, 1\]$'),
    (lambda m: m.velocity.__setitem__(0, -0.1), cv.OutOfRangeError, r'^velocity\[0\]'),
    (lambda m: m.effort.__setitem__(7, 0.0), cv.OutOfRangeError,
     r'^effort\[7\] \(cable_8\): tau_max 0 N must be > 0$'),
    (lambda m: m.position.__setitem__(1, math.nan), cv.NonFiniteError,
     r'^position\[1\] \(cable_2\) is NaN$'),
    (lambda m: setattr(m, 'effort', []), cv.WrongLengthError, r'^effort: expected 8 values'),
    (lambda m: m.name.__setitem__(0, 'winch_1'), cv.UnknownNameError, r'^name\[0\]'),
])
def test_management_from_bad_msg(change, error, match):
    msg = ManagementCommand.nominal(0, 100.0).to_msg()
    change(msg)
    with pytest.raises(error, match=match):
        ManagementCommand.from_msg(msg)
    with pytest.raises(error, match=match):     # the same from the nodes' raw subscription
        ManagementCommandCdr().decode(serialize_message(msg))


def test_management_constructor_validates():
    with pytest.raises(cv.OutOfRangeError, match=r'^feedback_factor\[4\] \(cable_5\)'):
        ManagementCommand(0, np.zeros(8), [1, 1, 1, 1, 2, 1, 1, 1], np.ones(8))
    with pytest.raises(cv.WrongLengthError, match='^delta_q: expected 8 values, got 3'):
        ManagementCommand(0, np.zeros(3), np.ones(8), np.ones(8))
    with pytest.raises(TypeError, match='stamp_ns'):
        ManagementCommand(0.5, np.zeros(8), np.ones(8), np.ones(8))


@given(stamps, vector8, vector8, hnp.arrays(np.float64, 3, elements=finite),
       st.sampled_from(Phase), st.integers(0, 8), st.sampled_from(Severity),
       st.sampled_from((0, 1, 2)))
def test_residuals_round_trip(ns, dtau, g, f_eq, phase, cable, severity, strategy):
    residuals = Residuals(ns, dtau, g, f_eq, int(phase), cable, int(severity), strategy)
    msg = residuals.to_msg()
    assert [dim.label for dim in msg.layout.dim] == [label for label, _ in LAYOUT]
    assert len(msg.data) == DATA_LENGTH
    back = Residuals.from_msg(msg)
    assert back.stamp_ns == ns and back.phase is phase and back.severity is severity
    assert (back.cable, back.strategy) == (cable, strategy)
    for field in ('dtau', 'g', 'f_eq'):
        assert np.array_equal(getattr(back, field), getattr(residuals, field))
    assert Residuals.from_msg(residuals.to_msg(msg)).stamp_ns == ns


@given(stamps, vector8, vector8, hnp.arrays(np.float64, 3, elements=finite),
       st.sampled_from(Phase), st.integers(0, 8), st.sampled_from(Severity),
       st.sampled_from((0, 1, 2)))
def test_residuals_cdr_is_the_message_path(ns, dtau, g, f_eq, phase, cable, severity, strategy):
    codes = (int(phase), cable, int(severity), strategy)
    raw = ResidualsCdr().encode(ns, dtau, g, f_eq, *codes)
    assert _same_message(raw, serialize_message(Residuals(ns, dtau, g, f_eq, *codes).to_msg()))
    slow = Residuals.from_msg(deserialize_message(raw, Float64MultiArray))
    # ours read at the data offset; rclpy's (undefined padding) deserialised first
    for fast in (ResidualsCdr().decode(raw), ResidualsCdr().decode(serialize_message(
            Residuals(ns, dtau, g, f_eq, *codes).to_msg()))):
        for field in ('stamp_ns', 'phase_code', 'cable', 'severity_code', 'strategy'):
            assert getattr(fast, field) == getattr(slow, field)
            assert type(getattr(fast, field)) is int
        for field in ('dtau', 'g', 'f_eq'):
            assert np.array_equal(getattr(fast, field), getattr(slow, field))
            assert not getattr(fast, field).flags.writeable


def test_residuals_cdr_encode_checks_and_converts_as_the_constructor():
    cdr = ResidualsCdr()
    with pytest.raises(cv.NonFiniteError, match=r'^g\[0\] \(cable_1\) is NaN'):
        cdr.encode(0, np.zeros(8), np.array([math.nan] + [0.0] * 7), np.zeros(3))
    with pytest.raises(cv.WrongLengthError, match='^dtau: expected 8 values, got 7'):
        cdr.encode(0, np.zeros(7), np.zeros(8), np.zeros(3))
    with pytest.raises(cv.OutOfRangeError, match='^severity_code'):
        cdr.encode(0, np.zeros(8), np.zeros(8), np.zeros(3), severity_code=5)
    with pytest.raises(cv.OutOfRangeError, match='^phase_code'):
        cdr.encode(0, np.zeros(8), np.zeros(8), np.zeros(3), phase_code=True)
    with pytest.raises(TypeError, match='stamp_ns'):
        cdr.encode(0.5, np.zeros(8), np.zeros(8), np.zeros(3))
    converted = cdr.encode(np.int64(7), [1] * 8, np.ones(8, dtype=np.float32), (0, 0, 2),
                           np.int64(2), 3, 1, np.int8(1))
    assert _same_message(converted, serialize_message(
        Residuals(7, np.ones(8), np.ones(8), np.array([0.0, 0.0, 2.0]), 2, 3, 1, 1).to_msg()))


def test_residuals_cdr_writes_the_same_bytes_before_the_data_every_time():
    """Padding zeroed (rclpy's serialiser leaves it undefined): the decoder's fast path."""
    cdr = ResidualsCdr()
    first = cdr.encode(1, np.ones(8), np.ones(8), np.ones(3))
    second = ResidualsCdr().encode(2, np.zeros(8), np.zeros(8), np.zeros(3), 1, 8, 2, 2)
    assert first[:-8 * DATA_LENGTH] == second[:-8 * DATA_LENGTH]


def _same_message(raw: bytes, expected: bytes) -> bool:
    """Tell whether two messages are the same Float64MultiArray with the same data bytes.

    The padding bytes of `expected` are undefined.
    """
    ours, theirs = (deserialize_message(r, Float64MultiArray) for r in (raw, expected))
    return (len(raw) == len(expected) and raw[-8 * DATA_LENGTH:] == expected[-8 * DATA_LENGTH:]
            and ours.layout == theirs.layout and list(ours.data) == list(theirs.data))


def _residuals_msg():
    return Residuals(5_000_000, np.ones(8), np.ones(8), np.zeros(3), 1, 8, 2, 2).to_msg()


@pytest.mark.parametrize('change, error, match', [
    (lambda m: m.layout.dim.pop(), cv.LayoutError, r'^layout\.dim: expected 5 dimensions'),
    (lambda m: setattr(m.layout.dim[1], 'label', 'x'), cv.LayoutError,
     r"^layout\.dim\[1\]\.label: expected 'g', got 'x'"),
    (lambda m: setattr(m.layout.dim[2], 'size', 4), cv.LayoutError, r'^layout\.dim\[2\] \(f_eq\)'),
    (lambda m: setattr(m.layout, 'data_offset', 1), cv.LayoutError, r'^layout\.data_offset'),
    (lambda m: m.data.pop(), cv.WrongLengthError, r'^data: expected 25 values, got 24'),
    (lambda m: m.data.__setitem__(9, math.nan), cv.NonFiniteError,
     r'^data\[9\] \(g\[1\]\) is nan'),
    (lambda m: m.data.__setitem__(22, 9.0), cv.OutOfRangeError,
     r'^verdict\.cable: expected 0\.\.8'),
    (lambda m: m.data.__setitem__(21, 7.0), cv.OutOfRangeError, r'^verdict\.phase_code'),
    (lambda m: m.data.__setitem__(23, 1.5), cv.OutOfRangeError,
     r'^data\[23\] \(verdict\[2\]\): expected an integer'),
    (lambda m: m.data.__setitem__(24, 3.0), cv.OutOfRangeError, r'^verdict\.strategy'),
    (lambda m: m.data.__setitem__(20, 2e9), cv.OutOfRangeError, r'^data\[20\] \(stamp\[1\]\)'),
    (lambda m: m.data.__setitem__(19, 2.0 ** 31), cv.OutOfRangeError, r'^stamp\.sec: 2147483648'),
])
def test_residuals_bad_layout_or_data(change, error, match):
    msg = _residuals_msg()
    change(msg)
    with pytest.raises(error, match=match):
        Residuals.from_msg(msg)
    with pytest.raises(error, match=match):
        ResidualsCdr().decode(serialize_message(msg))


def test_residuals_to_msg_repairs_a_reused_bad_layout():
    msg = _residuals_msg()
    msg.layout.dim = [MultiArrayDimension(label='x', size=1, stride=1)]
    Residuals(1, np.zeros(8), np.zeros(8), np.zeros(3)).to_msg(msg)
    assert Residuals.from_msg(msg).stamp_ns == 1


def test_residuals_constructor_validates():
    with pytest.raises(cv.NonFiniteError, match=r'^g\[0\] \(cable_1\) is NaN'):
        Residuals(0, np.zeros(8), [math.nan] + [0] * 7, np.zeros(3))
    with pytest.raises(cv.OutOfRangeError, match='^severity_code'):
        Residuals(0, np.zeros(8), np.zeros(8), np.zeros(3), severity_code=5)


def test_phase_and_severity_codes_are_stable():
    assert [(p.label, int(p)) for p in Phase] == [
        ('idle', 0), ('detected', 1), ('managing', 2), ('ended', 3), ('recovering', 4)]
    assert [(s.label, int(s)) for s in Severity] == [('none', 0), ('minor', 1), ('severe', 2)]
    assert Phase.parse('managing') is Phase.MANAGING and Severity.parse(2) is Severity.SEVERE
    with pytest.raises(ValueError, match='phase: expected one of idle'):
        Phase.parse('lost')


@given(stamps, st.sampled_from(Phase), st.integers(0, 8), st.integers(0, 8),
       st.sampled_from(Severity), st.sampled_from((0, 1, 2)), st.floats(0, 1e4),
       optional_seconds, optional_seconds, optional_seconds)
def test_collision_state_round_trip(ns, phase, cable, cable_max, severity, strategy, norm,
                                    t_detected, t_ended, t):
    state = CollisionState(ns, phase, cable, cable_max, severity, strategy, norm, t_detected,
                           t_ended, t)
    msg = state.to_msg()
    status = msg.status[0]
    assert status.name == 'cdpr/collision' and status.message == phase.label
    assert status.level == (DiagnosticStatus.OK if phase is Phase.IDLE else DiagnosticStatus.WARN)
    assert CollisionState.from_msg(msg) == state


def test_collision_state_times_blank_when_unset():
    values = {kv.key: kv.value for kv in CollisionState(0).to_msg().status[0].values}
    assert values['t_detected'] == values['t_ended'] == values['t'] == ''
    assert values['phase'] == 'idle' and values['severity'] == 'none'


def _state_msg():
    return CollisionState(0, 'managing', 2, 2, 'severe', 2, 12.5, 1.0, None, 2.0).to_msg()


def _set_value(msg, key, value):
    next(kv for kv in msg.status[0].values if kv.key == key).value = value


@pytest.mark.parametrize('change, error, match', [
    (lambda m: setattr(m, 'status', []), cv.LayoutError, "no status named 'cdpr/collision'"),
    (lambda m: setattr(m.status[0], 'values', [kv for kv in m.status[0].values
                                               if kv.key != 't']),
     cv.LayoutError, r'^values: missing key\(s\) t$'),
    (lambda m: _set_value(m, 'cable', '9'), cv.OutOfRangeError,
     r'^values\.cable: expected 0\.\.8'),
    (lambda m: _set_value(m, 'cable', 'two'), cv.OutOfRangeError, r'^values\.cable: cannot read'),
    (lambda m: _set_value(m, 'phase', 'lost'), cv.OutOfRangeError, r'^values\.phase'),
    (lambda m: _set_value(m, 't', 'nan'), cv.NonFiniteError, r'^values\.t is nan'),
    (lambda m: _set_value(m, 'f_eq_norm', '-1'), cv.OutOfRangeError, r'^values\.f_eq_norm'),
    (lambda m: setattr(m.status[0], 'level', DiagnosticStatus.OK), cv.LayoutError, '^level'),
    (lambda m: setattr(m.status[0], 'message', 'idle'), cv.LayoutError, '^message'),
])
def test_collision_state_bad_msg(change, error, match):
    msg = _state_msg()
    change(msg)
    with pytest.raises(error, match=match):
        CollisionState.from_msg(msg)


def test_collision_state_found_among_other_statuses_and_blank_cable():
    msg = _state_msg()
    _set_value(msg, 'cable', '')
    msg.status.insert(0, DiagnosticStatus(name='other', values=[KeyValue(key='a', value='b')]))
    state = CollisionState.from_msg(msg)
    assert state.cable == 0 and state.phase is Phase.MANAGING
    assert isinstance(msg, DiagnosticArray)


def test_collision_state_accepts_numpy_scalars_from_cores():
    state = CollisionState(np.int64(5), np.int64(1), cable=np.int64(3), cable_max_dtau=3,
                           strategy=np.int64(1), f_eq_norm=np.float64(2.0), t=np.float64(1.5))
    assert type(state.cable) is int and type(state.stamp_ns) is int
    assert CollisionState.from_msg(state.to_msg()) == state


def test_collision_state_carries_the_management_of_its_cable_optionally():
    state = CollisionState(0, 'managing', 8, 8, 'minor', 1, 6.0, 1.0, None, 2.0,
                           tau_max=42.5, feedback_factor=0.25, delta_q=-0.0125)
    decoded = CollisionState.from_msg(state.to_msg())
    assert decoded == state and decoded.management == (42.5, 0.25, -0.0125)
    old = state.to_msg()           # a state written before these keys existed
    old.status[0].values = [kv for kv in old.status[0].values
                            if kv.key not in ('tau_max', 'feedback_factor', 'delta_q')]
    assert CollisionState.from_msg(old).management is None
    with pytest.raises(cv.OutOfRangeError, match='all three or none'):
        CollisionState(0, tau_max=10.0)
    with pytest.raises(cv.OutOfRangeError, match='feedback_factor'):
        CollisionState(0, tau_max=10.0, feedback_factor=2.0, delta_q=0.0)
    msg = state.to_msg()
    _set_value(msg, 'tau_max', 'nan')
    with pytest.raises(cv.NonFiniteError, match='values.tau_max'):
        CollisionState.from_msg(msg)


def test_management_range_checks_at_the_exact_bounds():
    below_zero, above_one = np.nextafter(0.0, -1.0), np.nextafter(1.0, 2.0)
    ok = ManagementCommand(0, np.zeros(8), [0.0, -0.0, 1.0, 1, 1, 1, 1, 1],
                           [5e-324, 1, 1, 1, 1, 1, 1, 1])
    assert ok.feedback_factor[1] == 0.0
    for factor, bad in ((below_zero, 0), (above_one, 6)):
        factors = np.ones(8)
        factors[bad] = factor
        with pytest.raises(cv.OutOfRangeError, match=rf'^feedback_factor\[{bad}\]'):
            ManagementCommand(0, np.zeros(8), factors, np.ones(8))
    for ceiling in (0.0, -0.0, -1.0):
        with pytest.raises(cv.OutOfRangeError, match=r'^tau_max\[3\] \(cable_4\)'):
            ManagementCommand(0, np.zeros(8), np.ones(8), [1, 1, 1, ceiling, 1, 1, 1, 1])


def test_a_repeated_command_is_decoded_once_and_restamped():
    """A repeated command is decoded once, then restamped.

    The same command on later ticks: the arrays of the first decode again (read-only), each with
    its own stamp; a changed command or a bad stamp is decoded / refused anew.
    """
    cdr = ManagementCommandCdr()
    tau_max = np.full(8, 100.0)
    first = cdr.decode(cdr.encode(ManagementCommand.nominal(1_000_000, tau_max)))
    again = cdr.decode(cdr.encode(ManagementCommand.nominal(2_000_000, tau_max)))
    assert again.stamp_ns == 2_000_000 and first.stamp_ns == 1_000_000
    assert again.tau_max is first.tau_max and again.delta_q is first.delta_q
    assert not again.tau_max.flags.writeable
    lowered = tau_max.copy()
    lowered[7] = 5.0
    changed = cdr.decode(cdr.encode(ManagementCommand(3_000_000, np.zeros(8), np.ones(8),
                                                      lowered)))
    assert changed.tau_max[7] == 5.0 and changed.tau_max is not first.tau_max
    raw = bytearray(cdr.encode(ManagementCommand(4_000_000, np.zeros(8), np.ones(8), lowered)))
    raw[8:12] = (2_000_000_000).to_bytes(4, 'little')   # nanosec out of range
    with pytest.raises(cv.MessageError, match='nanosec'):
        cdr.decode(bytes(raw))


def test_a_command_with_the_last_ones_arrays_is_encoded_by_restamping_its_bytes():
    """A command with the last one's arrays is encoded by restamping its bytes.

    The arbiter's idle ticks: the same read-only arrays, another stamp; the bytes are those of a
    fresh encode, and a command with other arrays is encoded anew.
    """
    from sensor_msgs.msg import JointState
    cdr = ManagementCommandCdr()
    nominal = ManagementCommand.nominal(1_000_000, 100.0)
    first = cdr.encode(nominal)
    for stamp_ns in (2_000_000, 3 * cv.NS_PER_S + 7, 0):
        later = nominal.with_stamp(stamp_ns)
        assert cdr.encode(later) == ManagementCommandCdr().encode(later)
        assert ManagementCommand.from_msg(deserialize_message(cdr.encode(later), JointState)) \
            == later
    changed = ManagementCommand(4_000_000, np.full(8, -0.01), np.ones(8), np.full(8, 100.0))
    assert cdr.encode(changed) == ManagementCommandCdr().encode(changed) != first
    with pytest.raises(cv.OutOfRangeError, match='stamp.sec'):
        cdr.encode(changed.with_stamp(2 ** 40 * cv.NS_PER_S))
