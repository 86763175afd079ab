from cdpr_collision.detection import Detector
import numpy as np
import pytest

NONE = np.zeros(8, dtype=bool)


def test_fires_above_threshold_with_the_largest_cable():
    detector = Detector(5.0)
    assert detector.update(np.full(8, 4.9), NONE) is None
    dtau = np.array([0, 0, 5.2, 0, 0, 0, 0, 6.0])
    assert detector.update(dtau, NONE) == 7


def test_threshold_is_strict():
    assert Detector(5.0).update(np.full(8, 5.0), NONE) is None


def test_excluded_cables_do_not_fire_but_others_still_do():
    detector = Detector(5.0)
    excluded = np.zeros(8, dtype=bool)
    excluded[7] = True
    assert detector.update(np.array([0, 0, 0, 0, 0, 0, 0, 30.0]), excluded) is None
    assert detector.update(np.array([0, 0, 0, 6.0, 0, 0, 0, 30.0]), excluded) == 3


def test_debounce_needs_consecutive_samples():
    detector = Detector(5.0, samples=3)
    high, low = np.full(8, 6.0), np.zeros(8)
    assert detector.update(high, NONE) is None
    assert detector.update(high, NONE) is None
    assert detector.update(low, NONE) is None
    for _ in range(2):
        assert detector.update(high, NONE) is None
    assert detector.update(high, NONE) == 0


@pytest.mark.parametrize('kwargs', [{'threshold_n': 0.0}, {'samples': 0}])
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        Detector(**kwargs)
