"""Tension distribution, eq. (5)-(6), with OSQP and a documented fallback (no rclpy).

`tau = W^+ w_ext + N lambda` (plus sign: docs/ARCHITECTURE.md section 1) keeps `W tau = w_ext`
for any lambda. `W^+ w_ext` is orthogonal to the kernel, so `|tau|^2 = |W^+ w_ext|^2 +
|lambda|^2` and eq. (5) is `min |lambda|^2` subject to `tau_min <= tau <= tau_max`.

When the bounds cannot all hold (e.g. a collided cable's ceiling ramped down to tau_min), the
platform must still be held (Assumption 2), so `W tau = w_ext` is kept exactly and the bounds
are relaxed by non-negative slacks with an exact (linear) penalty: the distribution that exceeds
the bounds as little as possible, in the weighted-sum sense. A ceiling lowered below the robot's
`tau_max` (the managed, collided cable) and the floors `tau_min` (a cable cannot push; a slack
cable drops the platform) are weighted `priority_weight` times heavier than the nominal
ceilings, so the excess lands on the nominal ceilings first. When the bounds are
feasible the penalty is exact, i.e. the result is the eq. (5) optimum. The result is flagged
`RELAXED`. If OSQP fails or the inputs are not finite, the previous lambda is reused with the
new `W` (`W tau = w_ext` still holds) and the result is flagged `FALLBACK`; never NaN, never an
exception on the hot path.

The kernel basis N (8, 2) is kept continuous between calls: each new orthonormal basis is
rotated (or reflected) onto the previous one (orthogonal Procrustes), so lambda is continuous.
"""

from enum import IntEnum
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sparse

_NUM = 8
_KERNEL = 2
_SLACK_CURVATURE = 1e-6   # small quadratic term on the slacks keeps the QP strictly convex


class TdaStatus(IntEnum):
    """Outcome of one tension distribution (0 = nominal)."""

    OK = 0        # eq. (5) optimum, every bound holds (within `tolerance`)
    RELAXED = 1   # bounds infeasible: minimal weighted violation, W tau = w_ext kept
    FALLBACK = 2  # solver failure or non-finite input: previous lambda (or tensions) reused


