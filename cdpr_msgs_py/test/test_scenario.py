"""Scenario files: validation names the field; round trips; the shipped scenarios load."""

import copy

from cdpr_msgs_py.paths import share_dir
from cdpr_msgs_py.scenario import Contact, load_scenario, Scenario, scenario_from_mapping
from cdpr_msgs_py.yaml_fields import ConfigError
from hypothesis import given
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

BASE = {
    'duration': 20.0, 'seed': 7, 'trajectory': 'craft_8phase', 'management': 'auto',
    'collisions': [
        {'cable': 8, 'start': 5.0, 'duration': 3.0, 'depth': 0.04, 'position': 0.5,
         'direction': [0, 1, 0], 'rise': 0.2},
        {'cable': 4, 'start': 6.0, 'duration': 3.0, 'force': 20.0, 'position': 0.3,
         'direction': [1, 0, 0], 'rise': 0.0},
    ],
}


def _with(change):
    data = copy.deepcopy(BASE)
    change(data)
    return data


def test_design_example_loads(tmp_path):
    path = tmp_path / 'push.yaml'
    path.write_text(yaml.safe_dump(BASE))
    scenario = load_scenario(path)
    assert scenario.name == 'push' and scenario.realtime is False
    first, second = scenario.collisions
    assert (first.cable, first.depth, first.force, first.end) == (8, 0.04, None, 8.0)
    assert (second.force, second.depth) == (20.0, None)
    assert np.array_equal(first.direction, [0, 1, 0]) and not first.direction.flags.writeable


def test_shipped_scenarios_load():
    files = sorted((share_dir('cdpr_bringup') / 'scenarios').glob('*.yaml'))
    for path in files:
        assert load_scenario(path).duration > 0
    if any(path.stem == 'demo' for path in files):
        assert load_scenario('demo').name == 'demo'


def _set_contact(key, value, index=1):
    return lambda data: data['collisions'][index].__setitem__(key, value)


def _drop_contact(key, index=0):
    return lambda data: data['collisions'][index].pop(key)


