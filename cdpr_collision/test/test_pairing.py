import pytest

from cdpr_collision.pairing import StampPairer


def test_pairs_by_stamp_whatever_the_arrival_order():
    pairer = StampPairer(('a', 'b'))
    assert pairer.add('a', 2, 'a2') == []
    assert pairer.add('a', 1, 'a1') == []
    assert pairer.add('b', 1, 'b1') == [(1, {'a': 'a1', 'b': 'b1'})]
    assert pairer.add('b', 2, 'b2') == [(2, {'a': 'a2', 'b': 'b2'})]
    assert pairer.dropped == 0 and pairer.paired == 2


def test_old_unmatched_stamps_are_dropped_and_counted():
    pairer = StampPairer(('a', 'b'))
    pairer.add('a', 1, 'a1')
    pairer.add('a', 2, 'a2')
    pairer.add('b', 2, 'b2')
    assert pairer.dropped == 1
    assert pairer.add('b', 1, 'late') == []
    assert pairer.dropped == 2


def test_buffer_is_bounded():
    pairer = StampPairer(('a', 'b'), depth=3)
    for stamp in range(10):
        pairer.add('a', stamp, stamp)
    assert pairer.dropped == 7
    assert pairer.add('b', 9, 'b') == [(9, {'a': 9, 'b': 'b'})]
    assert pairer.dropped == 9


def test_unknown_stream_is_refused():
    with pytest.raises(KeyError, match='stream'):
        StampPairer(('a',)).add('c', 0, None)
