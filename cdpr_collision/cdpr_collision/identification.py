"""Collided-cable identification: paper eq. (16) and the composite criterion of section III-C.

And the wrench-consistency rule (`identify_wrench`, the monitor's default; see below).

g(x) = |sum_{i != x} u_id delta_tau_i| - |delta_tau_x| [N], vectorised from S = U_d delta_tau:
sum_{i != x} u_id delta_tau_i = S - u_xd delta_tau_x. Ideally g(c) = 0 for the collided cable c;
Ranking: `signed` (default) takes the smallest g itself, the paper's "smallest g(x)" read
literally (Fig. 7: the collided cable has the lowest g); `abs` takes the smallest |g| (closest
to the ideal g(c) = 0). On 200 seeded contacts on the physics simulator at the detection tick
the composite rule was right 70 % of the time with `signed` and 26 % with `abs` (max-delta_tau
heuristic 68 %); `abs` wins only on the static synthetic model, where eq. (13) holds exactly
(cdpr_bringup.bench_collision.identification_suite /
benchmarks.identification_accuracy_synthetic).

Composite rule (0-based indices, cables under management excluded from every set):
- A = the two largest delta_tau, B = the two smallest g (ranked as above), answer = A & B;
- |A & B| = 1: that cable, confidence 'high';
- |A & B| = 2 (A == B): the one ranked first by g, confidence 'medium';
- empty: widen both sets to three; if they meet, the first by g of the meet, else the first by
  g among cables with delta_tau > 0 (else the largest delta_tau), confidence 'low'.
The max-delta_tau heuristic's answer is reported beside it (`cable_max_dtau`).
"""

from dataclasses import dataclass
import math

from cdpr_control.kinematics import cable_geometry
import numpy as np


@dataclass(frozen=True)
class Identification:
    """Result of identification; cables 0-based."""

    cable: int
    cable_max_dtau: int
    confidence: str  # 'high' | 'medium' | 'low'


def g_values(unit_d: np.ndarray, dtau: np.ndarray) -> np.ndarray:
    """Eq. (16) for all x at once: unit_d (3, 8) desired unit vectors, dtau (8,) [N] -> (8,)."""
    return g_values_and_sum(unit_d, dtau)[0]


