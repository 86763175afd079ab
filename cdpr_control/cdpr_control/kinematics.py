"""Inverse geometric model of the CDPR with swivel pulleys (no rclpy).

Conventions (docs/ARCHITECTURE.md section 1): `p` [m] and `R` map `platform` to `world`;
`R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`; the cable unit vector `u_i` points from the platform
anchor towards the point where cable i leaves its swivel pulley; wrench matrix column
`[u_i; (R b_i) x u_i]` (moments about the platform origin, in `world`), so `l_dot = -W.T @ v`.

Swivel pulley model: the pulley of radius `r` turns about the axis through the exit point
`A_i` (unit `a_i`, pointing from `A_i` towards the winch side). The pulley plane contains the
axis and the anchor; the pulley touches the axis at `A_i`, so its centre is `C = A + r e` with
`e` the unit vector from the axis towards the anchor, perpendicular to the axis. The cable
runs along the axis into `A_i`, wraps the pulley by the angle `beta` and leaves it at the
tangent point `L_i`, then runs straight to the anchor. Length `l = r beta + |B - L|`.
"""

import functools
from typing import NamedTuple

import numpy as np

_TINY = 1e-12
_BATCH_CHUNK = 1024     # poses per vectorised step of the batched IGM (cache-sized arrays)


class CableGeometry:
    """Cable geometry at one platform pose.

    Arrays are 0-based over the 8 cables (not to be modified: `unit` is a view of `wrench`).

    The unit vectors are solved at construction, every other field on first use and then
    kept (the 1 kHz monitor reads only `unit`, the physics the lengths and the wrench): the
    same numbers as solving them all at once, for the cost of what is read.

    lengths (8,) [m] path length from exit point A_i to anchor B_i; unit (3, 8) unit vectors
    from the anchor towards the leave point; wrench (6, 8) wrench matrix W (world frame);
    anchors_world (8, 3) [m] anchors B_i in `world`; leave_points (8, 3) [m] points where the
    cables leave the pulleys; wrap_angles (8,) [rad] wrap angle of each cable on its pulley.
    """

    def __init__(self, constants: '_CableConstants', tangency: '_Tangency', moment_arms):
        """Keep the pose's solved tangency and moment arms R b_i (3, 8) [m]."""
        self._constants = constants
        self._tangency = tangency
        self._moment_arms = moment_arms
        self._wrench = np.empty((6, 8))
        self.unit = _unit_vectors(constants, tangency, self._wrench[:3])

    @functools.cached_property
    def wrap_angles(self) -> np.ndarray:
        return _wrap_angles(self._constants, self._tangency)

    @functools.cached_property
    def lengths(self) -> np.ndarray:
        return self._constants.radius * self.wrap_angles + self._tangency.free

    @functools.cached_property
    def wrench(self) -> np.ndarray:
        _moment_rows(self._moment_arms, self.unit, self._wrench[3:])
        return self._wrench

    @functools.cached_property
    def anchors_world(self) -> np.ndarray:
        return self._tangency.anchors_world.T

    @functools.cached_property
    def leave_points(self) -> np.ndarray:
        constants, tangency = self._constants, self._tangency
        radius, dist_sq = constants.radius, tangency.dist_sq
        e = -tangency.away / tangency.perp_floor
        leave = (constants.exit_points + (radius * (1.0 + tangency.cos_num / dist_sq)) * e
                 - (radius * tangency.sin_num / dist_sq) * constants.axis)
        return leave.T


def rotation_rpy(rpy) -> np.ndarray:
    """Rotation matrix `Rz(yaw) @ Ry(pitch) @ Rx(roll)` from `rpy = [roll, pitch, yaw]` [rad]."""
    roll, pitch, yaw = (float(x) for x in rpy)
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rpy_from_rotation(rotation) -> np.ndarray:
    """Roll-pitch-yaw [rad] of a rotation (pitch in [-pi/2, pi/2]); inverse of rotation_rpy."""
    m = np.asarray(rotation, dtype=float)
    pitch = np.arcsin(np.clip(-m[2, 0], -1.0, 1.0))
    if abs(m[2, 0]) > 1.0 - 1e-12:
        # Gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in yaw.
        return np.array([0.0, pitch, np.arctan2(-m[0, 1], m[1, 1])])
    return np.array([np.arctan2(m[2, 1], m[2, 2]), pitch, np.arctan2(m[1, 0], m[0, 0])])


def angular_velocity_map(rpy) -> np.ndarray:
    """Matrix E with `omega = E @ rpy_dot` (omega in `world`, rad/s) for R = Rz Ry Rx."""
    _, pitch, yaw = rpy
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])


