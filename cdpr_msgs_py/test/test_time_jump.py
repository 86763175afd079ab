"""The backward-time-jump guard: jumps, interleaved streams, stragglers from before a jump."""

import pytest

from cdpr_msgs_py.time_jump import StampVerdict, TimeJumpGuard

MS = 1_000_000
OK, JUMP, STALE = StampVerdict.OK, StampVerdict.JUMP, StampVerdict.STALE


def test_increasing_and_slightly_interleaved_stamps_are_ok():
    guard = TimeJumpGuard(tolerance_ns=50 * MS)
    stamps = [1, 2, 3, 1, 2, 3, 4, 5, 3, 4, 5, 40, 6]    # three streams a few ticks apart
    assert [guard.check(s * MS) for s in stamps] == [OK] * len(stamps)
    assert guard.jumps == 0 and guard.stale == 0


def test_a_loop_jump_is_reported_once_then_the_new_time_line_is_ok():
    guard = TimeJumpGuard(tolerance_ns=200 * MS)
    for k in range(1, 8001):
        assert guard.check(k * MS) is OK
    assert guard.check(1 * MS) is JUMP
    assert guard.jumped_from_ns == 8000 * MS
    assert '8.000 s to 0.001 s' in guard.describe(1 * MS)
    assert [guard.check(k * MS) for k in range(2, 8001)] == [OK] * 7999
    assert guard.check(1 * MS) is JUMP and guard.jumps == 2


def test_stragglers_from_before_the_jump_are_stale_not_a_second_jump():
    guard = TimeJumpGuard(tolerance_ns=200 * MS, grace_samples=10)
    for k in range(1, 5001):
        guard.check(k * MS)
    assert guard.check(1 * MS) is JUMP          # measured(1) overtook pose(4999), pose(5000)
    assert guard.check(4999 * MS) is STALE
    assert guard.check(5000 * MS) is STALE
    assert guard.check(1 * MS) is OK            # pose(1)
    assert guard.check(2 * MS) is OK
    assert guard.stale == 2 and guard.jumps == 1


def test_after_the_grace_a_forward_gap_is_accepted():
    guard = TimeJumpGuard(tolerance_ns=200 * MS, grace_samples=2)
    guard.check(5000 * MS)
    assert guard.check(1 * MS) is JUMP
    guard.check(2 * MS)
    guard.check(3 * MS)
    assert guard.check(3000 * MS) is OK         # a gap in the data, not a straggler
    assert guard.check(3001 * MS) is OK


def test_from_seconds_and_bad_arguments():
    assert TimeJumpGuard.from_seconds(0.2).tolerance_ns == 200 * MS
    with pytest.raises(ValueError, match='tolerance_ns'):
        TimeJumpGuard(-1)
    with pytest.raises(ValueError, match='grace_samples'):
        TimeJumpGuard(0, -1)
