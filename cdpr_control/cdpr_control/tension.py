"""Tension distribution, eq. (5)-(6), with OSQP and a documented relaxation (no rclpy).

`tau = W^+ w_ext + N lambda` (plus sign: docs/ARCHITECTURE.md section 1) keeps `W tau = w_ext`
for any lambda. `W^+ w_ext` is orthogonal to the kernel, so `|tau|^2 = |W^+ w_ext|^2 +
|lambda|^2` and eq. (5) is `min |lambda|^2` subject to `tau_min <= tau <= tau_max`: lambda = 0
when `W^+ w_ext` is within the bounds, else the 2-variable QP solved by OSQP (warm-started,
polished, workspace reused).

When the bounds cannot all hold (OSQP reports infeasibility or does not converge within
`max_iter`; e.g. a collided cable's ceiling ramped down to tau_min where the pose needs more),
the platform must still be held (Assumption 2), so `W tau = w_ext` is kept exactly and lambda
minimises the weighted squared bound violation `sum_i w_i v_i^2 (+ 1e-9 |lambda|^2)`, solved
exactly by an active-set (semi-smooth) Newton iteration on the 2-vector lambda. Weights: a
floor `tau_min` violation weighs `floor_weight` (a cable cannot push: the platform would drop),
a ceiling lowered below the robot's `tau_max` (the managed cable) `lowered_ceiling_weight`, a
nominal ceiling 1; so the excess lands on the nominal ceilings, then on the lowered ceiling,
and the floors give only ~1/floor_weight of what the others need. The result is flagged
`RELAXED`. Non-finite input or a rank-deficient W returns the previous tensions flagged
`FALLBACK`; never NaN, never an exception on the hot path.

The kernel basis N (8, 2) is kept continuous between calls (aligned to the last one solved
by orthogonal Procrustes), so lambda and the warm start stay continuous. It is solved only
when needed: by a call whose `W^+ w_ext` breaks a bound, or on reading `kernel`; the nominal
tick (lambda = 0) needs one Cholesky solve of `W W^T` and no kernel.
"""

from enum import IntEnum
import math
from typing import NamedTuple

import numpy as np
import osqp
from scipy.linalg.lapack import dposv, dpotrs
import scipy.sparse as sparse

_NUM = 8
_KERNEL = 2
# Reductions called directly: the ndarray methods .max() / .all() add a Python-level wrapper.
_add_reduce = np.add.reduce
_max_reduce = np.maximum.reduce
_all = np.logical_and.reduce
_LAMBDA_REGULARISATION = 1e-9
_REGULARISATION_2X2 = _LAMBDA_REGULARISATION * np.eye(_KERNEL)
_NEWTON_ITERATIONS = 50
_ZERO_LAMBDA = np.zeros(_KERNEL)
_ZERO_LAMBDA.setflags(write=False)
_SOLVED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


class TdaStatus(IntEnum):
    """Outcome of one tension distribution (0 = nominal)."""

    OK = 0        # eq. (5) optimum, every bound holds (within `tolerance`)
    RELAXED = 1   # bounds infeasible: minimal weighted violation, W tau = w_ext kept
    FALLBACK = 2  # non-finite input or rank-deficient W: previous tensions reused


class TensionResult(NamedTuple):
    """Tensions, kernel coordinates, status and max violation of one tension distribution.

    Tensions [N] (8,), lambda [N] (2,) in the basis `TensionDistributor.kernel`, status, max
    violation [N].
    """

    tensions: np.ndarray
    lam: np.ndarray
    status: TdaStatus
    max_violation: float


def _closest_orthogonal_2x2(m):
    """Orthogonal 2x2 matrix closest to `m` (polar factor), in closed form."""
    a, b, c, d = m[0, 0], m[0, 1], m[1, 0], m[1, 1]
    if a * d - b * c >= 0.0:
        angle = np.arctan2(c - b, a + d)
        cos, sin = np.cos(angle), np.sin(angle)
        return np.array([[cos, -sin], [sin, cos]])
    angle = np.arctan2(b + c, a - d)
    cos, sin = np.cos(angle), np.sin(angle)
    return np.array([[cos, sin], [sin, -cos]])