class TensionResult(NamedTuple):
    """Tensions [N] (8,), kernel basis (8, 2), lambda [N] (2,), status, max violation [N]."""

    tensions: np.ndarray
    kernel: np.ndarray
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
    """Eq. (5)-(6) for one robot, warm-started OSQP workspace reused every tick."""

    def __init__(self, robot, violation_weight=1e4, priority_weight=100.0, tolerance=1e-6,
                 max_iter=4000):
        """Set up the QP.

        violation_weight [1/N]: cost per newton of bound violation (exact penalty, must exceed
        the bound multipliers ~ 2 |lambda|); priority_weight: extra factor on the violation of
        the floors and of a ceiling lowered below the robot's tau_max; tolerance [N]: bound
        violation accepted as met.
        """
        self._tau_min = np.array(robot.tension_min)
        self._tau_max = np.array(robot.tension_max)
        self._violation_weight = float(violation_weight)
        self._priority_weight = float(priority_weight)
        self._tolerance = float(tolerance)
        self._kernel = None
        self._lam = np.zeros(_KERNEL)
        self._tensions = np.clip(np.zeros(_NUM), self._tau_min, self._tau_max)
        self._max_violation = 0.0
        self._solution = None
        self._setup_qp(max_iter)

    def _setup_qp(self, max_iter):
        # x = [lambda (2), s_lo (8), s_hi (8)]; rows: N lam + s_lo >= tau_min - tau0 (8),
        # N lam - s_hi <= tau_max - tau0 (8), s >= 0 (16).
        n = _KERNEL + 2 * _NUM
        rows, cols, data = [], [], []
        for j in range(_KERNEL):
            rows += list(range(2 * _NUM))
            cols += [j] * (2 * _NUM)
            data += [1.0] * (2 * _NUM)
        for i in range(_NUM):
            rows += [i, 2 * _NUM + i, _NUM + i, 3 * _NUM + i]
            cols += [_KERNEL + i, _KERNEL + i, _KERNEL + _NUM + i, _KERNEL + _NUM + i]
            data += [1.0, 1.0, -1.0, 1.0]
        a_matrix = sparse.csc_matrix((data, (rows, cols)), shape=(4 * _NUM, n))
        a_matrix.sort_indices()
        self._a_data = a_matrix.data.copy()
        # Data index of the N entries: column j holds rows 0..15 first (sorted indices).
        starts = a_matrix.indptr[:_KERNEL]
        self._n_index = np.concatenate([np.arange(s, s + 2 * _NUM) for s in starts])
        p_matrix = sparse.diags(np.r_[np.full(_KERNEL, 2.0), np.full(2 * _NUM, _SLACK_CURVATURE)],
                                format='csc')
        self._lower = np.r_[np.zeros(_NUM), np.full(_NUM, -np.inf), np.zeros(2 * _NUM)]
        self._upper = np.r_[np.full(_NUM, np.inf), np.zeros(_NUM), np.full(2 * _NUM, np.inf)]
        self._cost = np.zeros(n)
        self._cost[_KERNEL:_KERNEL + _NUM] = self._violation_weight * self._priority_weight
        self._cost[_KERNEL + _NUM:] = self._violation_weight
        self._solver = osqp.OSQP()
        self._solver.setup(P=p_matrix, q=self._cost, A=a_matrix, l=self._lower, u=self._upper,
                           verbose=False, polishing=True, warm_starting=True, eps_abs=1e-7,
                           eps_rel=1e-7, max_iter=int(max_iter), polish_refine_iter=5)

    @property
    def kernel(self):
        """Last kernel basis N (8, 2), or None before the first call."""
        return self._kernel

    def _aligned_kernel(self, vt):
        kernel = vt[6:].T
        if self._kernel is not None:
            kernel = kernel @ _closest_orthogonal_2x2(kernel.T @ self._kernel)
        return kernel

    def distribute(self, wrench_matrix, w_ext, tau_min=None, tau_max=None) -> TensionResult:
        """Tensions [N] with `W tau = w_ext` for W (6, 8) and w_ext (6,) [N, N m].

        tau_min, tau_max (8,) [N] default to the robot's bounds (per call, e.g. the management
        command's tau_max).
        """
        tau_min = self._tau_min if tau_min is None else tau_min
        tau_max = self._tau_max if tau_max is None else tau_max
        try:
            u, s, vt = np.linalg.svd(wrench_matrix)
        except (np.linalg.LinAlgError, ValueError):
            return self._fallback()
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(w_ext)) and s[-1] > 1e-9 * s[0]
                and np.all(np.isfinite(tau_min)) and np.all(np.isfinite(tau_max))):
            return self._fallback()
        tau0 = vt[:6].T @ ((u.T @ w_ext) / s)
        kernel = self._aligned_kernel(vt)
        self._kernel = kernel
        tol = self._tolerance
        if np.all(tau0 >= tau_min - tol) and np.all(tau0 <= tau_max + tol):
            return self._accept(tau0, kernel, np.zeros(_KERNEL), TdaStatus.OK, tau_min, tau_max)
        lam = self._solve_qp(tau0, kernel, tau_min, tau_max)
        if lam is None:
            return self._accept(tau0 + kernel @ self._lam, kernel, self._lam, TdaStatus.FALLBACK,
                                tau_min, tau_max)
        return self._accept(tau0 + kernel @ lam, kernel, lam, None, tau_min, tau_max)

    def _solve_qp(self, tau0, kernel, tau_min, tau_max):
        self._a_data[self._n_index] = np.concatenate(
            (kernel[:, 0], kernel[:, 0], kernel[:, 1], kernel[:, 1]))
        self._lower[:_NUM] = tau_min - tau0
        self._upper[_NUM:2 * _NUM] = tau_max - tau0
        ceiling_lowered = tau_max < self._tau_max - self._tolerance
        self._cost[_KERNEL + _NUM:] = self._violation_weight * np.where(
            ceiling_lowered, self._priority_weight, 1.0)
        solver = self._solver
        solver.update(q=self._cost, l=self._lower, u=self._upper, Ax=self._a_data)
        if self._solution is not None:
            solver.warm_start(x=self._solution[0], y=self._solution[1])
        result = solver.solve(raise_error=False)
        if result.info.status_val not in (osqp.SolverStatus.OSQP_SOLVED,
                                          osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            self._solution = None
            return None
        if not np.all(np.isfinite(result.x)):
            self._solution = None
            return None
        self._solution = (result.x.copy(), result.y.copy())
        return result.x[:_KERNEL].copy()

    def _accept(self, tensions, kernel, lam, status, tau_min, tau_max):
        violation = max(float(np.max(tau_min - tensions)), float(np.max(tensions - tau_max)),
                        0.0)
        if status is None:
            status = TdaStatus.OK if violation <= self._tolerance else TdaStatus.RELAXED
        self._lam = lam
        self._tensions = tensions
        self._max_violation = violation
        return TensionResult(tensions, kernel, lam, status, violation)

    def _fallback(self):
        kernel = self._kernel if self._kernel is not None else np.zeros((_NUM, _KERNEL))
        return TensionResult(self._tensions.copy(), kernel, self._lam.copy(),
                             TdaStatus.FALLBACK, self._max_violation)
