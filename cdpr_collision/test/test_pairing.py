from cdpr_collision.pairing import StampPairer
import pytest


def test_pairs_by_stamp_whatever_the_interleaving_of_the_streams():
    pairer = StampPairer(('a', 'b', 'c'))
    assert pairer.add('a', 1, 'a1') == []
    assert pairer.add('a', 2, 'a2') == []
    assert pairer.add('c', 1, 'c1') == []
    assert pairer.add('c', 2, 'c2') == []
    # b's 1 was lost (b delivers 2 first): stamp 1 is dropped at once and 2 is complete
    assert pairer.add('b', 2, 'b2') == [(2, {'a': 'a2', 'b': 'b2', 'c': 'c2'})]
    assert pairer.dropped == 1
    pairer = StampPairer(('a', 'b'))
    assert pairer.add('b', 1, 'b1') == []
    assert pairer.add('a', 1, 'a1') == [(1, {'a': 'a1', 'b': 'b1'})]
    assert pairer.add('a', 2, 'a2') == []
    assert pairer.add('b', 2, 'b2') == [(2, {'a': 'a2', 'b': 'b2'})]
    assert pairer.dropped == 0 and pairer.paired == 2


def test_a_lost_sample_is_dropped_once_its_stream_has_moved_on():
    pairer = StampPairer(('a', 'b'), depth=50)
    pairer.add('a', 0, 'b0 is lost')
    out = pairer.add('a', 1, 'a1')
    assert out == [] and pairer.dropped == 0     # b has not moved past 0 yet
    out = pairer.add('b', 1, 'b1')
    assert out == [(1, {'a': 'a1', 'b': 'b1'})] and pairer.dropped == 1
    pairer.reset()
    assert pairer.add('b', 0, 'after a reset') == []    # nothing newer is remembered
    assert pairer.add('a', 0, 'a0') == [(0, {'a': 'a0', 'b': 'after a reset'})]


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
