"""Human-cable contact model of the mock hardware (no rclpy).

A hand pushes cable c at the point a fraction `position` along its straight part, measured from
the platform anchor B towards the point L where the cable leaves its swivel pulley. The point is
pushed aside by a depth d [m] along the scenario `direction` with its along-cable component
removed: d is the contact's depth (a rigid obstacle), or where the cable's resistance balances
a constant push (`depth_for_force`) or a compliant arm (`CompliantHand`). The straight part
becomes two straight segments B-P and P-L through the contact point P (world frame). The cable
then pulls the platform along P - B (the real u_cr, not the controller's u_cd, paper eq. (11));
the force of the hand on the cable is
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


FORCE_TOLERANCE = 0.01         # force balance of a force-driven push: within this share
FORCE_EXTRA_ITERATIONS = 60     # ... reached in at most this many more steps per tick


def level_and_rate(contact, t: float) -> tuple[float, float]:
    """Trapezoid level in [0, 1] of `contact` at time `t` [s] and its rate [1/s].

    The level ramps in over `rise` and out over `release` (the contact's `release`, default
    its `rise`) inside [start, start + duration].
    """
    start, duration, rise = contact.start, contact.duration, contact.rise
    release = getattr(contact, 'release', None)
    release = rise if release is None else release
    elapsed = t - start
    if elapsed <= 0.0 or elapsed >= duration:
        return 0.0, 0.0
    value, rate = 1.0, 0.0
    if rise > 0.0 and elapsed / rise < value:
        value, rate = elapsed / rise, 1.0 / rise
    if release > 0.0 and (duration - elapsed) / release < value:
        value, rate = (duration - elapsed) / release, -1.0 / release
    return value, rate


def level(contact, t: float) -> float:
    """Trapezoid level in [0, 1] of `contact` at time `t` [s] (`level_and_rate`)."""
    return level_and_rate(contact, t)[0]


def active_contacts(contacts, t: float) -> list[int]:
    """Return the indices of the contacts whose window holds time `t` [s].

    Several cables may be pushed at once; one cable never twice.
    """
    return [index for index, contact in enumerate(contacts)
            if contact.start < t < contact.start + contact.duration]


def _components(vector) -> list:
    """Return the three components of a 3-vector (array or sequence) as Python floats.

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
    """Return the unit push direction.

    That is `direction` (3,) with its component along the cable B-L removed.
    """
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
                    max_depth: float, give: float = 0.0) -> float:
    """Return the depth [m] at which the hand force equals `force - give * depth` [N].

    Solved by Newton's method from `depth_guess`.

    `give` [N/m] = 0: a constant push (`force` hand); > 0: a hand that yields as it goes deeper
    (the compliant hand's series springs, `CompliantHand`). Tension model:
    `max(0, stiffness * (base_stretch + extra_length(depth)))` with `base_stretch` [m] the
    cable stretch without the push (negative when the cable would hang slack without it) and
    `stiffness` = ES / l_u [N/m]. The cable's force grows monotonically with depth and the
    hand's falls, so Newton steps kept inside the bracket [0, min(max_depth, force / give)]
    (falling back to bisection when a step leaves it or the cable is slack) converge:
    `iterations` steps, warm-started, then up to FORCE_EXTRA_ITERATIONS more until the
    force balance holds within FORCE_TOLERANCE of the push (a step into the slack range of
    a cable that hangs loose without the push would otherwise end the tick far off).
    """
    if force <= 0.0:
        return 0.0
    low, high = 0.0, max_depth if give <= 0.0 else min(max_depth, force / give)
    depth = min(max(depth_guess, 1e-4), high)
    tolerance = FORCE_TOLERANCE * force
    for k in range(iterations + FORCE_EXTRA_ITERATIONS + 1):
        extra, slope = extra_length_and_slope(free_length, position, depth)
        tension = max(stiffness * (base_stretch + extra), 0.0)
        spread, d_spread = _direction_sum(free_length, position, depth)
        residual = tension * spread - force + give * depth
        if k >= iterations and (abs(residual) <= tolerance or high - low <= 1e-9):
            break
        if residual > 0.0:
            high = depth
        else:
            low = depth
        d_tension = stiffness * slope if tension > 0.0 else 0.0
        derivative = d_tension * spread + tension * d_spread + give
        step = depth - residual / derivative if derivative > 0.0 else 0.5 * (low + high)
        depth = step if low < step < high else 0.5 * (low + high)
    return depth


class CompliantHand:
    """A person's arm pushing a cable: posture spring and damper in series with the body.

    Posture spring `stiffness` [N/m] and damper `damping` [N s/m] in parallel, in series with the
    body region's `body_stiffness` [N/m] (ISO/TS 15066).

    The posture (where the hand would be without the cable) moves to `posture` [m] along the
    push normal; the hand point `y` [m] between the posture spring and the body is massless:
    `k_p (x - y) + c_p (x_dot - y_dot) = F = k_b (y - d)` (>= 0, pushing only) with `d` the
    cable's push-aside. One implicit Euler step per tick of `dt` [s] gives `y = (B - F) / A`
    (A = k_p + c_p / dt, B = k_p x + c_p x_dot + c_p y_prev / dt), so the hand's force at a
    cable depth d is `F = (B / A - d) / (1 / A + 1 / k_b)`: a push that gives way as the cable
    does (`depth_for_force` with `give` = 1 / (1 / A + 1 / k_b)).
    """

    def __init__(self, stiffness: float, damping: float, body_stiffness: float, dt: float):
        self.stiffness, self.damping, self.body_stiffness = stiffness, damping, body_stiffness
        self.dt = dt
        self.hand = 0.0     # [m] hand point y

    def load(self, posture: float, posture_rate: float) -> tuple[float, float]:
        """Return (force at depth 0 [N], give [N/m]) of this tick's push.

        ``posture`` is the posture x [m], ``posture_rate`` its rate [m/s].
        """
        a = self.stiffness + self.damping / self.dt
        b = self.stiffness * posture + self.damping * (posture_rate + self.hand / self.dt)
        give = 1.0 / (1.0 / a + 1.0 / self.body_stiffness)
        return b / a * give, give

    def settle(self, posture: float, posture_rate: float, force: float) -> None:
        """End the tick: the hand point under the cable's resulting `force` [N] (>= 0)."""
        a = self.stiffness + self.damping / self.dt
        b = self.stiffness * posture + self.damping * (posture_rate + self.hand / self.dt)
        self.hand = (b - force) / a
