"""Embedded physics of the mock CRAFT hardware: `CraftSimulator` (pure Python/NumPy, no rclpy).

The "true" robot is the nominal one with the model errors of the mock-hardware config
(`mock_hardware.true_robot`), evaluated with the controller's own model code
(`cdpr_control.kinematics.cable_geometry`), plus an unmodelled payload (a communication cable
hanging from the platform whose carried weight grows with the platform's distance from its feed
point). State: platform pose (p [m], R) and twist v = [p_dot, omega] in `world`, drum angles
q [rad] and rates.

One `step(torque)` advances one tick `dt` (1 ms) in `substeps` semi-implicit (symplectic Euler)
substeps: cable tensions from the current lengths, drum update (`winch.WinchBank`), platform
velocity from Newton-Euler, then positions with the new velocity. The exact swivel-pulley
geometry (and the contact geometry) is evaluated once per tick; inside the tick cable lengths
advance with `l_dot = -W.T v` (second-order error ~ (v dt)^2 / l < 1e-8 m) and W is held.
Cable tension `ES (l - l_u) / l_u + damping`, never negative, 0 when slack.
"""

import math
from typing import NamedTuple

from cdpr_control.kinematics import cable_geometry, cable_lengths_and_wrench, rotation_rpy
from cdpr_hw_bridge.contact import (
    active_contacts, CompliantHand, contact_geometry, depth_for_force, distance, level_and_rate,
    push_normal
)
from cdpr_hw_bridge.mock_hardware import true_robot
from cdpr_hw_bridge.sensors import DynamometerFaults, Dynamometers, Encoders
from cdpr_hw_bridge.winch import WinchBank
import numpy as np
from scipy.optimize import minimize


class SimMeasurement(NamedTuple):
    """What the mock hardware reports at one tick (arrays over cables 1..8, 0-based)."""

    t: float                    # [s] sim time of the tick
    stamp_ns: int               # [ns] tick stamp, k * dt
    q: np.ndarray               # (8,) [rad] encoder-quantised drum angles
    q_dot: np.ndarray           # (8,) [rad/s] filtered encoder rate
    applied_torque: np.ndarray  # (8,) [N m] saturated motor torque applied during the tick
    cable_lengths: np.ndarray   # (8,) [m] unstretched length estimate L0 - r_d q (nominal model)
    tension_measured: np.ndarray  # (8,) [N] dynamometer readings (noisy)
    tension_true: np.ndarray    # (8,) [N] true cable tensions
    p: np.ndarray               # (3,) [m] true platform position, `world`
    R: np.ndarray               # (3, 3) true platform orientation
    twist: np.ndarray           # (6,) true [p_dot, omega], `world`
    contact_cable: int          # 1..8 (the first pushed cable), or 0 when no hand pushes
    contact_force: np.ndarray   # (3,) [N] force of the hands on the cables (sum), `world`
    contact_point: np.ndarray   # (3,) [m] contact point on contact_cable (zeros: no contact)
    hand_force: np.ndarray      # (8,) [N] magnitude of the hand's force on each cable


def _skew(x) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def _cross_xyz(a, b) -> tuple:
    """Cross product of two 3-sequences of Python floats, as a tuple of floats."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def _cross(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (cheaper than np.cross for one pair).

    The components are taken as Python floats: the same IEEE products as NumPy's scalars at a
    fraction of their cost.
    """
    return np.array(_cross_xyz(a.tolist(), b.tolist()))


def _rotation_from_vector(theta) -> np.ndarray:
    """Rotation matrix of the rotation vector `theta` [rad] (Rodrigues)."""
    x, y, z = np.asarray(theta, dtype=float).tolist()
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-15:
        return np.eye(3)
    x, y, z = x / angle, y / angle, z / angle
    s, c = math.sin(angle), math.cos(angle)
    v = 1.0 - c
    return np.array([
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
    ])


def equilibrium_tensions(wrench, load, tension_min, tension_max) -> np.ndarray:
    """Least-norm tensions (8,) [N] with `wrench @ tau = -load` inside [tension_min, tension_max].

    `load` (6,) is the external wrench on the platform (gravity, payload). Solved over the
    2-D kernel: tau = W^+ (-load) + N lambda.
    """
    particular = np.linalg.lstsq(wrench, -load, rcond=None)[0]
    kernel = np.linalg.svd(wrench)[2][6:].T
    lower, upper = tension_min - particular, tension_max - particular
    result = minimize(
        lambda lam: float(np.sum((particular + kernel @ lam) ** 2)),
        np.zeros(kernel.shape[1]),
        jac=lambda lam: 2.0 * kernel.T @ (particular + kernel @ lam),
        constraints=[{'type': 'ineq', 'fun': lambda lam: kernel @ lam - lower,
                      'jac': lambda lam: kernel},
                     {'type': 'ineq', 'fun': lambda lam: upper - kernel @ lam,
                      'jac': lambda lam: -kernel}],
        method='SLSQP', options={'ftol': 1e-14, 'maxiter': 200})
    tension = particular + kernel @ result.x
    if not result.success or np.any(tension < tension_min - 1e-6):
        raise ValueError('start pose: no tension distribution within the bounds holds it')
    return tension


