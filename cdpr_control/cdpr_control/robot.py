"""Robot parameters of the 8-cable CDPR: a frozen dataclass of arrays and its YAML loader.

Units SI; arrays are 0-based over cables 1..8. Exit points in `world`, anchors and centre of
mass in `platform`. The simulator builds its perturbed "true" robot with `RobotParams.replace`.
"""

import dataclasses

from cdpr_msgs_py.yaml_fields import (
    ConfigError, get_mapping, get_matrix, get_number, get_vector, load_yaml_mapping,
    reject_unknown_keys
)
import numpy as np

NUM_CABLES = 8

_PER_CABLE_VECTORS = ('exit_points', 'anchors', 'pulley_axis')
_PER_CABLE_SCALARS = (
    'pulley_radius', 'tension_min', 'tension_max', 'es', 'drum_radius', 'zero_angle_length',
    'motor_inertia', 'coulomb_friction', 'viscous_friction', 'torque_limit')
_VECTORS3 = ('center_of_mass', 'gravity', 'initial_position', 'initial_rpy')


@dataclasses.dataclass(frozen=True, eq=False)
class RobotParams:
    """Nominal (or perturbed) robot model; every array is read-only after construction."""

    exit_points: np.ndarray        # (8, 3) [m] cable exit points A_i, `world`
    anchors: np.ndarray            # (8, 3) [m] platform anchors b_i, `platform`
    pulley_radius: np.ndarray      # (8,) [m] swivel pulley radius, 0 = point anchor
    pulley_axis: np.ndarray        # (8, 3) unit swivel axis, from A_i towards the winch side
    mass: float                    # [kg] platform mass
    inertia: np.ndarray            # (3, 3) [kg m^2] platform inertia about its CoM, `platform`
    center_of_mass: np.ndarray     # (3,) [m] CoM in `platform`
    gravity: np.ndarray            # (3,) [m/s^2] in `world`
    tension_min: np.ndarray        # (8,) [N]
    tension_max: np.ndarray        # (8,) [N]
    initial_position: np.ndarray   # (3,) [m] in `world`
    initial_rpy: np.ndarray        # (3,) [rad] roll, pitch, yaw
    es: np.ndarray                 # (8,) [N] cable axial stiffness E*S
    drum_radius: np.ndarray        # (8,) [m]
    zero_angle_length: np.ndarray  # (8,) [m] unstretched length drum -> anchor at q = 0
    motor_inertia: np.ndarray      # (8,) [kg m^2] motor + gearbox at the drum
    coulomb_friction: np.ndarray   # (8,) [N m]
    viscous_friction: np.ndarray   # (8,) [N m s/rad]
    torque_limit: np.ndarray       # (8,) [N m] at the drum

    def __post_init__(self):
        """Coerce to read-only float arrays; check shapes and physics (errors name the field)."""
        shapes = {name: (NUM_CABLES, 3) for name in _PER_CABLE_VECTORS}
        shapes.update({name: (NUM_CABLES,) for name in _PER_CABLE_SCALARS})
        shapes.update({name: (3,) for name in _VECTORS3})
        shapes['inertia'] = (3, 3)
        for name, shape in shapes.items():
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ConfigError(name, f'expected shape {shape}, got {value.shape}')
            if not np.all(np.isfinite(value)):
                raise ConfigError(name, 'values must be finite')
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, 'mass', float(self.mass))
        self._check_physics()

    def _check_physics(self):
        if not (np.isfinite(self.mass) and self.mass > 0.0):
            raise ConfigError('mass', f'must be > 0 kg, got {self.mass}')
        if not np.allclose(self.inertia, self.inertia.T, atol=1e-12):
            raise ConfigError('inertia', 'must be symmetric')
        if np.linalg.eigvalsh(self.inertia).min() <= 0.0:
            raise ConfigError('inertia', 'must be positive definite')
        axis_norm = np.linalg.norm(self.pulley_axis, axis=1)
        if np.any(np.abs(axis_norm - 1.0) > 1e-6):
            raise ConfigError('pulley_axis', 'every axis must be a unit vector')
        for name in ('pulley_radius', 'tension_min', 'motor_inertia', 'coulomb_friction',
                     'viscous_friction'):
            if np.any(getattr(self, name) < 0.0):
                raise ConfigError(name, 'must be >= 0')
        for name in ('es', 'drum_radius', 'zero_angle_length', 'torque_limit'):
            if np.any(getattr(self, name) <= 0.0):
                raise ConfigError(name, 'must be > 0')
        if np.any(self.tension_min >= self.tension_max):
            raise ConfigError('tension_min', 'must be < tension_max')

    @property
    def num_cables(self) -> int:
        """Return the number of cables (8)."""
        return NUM_CABLES

    def replace(self, **changes) -> 'RobotParams':
        """Copy with some fields changed (validated again), e.g. a perturbed simulator robot."""
        return dataclasses.replace(self, **changes)