def angular_velocity_map_rate(rpy, rpy_dot) -> np.ndarray:
    """Time derivative of angular_velocity_map: `omega_dot = E @ rpy_ddot + E_dot @ rpy_dot`."""
    _, pitch, yaw = rpy
    _, pitch_dot, yaw_dot = rpy_dot
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([
        [-sy * cp * yaw_dot - cy * sp * pitch_dot, -cy * yaw_dot, 0.0],
        [cy * cp * yaw_dot - sy * sp * pitch_dot, -sy * yaw_dot, 0.0],
        [-cp * pitch_dot, 0.0, 0.0],
    ])


def quaternion_from_rotation(rotation) -> np.ndarray:
    """Return the unit quaternion [x, y, z, w] (w >= 0) of a rotation matrix."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def rotation_from_quaternion(quaternion) -> np.ndarray:
    """Rotation matrix of a quaternion [x, y, z, w] (normalised here; must be non-zero)."""
    x, y, z, w = np.asarray(quaternion, dtype=float) / np.linalg.norm(quaternion)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


class _CableConstants(NamedTuple):
    """Per-robot constants of the IGM in the column layout (3, 8), C-contiguous."""

    anchors: np.ndarray        # (3, 8) [m] b_i in `platform` (contiguous: the fast matmul)
    exit_points: np.ndarray    # (3, 8) [m] A_i in `world`
    axis: np.ndarray           # (3, 8) unit a_i
    negative_axis: np.ndarray  # (3, 8) -a_i
    radius: np.ndarray         # (8,) [m]
    radius_sq: np.ndarray      # (8,) [m^2]
    tiny: np.ndarray           # (8,) floor of |perp| (an anchor on the pulley axis)
    half_turn: np.ndarray      # (8,) pi (array-array ufunc calls cost less than with a scalar)


@functools.lru_cache(maxsize=16)
def _constants(robot) -> _CableConstants:
    """Constants of `robot` (RobotParams is immutable and hashed by identity)."""
    columns = [np.ascontiguousarray(array.T)
               for array in (robot.anchors, robot.exit_points, robot.pulley_axis)]
    radius = robot.pulley_radius
    return _CableConstants(*columns, -columns[2], radius, radius * radius,
                           np.full(radius.shape, _TINY), np.full(radius.shape, np.pi))


# Levi-Civita tensor eps_ijk as a (3, 9) matrix, column 3 j + k (xx, xy, xz, yx, ..., zz):
# (r x u)_i = sum_jk eps_ijk r_j u_k, i.e. r x u = _LEVI_CIVITA @ (r u^T).ravel().
_LEVI_CIVITA = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0],    # y z - z y
                         [0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],    # z x - x z
                         [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])   # x y - y x
_LEVI_CIVITA.setflags(write=False)


class _Tangency(NamedTuple):
    """Shared swivel-pulley solution for one pose (3, 8) or N poses (N, 3, 8).

    Vector components on axis -2, cables on the last axis. With phi the leave-point angle on the
    pulley (from e, the unit vector from the axis towards B_i, to -axis) and dist the distance
    from the pulley centre to the anchor: cos(phi) = cos_num / dist_sq, sin(phi) = sin_num /
    dist_sq, e = -away / perp_floor.
    """

    anchors_world: np.ndarray  # (..., 3, 8) [m] anchors B_i in `world`
    away: np.ndarray           # (..., 3, 8) [m] from B_i to the pulley axis, perpendicular to it
    perp_floor: np.ndarray     # (..., 8) [m] |away|, floored (an anchor on the pulley axis)
    cos_num: np.ndarray        # (..., 8) [m^2] dist^2 cos(phi)
    sin_num: np.ndarray        # (..., 8) [m^2] dist^2 sin(phi)
    dist_sq: np.ndarray        # (..., 8) [m^2]
    free: np.ndarray           # (..., 8) [m] straight segment leave point -> anchor


def _tangency(constants: _CableConstants, moment_arms, position) -> _Tangency:
    """Solve the pulley tangency at one pose or at N poses at once.

    `moment_arms` = R b_i (..., 3, 8) [m], `position` (..., 3, 1) [m] in `world`. Only
    element-wise operations and dot products over the 3 components, so one pose and a batch
    of poses give bit-identical results.
    """
    radius, axis = constants.radius, constants.axis
    anchors_world = moment_arms + position
    d = anchors_world - constants.exit_points     # exit point -> anchor
    along = np.vecdot(d, axis, axis=-2)           # component along the axis (towards winch)
    away = along[..., None, :] * axis - d         # -(the part of d perpendicular to the axis)
    perp_norm = np.sqrt(np.vecdot(away, away, axis=-2))
    # Pulley-plane coordinates of the anchor relative to the pulley centre:
    # h along e, w = -along along -axis (away from the winch side).
    h = perp_norm - radius
    dist_sq = h * h + along * along
    free = np.sqrt(dist_sq - constants.radius_sq)  # straight segment leave point -> anchor
    # Leave point at angle phi on the pulley (from e towards -axis): phi = psi + alpha with
    # psi the anchor's direction from the centre and cos(alpha) = r / dist (tangency):
    # cos(phi) = (h r - w free) / dist^2, sin(phi) = (w r + h free) / dist^2.
    cos_num = h * radius + along * free
    sin_num = h * free - along * radius
    return _Tangency(anchors_world, away, np.maximum(perp_norm, constants.tiny), cos_num,
                     sin_num, dist_sq, free)


def _unit_vectors(constants: _CableConstants, tangency: _Tangency, out: np.ndarray):
    """Write the unit vectors u_i = -sin(phi) e - cos(phi) a (anchor -> leave point) into `out`.

    Computed as `(sin_num / (dist_sq |away|)) away + (cos_num / dist_sq) (-a)`.
    """
    away_weight = tangency.sin_num / (tangency.dist_sq * tangency.perp_floor)
    np.multiply(away_weight[..., None, :], tangency.away, out=out)
    out += (tangency.cos_num / tangency.dist_sq)[..., None, :] * constants.negative_axis
    return out


def _pose_solution(robot, position, rotation):
    """Constants of `robot`, moment arms R b_i (3, 8) [m] and the tangency at one pose."""
    constants = _constants(robot)
    moment_arms = np.dot(rotation, constants.anchors)    # R b_i
    return constants, _tangency(constants, moment_arms, position[:, None]), moment_arms


def _wrap_angles(constants: _CableConstants, tangency: _Tangency) -> np.ndarray:
    """Wrap angles (8,) [rad] of the cables on their pulleys: pi - phi."""
    return constants.half_turn - np.arctan2(tangency.sin_num, tangency.cos_num)


def _moment_rows(moment_arms, unit, out) -> None:
    """Write the moment rows (R b_i) x u_i into `out` (3, 8).

    The 8 cross products as one product with the Levi-Civita tensor of the outer products
    (R b_i) u_i^T.
    """
    np.dot(_LEVI_CIVITA, (moment_arms[:, None, :] * unit).reshape(9, 8), out=out)


def cable_lengths_and_wrench(robot, position, rotation):
    """Return path lengths l (8,) [m] and wrench matrix W (6, 8) at a pose.

    The pose is `position` (3,) [m], `rotation` (3, 3); unit vectors U = W[:3]. The numbers of
    :func:`cable_geometry`, without the anchors and leave points (the 1 kHz controller's part).
    """
    constants, tangency, moment_arms = _pose_solution(robot, position, rotation)
    lengths = constants.radius * _wrap_angles(constants, tangency) + tangency.free
    wrench = np.empty((6, 8))
    _moment_rows(moment_arms, _unit_vectors(constants, tangency, wrench[:3]), wrench[3:])
    return lengths, wrench


def cable_geometry(robot, position, rotation) -> CableGeometry:
    """Swivel-pulley IGM at pose (`position` (3,) [m], `rotation` (3, 3)), all 8 cables at once.

    `robot` is a `cdpr_control.robot.RobotParams`. A pulley radius of 0 gives point anchors:
    `l = |A - B|`, `u = (A - B) / l`. The fields are solved on first use (CableGeometry).
    """
    return CableGeometry(*_pose_solution(robot, position, rotation))


def cable_unit_vectors_batch(robot, positions, rotations) -> np.ndarray:
    """Desired cable unit vectors at N poses: (N, 3, 8), world frame, C-contiguous.

    `positions` (N, 3) [m], `rotations` (N, 3, 3). Same maths as :func:`cable_geometry` (the
    shared :func:`_tangency`, the stacked form of the same matrix product R b_i), so `out[k]`
    equals `cable_geometry(robot, p_k, R_k).unit` (bit for bit with NumPy's matmul).
    """
    positions = np.asarray(positions, dtype=float)
    rotations = np.asarray(rotations, dtype=float)
    n = len(positions)
    if positions.shape != (n, 3) or rotations.shape != (n, 3, 3):
        raise ValueError(f'positions/rotations: expected shapes (N, 3) and (N, 3, 3), got '
                         f'{positions.shape} and {rotations.shape}')
    constants = _constants(robot)
    out = np.empty((n, 3, 8))
    for start in range(0, n, _BATCH_CHUNK):      # chunks that stay in the CPU cache
        chunk = slice(start, start + _BATCH_CHUNK)
        tangency = _tangency(constants, np.matmul(rotations[chunk], constants.anchors),
                             positions[chunk, :, None])
        _unit_vectors(constants, tangency, out[chunk])
    return out