class CraftSimulator:
    """The simulated CRAFT cell: true robot, drums, sensors and scripted human contacts."""

    def __init__(self, nominal_robot, hardware_config, scenario, seed=None, dt=1e-3,
                 start_pose=None):
        """Build the true robot and reset.

        `scenario`: a `cdpr_msgs_py.scenario.Scenario` (its `collisions` and, when it has
        them, `sensor_faults` are injected);
        `seed`: noise seed (default `scenario.seed`); `dt` [s]: tick; `start_pose`: (p (3,),
        R (3, 3)) of the trajectory start, default the robot's initial pose.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt: must be a positive number of seconds, got {dt}')
        self.nominal = nominal_robot
        self.config = hardware_config
        self.robot = true_robot(nominal_robot, hardware_config)
        self.contacts = tuple(scenario.collisions)
        for index, contact in enumerate(self.contacts):
            if not 1 <= contact.cable <= self.robot.num_cables:
                raise ValueError(f'collisions.{index}.cable: expected 1..8, got {contact.cable}')
        self.seed = scenario.seed if seed is None else seed
        self.dt = float(dt)
        self.sensor_faults = tuple(getattr(scenario, 'sensor_faults', ()))
        if start_pose is None:
            start_pose = (nominal_robot.initial_position,
                          rotation_rpy(nominal_robot.initial_rpy))
        self.start_position = np.array(start_pose[0], dtype=float)
        self.start_rotation = np.array(start_pose[1], dtype=float)
        self._es = np.array(self.robot.es)
        self._zero_length = np.array(self.robot.zero_angle_length)
        self._drum = np.array(self.robot.drum_radius)
        self._anchors = np.array(self.robot.anchors)
        self._feed = np.array(hardware_config.payload_feed_point_m)
        self._attach = np.array(hardware_config.payload_attach_point_m)
        self._com_at_origin = not np.any(self.robot.center_of_mass)
        self._inverse_inertia = np.linalg.inv(self.robot.inertia)
        self._weight = self.robot.mass * self.robot.gravity           # (3,) [N], `world`
        # the 3-vectors of the static load as Python floats (its scalar maths)
        self._weight_xyz, self._feed_xyz = self._weight.tolist(), self._feed.tolist()
        self._gravity_xyz = np.asarray(self.robot.gravity, dtype=float).tolist()
        self._payload_per_hanging_m = (hardware_config.payload_linear_density_kg_per_m
                                       * hardware_config.payload_carried_fraction)  # [kg/m]
        # the inverse mass matrix when the CoM is at the origin: the translational block is
        # constant, the rotational one rewritten each tick (a buffer of `_mass_matrix`)
        self._inverse_mass = np.zeros((6, 6))
        self._inverse_mass[:3, :3] = np.eye(3) / self.robot.mass
        # substep h [s], cable damping [s] and 0 as arrays: array-array ufuncs on the tick path
        self._h = self.dt / hardware_config.substeps
        self._h6, self._h8 = np.full(6, self._h), np.full(self.robot.num_cables, self._h)
        self._damping = np.full(self.robot.num_cables, hardware_config.cable_damping_s)
        self._zero8 = np.zeros(self.robot.num_cables)
        self.reset()

    # --- state -----------------------------------------------------------------------------
    def reset(self) -> SimMeasurement:
        """Platform at rest at the start pose, drums at the angles that hold it; tick 0."""
        self.rng = np.random.default_rng(self.seed)
        self.tick = 0
        self.p = self.start_position.copy()
        self.R = self.start_rotation.copy()
        self.v = np.zeros(6)
        geometry = cable_geometry(self.robot, self.p, self.R)
        load = self._static_load()
        tension = equilibrium_tensions(geometry.wrench, load, self.robot.tension_min,
                                       self.robot.tension_max)
        unstretched = geometry.lengths / (1.0 + tension / self._es)
        self.winches = WinchBank(self.robot, self.config)
        self.winches.angle = (self._zero_length - unstretched) / self._drum
        self.encoders = Encoders(self.config.encoder_counts_per_rev,
                                 self.config.velocity_filter_hz, self.dt)
        self.encoders.reset(self.winches.angle)
        self.dynamometers = Dynamometers(self.rng, self.config.dynamometer_noise_std_n,
                                         self.config.dynamometer_bias_std_n)
        self.dynamometer_faults = DynamometerFaults(self.sensor_faults, self.dt,
                                                    self.robot.num_cables)
        self.tension = tension
        self.applied = np.zeros(self.robot.num_cables)
        self._depths = [0.0] * len(self.contacts)     # [m] last push-aside of each contact
        self._hands = [CompliantHand(contact.stiffness, contact.damping,
                                     contact.body_stiffness, self.dt)
                       if getattr(contact, 'hand', None) == 'compliant' else None
                       for contact in self.contacts]
        self._engaged = ()
        self._contact = (0, np.zeros(3), np.zeros(3), np.zeros(self.robot.num_cables))
        return self._measure()

    @property
    def t(self) -> float:
        """Sim time [s] of the current tick."""
        return self.tick * self.dt

    def _static_load(self) -> np.ndarray:
        """External wrench (6,) on the platform about its origin: gravity + payload, `world`.

        The 3-vector maths in Python floats (NumPy's element-wise IEEE results and its in-order
        3-element dot); the rotations stay NumPy matrix products.
        """
        attach = (self.R @ self._attach).tolist()
        offset = [f - (p + a) for f, p, a in zip(self._feed_xyz, self.p.tolist(), attach)]
        hanging = math.sqrt(offset[0] * offset[0] + offset[1] * offset[1]
                            + offset[2] * offset[2])
        carried = self._payload_per_hanging_m * hanging                # [kg]
        payload = [carried * g for g in self._gravity_xyz]
        force = [w + f for w, f in zip(self._weight_xyz, payload)]
        moment = _cross_xyz(attach, payload)
        if not self._com_at_origin:     # (R c) x weight, exactly 0 with the CoM at the origin
            com = (self.R @ self.robot.center_of_mass).tolist()
            moment = [w + m for w, m in zip(_cross_xyz(com, self._weight_xyz), moment)]
        return np.array([*force, *moment])

    # --- one tick ---------------------------------------------------------------------------
    def step(self, torque) -> SimMeasurement:
        """Apply motor `torque` (8,) [N m] (saturated) for one tick; the measurement after it."""
        torque = np.asarray(torque, dtype=float)
        if torque.shape != (self.robot.num_cables,):
            raise ValueError(f'torque: expected 8 values, got shape {torque.shape}')
        if not math.isfinite(torque.sum()):     # one reduction on the 1 kHz path
            finite = np.isfinite(torque)
            if not finite.all():                # (a finite sum can overflow)
                raise ValueError(f'torque: non-finite value at cable '
                                 f'{int(np.argmin(finite)) + 1}')
        self.applied = self.winches.saturate(torque)
        lengths, wrench, pushes = self._tick_geometry()
        self._integrate(lengths, wrench)
        self.tick += 1
        hand_force = np.zeros(self.robot.num_cables)
        if pushes:
            total = np.zeros(3)
            for c, geom, hand, posture in pushes:
                force = -self.tension[c] * geom.unit_sum
                hand_force[c] = math.sqrt(force @ force)
                if hand is not None:
                    hand.settle(*posture, hand_force[c])
                total += force
            self._contact = (pushes[0][0] + 1, total, pushes[0][1].point, hand_force)
        else:
            self._contact = (0, np.zeros(3), np.zeros(3), hand_force)
        return self._measure()

    def _tick_geometry(self):
        """Return exact lengths (8,) and wrench (6, 8) at the tick start with the hands' pushes.

        Also the pushes: (cable 0-based, ContactGeometry, CompliantHand or None, (posture [m],
        posture rate [m/s])).
        """
        active = active_contacts(self.contacts, self.t)
        for index in self._engaged:
            if index not in active:     # a contact over: its state starts afresh
                self._depths[index] = 0.0
                if self._hands[index] is not None:
                    self._hands[index].hand = 0.0
        self._engaged = active
        if not active:                  # no push: the IGM without anchors / leave points
            return (*cable_lengths_and_wrench(self.robot, self.p, self.R), ())
        geometry = cable_geometry(self.robot, self.p, self.R)
        lengths, wrench = geometry.lengths, geometry.wrench     # fresh arrays of this call
        pushes = []
        for index in active:
            contact = self.contacts[index]
            scale, rate = level_and_rate(contact, self.t)
            c = contact.cable - 1
            anchor, leave = geometry.anchors_world[c], geometry.leave_points[c]
            free_length = distance(anchor, leave)
            max_depth = self.config.max_depth_fraction * free_length
            hand = self._hands[index]
            posture = (scale * contact.depth, rate * contact.depth) if hand is not None \
                else None
            if contact.force is None and hand is None:      # a rigid obstacle
                depth = min(scale * contact.depth, max_depth)
            else:
                force, give = (scale * contact.force, 0.0) if hand is None \
                    else hand.load(*posture)
                unstretched = self._zero_length[c] - self._drum[c] * self.winches.angle[c]
                depth = depth_for_force(
                    force, free_length, contact.position, float(lengths[c] - unstretched),
                    float(self._es[c] / unstretched), self._depths[index],
                    self.config.force_mode_iterations, max_depth, give)
            self._depths[index] = depth
            normal = push_normal(anchor, leave, contact.direction)
            geom = contact_geometry(anchor, leave, contact.position, normal, depth)
            lengths[c] += geom.extra_length
            wrench[:3, c] = geom.unit_platform
            wrench[3:, c] = _cross(anchor - self.p, geom.unit_platform)
            pushes.append((c, geom, hand, posture))
        return lengths, wrench, pushes

    def _mass_matrix(self):
        """Inverse 6x6 mass matrix and bias wrench (6,) about the platform origin, `world`."""
        robot, R = self.robot, self.R
        omega = self.v[3:]
        if self._com_at_origin:     # (the inverse is this tick's content of a buffer)
            inverse = self._inverse_mass
            inverse[3:, 3:] = R @ self._inverse_inertia @ R.T
            gyroscopic = _cross_xyz(omega.tolist(), (R @ (robot.inertia @ (R.T @ omega))).tolist())
            return inverse, np.array([0.0, 0.0, 0.0, *gyroscopic])
        bias = np.zeros(6)
        com = R @ robot.center_of_mass
        com_skew = _skew(com)
        inertia = R @ robot.inertia @ R.T - robot.mass * com_skew @ com_skew
        mass = np.zeros((6, 6))
        mass[:3, :3] = robot.mass * np.eye(3)
        mass[:3, 3:] = -robot.mass * com_skew
        mass[3:, :3] = robot.mass * com_skew
        mass[3:, 3:] = inertia
        bias[:3] = robot.mass * _cross(omega, _cross(omega, com))
        bias[3:] = _cross(omega, inertia @ omega)
        return np.linalg.inv(mass), bias

    def _integrate(self, lengths, wrench) -> None:
        """`substeps` symplectic-Euler substeps of platform, cables and drums over one tick."""
        h6, h8, zero = self._h6, self._h8, self._zero8
        inverse_mass, bias = self._mass_matrix()
        accel_per_tension = inverse_mass @ wrench                    # (6, 8)
        free_accel = inverse_mass @ (self._static_load() - bias)     # (6,)
        rate_map = -wrench.T        # l_dot = rate_map @ v; negated once, the same bytes
        es, zero_length, drum, damping = self._es, self._zero_length, self._drum, self._damping
        winches = self.winches
        winches.begin_tick(self.applied, self.tension, self._h)
        v = self.v
        length = lengths
        length_rate = rate_map @ v
        displacement = np.zeros(6)
        for _ in range(self.config.substeps):
            unstretched = zero_length - drum * winches.angle
            stretch = length - unstretched
            tension = es * (stretch + damping * (length_rate + drum * winches.rate)) / unstretched
            tension = np.maximum(tension, zero) * np.heaviside(stretch, zero)   # 0 when slack
            winches.substep(tension)
            v = v + h6 * (accel_per_tension @ tension + free_accel)
            length_rate = rate_map @ v
            length = length + h8 * length_rate
            displacement += h6 * v
        unstretched = zero_length - drum * winches.angle
        self.tension = np.maximum(es * (length - unstretched) / unstretched, zero)
        self.v = v
        self.p = self.p + displacement[:3]
        self.R = _rotation_from_vector(displacement[3:]) @ self.R

    # --- sensors ----------------------------------------------------------------------------
    def _measure(self) -> SimMeasurement:
        """Return the measurement of the current tick.

        State the next tick reads (pose, twist, tensions, encoder state) is copied; the applied
        torque and the contact arrays are fresh arrays of this tick, handed out as they are.
        """
        q, q_dot = self.encoders.read(self.winches.angle) if self.tick else (
            self.encoders.last_angle.copy(), np.zeros(self.robot.num_cables))
        cable, force, point, hand_force = self._contact
        return SimMeasurement(
            t=self.t, stamp_ns=self.tick * round(self.dt * 1e9), q=q, q_dot=q_dot,
            applied_torque=self.applied,
            cable_lengths=self.nominal.zero_angle_length - self.nominal.drum_radius * q,
            tension_measured=self.dynamometer_faults.apply(
                self.tick, self.dynamometers.read(self.tension)),
            tension_true=self.tension.copy(), p=self.p.copy(), R=self.R.copy(),
            twist=self.v.copy(), contact_cable=cable, contact_force=force,
            contact_point=point, hand_force=hand_force)
