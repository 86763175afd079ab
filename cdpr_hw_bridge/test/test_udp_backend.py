"""UdpBackend against a scripted target socket: only new, newer, well-formed data is delivered."""

import socket
import time
from types import SimpleNamespace

from cdpr_hw_bridge import udp_protocol as up
from cdpr_hw_bridge.udp_backend import UdpBackend
import numpy as np
import pytest

TIMEOUT_S = 5.0


def wait_for(predicate, timeout=TIMEOUT_S):
    """Poll ``predicate`` until true; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f'condition not met within {timeout} s')
        time.sleep(0.001)


def measurement(stamp_ns):
    return SimpleNamespace(
        stamp_ns=stamp_ns, q=np.full(8, stamp_ns * 1e-9), q_dot=np.zeros(8),
        applied_torque=np.zeros(8), cable_lengths=np.full(8, 3.0),
        tension_measured=np.full(8, 20.0), p=np.zeros(3), R=np.eye(3), twist=np.zeros(6),
        contact_cable=0, contact_force=np.zeros(3), contact_point=np.zeros(3))


@pytest.fixture
def link():
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(('127.0.0.1', 0))
    target.settimeout(TIMEOUT_S)
    backend = UdpBackend('127.0.0.1', target.getsockname()[1])
    backend.start()
    yield SimpleNamespace(target=target, backend=backend)
    backend.close()
    target.close()


def test_start_asks_for_state_and_torques_reach_the_target(link):
    datagram, bridge = link.target.recvfrom(2048)
    assert up.decode(datagram)[0].msg_type is up.MessageType.STATE_REQUEST
    link.backend.submit(np.full(8, 1.25), answering_stamp_ns=7_000_000)
    header, torque = up.decode(link.target.recvfrom(2048)[0])
    assert header.msg_type is up.MessageType.TORQUE and header.seq == 2
    assert torque.stamp_ns == 7_000_000
    np.testing.assert_array_equal(torque.torque, np.full(8, 1.25))


def test_only_new_newer_valid_measurements_are_delivered(link):
    _, bridge = link.target.recvfrom(2048)
    good = {seq: up.encode_measurement(seq, measurement(seq * 1_000_000)) for seq in range(1, 6)}
    stream = [good[1], good[2], good[2], good[4], good[3], b'garbage!' * 8,
              good[5][:-1] + bytes([good[5][-1] ^ 1]), good[5],
              up.encode_measurement(6, measurement(4_000_000)),  # new seq, old stamp
              up.encode_torque(7, 0, np.zeros(8))]
    for datagram in stream:
        link.target.sendto(datagram, bridge)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
        stranger.sendto(good[5], bridge)
    wait_for(lambda: link.backend.counters().get('received', 0) == len(stream) + 1)
    delivered = []
    while (sample := link.backend.poll()) is not None:
        delivered.append(sample.stamp_ns)
    assert delivered == [1_000_000, 2_000_000, 4_000_000, 5_000_000]
    counts = link.backend.counters()
    assert counts['seq_duplicate'] == 1 and counts['seq_reordered'] == 1
    assert counts['refused_bad_magic'] == 1 and counts['refused_bad_crc'] == 1
    assert counts['repeated_stamp'] == 1 and counts['refused_unexpected_type'] == 1
    assert counts['refused_foreign_sender'] == 1 and counts['delivered'] == 4


def test_close_is_idempotent(link):
    link.backend.close()
    link.backend.close()
