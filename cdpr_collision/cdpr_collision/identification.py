"""Collided-cable identification: paper eq. (16) and the composite criterion of section III-C.

g(x) = |sum_{i != x} u_id delta_tau_i| - |delta_tau_x| [N], vectorised from S = U_d delta_tau:
sum_{i != x} u_id delta_tau_i = S - u_xd delta_tau_x. Ideally g(c) = 0 for the collided cable c;
Ranking: `signed` (default) takes the smallest g itself, the paper's "smallest g(x)" read
literally (Fig. 7: the collided cable has the lowest g); `abs` takes the smallest |g| (closest
to the ideal g(c) = 0). On 200 seeded contacts on the physics simulator at the detection tick
the composite rule was right 70 % of the time with `signed` and 26 % with `abs` (max-delta_tau
heuristic 68 %); `abs` wins only on the static synthetic model, where eq. (13) holds exactly
(benchmarks.identification_suite / identification_accuracy_synthetic).

Composite rule (0-based indices, cables under management excluded from every set):
- A = the two largest delta_tau, B = the two smallest g (ranked as above), answer = A & B;
- |A & B| = 1: that cable, confidence 'high';
- |A & B| = 2 (A == B): the one ranked first by g, confidence 'medium';
- empty: widen both sets to three; if they meet, the first by g of the meet, else the first by
  g among cables with delta_tau > 0 (else the largest delta_tau), confidence 'low'.
The max-delta_tau heuristic's answer is reported beside it (`cable_max_dtau`).
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Identification:
    """Result of identification; cables 0-based."""

    cable: int
    cable_max_dtau: int
    confidence: str  # 'high' | 'medium' | 'low'


def g_values(unit_d: np.ndarray, dtau: np.ndarray) -> np.ndarray:
    """Eq. (16) for all x at once: unit_d (3, 8) desired unit vectors, dtau (8,) [N] -> (8,)."""
    total = unit_d @ dtau
    others = total[:, None] - unit_d * dtau
    return np.sqrt(np.einsum('ij,ij->j', others, others)) - np.abs(dtau)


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
