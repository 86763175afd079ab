"""mock_rt_target protocol logic (in-process, over a local socket pair) and fault injection."""

import socket
import subprocess
import sys

from cdpr_hw_bridge import udp_protocol as up
from cdpr_hw_bridge.backends import build_simulator
from cdpr_hw_bridge.mock_rt_target import FaultInjector, MockTarget
from cdpr_msgs_py.paths import config_file
import pytest

MS = 1_000_000


@pytest.fixture(scope='module')
def simulator():
    sim, _ = build_simulator(str(config_file('cdpr_bringup', 'craft.yaml')),
                             str(config_file('cdpr_hw_bridge', 'mock_hardware.yaml')),
                             'nominal', seed=-1)
    return sim


@pytest.fixture
def wire(simulator):
    target_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    bridge_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for sock in (target_sock, bridge_sock):
        sock.bind(('127.0.0.1', 0))
        sock.settimeout(5.0)
    target = MockTarget(simulator, target_sock, lockstep=True, faults=FaultInjector())
    bridge = bridge_sock.getsockname()
    yield target, bridge_sock, bridge
    target_sock.close()
    bridge_sock.close()


def receive_measurement(sock):
    header, measurement = up.decode(sock.recvfrom(2048)[0])
    assert header.msg_type is up.MessageType.MEASUREMENT
    return measurement


def test_lockstep_steps_on_the_answer_resends_on_an_old_one(wire):
    target, sock, bridge = wire
    target.handle(up.encode_state_request(1), bridge)
    assert receive_measurement(sock).stamp_ns == 0
    hold = 0.05 * target.current.tension_measured
    target.handle(up.encode_torque(2, 0, hold), bridge)
    assert receive_measurement(sock).stamp_ns == 1 * MS
    target.handle(up.encode_torque(3, 0, hold), bridge)
    assert receive_measurement(sock).stamp_ns == 1 * MS
    target.handle(up.encode_torque(4, 5 * MS, hold), bridge)
    target.handle(up.encode_torque(4, 1 * MS, hold), bridge)
    target.handle(b'\x00' * 40, bridge)
    assert target.current.stamp_ns == 1 * MS
    assert target.counts['torques_applied'] == 1 and target.counts['resent'] == 1
    assert target.counts['refused_future_stamp'] == 1
    assert target.counts['refused_bad_magic'] == 1
    assert target.summary()['seq_duplicate'] == 1


def test_fault_injector_is_seeded_and_does_what_it_says():
    datagrams = [bytes([i]) * 30 for i in range(200)]

    def run(**faults):
        injector = FaultInjector(seed=5, **faults)
        return [out for d in datagrams for out in injector.outgoing(d)], injector.counts

    assert run() == (datagrams, {})
    dropped, counts = run(drop=0.2)
    assert len(dropped) == 200 - counts['injected_drop'] and counts['injected_drop'] > 10
    assert run(drop=0.2) == (dropped, counts)
    doubled, counts = run(duplicate=0.2)
    assert len(doubled) == 200 + counts['injected_duplicate']
    shuffled, counts = run(reorder=0.2)
    assert len(shuffled) in (199, 200) and shuffled != datagrams[:len(shuffled)]
    assert sorted(shuffled) == datagrams[:len(shuffled)]  # only the very last may stay held
    corrupted, counts = run(garbage=0.2)
    assert len(corrupted) == 200 + counts['injected_garbage']
    with pytest.raises(ValueError, match='--drop'):
        FaultInjector(drop=1.5)


def test_cli_refuses_a_bad_probability_with_one_clear_line():
    result = subprocess.run([sys.executable, '-m', 'cdpr_hw_bridge.mock_rt_target',
                             '--garbage', '-0.1'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == ('mock_rt_target: --garbage: expected a probability in '
                                     '[0, 1], got -0.1')