@pytest.mark.parametrize('change, match', [
    (_set_contact('cable', 9), r'^collisions\.1\.cable: expected an integer 1\.\.8, got 9$'),
    (_set_contact('cable', 0), r'^collisions\.1\.cable: expected an integer 1\.\.8, got 0$'),
    (_set_contact('cable', 2.0), r'^collisions\.1\.cable: expected an integer 1\.\.8'),
    (_drop_contact('cable'), r'^collisions\.0\.cable: required field is missing'),
    (_set_contact('depth', 0.05), r'^collisions\.1\.force: give depth or force, not both'),
    (_drop_contact('depth'), r'^collisions\.0: expected depth \[m\] or force \[N\]'),
    (_set_contact('force', -1.0), r'^collisions\.1\.force: must be > 0'),
    (_set_contact('position', 1.0), r'^collisions\.1\.position: must be < 1'),
    (_set_contact('position', 0.0), r'^collisions\.1\.position: must be > 0'),
    (_set_contact('direction', [0, 0, 0]), r'^collisions\.1\.direction: must not be zero'),
    (_set_contact('direction', [0, 1]), r'^collisions\.1\.direction: expected 3 numbers, got 2'),
    (_set_contact('rise', -0.1), r'^collisions\.1\.rise: must be >= 0'),
    (_set_contact('rise', 1.6), r'^collisions\.1\.rise: rise \+ release \(3\.2 s\) exceeds'),
    (_set_contact('release', 3.5), r'^collisions\.1\.rise: rise \+ release \(3\.5 s\) exceeds'),
    (_set_contact('release', -1), r'^collisions\.1\.release: must be >= 0'),
    (_set_contact('hand', 'glove'), r'^collisions\.1\.hand: expected one of'),
    (_set_contact('hand', 'depth'), r'^collisions\.1\.depth: required for hand depth'),
    (_set_contact('hand', 'compliant'), r'^collisions\.1\.depth: required for hand compliant'),
    (_set_contact('stiffness', 500.0), r'^collisions\.1\.stiffness: only for hand compliant'),
    (lambda d: d['collisions'][0].update(hand='compliant'),
     r'^collisions\.0\.stiffness: required for hand compliant'),
    (lambda d: d['collisions'][0].update(hand='compliant', stiffness=0),
     r'^collisions\.0\.stiffness: must be > 0'),
    (lambda d: d['collisions'][0].update(hand='compliant', stiffness=500, damping=-1),
     r'^collisions\.0\.damping: must be >= 0'),
    (lambda d: d['collisions'][0].update(hand='force'), r'^collisions\.0\.force: required'),
    (_set_contact('duration', 0), r'^collisions\.1\.duration: must be > 0'),
    (_set_contact('start', -1), r'^collisions\.1\.start: must be >= 0'),
    (_set_contact('start', 20.0), r'^collisions\.1\.start: 20 s is not before the end'),
    (_set_contact('speed', 1), r'^collisions\.1\.speed: unknown key'),
    (_set_contact('cable', 8), r'^collisions\.1\.start: overlaps collisions\.0 on cable 8'),
    (lambda d: d.__setitem__('collisions', {}), r'^collisions: expected a list'),
    (lambda d: d['collisions'].append(3), r'^collisions\.2: expected a mapping'),
    (lambda d: d.__setitem__('management', 'manual'), r'^management: expected one of auto'),
    (lambda d: d.__setitem__('duration', 0), r'^duration: must be > 0'),
    (lambda d: d.pop('duration'), r'^duration: required field is missing'),
    (lambda d: d.__setitem__('seed', -1), r'^seed: must be >= 0'),
    (lambda d: d.__setitem__('seed', 1.5), r'^seed: expected an integer'),
    (lambda d: d.__setitem__('realtime', 'no'), r'^realtime: expected true or false'),
    (lambda d: d.__setitem__('trajectory', ''), r'^trajectory: expected a non-empty string'),
    (lambda d: d.__setitem__('colisions', []), r'^colisions: unknown key \(did you mean'),
])
def test_bad_scenarios_name_the_field(change, match):
    with pytest.raises(ConfigError, match=match):
        scenario_from_mapping(_with(change))


def test_hand_models_and_release_resolve_their_defaults():
    def change(data):
        data['collisions'][0].update(hand='compliant', stiffness=800.0, release=0.1)
    first, second = scenario_from_mapping(_with(change)).collisions
    assert (first.hand, first.stiffness, first.damping, first.body_stiffness) == (
        'compliant', 800.0, 20.0, 75_000.0)
    assert (first.rise, first.release) == (0.2, 0.1)
    assert (second.hand, second.release, second.stiffness) == ('force', 0.0, None)


def test_contacts_on_different_cables_may_overlap():
    def change(data):
        data['collisions'][1].update(start=5.5)
    first, second = scenario_from_mapping(_with(change)).collisions
    assert second.start < first.end


def test_touching_contacts_on_one_cable_are_fine_and_yaml_off_is_off():
    def change(data):
        data['collisions'][1].update(cable=8, start=8.0)
        data['management'] = False
    scenario = scenario_from_mapping(_with(change))
    assert scenario.management == 'off'


def test_relative_trajectory_path_is_taken_from_the_scenario_folder(tmp_path):
    path = tmp_path / 'sub' / 's.yaml'
    path.parent.mkdir()
    path.write_text(yaml.safe_dump(_with(lambda d: d.update(trajectory='traj/t.yaml'))))
    assert load_scenario(path).trajectory == str(tmp_path / 'sub' / 'traj' / 't.yaml')


