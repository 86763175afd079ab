"""Open-loop tests of the mock-hardware physics (CraftSimulator, drive, sensors)."""

from pathlib import Path

from cdpr_control.kinematics import cable_geometry
from cdpr_control.robot import load_robot
from cdpr_hw_bridge.mock_hardware import HardwareConfig, load_hardware
from cdpr_hw_bridge.physics import CraftSimulator
from cdpr_hw_bridge.winch import WinchBank
from cdpr_msgs_py.paths import config_file
from cdpr_msgs_py.yaml_fields import ConfigError
import numpy as np
import pytest

ROBOT_FILE = Path(__file__).resolve().parents[2] / 'cdpr_bringup' / 'config' / 'craft.yaml'


class _Scenario:
    """The two fields the simulator reads from a Scenario."""

    def __init__(self, collisions=(), seed=3):
        self.collisions = tuple(collisions)
        self.seed = seed


class _Contact:
    def __init__(self, cable=8, start=0.0, duration=10.0, depth=None, force=None,
                 position=0.5, direction=(1.0, 1.0, 0.0), rise=0.0, hand=None, stiffness=None,
                 damping=20.0, body_stiffness=75e3, release=None):
        self.cable, self.start, self.duration = cable, start, duration
        self.depth, self.force, self.position = depth, force, position
        self.direction, self.rise, self.release = direction, rise, release
        self.hand, self.stiffness = hand, stiffness
        self.damping, self.body_stiffness = damping, body_stiffness


@pytest.fixture(scope='module')
def robot():
    return load_robot(ROBOT_FILE)


@pytest.fixture(scope='module')
def hardware():
    return load_hardware()


def _holding_torque(sim):
    return sim.robot.drum_radius * sim.tension


def test_reset_is_static_equilibrium_of_the_true_robot(robot, hardware):
    sim = CraftSimulator(robot, hardware, _Scenario())
    first = sim.reset()
    geometry = cable_geometry(sim.robot, first.p, first.R)
    np.testing.assert_allclose(geometry.wrench @ first.tension_true, -sim._static_load(),
                               atol=1e-9)
    assert np.all(first.tension_true >= robot.tension_min - 1e-9)
    hold = _holding_torque(sim)
    for _ in range(500):
        last = sim.step(hold)
    assert np.linalg.norm(last.p - first.p) < 1e-6
    assert np.linalg.norm(last.twist) < 1e-5
    np.testing.assert_allclose(last.tension_true, first.tension_true, atol=0.05)


def test_true_robot_differs_from_nominal_only_by_small_errors(robot, hardware):
    sim = CraftSimulator(robot, hardware, _Scenario())
    offsets = np.abs(sim.robot.exit_points - robot.exit_points)
    assert 0.0 < offsets.max() < 5e-4
    assert np.all(np.abs(sim.robot.es / robot.es - 1.0) < 0.05)
    ideal = CraftSimulator(robot, hardware.ideal(), _Scenario())
    np.testing.assert_array_equal(ideal.robot.exit_points, robot.exit_points)


@pytest.mark.parametrize('substeps', [1, 2, 8])
def test_free_response_decays_and_is_stable(robot, hardware, substeps):
    sim = CraftSimulator(robot, hardware.replace(substeps=substeps), _Scenario())
    start = sim.reset()
    hold = _holding_torque(sim)
    sim.v[:] = [0.02, -0.01, 0.01, 0.1, -0.1, 0.05]
    peak = np.linalg.norm(sim.step(hold).twist)
    for _ in range(3000):
        last = sim.step(hold)
        assert np.all(np.isfinite(last.twist))
    assert np.linalg.norm(last.twist) < 0.01 * peak
    assert np.linalg.norm(last.p - start.p) < 1e-3


def test_substep_count_converges(robot, hardware):
    finals = []
    for substeps in (2, 16):
        sim = CraftSimulator(robot, hardware.replace(substeps=substeps), _Scenario())
        sim.reset()
        hold = _holding_torque(sim)
        sim.v[:] = [0.02, 0.0, 0.0, 0.0, 0.05, 0.0]
        for _ in range(200):
            last = sim.step(hold)
        finals.append(last.tension_true)
    np.testing.assert_allclose(finals[0], finals[1], atol=0.3)


