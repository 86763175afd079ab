"""Mock-hardware configuration of the simulated cell: loader of config/mock_hardware.yaml.

Every number of the simulated hardware that the controller does not know lives here: the
model errors that turn the nominal robot into the "true" one, the unmodelled payload, the drive,
the sensors and the hand. Units SI; errors are `ConfigError`s naming the dotted field.
"""

import dataclasses
from pathlib import Path

from cdpr_msgs_py.paths import config_file
from cdpr_msgs_py.yaml_fields import (
    get_int, get_mapping, get_number, get_vector, load_yaml_mapping, reject_unknown_keys
)
import numpy as np


@dataclasses.dataclass(frozen=True)
class HardwareConfig:
    """Simulated hardware parameters (see mock_hardware.yaml for the reasons of each value)."""

    substeps: int = 2
    cable_damping_s: float = 2.0e-3
    model_error_seed: int = 2024
    exit_point_std_m: float = 5.0e-5
    anchor_std_m: float = 5.0e-5
    pulley_radius_std_m: float = 2.0e-5
    es_relative_std: float = 0.01
    motor_inertia_relative: float = 1.05
    coulomb_friction_nm: float = 0.2
    viscous_relative: float = 1.0
    payload_feed_point_m: tuple = (1.8, 2.2, 2.8)
    payload_attach_point_m: tuple = (0.0, 0.0, 0.10)
    payload_linear_density_kg_per_m: float = 0.03
    payload_carried_fraction: float = 0.5
    backdrive_damping_nm_s_per_rad: float = 17.5
    overhaul_threshold_nm: float = 0.5
    release_torque_nm: float = 0.25
    engagement_ramp_nm: float = 0.1
    encoder_counts_per_rev: int = 131072
    velocity_filter_hz: float = 250.0
    dynamometer_noise_std_n: float = 0.6
    dynamometer_bias_std_n: float = 0.0
    force_mode_iterations: int = 6
    max_depth_fraction: float = 0.45

    def replace(self, **changes) -> 'HardwareConfig':
        """Copy with some fields changed (tests, tuning)."""
        return dataclasses.replace(self, **changes)

    def ideal(self) -> 'HardwareConfig':
        """Return the same hardware without model errors, payload or noise.

        With it, the true robot is the nominal one.
        """
        return self.replace(exit_point_std_m=0.0, anchor_std_m=0.0, pulley_radius_std_m=0.0,
                            es_relative_std=0.0, motor_inertia_relative=1.0,
                            viscous_relative=1.0, payload_linear_density_kg_per_m=0.0,
                            dynamometer_noise_std_n=0.0, dynamometer_bias_std_n=0.0)


_SECTIONS = ('integration', 'model_error', 'payload', 'drive', 'sensors', 'hand')


