import pytest

from cdpr_collision.pairing import StampPairer


def test_pairs_by_stamp_whatever_the_arrival_order():
    pairer = StampPairer(('a', 'b'))
    assert pairer.add('a', 1, 'a1') == []
    assert pairer.add('a', 2, 'a2') == []
    assert pairer.add('b', 2, 'b2') == []
    assert pairer.add('b', 1, 'b1') == [(1, {'a': 'a1', 'b': 'b1'}), (2, {'a': 'a2', 'b': 'b2'})]
    assert pairer.dropped == 0 and pairer.paired == 2


def test_late_sample_of_an_emitted_stamp_is_dropped_and_counted():
    pairer = StampPairer(('a', 'b'))
    pairer.add('a', 1, 'a1')
    pairer.add('b', 1, 'b1')
    assert pairer.add('b', 1, 'again') == []
    assert pairer.dropped == 1


def test_lost_message_stalls_at_most_depth_stamps():
    pairer = StampPairer(('a', 'b'), depth=3)
    pairer.add('a', 0, 'lost b')
    out = []
    for stamp in range(1, 5):
        out += pairer.add('a', stamp, stamp)
        out += pairer.add('b', stamp, stamp)
    assert [stamp for stamp, _ in out] == [1, 2, 3, 4]
    assert pairer.dropped == 1


def test_unknown_stream_is_refused():
    with pytest.raises(KeyError, match='stream'):
        StampPairer(('a',)).add('c', 0, None)
