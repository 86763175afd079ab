"""Event schema, the JSON-lines writer / reader and atomic writes."""

import json
import multiprocessing
import os

from cdpr_msgs_py import events as ev
from cdpr_msgs_py.events import EventError
from hypothesis import given
from hypothesis import strategies as st
import numpy as np
import pytest

VALID = {
    'collision_detected': {'cable_max_dtau': 8, 'dtau_max': 5.3},
    'cable_identified': {'cable': 8, 'g': [0.0] * 8, 'dtau': [1.0] * 8, 'cable_max_dtau': 8},
    'cable_renamed': {'cable': 8, 'renamed_from': 4},
    'classified': {'cable': 8, 'severity': 'minor', 'f_eq': 6.1},
    'management_started': {'cable': 8, 'strategy': 1},
    'management_transferred': {'cable': 8, 'from_cable': 4},
    'release_limited': {'cable': 3, 'tau_floor': 4.3},
    'escalated': {'cable': 3, 'from_strategy': 1, 'to_strategy': 2},
    'payout_stopped': {'cable': 3, 'payout_m': 0.004, 'excess_n': 21.5},
    'collision_ended': {'cable': 8},
    'recovered': {'cable': 8},
    'sensor_fault': {'cable': 2, 'kind': 'stuck'},
    'sensor_recovered': {'cable': 2, 'kind': 'stuck', 'duration': 1.5},
}


def test_every_kind_has_a_valid_example():
    assert set(VALID) == set(ev.EVENT_KINDS)
    for kind, fields in VALID.items():
        event = ev.make_event(kind, 5.214, **fields)
        assert list(event)[:2] == ['t', 'event'] and event['event'] == kind


def test_numpy_values_are_converted_and_extras_kept():
    event = ev.make_event('cable_identified', np.float64(1.5), cable=np.int64(4),
                          g=np.arange(8.0), dtau=np.ones(8), cable_max_dtau=4,
                          note='extra', candidates=(4, 5))
    assert event['cable'] == 4 and type(event['cable']) is int
    assert event['g'] == list(range(8)) and event['candidates'] == [4, 5]
    json.dumps(event, allow_nan=False)


@pytest.mark.parametrize('kind, fields, match', [
    ('collision_started', {}, "event: unknown kind 'collision_started'"),
    ('collision_detected', {'dtau_max': 5.3}, 'cable_max_dtau: required by collision_detected'),
    ('collision_detected', {'cable_max_dtau': 9, 'dtau_max': 1.0},
     'cable_max_dtau: expected a cable'),
    ('collision_detected', {'cable_max_dtau': True, 'dtau_max': 1.0}, 'cable_max_dtau: expected'),
    ('collision_detected', {'cable_max_dtau': 1, 'dtau_max': float('nan')},
     'dtau_max: expected a finite'),
    ('cable_identified', {'cable': 1, 'g': [0.0] * 7, 'dtau': [0.0] * 8, 'cable_max_dtau': 1},
     'g: expected a list of 8 numbers, got 7 values'),
    ('cable_identified',
     {'cable': 1, 'g': [0.0] * 8, 'dtau': [0.0] * 7 + ['x'], 'cable_max_dtau': 1},
     r'dtau\[7\]: expected a number'),
    ('classified', {'cable': 1, 'severity': 'bad', 'f_eq': 1.0}, "severity: expected 'minor'"),
    ('classified', {'cable': 1, 'severity': 'minor', 'f_eq': -1.0}, 'f_eq: expected >= 0'),
    ('management_started', {'cable': 1, 'strategy': 3}, 'strategy: expected strategy 1 or 2'),
    ('escalated', {'cable': 1, 'from_strategy': 1, 'to_strategy': 1.0}, 'to_strategy: expected'),
    ('sensor_fault', {'cable': 1, 'kind': ''}, 'kind: expected a non-empty string'),
    ('sensor_recovered', {'cable': 1, 'kind': 'nan', 'duration': -1.0}, 'duration: expected >= 0'),
    ('recovered', {'cable': 1, 'extra': float('inf')}, 'not serialisable as strict JSON'),
    ('recovered', {'cable': 1, 'extra': object()}, 'not serialisable'),
])
def test_bad_events_are_refused(kind, fields, match):
    with pytest.raises(EventError, match=match):
        ev.make_event(kind, 1.0, **fields)