def g_values_and_sum(unit_d: np.ndarray, dtau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return eq. (16) (8,) [N] and the sum S = U_d dtau (3,) [N] it starts from.

    S is the monitor's f_eq on an idle tick: one matrix product per tick, not two.
    """
    total = unit_d @ dtau
    others = total[:, None] - unit_d * dtau
    return np.sqrt(np.einsum('ij,ij->j', others, others)) - np.abs(dtau), total


def _smallest(values: np.ndarray, allowed: np.ndarray, count: int) -> list[int]:
    order = [int(i) for i in np.argsort(values, kind='stable') if allowed[i]]
    return order[:count]


RANKINGS = ('signed', 'abs')


def identify(dtau: np.ndarray, g: np.ndarray, excluded: np.ndarray,
             ranking: str = 'signed') -> Identification:
    """Composite criterion; dtau, g (8,) [N], excluded (8,) bool (cables already managed)."""
    allowed = ~np.asarray(excluded, dtype=bool)
    if not allowed.any():
        raise ValueError('excluded: every cable is excluded, nothing to identify')
    if ranking not in RANKINGS:
        raise ValueError(f'ranking: expected one of {RANKINGS}, got {ranking!r}')
    rank_g = np.abs(g) if ranking == 'abs' else np.asarray(g)
    by_dtau = _smallest(-dtau, allowed, 3)
    by_g = _smallest(rank_g, allowed, 3)
    cable_max_dtau = by_dtau[0]
    meet = set(by_dtau[:2]) & set(by_g[:2])
    if len(meet) == 1:
        return Identification(meet.pop(), cable_max_dtau, 'high')
    if len(meet) == 2:
        return Identification(min(meet, key=lambda i: rank_g[i]), cable_max_dtau, 'medium')
    meet = set(by_dtau) & set(by_g)
    if meet:
        return Identification(min(meet, key=lambda i: rank_g[i]), cable_max_dtau, 'low')
    positive = _smallest(rank_g, allowed & (dtau > 0.0), 1)
    cable = positive[0] if positive else cable_max_dtau
    return Identification(cable, cable_max_dtau, 'low')


# --- Wrench-consistency rule (beyond the paper, default of the monitor) --------------------
#
# With the platform held (Assumption 2) a contact on cable c changes the tensions by
# - a tension pattern that keeps the cable wrench unchanged: the stretch of cable c spread by
#   the platform's stiffness, P e_c with P = I - W^+ W the projector on the kernel of W
#   (internal-force mode); it is nearly the same for diagonal partners (1-5, 2-6, 3-7, 4-8);
# - the wrench of the redirected cable c, tau_c (u_cd - u_cr): a force f through the anchor
#   B_c of cable c, i.e. W delta_tau = [f; b_c x f] (b_c = R_d b_c about the platform origin).
# Candidate c explains delta_tau by delta_tau ~ a P e_c + W^+ [f; b_c x f] (a > 0 and f: four
# unknowns, least squares over the eight cables); the collided cable leaves the smallest
# residual. The 3 moment rows tell the diagonal partners apart, which the 3-row g(x) cannot.

WRENCH_CONFIDENCE_RATIOS = (2.0, 1.2)   # second / best residual: above 'high', above 'medium'


def wrench_residuals(wrench: np.ndarray, moment_arms: np.ndarray, dtau: np.ndarray,
                     positive: bool = True, rows: np.ndarray | None = None) -> np.ndarray:
    """Residual norm [N] (8,) of the fit of each candidate cable; inf when its a <= 0.

    `positive` False: any sign of a (a contact that eases, e.g. under a Strategy 2 pay-out).
    `rows` (8,) bool: the cables whose dtau the fit uses (None: all; a faulty sensor's is not).

    wrench (6, 8) desired wrench matrix, moment_arms (3, 8) R_d b_i [m] (world), dtau (8,) [N].
    """
    pinv = np.linalg.pinv(wrench)                       # (8, 6)
    kernel = np.eye(wrench.shape[1]) - pinv @ wrench    # (8, 8)
    force_part = pinv[:, :3]                            # W^+ [f; 0]
    moment_part = pinv[:, 3:]                           # W^+ [0; m]
    residuals = np.empty(wrench.shape[1])
    for c in range(wrench.shape[1]):
        bx, by, bz = moment_arms[:, c]
        arm_skew = np.array([[0.0, -bz, by], [bz, 0.0, -bx], [-by, bx, 0.0]])
        columns = np.column_stack((kernel[:, c], force_part + moment_part @ arm_skew))
        target = dtau
        if rows is not None:
            columns, target = columns[rows], dtau[rows]
        solution = np.linalg.lstsq(columns, target, rcond=None)[0]
        error = columns @ solution - target
        residuals[c] = math.sqrt(error @ error) if solution[0] > 0.0 or not positive \
            else np.inf
    return residuals


def identify_wrench(dtau: np.ndarray, wrench: np.ndarray, moment_arms: np.ndarray,
                    excluded: np.ndarray, rows: np.ndarray | None = None) -> Identification:
    """Cable with the smallest wrench-fit residual among allowed cables with dtau > 0.

    `rows` (8,) bool: cables whose dtau the fit uses (None: all).

    Confidence from the ratio of the second-best residual to the best one. Falls back to the
    largest dtau (confidence 'low') when no candidate fits with a > 0.
    """
    allowed = ~np.asarray(excluded, dtype=bool)
    if not allowed.any():
        raise ValueError('excluded: every cable is excluded, nothing to identify')
    cable_max_dtau = _smallest(-dtau, allowed, 1)[0]
    residuals = np.where(allowed & (dtau > 0.0),
                         wrench_residuals(wrench, moment_arms, dtau, rows=rows), np.inf)
    best, second = np.sort(residuals)[:2]
    if not math.isfinite(best):
        return Identification(cable_max_dtau, cable_max_dtau, 'low')
    ratio = second / max(best, 1e-12)
    high, medium = WRENCH_CONFIDENCE_RATIOS
    confidence = 'high' if ratio > high else 'medium' if ratio > medium else 'low'
    return Identification(int(np.argmin(residuals)), cable_max_dtau, confidence)


def pair_partner(wrench: np.ndarray, cable: int) -> int:
    """Return the diagonal partner (0-based) of `cable` (0-based) under the wrench matrix (6, N).

    The cable whose internal-force column P e_j (P = I - W^+ W, the kernel projector) is
    closest in direction to P e_cable: the tension distribution cannot lower one without the
    other, and a push on one raises the other (on CRAFT 1-5, 2-6, 3-7, 4-8, about 0.88 x).
    """
    kernel = np.eye(wrench.shape[1]) - np.linalg.pinv(wrench) @ wrench
    diagonal = np.sqrt(np.maximum(np.diag(kernel), 1e-12))
    similarity = kernel[cable] / (diagonal[cable] * diagonal)
    similarity[cable] = -np.inf
    return int(np.argmax(similarity))


def pose_from_unit_vectors(robot, unit_d: np.ndarray, iterations: int = 3):
    """Desired pose (p (3,) [m], R (3, 3)) and its CableGeometry recovered from U_d (3, 8).

    Solves B_i-side closure L_i = p + R b_i + s_i u_i (linear in p, R, s_i; leave points L_i
    from the swivel-pulley IGM of the previous estimate, first the exit points), R made a
    rotation by SVD. Exact to ~1e-8 on the nominal model after 3 iterations.
    """
    anchors = robot.anchors
    num = anchors.shape[0]
    matrix = np.zeros((3 * num, 12 + num))
    for i in range(num):
        rows = slice(3 * i, 3 * i + 3)
        matrix[rows, 0:3] = np.eye(3)
        for axis in range(3):
            matrix[3 * i + axis, 3 + 3 * axis:6 + 3 * axis] = anchors[i]
        matrix[rows, 12 + i] = unit_d[:, i]
    leave = robot.exit_points
    for _ in range(iterations):
        solution = np.linalg.lstsq(matrix, leave.reshape(-1), rcond=None)[0]
        left, _, right = np.linalg.svd(solution[3:12].reshape(3, 3))
        rotation = left @ np.diag([1.0, 1.0, np.linalg.det(left @ right)]) @ right
        position = solution[:3]
        geometry = cable_geometry(robot, position, rotation)
        leave = geometry.leave_points
    return position, rotation, geometry