# YAML path of the RobotParams fields, so physical checks name the field the user wrote.
_YAML_PATHS = {
    'mass': 'platform.mass_kg', 'inertia': 'platform.inertia_kg_m2',
    'center_of_mass': 'platform.center_of_mass_m', 'gravity': 'gravity_m_s2',
    'tension_min': 'tension_min_n', 'tension_max': 'tension_max_n',
    'initial_position': 'initial_pose.position_m', 'initial_rpy': 'initial_pose.rpy_rad',
    'pulley_radius': 'pulley.radius', 'pulley_axis': 'pulley.axis', 'es': 'cable.es_n',
    'drum_radius': 'winch.drum_radius_m', 'zero_angle_length': 'winch.zero_angle_length_m',
    'motor_inertia': 'winch.inertia_kg_m2', 'coulomb_friction': 'winch.coulomb_friction_nm',
    'viscous_friction': 'winch.viscous_friction_nm_s_per_rad',
    'torque_limit': 'winch.torque_limit_nm',
}
_WINCH_KEYS = {
    'drum_radius': 'drum_radius_m', 'zero_angle_length': 'zero_angle_length_m',
    'motor_inertia': 'inertia_kg_m2', 'coulomb_friction': 'coulomb_friction_nm',
    'viscous_friction': 'viscous_friction_nm_s_per_rad', 'torque_limit': 'torque_limit_nm',
}


def _load_cables(doc):
    cables = get_mapping(doc, 'cables')
    numbers = list(range(1, NUM_CABLES + 1))
    for key in cables:
        if key not in numbers:
            raise ConfigError(f'cables.{key}', f'cables must be numbered 1..{NUM_CABLES}')
    exits = np.empty((NUM_CABLES, 3))
    anchors = np.empty((NUM_CABLES, 3))
    for number in numbers:
        cable = get_mapping(cables, number, 'cables')
        path = f'cables.{number}'
        reject_unknown_keys(cable, ('exit', 'anchor'), path)
        exits[number - 1] = get_vector(cable, 'exit', path, 3)
        anchors[number - 1] = get_vector(cable, 'anchor', path, 3)
    return exits, anchors


def load_robot(path) -> RobotParams:
    """Load and validate a robot YAML (layout: cdpr_bringup/config/craft.yaml).

    Every error is a ConfigError naming the dotted YAML field, e.g.
    `cables.4.exit: expected 3 numbers, got 2` or `platform.mass_kg: must be > 0 kg, got 0.0`.
    """
    doc = load_yaml_mapping(path)
    reject_unknown_keys(doc, ('cables', 'platform', 'gravity_m_s2', 'tension_min_n',
                              'tension_max_n', 'initial_pose', 'pulley', 'cable', 'winch'))
    exits, anchors = _load_cables(doc)
    platform = get_mapping(doc, 'platform')
    reject_unknown_keys(platform, ('mass_kg', 'inertia_kg_m2', 'center_of_mass_m'), 'platform')
    pose = get_mapping(doc, 'initial_pose')
    reject_unknown_keys(pose, ('position_m', 'rpy_rad'), 'initial_pose')
    pulley = get_mapping(doc, 'pulley')
    reject_unknown_keys(pulley, ('radius', 'axis'), 'pulley')
    axis = get_vector(pulley, 'axis', 'pulley', 3)
    norm = float(np.linalg.norm(axis))
    if norm < 1e-9:
        raise ConfigError('pulley.axis', 'must be a non-zero vector')
    cable = get_mapping(doc, 'cable')
    reject_unknown_keys(cable, ('es_n',), 'cable')
    winch = get_mapping(doc, 'winch')
    reject_unknown_keys(winch, _WINCH_KEYS.values(), 'winch')
    fields = {name: np.full(NUM_CABLES, get_number(winch, key, 'winch'))
              for name, key in _WINCH_KEYS.items()}
    try:
        return RobotParams(
            exit_points=exits, anchors=anchors,
            pulley_radius=np.full(NUM_CABLES, get_number(pulley, 'radius', 'pulley')),
            pulley_axis=np.tile(axis / norm, (NUM_CABLES, 1)),
            mass=get_number(platform, 'mass_kg', 'platform'),
            inertia=get_matrix(platform, 'inertia_kg_m2', 'platform', (3, 3)),
            center_of_mass=get_vector(platform, 'center_of_mass_m', 'platform', 3),
            gravity=get_vector(doc, 'gravity_m_s2', '', 3),
            tension_min=np.full(NUM_CABLES, get_number(doc, 'tension_min_n')),
            tension_max=np.full(NUM_CABLES, get_number(doc, 'tension_max_n')),
            initial_position=get_vector(pose, 'position_m', 'initial_pose', 3),
            initial_rpy=get_vector(pose, 'rpy_rad', 'initial_pose', 3),
            es=np.full(NUM_CABLES, get_number(cable, 'es_n', 'cable')),
            **fields)
    except ConfigError as error:
        raise ConfigError(_YAML_PATHS.get(error.field, error.field), error.problem) from None
