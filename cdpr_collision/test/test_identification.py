from cdpr_collision.identification import (
    g_values, identify, identify_wrench, pair_partner, pose_from_unit_vectors, wrench_residuals
)
from cdpr_collision.synthetic import contact_residuals
from cdpr_control.kinematics import cable_geometry, rotation_rpy
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

NONE = np.zeros(8, dtype=bool)


def test_g_matches_the_loop_form_of_eq16(geometry, rng):
    dtau = rng.normal(0, 5, 8)
    expected = [np.linalg.norm(sum(geometry.unit[:, i] * dtau[i] for i in range(8) if i != x))
                - abs(dtau[x]) for x in range(8)]
    np.testing.assert_allclose(g_values(geometry.unit, dtau), expected, atol=1e-12)


def test_g_is_zero_for_the_cable_that_balances_the_others(geometry):
    dtau = np.zeros(8)
    dtau[[1, 4]] = [3.0, 2.0]
    dtau[6] = np.linalg.norm(geometry.unit[:, [1, 4]] @ dtau[[1, 4]])
    assert g_values(geometry.unit, dtau)[6] == pytest.approx(0.0, abs=1e-12)


def test_single_intersection_is_high_confidence():
    dtau = np.array([0, 0, 0, 7.0, 0, 0, 0, 9.0])
    g = np.array([5, 5, 5, 0.1, 5, 5, 3.0, 4.5])
    result = identify(dtau, g, NONE)
    assert (result.cable, result.cable_max_dtau, result.confidence) == (3, 7, 'high')


def test_tie_takes_the_smaller_abs_g_even_when_g_is_negative():
    dtau = np.array([0, 0, 0, 7.0, 0, 0, 0, 9.0])
    g = np.array([5, 5, 5, 0.4, 5, 5, 5, -0.3])
    result = identify(dtau, g, NONE, 'abs')
    assert (result.cable, result.confidence) == (7, 'medium')
    g[7] = -0.5
    assert identify(dtau, g, NONE, 'abs').cable == 3
    assert identify(dtau, g, NONE, 'signed').cable == 7


def test_empty_intersection_widens_to_three():
    dtau = np.array([8.0, 7.0, 6.0, 0, 0, 0, 0, 0])
    g = np.array([5, 5, 0.5, 5, 0.1, 0.2, 5, 5])
    result = identify(dtau, g, NONE)
    assert (result.cable, result.confidence) == (2, 'low')


def test_empty_after_widening_takes_smallest_abs_g_with_positive_dtau():
    dtau = np.array([8.0, 7.0, 6.0, 1.0, -2.0, -2.0, -2.0, 0])
    g = np.array([5, 5, 5, 0.9, 0.1, 0.2, 0.3, 5])
    result = identify(dtau, g, NONE)
    assert (result.cable, result.confidence) == (3, 'low')


def test_managed_cables_are_left_out_of_both_sets():
    dtau = np.array([0, 0, 0, 7.0, 0, 0, 6.0, 30.0])
    g = np.array([5, 5, 5, 0.1, 5, 5, 0.3, 0.0])
    excluded = np.zeros(8, dtype=bool)
    excluded[7] = True
    result = identify(dtau, g, excluded)
    assert (result.cable, result.cable_max_dtau, result.confidence) == (3, 3, 'medium')


def test_all_excluded_is_an_error():
    with pytest.raises(ValueError, match='excluded'):
        identify(np.zeros(8), np.zeros(8), np.ones(8, dtype=bool))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=8, max_size=8),
       st.lists(st.floats(-50, 50), min_size=8, max_size=8),
       st.lists(st.booleans(), min_size=8, max_size=8))
def test_answer_is_never_a_managed_cable(dtau, g, excluded):
    excluded = np.array(excluded)
    if excluded.all():
        return
    result = identify(np.array(dtau), np.array(g), excluded)
    assert not excluded[result.cable] and not excluded[result.cable_max_dtau]


def test_abs_composite_beats_max_dtau_on_synthetic_contacts(robot, pose, geometry, rng):
    """The static synthetic model satisfies eq. (13) exactly: there the |g| ranking is right."""
    tau_d = np.full(8, 15.0)
    hits_composite = hits_max = 0
    trials = 200
    for _ in range(trials):
        cable = int(rng.integers(8))
        dtau = contact_residuals(geometry, pose[0], robot.es, tau_d, cable,
                                 rng.uniform(0.02, 0.06), rng.uniform(0.2, 0.8),
                                 rng.normal(size=3), rng.uniform(6.0, 15.0), 0.0, rng)
        result = identify(dtau, g_values(geometry.unit, dtau), NONE, 'abs')
        hits_composite += result.cable == cable
        hits_max += result.cable_max_dtau == cable
    assert hits_composite / trials > 0.9
    assert hits_composite > hits_max


def test_signed_ranking_prefers_the_most_negative_g():
    dtau = np.array([0, 0, 0, 7.0, 0, 0, 0, 9.0])
    g = np.array([5, 5, 5, -2.0, 5, 5, 5, 0.1])
    assert identify(dtau, g, NONE, 'abs').cable == 7
    assert identify(dtau, g, NONE).cable == 3
    with pytest.raises(ValueError, match='ranking'):
        identify(dtau, g, NONE, 'sideways')


def test_pose_is_recovered_from_the_desired_unit_vectors(robot):

    position = robot.initial_position + np.array([0.2, -0.15, 0.1])
    rotation = rotation_rpy(robot.initial_rpy + np.array([0.03, -0.04, 0.08]))
    unit = cable_geometry(robot, position, rotation).unit
    found_p, found_r, geometry = pose_from_unit_vectors(robot, unit)
    np.testing.assert_allclose(found_p, position, atol=1e-6)
    np.testing.assert_allclose(found_r, rotation, atol=1e-6)
    np.testing.assert_allclose(geometry.unit, unit, atol=1e-6)


def test_wrench_rule_tells_diagonal_partners_apart(robot, pose, geometry):
    rng = np.random.default_rng(3)
    arms = pose[1] @ robot.anchors.T
    none = np.zeros(8, dtype=bool)
    for cable in range(8):
        dtau = contact_residuals(geometry, pose[0], robot.es, np.full(8, 15.0), cable, 0.05,
                                 0.4, rng.normal(size=3), 10.0, 0.0, rng)
        residuals = wrench_residuals(geometry.wrench, arms, dtau)
        partner = (cable + 4) % 8
        assert residuals[cable] < 0.2 * residuals[partner]
        result = identify_wrench(dtau, geometry.wrench, arms, none)
        assert result.cable == cable and result.confidence == 'high'
        excluded = np.arange(8) == cable
        assert identify_wrench(dtau, geometry.wrench, arms, excluded).cable != cable


def test_wrench_rule_refuses_all_excluded(geometry, pose, robot):
    with pytest.raises(ValueError, match='excluded'):
        identify_wrench(np.ones(8), geometry.wrench, pose[1] @ robot.anchors.T,
                        np.ones(8, dtype=bool))


def test_pair_partners_are_the_diagonals_on_craft(robot, geometry):
    """The kernel columns pair 1-5, 2-6, 3-7, 4-8 (0-based 0-4, 1-5, 2-6, 3-7).

    Also off the centre of the workspace.
    """
    expected = [4, 5, 6, 7, 0, 1, 2, 3]
    assert [pair_partner(geometry.wrench, c) for c in range(8)] == expected
    moved = cable_geometry(robot, robot.initial_position + np.array([0.4, -0.3, 0.2]),
                           rotation_rpy(robot.initial_rpy))
    assert [pair_partner(moved.wrench, c) for c in range(8)] == expected