def _position_held(sim, steps, stiffness=90.0, damping=2.0):
    """Run `steps` ticks with a stiff joint PD [N m/rad, N m s/rad] holding the start angles."""
    first = sim.reset()
    feedforward = _holding_torque(sim)
    last = first
    for _ in range(steps):
        last = sim.step(feedforward + stiffness * (first.q - last.q) - damping * last.q_dot)
    return last


def _pushed(robot, hardware, depth):
    contact = _Contact(cable=8, depth=depth)
    sim = CraftSimulator(robot, hardware.ideal(), _Scenario([contact]))
    return sim, _position_held(sim, 300)


def test_tension_rises_with_depth_and_direction_at_platform_changes(robot, hardware):
    tensions = []
    for depth in (0.02, 0.05, 0.08):
        sim, last = _pushed(robot, hardware, depth)
        tensions.append(last.tension_true[7])
        assert last.contact_cable == 8
        geometry = cable_geometry(sim.robot, last.p, last.R)
        straight = geometry.unit[:, 7]
        real = last.contact_point - geometry.anchors_world[7]
        real /= np.linalg.norm(real)
        assert np.degrees(np.arccos(straight @ real)) > 0.5
        force = last.contact_force
        # The hand pushes the cable along the push direction (aside, perpendicular-ish).
        assert force @ np.array([1.0, 1.0, 0.0]) > 0.0
        two_sides = np.linalg.norm(force) / last.tension_true[7]
        assert 0.0 < two_sides < 2.0
    assert tensions[0] < tensions[1] < tensions[2]


def test_force_mode_reaches_the_requested_hand_force(robot, hardware):
    contact = _Contact(cable=4, force=20.0, direction=(1.0, 1.0, 0.0))
    sim = CraftSimulator(robot, hardware.ideal(), _Scenario([contact]))
    last = _position_held(sim, 300)
    assert last.contact_cable == 4
    assert abs(np.linalg.norm(last.contact_force) - 20.0) < 1.5


def test_overlapping_contacts_push_both_cables_each_on_its_own_ramp(robot, hardware):
    first = _Contact(cable=8, start=0.0, duration=0.3, depth=0.06, rise=0.05)
    second = _Contact(cable=3, start=0.15, duration=0.4, depth=0.06, rise=0.1,
                      direction=(-1.0, 0.0, 0.0))
    sim = CraftSimulator(robot, hardware.ideal(), _Scenario([first, second]))
    sim.reset()
    hold, forces, tensions = _holding_torque(sim), [], []
    for _ in range(600):
        last = sim.step(hold)
        forces.append(last.hand_force.copy())
        tensions.append(last.tension_true[2])
    forces, tensions = np.array(forces), np.array(tensions)
    assert forces[200, 7] > 0.5 and forces[200, 2] > 0.5      # both pushed at 0.2 s
    assert forces[400, 7] == 0.0 and forces[400, 2] > 0.5     # the first let go
    # cable 3's push follows its own ramp: no step when the first contact ends at 0.3 s
    assert np.abs(np.diff(tensions[280:320])).max() < 2.0
    assert forces[590].max() == 0.0


def _compliant_hold(robot, hardware, stiffness, payout_rad=0.0):
    """Return hand force [N] and cable push-aside of a compliant hand on cable 8.

    The hand's posture is 0.1 m; both are taken after 0.6 s with the drums held; `payout_rad`
    unwinds drum 8 by that much half-way.
    """
    contact = _Contact(cable=8, depth=0.1, rise=0.1, hand='compliant', stiffness=stiffness)
    sim = CraftSimulator(robot, hardware.ideal(), _Scenario([contact]))
    first = sim.reset()
    target = first.q.copy()
    feedforward, last = _holding_torque(sim), first
    for k in range(600):
        if k == 300:
            target[7] -= payout_rad
        last = sim.step(feedforward + 90.0 * (target - last.q) - 2.0 * last.q_dot)
    return last.hand_force[7], sim._depths[0]


