"""Human-cable contact model of the mock hardware (no rclpy).

A hand pushes cable c at the point a fraction `position` along its straight part, measured from
the platform anchor B towards the point L where the cable leaves its swivel pulley. The point is
pushed aside by a depth d [m] along the scenario `direction` with its along-cable component
removed. The straight part becomes two straight segments B-P and P-L through the contact point
P (world frame). The cable then pulls the platform along P - B (the real u_cr, not the
controller's u_cd, paper eq. (11)); the force of the hand on the cable is
`-tau (e_PB + e_PL)` with e_PB, e_PL the unit vectors from P towards B and L.
"""

import math
from typing import NamedTuple

import numpy as np

_TINY = 1e-12


class ContactGeometry(NamedTuple):
    """The pushed cable's geometry at one instant (world frame)."""

    point: np.ndarray          # (3,) [m] contact point P
    unit_platform: np.ndarray  # (3,) unit vector from the anchor B towards P
    unit_sum: np.ndarray       # (3,) e_PB + e_PL (hand force = -tension * unit_sum)
    extra_length: float        # [m] |B-P| + |P-L| - |B-L| (>= 0)


def level(contact, t: float) -> float:
    """Trapezoid level in [0, 1] of `contact` at time `t` [s]: `rise` ramps in and out."""
    start, duration, rise = contact.start, contact.duration, contact.rise
    elapsed = t - start
    if elapsed <= 0.0 or elapsed >= duration:
        return 0.0
    if rise <= 0.0:
        return 1.0
    return min(1.0, elapsed / rise, (duration - elapsed) / rise)


def active_contact(contacts, t: float):
    """(index, level) of the contact acting at time `t` [s], or (-1, 0.0) when none acts."""
    for index, contact in enumerate(contacts):
        if contact.start < t < contact.start + contact.duration:
            return index, level(contact, t)
    return -1, 0.0


def _components(vector) -> list:
    """The three components of a 3-vector (array or sequence) as Python floats.

    The contact geometry is scalar maths on 3-vectors: Python floats give the same IEEE
    results as NumPy's element-wise operations and its 3-element dot products (summed in
    order), at a fraction of the per-call cost.
    """
    return vector.tolist() if isinstance(vector, np.ndarray) else [float(x) for x in vector]


def _norm(x: float, y: float, z: float) -> float:
    """Euclidean norm of (x, y, z) (NumPy's in-order 3-element sum)."""
    return math.sqrt(x * x + y * y + z * z)


def distance(a, b) -> float:
    """|b - a| [m] of two points (3,)."""
    (ax, ay, az), (bx, by, bz) = _components(a), _components(b)
    return _norm(bx - ax, by - ay, bz - az)


def push_normal(anchor, leave, direction) -> np.ndarray:
    """Unit push direction: `direction` (3,) with its component along the cable B-L removed."""
    (bx, by, bz), (lx, ly, lz) = _components(anchor), _components(leave)
    dx, dy, dz = _components(direction)
    ax, ay, az = lx - bx, ly - by, lz - bz
    scale = max(_norm(ax, ay, az), _TINY)
    ax, ay, az = ax / scale, ay / scale, az / scale
    along = dx * ax + dy * ay + dz * az
    nx, ny, nz = dx - along * ax, dy - along * ay, dz - along * az
    norm = _norm(nx, ny, nz)
    if norm < 1e-9:
        raise ValueError('direction: parallel to the cable, no push component is left')
    return np.array([nx / norm, ny / norm, nz / norm])


def contact_geometry(anchor, leave, position: float, normal, depth: float) -> ContactGeometry:
    """Two-segment geometry of the cable B-L pushed at fraction `position` by `depth` [m]."""
    (bx, by, bz), (lx, ly, lz) = _components(anchor), _components(leave)
    nx, ny, nz = _components(normal)
    px = bx + position * (lx - bx) + depth * nx
    py = by + position * (ly - by) + depth * ny
    pz = bz + position * (lz - bz) + depth * nz
    ax, ay, az = bx - px, by - py, bz - pz             # P -> B
    qx, qy, qz = lx - px, ly - py, lz - pz             # P -> L
    len_a, len_l = _norm(ax, ay, az), _norm(qx, qy, qz)
    extra = len_a + len_l - _norm(lx - bx, ly - by, lz - bz)
    scale_a, scale_l = max(len_a, _TINY), max(len_l, _TINY)
    ax, ay, az = ax / scale_a, ay / scale_a, az / scale_a
    qx, qy, qz = qx / scale_l, qy / scale_l, qz / scale_l
    point, unit_platform, unit_sum = np.array(
        [[px, py, pz], [-ax, -ay, -az], [ax + qx, ay + qy, az + qz]])
    return ContactGeometry(point, unit_platform, unit_sum, max(extra, 0.0))


def extra_length_and_slope(free_length: float, position: float, depth: float):
    """Path elongation [m] of a straight cable of `free_length` pushed by `depth`, and d/d depth.

    Closed form for the pushed point at `position`: segments sqrt(a^2 + d^2) + sqrt(b^2 + d^2)
    with a = position * L, b = (1 - position) * L.
    """
    a = position * free_length
    b = free_length - a
    root_a = math.sqrt(a * a + depth * depth)
    root_b = math.sqrt(b * b + depth * depth)
    return root_a + root_b - free_length, depth / root_a + depth / root_b


def _direction_sum(free_length: float, position: float, depth: float):
    """|e_PB + e_PL| and its derivative with respect to depth, for a perpendicular push."""
    a = position * free_length
    b = free_length - a
    ra = math.sqrt(a * a + depth * depth)
    rb = math.sqrt(b * b + depth * depth)
    across = depth / ra + depth / rb             # component along the push normal
    along = b / rb - a / ra                      # component along the cable
    d_across = a * a / ra ** 3 + b * b / rb ** 3
    d_along = depth * (a / ra ** 3 - b / rb ** 3)
    norm = math.sqrt(across * across + along * along)
    return norm, (across * d_across + along * d_along) / max(norm, 1e-12)


def hand_force_magnitude(free_length: float, position: float, depth: float, tension: float):
    """|hand force| [N] at `depth` [m] for a cable `tension` [N]: tension * |e_PB + e_PL|."""
    return tension * _direction_sum(free_length, position, depth)[0]


def depth_for_force(force: float, free_length: float, position: float, base_stretch: float,
                    stiffness: float, depth_guess: float, iterations: int,
                    max_depth: float) -> float:
    """Depth [m] at which the hand force equals `force` [N] (Newton from `depth_guess`).

    Tension model: `max(0, stiffness * (base_stretch + extra_length(depth)))` with
    `base_stretch` [m] the cable stretch without the push and `stiffness` = ES / l_u [N/m].
    The force grows monotonically with depth, so Newton steps kept inside [0, max_depth]
    (falling back to bisection when a step leaves the bracket) converge in a few iterations.
    """
    if force <= 0.0:
        return 0.0
    low, high = 0.0, max_depth
    depth = min(max(depth_guess, 1e-4), max_depth)
    for _ in range(iterations):
        extra, slope = extra_length_and_slope(free_length, position, depth)
        tension = max(stiffness * (base_stretch + extra), 0.0)
        spread, d_spread = _direction_sum(free_length, position, depth)
        residual = tension * spread - force
        if residual > 0.0:
            high = depth
        else:
            low = depth
        d_tension = stiffness * slope if tension > 0.0 else 0.0
        derivative = d_tension * spread + tension * d_spread
        step = depth - residual / derivative if derivative > 0.0 else 0.5 * (low + high)
        depth = step if low < step < high else 0.5 * (low + high)
    return depth
