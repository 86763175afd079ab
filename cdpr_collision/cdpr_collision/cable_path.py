"""Is a hand still on a cable? The platform pose from the other cables, and what the cable would
carry without a hand (no rclpy).

Each cable's path length follows from its encoder and its tension (the IGEM, elastic model):
l_i = l_u,i (1 + tau_i / ES_i). The taut cables other than the one watched give the platform's
actual pose (`estimate_pose`: Gauss-Newton on the swivel-pulley IGM, the Jacobian of the path
lengths being -W^T); at that pose the watched cable, straight, would carry
ES (l_c - l_u,c) / l_u,c, or nothing when its unstretched length exceeds the straight path.
What its measured tension has above that is what a hand pushing it aside adds
(`hand_residual`): about its whole tension while a hand holds a paid-out cable, about 0 once
the hand has gone, whatever the pay-out did to the cable or to its diagonal partner.
"""

import math

import numpy as np

from cdpr_control.kinematics import cable_geometry

MIN_TAUT_CABLES = 6      # a 6-DoF pose needs six straight cables


def _rotation(vector) -> np.ndarray:
    """Rotation matrix of the rotation vector `vector` [rad] (Rodrigues)."""
    x, y, z = vector
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-15:
        return np.eye(3)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]) / angle
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def estimate_pose(robot, l_u: np.ndarray, tension: np.ndarray, position: np.ndarray,
                  rotation: np.ndarray, use: np.ndarray, iterations: int = 2):
    """Platform pose (p (3,) [m], R (3, 3), world) whose IGM path lengths best match the
    cables `use` (8,) bool (at least six, taut): l_u (8,) [m] unstretched lengths from the
    encoders, tension (8,) [N]; Gauss-Newton from (`position`, `rotation`)."""
    measured = l_u * (1.0 + tension / robot.es)
    for _ in range(iterations):
        geometry = cable_geometry(robot, position, rotation)
        error = geometry.lengths[use] - measured[use]
        step = np.linalg.lstsq(-geometry.wrench[:, use].T, -error, rcond=None)[0]
        position = position + step[:3]
        rotation = _rotation(step[3:]) @ rotation
    return position, rotation


def hand_residual(robot, cable: int, l_u: float, tension: float, position, rotation) -> float:
    """Tension [N] of `cable` (0-based) above what it would carry straight at the pose
    (`estimate_pose`) with its unstretched length `l_u` [m]."""
    straight = cable_geometry(robot, position, rotation).lengths[cable]
    free = robot.es[cable] * (straight - l_u) / l_u
    return tension - max(free, 0.0)