class TensionDistributor:
    """Eq. (5)-(6) for one robot, one warm-started OSQP workspace reused every tick."""

    def __init__(self, robot, floor_weight=1e6, lowered_ceiling_weight=100.0, tolerance=1e-6,
                 max_iter=400):
        """Set up the QP.

        floor_weight, lowered_ceiling_weight: weights of a floor / lowered-ceiling violation
        relative to a nominal ceiling's in the relaxation; tolerance [N]: bound violation
        accepted as met; max_iter: OSQP iterations before the bounds are treated as infeasible.
        """
        self._tau_min = np.array(robot.tension_min)
        self._tau_max = np.array(robot.tension_max)
        self._floor_weight = float(floor_weight)
        self._lowered_ceiling_weight = float(lowered_ceiling_weight)
        self._tolerance = float(tolerance)
        # The robot's bounds (finite: RobotParams) and their tolerance band, built once.
        for bound in (self._tau_min, self._tau_max):
            bound.setflags(write=False)
        self._robot_bands = (self._tau_min - self._tolerance, self._tau_max + self._tolerance)
        self._kernel = None
        self._pending = None     # (W, Cholesky factor of W W^T) whose kernel is not solved yet
        self._lam = np.zeros(_KERNEL)
        self._tensions = np.clip(np.zeros(_NUM), self._tau_min, self._tau_max)
        self._max_violation = 0.0
        self._warm = None
        self._was_relaxed = False
        self._solver = osqp.OSQP()
        self._solver.setup(
            P=sparse.csc_matrix(2.0 * np.eye(_KERNEL)), q=np.zeros(_KERNEL),
            A=sparse.csc_matrix(np.ones((_NUM, _KERNEL))), l=-np.ones(_NUM), u=np.ones(_NUM),
            verbose=False, polishing=True, warm_starting=True, eps_abs=1e-6, eps_rel=1e-6,
            rho=0.1, check_termination=1, max_iter=int(max_iter))

    @property
    def kernel(self):
        """Kernel basis N (8, 2) of the last call's W, or None before the first call.

        Solved on first read, or by the call itself when the bounds needed it (the nominal
        tick, lambda = 0, does not): aligned to the last basis solved, however many calls
        back, so the basis read tick after tick is continuous.
        """
        if self._pending is not None:
            self._solve_pending_kernel()
        return self._kernel

    def _solve_pending_kernel(self):
        """Solve the kernel basis of the last call's W and keep it as the last one solved.

        Return it, or None (the last one kept) when it is not finite.
        """
        wrench_matrix, factor = self._pending
        self._pending = None
        kernel = self._aligned_kernel(wrench_matrix, factor)
        if not math.isfinite(_add_reduce(kernel, axis=None)):
            return None
        self._kernel = kernel
        return kernel

    def _particular(self, wrench_matrix, w_ext):
        """Return the minimum-norm solution (8,) [N] and the Cholesky factor of `W W^T`.

        The solution is `W^T (W W^T)^-1 w_ext`; (None, None) when W W^T is too ill-conditioned for
        an exact one.
        """
        factor, solved, info = dposv(np.dot(wrench_matrix, wrench_matrix.T), w_ext)
        if info != 0:
            return None, None
        tau0 = np.dot(solved, wrench_matrix)
        residual = np.dot(wrench_matrix, tau0) - w_ext
        # |W tau0 - w_ext| <= 1e-10 (1 + |w_ext|), squared; false for NaN (finite tau0 kept).
        if not np.dot(residual, residual) <= 1e-20 * (1.0 + np.dot(w_ext, w_ext)):
            return None, None
        return tau0, factor

    def _aligned_kernel(self, wrench_matrix, factor):
        """Kernel basis of W aligned to the last one solved.

        The previous basis projected onto the new kernel, `N' = N_prev - W^T (W W^T)^-1 W
        N_prev` (`factor`: the Cholesky factor of W W^T), orthonormalised symmetrically,
        `N' (N'^T N')^-1/2`, is exactly the orthogonal Procrustes alignment of any new basis
        to N_prev. SVD on the first call, without a factor, or when the kernel turned too far.
        """
        previous = self._kernel
        if previous is not None and factor is not None:
            solved, info = dpotrs(factor, np.dot(wrench_matrix, previous))
            kernel = previous - np.dot(wrench_matrix.T, solved)
            (a, b), (_, d) = np.dot(kernel.T, kernel).tolist()
            det = a * d - b * b
            if info == 0 and det > 0.25:   # columns kept over half their length
                root_det = math.sqrt(det)
                scale = 1.0 / (math.sqrt(a + d + 2.0 * root_det) * root_det)
                # S = [[a, b], [b, d]]: S^1/2 = (S + sqrt(det) 1) / sqrt(tr + 2 sqrt(det))
                inv_sqrt = np.array([[(d + root_det) * scale, -b * scale],
                                     [-b * scale, (a + root_det) * scale]])
                return np.dot(kernel, inv_sqrt)
        _, _, vt = np.linalg.svd(wrench_matrix)
        kernel = vt[6:].T
        if previous is not None:
            kernel = kernel @ _closest_orthogonal_2x2(kernel.T @ previous)
        return kernel

    def _particular_by_svd(self, wrench_matrix, w_ext):
        """W^+ w_ext (8,) [N] by SVD (any conditioning); LinAlgError when W is rank deficient."""
        u, s, vt = np.linalg.svd(wrench_matrix)
        if not s[-1] > 1e-9 * s[0]:
            raise np.linalg.LinAlgError('wrench matrix is rank deficient')
        return vt[:6].T @ ((u.T @ w_ext) / s)

    def distribute(self, wrench_matrix, w_ext, tau_min=None, tau_max=None) -> TensionResult:
        """Tensions [N] with `W tau = w_ext` for W (6, 8) and w_ext (6,) [N, N m].

        tau_min, tau_max (8,) [N] default to the robot's bounds (per call, e.g. the management
        command's tau_max). W is kept (not copied) until the next call, for `kernel`.
        """
        tol = self._tolerance
        if tau_min is None and tau_max is None:
            tau_min, tau_max = self._tau_min, self._tau_max
            (floor, ceiling), bounds_finite = self._robot_bands, True
        else:
            tau_min = self._tau_min if tau_min is None else tau_min
            tau_max = self._tau_max if tau_max is None else tau_max
            floor, ceiling = tau_min - tol, tau_max + tol
            bounds_finite = math.isfinite(_add_reduce(tau_min) + _add_reduce(tau_max))
        try:
            tau0, factor = self._particular(wrench_matrix, w_ext)
            if tau0 is None:
                tau0 = self._particular_by_svd(wrench_matrix, w_ext)
        except (np.linalg.LinAlgError, ValueError):
            return self._fallback()
        # tau0 of the Cholesky solve is finite (its residual test); the SVD's may not be.
        if not (bounds_finite and (factor is not None or math.isfinite(_add_reduce(tau0)))):
            return self._fallback()
        self._pending = (wrench_matrix, factor)
        if _all(tau0 >= floor) and _all(tau0 <= ceiling):
            return self._accept(tau0, _ZERO_LAMBDA, 0.0)
        kernel = self._solve_pending_kernel()
        if kernel is None:
            return self._fallback()
        if not self._was_relaxed and _all(tau_min <= tau_max):
            lam = self._solve_qp(tau0, kernel, tau_min, tau_max)
            if lam is not None:
                tensions = tau0 + kernel @ lam
                violation = self._violation(tensions, tau_min, tau_max)
                if violation <= tol:
                    return self._accept(tensions, lam, violation)
        lam = self._relax(tau0, kernel, tau_min, tau_max)
        tensions = tau0 + kernel @ lam
        return self._accept(tensions, lam, self._violation(tensions, tau_min, tau_max))

    def _solve_qp(self, tau0, kernel, tau_min, tau_max):
        """Eq. (5) in lambda by OSQP; None when not solved (infeasible or not converged)."""
        solver = self._solver
        solver.update(Ax=kernel.ravel(order='F'), l=tau_min - tau0, u=tau_max - tau0)
        if self._warm is not None:
            solver.warm_start(x=self._warm[0], y=self._warm[1])
        result = solver.solve(raise_error=False)
        if result.info.status_val not in _SOLVED or not math.isfinite(_add_reduce(result.x)):
            self._warm = None
            return None
        self._warm = (result.x.copy(), result.y.copy())
        return result.x.copy()

    def _relax(self, tau0, kernel, tau_min, tau_max):
        """Lambda minimising the weighted squared bound violation (active-set Newton).

        The objective is convex and piecewise quadratic in lambda; on a fixed set of violated
        bounds it is quadratic, minimised by one 2x2 solve (the Newton step). The step length
        is the exact minimiser along the step (the derivative is piecewise linear in the step
        length with breakpoints where a bound becomes active or inactive). Iterate from the
        previous lambda until lambda is the minimiser of its own piece.
        """
        lowered = tau_max < self._tau_max - self._tolerance
        ceiling_weight = np.where(lowered, self._lowered_ceiling_weight, 1.0)
        weights_all = np.concatenate((np.full(_NUM, self._floor_weight), ceiling_weight))
        # Rows: -tau <= -tau_min (floors), tau <= tau_max (ceilings); excess > 0 is violated.
        bounds = np.concatenate((tau_min - tau0, tau_max - tau0))
        signed = np.concatenate((-kernel, kernel))                # d excess / d lambda
        lam = self._lam.copy()
        for _ in range(_NEWTON_ITERATIONS):
            excess = signed @ lam
            excess[:_NUM] += bounds[:_NUM]
            excess[_NUM:] -= bounds[_NUM:]
            weights = np.where(excess > 0.0, weights_all, 0.0)
            weighted = signed * weights[:, None]
            hessian = weighted.T @ signed + _REGULARISATION_2X2
            gradient = weighted.T @ excess + _LAMBDA_REGULARISATION * lam
            step = -np.linalg.solve(hessian, gradient)
            if step @ step < 1e-24:   # lambda minimises its own piece: the optimum
                break
            lam = lam + self._line_minimum(excess, signed @ step, weights_all, lam, step) * step
        return lam

    @staticmethod
    def _line_minimum(excess, rate, weights, lam, step):
        """Step length in (0, 1] minimising sum w max(0, excess + a rate)^2 + reg |lam + a step|^2.

        The derivative in `a` is piecewise linear and non-decreasing: evaluate it at the sorted
        breakpoints and interpolate its zero.
        """
        with np.errstate(divide='ignore', invalid='ignore'):
            breaks = -excess / rate
        points = np.sort(np.append(breaks[(breaks > 0.0) & (breaks < 1.0)], 1.0))
        values = excess[None, :] + points[:, None] * rate[None, :]
        slopes = (2.0 * (np.maximum(values, 0.0) * weights) @ rate
                  + 2.0 * _LAMBDA_REGULARISATION * ((lam @ step) + points * (step @ step)))
        index = int(np.searchsorted(slopes, 0.0))
        if index >= len(points):
            return 1.0
        start = 0.0 if index == 0 else points[index - 1]
        start_slope = (2.0 * (np.maximum(excess + start * rate, 0.0) * weights) @ rate
                       + 2.0 * _LAMBDA_REGULARISATION * ((lam @ step) + start * (step @ step)))
        end, end_slope = points[index], slopes[index]
        if end_slope - start_slope <= 0.0:
            return float(end)
        return float(start + (end - start) * (-start_slope) / (end_slope - start_slope))

    def _violation(self, tensions, tau_min, tau_max):
        return max(float(_max_reduce(tau_min - tensions)), float(_max_reduce(tensions - tau_max)),
                   0.0)

    def _accept(self, tensions, lam, violation):
        relaxed = violation > self._tolerance
        self._was_relaxed = relaxed
        self._lam = lam
        self._tensions = tensions
        self._max_violation = violation
        status = TdaStatus.RELAXED if relaxed else TdaStatus.OK
        return TensionResult(tensions, lam, status, violation)

    def _fallback(self):
        return TensionResult(self._tensions.copy(), self._lam.copy(),
                             TdaStatus.FALLBACK, self._max_violation)