def test_load_errors_name_the_file(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('duration: [1\n')
    with pytest.raises(ConfigError, match=r'bad\.yaml:\d+:\d+: YAML syntax error'):
        load_scenario(path)
    with pytest.raises(FileNotFoundError):
        load_scenario(tmp_path / 'missing.yaml')


def test_contact_built_in_code_is_validated():
    with pytest.raises(ConfigError, match=r'^contact\.cable: expected an integer 1\.\.8'):
        Contact(9, 0.0, 1.0, 0.01, None, 0.5, np.array([0, 1, 0]), 0.1)
    with pytest.raises(ConfigError, match=r'^collisions\.0\.start: 5 s is not before'):
        Scenario(5.0, 1, 'craft_8phase', (Contact(1, 5.0, 1.0, None, 5.0, 0.5, [1, 0, 0], 0),))


contacts = st.builds(
    dict, cable=st.integers(1, 8), start=st.floats(0, 9), duration=st.floats(0.5, 5),
    depth=st.floats(0.001, 0.3), position=st.floats(0.01, 0.99),
    direction=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 0.01),
    rise=st.floats(0, 0.25))


@given(st.lists(contacts, max_size=4), st.sampled_from(['auto', 'off', 'strategy1']),
       st.integers(0, 2 ** 32))
def test_scenario_round_trip(items, management, seed):
    placed, end_by_cable = [], {}
    for item in items:
        if item['start'] < end_by_cable.get(item['cable'], -1.0):
            continue
        placed.append(item)
        end_by_cable[item['cable']] = item['start'] + item['duration']
    data = {'duration': 10.0, 'seed': seed, 'trajectory': 'craft_8phase',
            'collisions': placed, 'management': management, 'name': 'x'}
    scenario = scenario_from_mapping(data)
    assert scenario_from_mapping(yaml.safe_load(yaml.safe_dump(scenario.to_mapping()))) == \
        scenario


FAULTS = [{'cable': 3, 'kind': 'dropout', 'start': 2.0, 'duration': 1.0},
          {'cable': 5, 'kind': 'spike', 'start': 2.0, 'duration': 1.0, 'magnitude': 30.0}]


def _set_fault(key, value, index=1):
    def change(data):
        data['sensor_faults'] = copy.deepcopy(FAULTS)
        data['sensor_faults'][index][key] = value
    return change


def test_sensor_faults_load_and_round_trip():
    scenario = scenario_from_mapping({**BASE, 'sensor_faults': copy.deepcopy(FAULTS)})
    dropout, spike = scenario.sensor_faults
    assert (dropout.cable, dropout.kind, dropout.magnitude, dropout.interval) == \
        (3, 'dropout', None, None)
    assert (spike.magnitude, spike.interval, spike.end) == (30.0, 0.05, 3.0)
    assert scenario_from_mapping(scenario.to_mapping()) == scenario
    assert 'sensor_faults' not in scenario_from_mapping(BASE).to_mapping()


@pytest.mark.parametrize('change, match', [
    (_set_fault('kind', 'drift'), r'^sensor_faults\.1\.kind: expected one of dropout, stuck'),
    (_set_fault('cable', 9), r'^sensor_faults\.1\.cable: expected an integer 1\.\.8, got 9$'),
    (_set_fault('start', 20.0), r'^sensor_faults\.1\.start: 20 s is not before the end'),
    (_set_fault('duration', 0.0), r'^sensor_faults\.1\.duration: must be > 0'),
    (_set_fault('magnitude', -2.0), r'^sensor_faults\.1\.magnitude: must be > 0'),
    (_set_fault('interval', 0.0), r'^sensor_faults\.1\.interval: must be > 0'),
    (_set_fault('magnitude', 2.0, 0), r'^sensor_faults\.0\.magnitude: only for kind spike'),
    (_set_fault('cable', 3), r'^sensor_faults\.1\.start: overlaps sensor_faults\.0 on cable 3'),
    (_set_fault('size', 1), r'^sensor_faults\.1\.size: unknown key'),
    (lambda d: d.__setitem__('sensor_faults', [{'cable': 1, 'kind': 'spike', 'start': 1.0,
                                                'duration': 1.0}]),
     r'^sensor_faults\.0\.magnitude: required for kind spike'),
])
def test_bad_sensor_faults_name_the_field(change, match):
    with pytest.raises(ConfigError, match=match):
        scenario_from_mapping(_with(change))
