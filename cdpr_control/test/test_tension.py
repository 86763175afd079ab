"""Tests of the OSQP tension distribution (eq. (5)-(6))."""

from cdpr_control.dynamics import InverseDynamics
from cdpr_control.kinematics import cable_geometry, rotation_rpy
from cdpr_control.tension import TdaStatus, TensionDistributor
from cdpr_control.trajectory import Trajectory
import numpy as np
import pytest
from scipy.optimize import minimize


@pytest.fixture
def static_case(robot):
    rot = rotation_rpy(robot.initial_rpy)
    geo = cable_geometry(robot, robot.initial_position, rot)
    w_ext = InverseDynamics(robot).required_wrench(rot, np.zeros(6), np.zeros(6))
    return geo.wrench, w_ext


def test_static_hold_is_minimum_norm_and_exact(robot, static_case):
    wrench, w_ext = static_case
    np.testing.assert_allclose(w_ext, [0, 0, 98.1, 0, 0, 0])
    distributor = TensionDistributor(robot)
    result = distributor.distribute(wrench, w_ext)
    assert result.status == TdaStatus.OK
    np.testing.assert_allclose(wrench @ result.tensions, w_ext, atol=1e-9)
    np.testing.assert_allclose(result.tensions, np.linalg.pinv(wrench) @ w_ext, atol=1e-9)
    kernel = distributor.kernel
    np.testing.assert_allclose(kernel.T @ kernel, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(wrench @ kernel, 0.0, atol=1e-12)


@pytest.mark.parametrize('cable, ceiling', [(7, 1.0), (7, 12.0), (3, 8.0), (0, 3.0)])
def test_lowered_ceiling_matches_reference_qp(robot, static_case, cable, ceiling):
    wrench, w_ext = static_case
    tau_max = np.full(8, 100.0)
    tau_max[cable] = ceiling
    result = TensionDistributor(robot).distribute(wrench, w_ext, tau_max=tau_max)
    assert result.status == TdaStatus.OK
    np.testing.assert_allclose(wrench @ result.tensions, w_ext, atol=1e-9)
    assert np.all(result.tensions >= 1.0 - 1e-6) and np.all(result.tensions <= tau_max + 1e-6)
    # Reference: eq. (5) solved by SLSQP on tau directly.
    constraints = [{'type': 'eq', 'fun': lambda t: wrench @ t - w_ext}]
    reference = minimize(lambda t: t @ t, np.full(8, 20.0), jac=lambda t: 2 * t,
                         bounds=list(zip(np.ones(8), tau_max)), constraints=constraints,
                         method='SLSQP', options={'ftol': 1e-12, 'maxiter': 500})
    np.testing.assert_allclose(result.tensions, reference.x, atol=1e-4)


def test_single_infeasible_ceiling_exceeded_by_the_minimum(robot, static_case):
    """At the initial pose cable 4 cannot go below 5.92 N (LP) with the others in [1, 100] N."""
    wrench, w_ext = static_case
    tau_max = np.full(8, 100.0)
    tau_max[3] = 1.0
    result = TensionDistributor(robot).distribute(wrench, w_ext, tau_max=tau_max)
    assert result.status == TdaStatus.RELAXED
    np.testing.assert_allclose(wrench @ result.tensions, w_ext, atol=1e-9)
    others = np.delete(result.tensions, 3)
    assert np.all(others >= 1.0 - 0.005) and np.all(others <= 100.0 + 1e-6)
    np.testing.assert_allclose(result.tensions[3], 5.9215, atol=0.05)
    np.testing.assert_allclose(result.max_violation, result.tensions[3] - 1.0, atol=1e-9)


def test_infeasible_ceilings_keep_wrench_and_flag(robot, static_case):
    wrench, w_ext = static_case
    tau_max = np.full(8, 100.0)
    tau_max[[1, 5]] = 1.0
    tau_max[[2, 6]] = 2.0    # too few cables left to hold 98 N
    tau_min = np.ones(8)
    distributor = TensionDistributor(robot)
    result = distributor.distribute(wrench, w_ext, tau_min=tau_min, tau_max=tau_max)
    assert result.status == TdaStatus.RELAXED
    assert result.max_violation > 1e-3
    np.testing.assert_allclose(wrench @ result.tensions, w_ext, atol=1e-9)
    assert np.all(np.isfinite(result.tensions))
    # Floors and lowered ceilings are weighted heaviest: less violation there than unweighted.
    excess = np.maximum(result.tensions - tau_max, 0.0)
    deficit = np.maximum(tau_min - result.tensions, 0.0)
    any_other = TensionDistributor(robot, floor_weight=1.0, lowered_ceiling_weight=1.0).distribute(
        wrench, w_ext, tau_min=tau_min, tau_max=tau_max)
    other_excess = np.maximum(any_other.tensions - tau_max, 0.0)
    other_deficit = np.maximum(tau_min - any_other.tensions, 0.0)
    assert (excess[[1, 2, 5, 6]].sum() + deficit.sum()
            <= other_excess[[1, 2, 5, 6]].sum() + other_deficit.sum() + 1e-6)


def test_non_finite_input_falls_back_without_nan(robot, static_case):
    wrench, w_ext = static_case
    distributor = TensionDistributor(robot)
    good = distributor.distribute(wrench, w_ext)
    bad = distributor.distribute(wrench, np.full(6, np.nan))
    assert bad.status == TdaStatus.FALLBACK
    np.testing.assert_allclose(bad.tensions, good.tensions)
    singular = distributor.distribute(np.zeros((6, 8)), w_ext)
    assert singular.status == TdaStatus.FALLBACK and np.all(np.isfinite(singular.tensions))


def test_kernel_basis_continuous_under_sign_flips(robot, static_case):
    """SVD may return the kernel with any sign / rotation; the distributor aligns it."""
    wrench, w_ext = static_case
    distributor = TensionDistributor(robot)
    distributor.distribute(wrench, w_ext)
    first = distributor.kernel.copy()
    rng = np.random.default_rng(0)
    for _ in range(5):
        # Same W, perturbed slightly: the basis must stay close to the previous one.
        perturbed = wrench + 1e-4 * rng.normal(size=wrench.shape)
        result = distributor.distribute(perturbed, w_ext)
        kernel = distributor.kernel
        assert np.linalg.norm(kernel - first) < 1e-2
        np.testing.assert_allclose(kernel.T @ kernel, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(perturbed @ kernel, 0.0, atol=1e-12)
        np.testing.assert_allclose(perturbed @ result.tensions, w_ext, atol=1e-9)


def test_continuity_along_the_trajectory_with_active_ceiling(robot):
    """Cable 8 capped at 5 N for the whole run: the QP is active, tensions stay continuous."""
    trajectory = Trajectory.load('craft_8phase', robot)
    dynamics = InverseDynamics(robot)
    distributor = TensionDistributor(robot)
    tau_max = np.full(8, 100.0)
    tau_max[7] = 5.0
    previous = previous_kernel = None
    statuses = set()
    for t in np.arange(0.0, 60.0, 0.02):
        sample = trajectory.sample(t)
        geometry = cable_geometry(robot, sample.position, sample.rotation)
        w_ext = dynamics.required_wrench(sample.rotation, sample.twist, sample.twist_rate)
        result = distributor.distribute(geometry.wrench, w_ext, tau_max=tau_max)
        statuses.add(result.status)
        np.testing.assert_allclose(geometry.wrench @ result.tensions, w_ext, atol=1e-9)
        kernel = distributor.kernel.copy()
        if previous is not None:
            assert np.abs(result.tensions - previous.tensions).max() < 1.0
            assert np.abs(kernel - previous_kernel).max() < 0.02
        previous, previous_kernel = result, kernel
    assert statuses <= {TdaStatus.OK, TdaStatus.RELAXED}


def test_kernel_read_seldom_stays_continuous_and_matches_lambda(robot):
    """The kernel, read seldom, stays continuous and matches lambda.

    The nominal tick leaves the kernel unsolved; read every 0.1 s (100 ticks) it is still a
    basis of the current W's kernel, aligned to the last read, and the lambda of a capped call
    is in that basis.
    """
    trajectory = Trajectory.load('craft_8phase', robot)
    dynamics = InverseDynamics(robot)
    distributor = TensionDistributor(robot)
    tau_max = np.full(8, 100.0)
    tau_max[7] = 5.0
    previous_kernel = None
    for tick in range(0, 6000):
        sample = trajectory.sample(tick * 1e-3)
        wrench = cable_geometry(robot, sample.position, sample.rotation).wrench
        w_ext = dynamics.required_wrench(sample.rotation, sample.twist, sample.twist_rate)
        capped = tick % 1000 == 999
        result = distributor.distribute(wrench, w_ext, tau_max=tau_max if capped else None)
        if tick % 100 != 99:
            continue
        kernel = distributor.kernel.copy()
        np.testing.assert_allclose(kernel.T @ kernel, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(wrench @ kernel, 0.0, atol=1e-12)
        if previous_kernel is not None:
            assert np.abs(kernel - previous_kernel).max() < 0.1
        particular = np.linalg.pinv(wrench) @ w_ext
        np.testing.assert_allclose(result.tensions, particular + kernel @ result.lam, atol=1e-9)
        if capped:
            assert result.status == TdaStatus.OK and np.any(result.lam != 0.0)
            assert result.tensions[7] <= 5.0 + 1e-6
        previous_kernel = kernel
