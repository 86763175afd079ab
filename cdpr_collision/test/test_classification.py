from cdpr_collision.classification import equivalent_force
import numpy as np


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
