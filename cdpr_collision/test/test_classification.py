import numpy as np
import pytest

from cdpr_collision.classification import EndDetector, equivalent_force


def test_equivalent_force_without_collision_is_u_d_dtau(geometry, rng):
    dtau = rng.normal(0, 3, 8)
    np.testing.assert_allclose(equivalent_force(geometry.unit, dtau, np.zeros(8, bool)),
                               geometry.unit @ dtau)


def test_equivalent_force_leaves_out_the_collided_cables(geometry):
    dtau = np.zeros(8)
    dtau[[2, 5]] = [4.0, 100.0]
    collided = np.zeros(8, bool)
    collided[5] = True
    np.testing.assert_allclose(equivalent_force(geometry.unit, dtau, collided),
                               geometry.unit[:, 2] * 4.0)


def test_end_needs_one_continuous_second_below_threshold():
    end = EndDetector(5.0, 1.0)
    end.restart(0.0)
    ticks = np.arange(0.0, 3.0, 0.001)
    ended = [end.update(t, 8.0 if t < 0.5 or 1.0 <= t < 1.2 else 2.0) for t in ticks]
    first = ticks[ended.index(True)]
    assert first == pytest.approx(2.2, abs=1.5e-3)


def test_end_restart_counts_from_the_restart():
    end = EndDetector(5.0, 1.0)
    assert not end.update(0.0, 1.0)
    end.restart(0.5)
    assert not end.update(1.0, 1.0)
    assert end.update(1.5, 1.0)


@pytest.mark.parametrize('kwargs', [{'threshold_n': -1.0}, {'hold_s': -0.1}])
def test_bad_end_parameters_are_refused(kwargs):
    with pytest.raises(ValueError):
        EndDetector(**kwargs)
