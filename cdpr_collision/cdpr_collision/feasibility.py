"""Release feasibility (beyond the paper) of one cable's tension at a pose.

How low can one cable's tension go at a pose, and how stiffly does it answer a change of its own
length?

With W (6, n) of full row rank, every tension distribution is tau = tau_p + N lambda (tau_p =
W^+ w_ext, N the kernel basis); with the 8 cables of CRAFT lambda has two components, and the
LP below is a 2-variable LP over 2n half-planes: its optimum lies on a vertex, the
intersection of two bound lines, so it is solved exactly by checking every vertex (a few
microseconds, against milliseconds for a general LP solver's set-up on every call). Other
kernel dimensions go to HiGHS.
"""

import itertools

import numpy as np
from scipy.optimize import linprog

_TOLERANCE_N = 1e-7     # a vertex within this of every bound is feasible


def least_feasible_tension(wrench: np.ndarray, w_ext: np.ndarray, cable: int,
                           lower: np.ndarray, upper: np.ndarray) -> float | None:
    """Smallest tau_cable [N] with W tau = w_ext and lower <= tau <= upper.

    wrench (6, 8) W at the pose; w_ext (6,) the wrench the cables must supply (IDM, eq. 4);
    cable 0-based; lower, upper (8,) [N]. None when no tension distribution exists at all.
    """
    wrench = np.asarray(wrench, dtype=float)
    u, singular, vt = np.linalg.svd(wrench)
    rank = int((singular > 1e-9 * singular[0]).sum())
    if wrench.shape[1] - rank != 2:
        return _least_by_highs(wrench, w_ext, cable, lower, upper)
    particular = vt[:rank].T @ ((u[:, :rank].T @ w_ext) / singular[:rank])     # W^+ w_ext
    if np.abs(wrench @ particular - w_ext).max() > 1e-6 * max(1.0, np.abs(w_ext).max()):
        return None     # w_ext outside the range of W
    kernel = vt[rank:].T                                        # (n, 2)
    # bound lines: kernel[i] @ lam = lower[i] - particular[i] or upper[i] - particular[i]
    rows = np.vstack([kernel, kernel])
    offsets = np.concatenate([lower - particular, upper - particular])
    pairs = np.array(list(itertools.combinations(range(len(rows)), 2)))
    a, b = rows[pairs[:, 0]], rows[pairs[:, 1]]
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    regular = np.abs(det) > 1e-12
    a, b, det = a[regular], b[regular], det[regular]
    ra, rb = offsets[pairs[regular, 0]], offsets[pairs[regular, 1]]
    lam = np.column_stack(((ra * b[:, 1] - rb * a[:, 1]) / det,
                           (a[:, 0] * rb - b[:, 0] * ra) / det))       # (m, 2)
    tension = particular + lam @ kernel.T                          # (m, n)
    feasible = ((tension >= lower - _TOLERANCE_N) & (tension <= upper + _TOLERANCE_N)).all(axis=1)
    if not feasible.any():
        return None
    return float(np.clip(tension[feasible, cable].min(), lower[cable], upper[cable]))


def held_stiffness(es, lengths, wrench, cable: int) -> float:
    """Return the stiffness [N/m] of `cable`'s tension against its own length with every drum held.

    It is its axial stiffness k_c = ES / l_c in series with the platform held by all the cables,
    k_c (1 - k_c w_c^T (W K W^T)^-1 w_c) (es, lengths (8,); wrench (6, 8)).
    """
    stiffness = np.asarray(es, dtype=float) / np.asarray(lengths, dtype=float)
    platform = (wrench * stiffness) @ wrench.T
    column = wrench[:, cable]
    k = stiffness[cable]
    return float(k * (1.0 - k * column @ np.linalg.solve(platform, column)))


def _least_by_highs(wrench, w_ext, cable, lower, upper) -> float | None:
    """Solve the same LP for any kernel dimension (HiGHS)."""
    cost = np.zeros(wrench.shape[1])
    cost[cable] = 1.0
    result = linprog(cost, A_eq=wrench, b_eq=w_ext, bounds=np.column_stack([lower, upper]),
                     method='highs')
    if result.status != 0:
        return None
    return float(result.x[cable])