def test_compliant_hand_gives_way_and_follows_a_paid_out_cable(robot, hardware):
    stiff_force, stiff_depth = _compliant_hold(robot, hardware, 2000.0)
    soft_force, soft_depth = _compliant_hold(robot, hardware, 200.0)
    # the posture reaches 0.1 m; the cable is pushed aside less, the less so the softer the arm
    assert soft_depth < stiff_depth < 0.1
    # the arm's force is its posture spring's: k_p (posture - hand), the body barely compresses
    assert soft_force == pytest.approx(200.0 * (0.1 - soft_depth), rel=0.05)
    assert stiff_force == pytest.approx(2000.0 * (0.1 - stiff_depth), rel=0.05)
    # paying out 2 mm of cable: the arm follows it deeper and pushes less
    followed_force, followed_depth = _compliant_hold(robot, hardware, 200.0, 0.04)
    assert followed_depth > soft_depth and followed_force < soft_force


def test_no_contact_outside_its_window(robot, hardware):
    contact = _Contact(cable=2, start=0.1, duration=0.1, depth=0.05, rise=0.02)
    sim = CraftSimulator(robot, hardware, _Scenario([contact]))
    sim.reset()
    hold = _holding_torque(sim)
    cables = [sim.step(hold).contact_cable for _ in range(300)]
    assert cables[50] == 0 and cables[150] == 2 and cables[250] == 0


def test_dynamometer_noise_band(robot, hardware):
    sim = CraftSimulator(robot, hardware, _Scenario())
    sim.reset()
    hold = _holding_torque(sim)
    errors = np.array([(lambda m: m.tension_measured - m.tension_true)(sim.step(hold))
                       for _ in range(2000)])
    assert 0.5 < errors.std() < 0.8
    assert np.percentile(np.abs(errors), 99.7) < 2.6


def test_same_seed_same_arrays_other_seed_differs(robot, hardware):
    contact = _Contact(cable=8, start=0.05, duration=0.2, depth=0.04, rise=0.05)

    def run(seed):
        sim = CraftSimulator(robot, hardware, _Scenario([contact], seed=seed))
        sim.reset()
        hold = _holding_torque(sim) * 1.01
        return np.array([sim.step(hold).tension_measured for _ in range(300)])

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_encoder_quantisation_and_measured_lengths(robot, hardware):
    sim = CraftSimulator(robot, hardware, _Scenario())
    first = sim.reset()
    counts = first.q / (2.0 * np.pi / hardware.encoder_counts_per_rev)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    np.testing.assert_allclose(
        first.cable_lengths, robot.zero_angle_length - robot.drum_radius * first.q)


def test_bad_torque_is_refused_naming_the_field(robot, hardware):
    sim = CraftSimulator(robot, hardware, _Scenario())
    with pytest.raises(ValueError, match='torque'):
        sim.step(np.zeros(7))
    with pytest.raises(ValueError, match='torque: non-finite value at cable 3'):
        sim.step(np.array([0, 0, np.nan, 0, 0, 0, 0, 0], dtype=float))


@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')
def test_huge_finite_torque_is_saturated_not_refused(robot, hardware):
    """The one-sum finiteness check overflows to inf here; the element check decides."""
    sim = CraftSimulator(robot, hardware, _Scenario())
    measurement = sim.step(np.full(8, 1e308))
    np.testing.assert_array_equal(measurement.applied_torque, robot.torque_limit)


def test_winch_fast_clips_equal_np_clip(robot, hardware):
    bank = WinchBank(robot, hardware)
    rng = np.random.default_rng(4)
    for _ in range(200):
        torque = rng.normal(0.0, 20.0, 8)
        tension = rng.uniform(0.0, 400.0, 8)
        np.testing.assert_array_equal(
            bank.saturate(torque), np.clip(torque, -bank.torque_limit, bank.torque_limit))
        ramp = bank.engagement_ramp
        overhauled = (bank.drum_radius * tension - torque - bank.overhaul_threshold) / ramp
        released = (bank.release_torque - torque) / ramp
        expected = (np.clip(np.maximum(overhauled, released), 0.0, 1.0)
                    * np.clip(torque / ramp + 1.0, 0.0, 1.0))
        np.testing.assert_array_equal(bank.brake_engagement(torque, tension), expected)


