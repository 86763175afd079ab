"""Inverse geometric elasto-static model (IGEM) of cables and winches (no rclpy).

Linear elastic cable: the stretched (geometric) path length is `l = l_u (1 + tau / ES)` [m]
with `l_u` the unstretched length between drum and anchor [m], `tau` the tension [N] and
`ES` the axial stiffness [N]. Winch angle `q` [rad] winds cable in:
`l_u = L0 - r_d q` with `L0 = robot.zero_angle_length` [m] and `r_d = robot.drum_radius` [m].
Functions take and return (8,) arrays (or anything broadcasting against them).
"""

import numpy as np


def unstretched_length(length, tension, es):
    """Unstretched length `l / (1 + tau / ES)` [m] of a cable of path length `l` under `tau`."""
    return length / (1.0 + tension / es)


def stretched_length(unstretched, tension, es):
    """Path length `l_u (1 + tau / ES)` [m] of a cable of unstretched length `l_u` under `tau`."""
    return unstretched * (1.0 + tension / es)


def motor_angle(unstretched, robot):
    """Winch angle `(L0 - l_u) / r_d` [rad] that leaves `l_u` [m] of cable out."""
    return (robot.zero_angle_length - unstretched) / robot.drum_radius


def unstretched_from_angle(angle, robot):
    """Unstretched cable length `L0 - r_d q` [m] paid out at winch angle `q` [rad]."""
    return robot.zero_angle_length - robot.drum_radius * angle


def elastic_tension(length, unstretched, es):
    """Tension `ES (l - l_u) / l_u` [N] of a cable stretched to `l` [m], 0 when slack."""
    return np.maximum(es * (length - unstretched) / unstretched, 0.0)
