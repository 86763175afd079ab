"""The backward-time-jump guard: jumps, interleaved streams, stragglers from before a jump."""

from cdpr_msgs_py.time_jump import StampVerdict, TimeJumpGuard
import pytest

MS = 1_000_000
OK, JUMP, STALE = StampVerdict.OK, StampVerdict.JUMP, StampVerdict.STALE


def test_increasing_and_slightly_interleaved_stamps_are_ok():
    guard = TimeJumpGuard(tolerance_ns=50 * MS)
    samples = [('a', 1), ('b', 1), ('a', 2), ('c', 1), ('b', 3), ('a', 40), ('c', 3), ('b', 6)]
    assert [guard.check(s * MS, stream) for stream, s in samples] == [OK] * len(samples)
    assert guard.jumps == 0 and guard.stale == 0


def test_a_loop_jump_is_reported_once_then_the_new_time_line_is_ok():
    guard = TimeJumpGuard(tolerance_ns=200 * MS)
    for k in range(1, 8001):
        assert guard.check(k * MS, 'a') is OK
    assert guard.check(1 * MS, 'a') is JUMP
    assert guard.jumped_from_ns == 8000 * MS
    assert '8.000 s to 0.001 s' in guard.describe(1 * MS)
    assert [guard.check(k * MS, 'a') for k in range(2, 8001)] == [OK] * 7999
    assert guard.check(1 * MS, 'a') is JUMP and guard.jumps == 2


def test_a_stream_lagging_across_the_jump_gives_stragglers_not_a_second_jump():
    guard = TimeJumpGuard(tolerance_ns=200 * MS)
    for k in range(1, 1501):
        guard.check(k * MS, 'measured')
        if k <= 700:                            # pose lags 0.8 s behind (a loaded node)
            guard.check(k * MS, 'pose')
    assert guard.check(1 * MS, 'measured') is JUMP
    new_line, late = [], []
    for k in range(2, 801):                     # both go on: pose still on the old time line
        new_line.append(guard.check(k * MS, 'measured'))
        late.append(guard.check((699 + k) * MS, 'pose'))
    # the stragglers, ahead of the new time line by more than the tolerance, are all dropped
    assert new_line == [OK] * 799 and late == [STALE] * 799
    assert guard.check(1 * MS, 'pose') is OK    # pose jumps too: caught up, no second reset
    assert guard.check(801 * MS, 'measured') is OK
    assert guard.jumps == 1 and guard.stale == late.count(STALE)


def test_a_straggler_is_dropped_while_its_stream_is_on_the_old_time_line():
    guard = TimeJumpGuard(tolerance_ns=200 * MS)
    for k in range(1, 5001):
        guard.check(k * MS, 'measured' if k % 2 else 'pose')
    assert guard.check(1 * MS, 'measured') is JUMP
    assert guard.check(5000 * MS, 'pose') is STALE
    assert guard.check(1 * MS, 'pose') is OK
    assert guard.check(5000 * MS, 'measured') is OK   # on the new time line: a gap in the data
    assert guard.stale == 1 and guard.jumps == 1


def test_a_sparse_stream_silent_across_the_jump_is_back_in_line():
    guard = TimeJumpGuard(tolerance_ns=200 * MS)
    guard.check(100 * MS, 'status')
    for k in range(1, 3001):
        guard.check(k * MS, 'measured')
    assert guard.check(1 * MS, 'measured') is JUMP
    for k in range(2, 300):
        guard.check(k * MS, 'measured')
    assert guard.check(150 * MS, 'status') is OK      # no jump of its own, but in line
    assert guard.jumps == 1 and guard.stale == 0


def test_a_new_stream_behind_the_time_line_is_a_jump():
    guard = TimeJumpGuard(tolerance_ns=200 * MS)
    guard.check(5000 * MS, 'measured')
    assert guard.check(10 * MS, 'restarted') is JUMP
    assert guard.check(4000 * MS, 'restarted') is OK   # its own stream: a forward gap


def test_a_lag_of_more_than_the_loop_is_taken_for_a_second_jump():
    # the documented limit: the straggler falls in line before its stream jumps
    guard = TimeJumpGuard(tolerance_ns=200 * MS)
    for k in range(1, 1001):
        guard.check(k * MS, 'measured')
        if k <= 100:
            guard.check(k * MS, 'pose')
    assert guard.check(1 * MS, 'measured') is JUMP
    guard.check(150 * MS, 'measured')
    assert guard.check(101 * MS, 'pose') is OK
    assert guard.check(1000 * MS, 'pose') is OK
    assert guard.check(1 * MS, 'pose') is JUMP and guard.jumps == 2


def test_from_seconds_and_bad_arguments():
    assert TimeJumpGuard.from_seconds(0.2).tolerance_ns == 200 * MS
    with pytest.raises(ValueError, match='tolerance_ns'):
        TimeJumpGuard(-1)
