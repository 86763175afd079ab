"""Tension-sensor faults on the whole cell (real processes over DDS, lockstep).

The scenario `tests/scenarios/sensor_faults.yaml` holds the start pose without contact while the
mock dynamometers of cables 1, 3, 5 and 7 drop out, stick, spike and hand NaN. Each faulted cable
is reported as `sensor_fault` with its kind and re-admitted (`sensor_recovered`); nothing is taken
for a collision, no management starts, and nothing non-finite is published. The NaN readings are
held by the bridge and flagged on `cables/held`, the only way the monitor learns of them (it does
not read /diagnostics).
"""

from pathlib import Path

from cdpr_hw_bridge.bridge_node import FINISHED_QOS
from cdpr_msgs_py import names
from cdpr_msgs_py.events import read_events
from cdpr_msgs_py.scenario import load_scenario
from diagnostic_msgs.msg import DiagnosticStatus
from fault_utils import activate_bridge, cell_specs, CellUnderTest, non_finite_in, stamp_ns
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
CELL = ['hw_bridge', 'controller', 'monitor', 'arbiter']
STREAMS = {names.CABLES_MEASURED: JointState, names.CABLES_HELD: JointState,
           names.COLLISION_RESIDUALS: Float64MultiArray, names.MANAGEMENT_COMMAND: JointState}
FAULTS = {1: 'dropout', 3: 'stuck', 5: 'spike', 7: 'nan'}
DURATION_S = load_scenario(Path(__file__).parent / 'scenarios' / 'sensor_faults.yaml').duration


def test_sensor_faults_are_reported_never_as_collisions(tmp_path):
    specs = cell_specs('sensor_faults', tmp_path)
    cell = CellUnderTest(specs, tmp_path)
    try:
        cell.start()
        watcher = cell.watch(STREAMS)
        finished = watcher.collect('/cdpr/hw_bridge/finished', Bool, FINISHED_QOS)
        watcher.wait_for_nodes([f'/cdpr/{n}' for n in CELL], 60, cell.group.check_alive)
        cell.wait_for_watched_streams(STREAMS)
        activate_bridge(watcher, specs, cell.group.check_alive)
        watcher.wait_until(lambda: any(m.data for m in finished), 90, 'hw_bridge finished',
                           cell.group.check_alive)
        # finished comes with the answer to the last tick, which needed the management
        # command of two ticks before (management_delay_ticks): its events and streams are
        # complete up to there once that command is in here too
        commands = cell.streams[names.MANAGEMENT_COMMAND]
        last_ns = round(DURATION_S * 1e9) - 2_000_000
        watcher.wait_until(lambda: commands and stamp_ns(commands[-1]) >= last_ns, 30,
                           'the management command of the last tick', cell.group.check_alive)
        events_file = tmp_path / 'events.jsonl'

        def recovered():
            events = read_events(events_file) if events_file.is_file() else []
            return len([e for e in events if e['event'] == 'sensor_recovered']) == len(FAULTS)
        watcher.wait_until(recovered, 10, 'every faulted cable re-admitted',
                           cell.group.check_alive)
        watcher.wait_until(lambda: 'cdpr/hw_bridge/tension_sensors' in cell.diagnostics
                           and 'cdpr/monitor' in cell.diagnostics, 5,
                           'bridge and monitor diagnostics', cell.group.check_alive)
        held_readers = watcher.subscriber_nodes(f'/cdpr/{names.CABLES_HELD}')
        diagnostics_readers = watcher.subscriber_nodes(names.DIAGNOSTICS)
    finally:
        cell.close()

    events = read_events(events_file)
    faults = {e['cable']: e['kind'] for e in events if e['event'] == 'sensor_fault'}
    assert faults == FAULTS, cell.status_values('cdpr/monitor')   # its pairing drops, if any
    assert {e['cable']: e['kind'] for e in events if e['event'] == 'sensor_recovered'} == FAULTS
    kinds = {e['event'] for e in events}
    assert not kinds & {'collision_detected', 'cable_identified', 'management_started'}, events
    for topic in STREAMS:
        assert len(cell.streams[topic]) > 3000, topic
        bad = non_finite_in(cell.streams[topic])
        assert not bad, f'{topic}: non-finite values published: {bad[:5]}'
    # management commands all nominal: no ceiling lowered, no pay-out, no faded feedback
    for msg in cell.streams[names.MANAGEMENT_COMMAND]:
        assert not any(msg.position) and all(v == 1.0 for v in msg.velocity)
    # the held mask: one per cables/measured, same stamp, cable 7 flagged over its NaN second;
    # the monitor's nan fault on cable 7 came from it (the first flagged tick), not /diagnostics
    assert '/cdpr/monitor' in held_readers and '/cdpr/monitor' not in diagnostics_readers
    masks = {stamp_ns(m): np.array(m.effort) for m in cell.streams[names.CABLES_HELD]}
    assert sorted(masks) == sorted({stamp_ns(m) for m in cell.streams[names.CABLES_MEASURED]})
    flagged = np.array([masks[s] for s in sorted(masks)])
    assert set(np.unique(flagged)) == {0.0, 1.0}
    assert not np.delete(flagged, 6, axis=1).any()
    held_stamps = [s for s in sorted(masks) if masks[s][6] == 1.0]
    assert len(held_stamps) == 1000 and held_stamps[-1] - held_stamps[0] == 999_000_000
    [nan_fault] = [e for e in events if e['event'] == 'sensor_fault' and e['kind'] == 'nan']
    assert nan_fault['cable'] == 7 and nan_fault['t'] == pytest.approx(held_stamps[0] / 1e9,
                                                                       abs=1e-9)
    bridge = cell.status_values('cdpr/hw_bridge')
    assert int(bridge['nonfinite_tension_readings']) == 1000      # cable 7, 1 s at 1 kHz
    assert cell.status_values('cdpr/hw_bridge/tension_sensors')['held_cables'] == ''
    assert cell.diagnostics['cdpr/hw_bridge/tension_sensors'].level == DiagnosticStatus.OK