def test_bad_time():
    with pytest.raises(EventError, match='^t: expected >= 0'):
        ev.make_event('recovered', -1.0, cable=1)
    with pytest.raises(EventError, match='^t: expected a number'):
        ev.make_event('recovered', None, cable=1)


@given(st.lists(st.tuples(st.sampled_from(sorted(VALID)), st.floats(0, 1e5)), max_size=20))
def test_writer_reader_round_trip(tmp_path_factory, items):
    path = tmp_path_factory.mktemp('events') / 'events.jsonl'
    with ev.EventWriter(path, truncate=True) as writer:
        written = [writer.emit(kind, t, **VALID[kind]) for kind, t in items]
        assert writer.count == len(items)
    assert ev.read_events(path) == written


def test_writer_appends_by_default(tmp_path):
    path = tmp_path / 'run' / 'events.jsonl'
    with ev.EventWriter(path) as first:
        first.emit('recovered', 1.0, cable=1)
    with ev.EventWriter(path) as second:
        second.write({'t': 2.0, 'event': 'recovered', 'cable': np.int64(2)})
    assert [e['cable'] for e in ev.read_events(path)] == [1, 2]
    with ev.EventWriter(path, truncate=True):
        pass
    assert ev.read_events(path) == []
    writer = ev.EventWriter(path)
    writer.close()
    writer.close()
    with pytest.raises(ValueError, match='closed'):
        writer.emit('recovered', 1.0, cable=1)


def test_writer_refuses_invalid_event_and_writes_nothing(tmp_path):
    path = tmp_path / 'events.jsonl'
    with ev.EventWriter(path) as writer:
        with pytest.raises(EventError):
            writer.write({'t': 1.0, 'event': 'recovered'})
    assert path.read_text() == ''


def _append_many(path, cable, count):
    with ev.EventWriter(path) as writer:
        for index in range(count):
            writer.emit('sensor_fault', float(index), cable=cable, kind='x' * 2000)


def test_two_processes_share_one_file_without_torn_lines(tmp_path):
    path = tmp_path / 'events.jsonl'
    context = multiprocessing.get_context('fork')
    workers = [context.Process(target=_append_many, args=(path, cable, 200)) for cable in (1, 2)]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join(timeout=30)
        assert worker.exitcode == 0
    events = ev.read_events(path)
    assert sorted(e['cable'] for e in events) == [1] * 200 + [2] * 200


@pytest.mark.parametrize('lines, match', [
    (['{"t": 1.0, "event": "recovered", "cable": 1}', '{"t": 2.0, "event": "recovered"'],
     r'events\.jsonl:2: invalid JSON'),
    (['{"t": 1.0, "event": "recovered", "cable": 1}', '', '{}'], r'events\.jsonl:2: empty line'),
    (['{"t": NaN, "event": "recovered", "cable": 1}'], r'events\.jsonl:1: invalid JSON: NaN'),
    (['[1, 2]'], r'events\.jsonl:1: expected a JSON object'),
    (['{"t": 1.0, "event": "recovered", "cable": 1}'] * 11 + ['{"t": 1.0, "event": "recovered"}'],
     r'events\.jsonl:12: cable: required by recovered'),
])
def test_read_events_reports_bad_lines(tmp_path, lines, match):
    path = tmp_path / 'events.jsonl'
    path.write_text('\n'.join(lines) + '\n')
    with pytest.raises(EventError, match=match):
        ev.read_events(path)


def test_read_missing_file(tmp_path):
    with pytest.raises(EventError, match='no such file'):
        ev.read_events(tmp_path / 'events.jsonl')


def test_atomic_writes(tmp_path):
    target = tmp_path / 'out' / 'summary.json'
    ev.write_json_atomic(target, {'a': np.float64(1.5), 'b': np.arange(3), 'c': (1, 2)})
    assert json.loads(target.read_text()) == {'a': 1.5, 'b': [0, 1, 2], 'c': [1, 2]}
    ev.atomic_write_text(target, 'replaced\n')
    assert target.read_text() == 'replaced\n'
    with pytest.raises(ValueError, match='non-finite'):
        ev.write_json_atomic(target, {'a': float('nan')})
    assert target.read_text() == 'replaced\n'
    assert os.listdir(target.parent) == ['summary.json']