def load_hardware(path=None) -> HardwareConfig:
    """Load and validate a mock-hardware YAML; every section and key is required.

    Default: the package's config/mock_hardware.yaml.
    """
    if not path:
        path = config_file('cdpr_hw_bridge', 'mock_hardware.yaml')
    doc = load_yaml_mapping(Path(path))
    reject_unknown_keys(doc, _SECTIONS, '')
    integ, err, pay, drive, sens, hand = (get_mapping(doc, name, '') for name in _SECTIONS)
    reject_unknown_keys(integ, ('substeps', 'cable_damping_s'), 'integration')
    reject_unknown_keys(err, (
        'seed', 'exit_point_std_m', 'anchor_std_m', 'pulley_radius_std_m', 'es_relative_std',
        'motor_inertia_relative', 'coulomb_friction_nm', 'viscous_relative'), 'model_error')
    reject_unknown_keys(pay, ('feed_point_m', 'attach_point_m', 'linear_density_kg_per_m',
                              'carried_fraction'), 'payload')
    reject_unknown_keys(drive, ('backdrive_damping_nm_s_per_rad', 'overhaul_threshold_nm',
                                'release_torque_nm',
                                'engagement_ramp_nm'), 'drive')
    reject_unknown_keys(sens, ('encoder_counts_per_rev', 'velocity_filter_hz',
                               'dynamometer_noise_std_n', 'dynamometer_bias_std_n'), 'sensors')
    reject_unknown_keys(hand, ('force_mode_iterations', 'max_depth_fraction'), 'hand')
    return HardwareConfig(
        substeps=get_int(integ, 'substeps', 'integration', min=1, max=100),
        cable_damping_s=get_number(integ, 'cable_damping_s', 'integration', min=0.0, max=0.1),
        model_error_seed=get_int(err, 'seed', 'model_error', min=0),
        exit_point_std_m=get_number(err, 'exit_point_std_m', 'model_error', min=0.0, max=0.01),
        anchor_std_m=get_number(err, 'anchor_std_m', 'model_error', min=0.0, max=0.01),
        pulley_radius_std_m=get_number(err, 'pulley_radius_std_m', 'model_error',
                                       min=0.0, max=0.005),
        es_relative_std=get_number(err, 'es_relative_std', 'model_error', min=0.0, max=0.3),
        motor_inertia_relative=get_number(err, 'motor_inertia_relative', 'model_error',
                                          min_exclusive=0.0),
        coulomb_friction_nm=get_number(err, 'coulomb_friction_nm', 'model_error', min=0.0),
        viscous_relative=get_number(err, 'viscous_relative', 'model_error', min=0.0),
        payload_feed_point_m=tuple(get_vector(pay, 'feed_point_m', 'payload', 3)),
        payload_attach_point_m=tuple(get_vector(pay, 'attach_point_m', 'payload', 3)),
        payload_linear_density_kg_per_m=get_number(pay, 'linear_density_kg_per_m', 'payload',
                                                   min=0.0, max=1.0),
        payload_carried_fraction=get_number(pay, 'carried_fraction', 'payload',
                                            min=0.0, max=1.0),
        backdrive_damping_nm_s_per_rad=get_number(drive, 'backdrive_damping_nm_s_per_rad',
                                                  'drive', min=0.0),
        overhaul_threshold_nm=get_number(drive, 'overhaul_threshold_nm', 'drive', min=0.0),
        release_torque_nm=get_number(drive, 'release_torque_nm', 'drive', min=0.0),
        engagement_ramp_nm=get_number(drive, 'engagement_ramp_nm', 'drive', min_exclusive=0.0),
        encoder_counts_per_rev=get_int(sens, 'encoder_counts_per_rev', 'sensors', min=16),
        velocity_filter_hz=get_number(sens, 'velocity_filter_hz', 'sensors', min=0.0),
        dynamometer_noise_std_n=get_number(sens, 'dynamometer_noise_std_n', 'sensors',
                                           min=0.0, max=50.0),
        dynamometer_bias_std_n=get_number(sens, 'dynamometer_bias_std_n', 'sensors',
                                          min=0.0, max=50.0),
        force_mode_iterations=get_int(hand, 'force_mode_iterations', 'hand', min=1, max=100),
        max_depth_fraction=get_number(hand, 'max_depth_fraction', 'hand',
                                      min_exclusive=0.0, max_exclusive=1.0),
    )


def true_robot(nominal, config: HardwareConfig):
    """Return the simulator's "true" robot.

    That is the nominal one with the configured, seeded model errors.
    """
    rng = np.random.default_rng(config.model_error_seed)
    n = nominal.num_cables
    return nominal.replace(
        exit_points=nominal.exit_points + rng.normal(0.0, config.exit_point_std_m, (n, 3)),
        anchors=nominal.anchors + rng.normal(0.0, config.anchor_std_m, (n, 3)),
        pulley_radius=np.maximum(
            nominal.pulley_radius + rng.normal(0.0, config.pulley_radius_std_m, n)
            * (nominal.pulley_radius > 0.0), 0.0),
        es=nominal.es * (1.0 + rng.normal(0.0, config.es_relative_std, n)),
        motor_inertia=nominal.motor_inertia * config.motor_inertia_relative,
        coulomb_friction=np.full(n, config.coulomb_friction_nm),
        viscous_friction=nominal.viscous_friction * config.viscous_relative,
    )