def test_tick_geometry_without_contact_is_the_full_igm(robot, hardware):
    sim = CraftSimulator(robot, hardware, _Scenario())
    sim.reset()
    for _ in range(20):
        sim.step(_holding_torque(sim) + 0.3)
    lengths, wrench, pushes = sim._tick_geometry()
    geometry = cable_geometry(sim.robot, sim.p, sim.R)
    assert pushes == ()
    np.testing.assert_array_equal(lengths, geometry.lengths)
    np.testing.assert_array_equal(wrench, geometry.wrench)


def test_cross_equals_np_cross():
    from cdpr_hw_bridge.physics import _cross
    rng = np.random.default_rng(5)
    for _ in range(100):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_array_equal(_cross(a, b), np.cross(a, b))


def test_torque_is_saturated(robot, hardware):
    sim = CraftSimulator(robot, hardware, _Scenario())
    sim.reset()
    measurement = sim.step(np.full(8, 50.0))
    np.testing.assert_array_equal(measurement.applied_torque, robot.torque_limit)


class _SpringLoad:
    """A drum wound against a cable of fixed path length (stiffness ES / l_u)."""

    def __init__(self, robot, config, tension):
        self.bank = WinchBank(robot, config)
        self.es, self.r, self.l0 = robot.es[0], robot.drum_radius[0], robot.zero_angle_length[0]
        self.path = 3.0 * (1.0 + tension / self.es)
        self.bank.angle[:] = (self.l0 - 3.0) / self.r

    def tension(self):
        unstretched = self.l0 - self.r * self.bank.angle
        return np.maximum(self.es * (self.path - unstretched) / unstretched, 0.0)

    def run(self, torque, seconds, h=5e-4):
        for _ in range(int(seconds / h)):
            self.bank.begin_tick(np.full(8, torque), self.tension(), h)
            self.bank.substep(self.tension())
        return self.tension()


def test_released_drive_bleeds_a_small_excess_to_about_5_n(robot, hardware):
    true = robot.replace(coulomb_friction=np.full(8, hardware.coulomb_friction_nm))
    load = _SpringLoad(true, hardware, tension=20.0)
    after_half_second = load.run(true.drum_radius[0] * 1.0, 0.5)
    assert np.all(after_half_second > 8.0)          # slow, damped backdrive
    final = load.run(true.drum_radius[0] * 1.0, 4.0)
    np.testing.assert_allclose(final, 5.0, atol=0.3)


def test_drive_is_transparent_while_the_motor_carries_the_cable(robot, hardware):
    load = _SpringLoad(robot, hardware, tension=30.0)
    bank, tension = load.bank, np.full(8, 30.0)
    carrying = robot.drum_radius * tension - 0.3
    assert np.all(bank.brake_engagement(carrying, tension) == 0.0)
    assert np.all(bank.brake_engagement(np.full(8, -0.5), tension) == 0.0)   # paying out
    assert np.all(bank.brake_engagement(carrying - 0.6, tension) == 1.0)     # overhauled
    released = robot.drum_radius * 1.0
    assert np.all(bank.brake_engagement(released, np.full(8, 3.0)) == 1.0)


def test_hardware_yaml_errors_name_the_field(tmp_path):
    text = config_file('cdpr_hw_bridge', 'mock_hardware.yaml').read_text()
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text.replace('substeps: 2', 'substeps: 0'))
    with pytest.raises(ConfigError, match='integration.substeps'):
        load_hardware(bad)
    bad.write_text(text.replace('dynamometer_noise_std_n', 'dynamometer_noise'))
    with pytest.raises(ConfigError, match='sensors.dynamometer_noise'):
        load_hardware(bad)
    assert isinstance(load_hardware(), HardwareConfig)
