"""UDP protocol v1: round trips (property-based), bad datagrams, sequence tracking."""

import struct
from types import SimpleNamespace
import zlib

from cdpr_hw_bridge import udp_protocol as up
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
vec8 = st.lists(finite, min_size=8, max_size=8)
vec3 = st.lists(finite, min_size=3, max_size=3)
seqs = st.integers(0, up.MAX_SEQUENCE)
stamps = st.integers(-2 ** 63, 2 ** 63 - 1)


def measurement(stamp_ns=1_000_000, cable=0, **overrides):
    fields = {
        'stamp_ns': stamp_ns, 'q': np.arange(8.0), 'q_dot': np.ones(8),
        'applied_torque': np.full(8, 2.0), 'cable_lengths': np.full(8, 3.1),
        'tension_measured': np.full(8, 20.0), 'p': np.array([1.7, 2.2, 0.9]), 'R': np.eye(3),
        'twist': np.zeros(6), 'contact_cable': cable,
        'contact_force': np.array([0.0, 5.0, 0.0]), 'contact_point': np.array([1.0, 1.0, 2.0])}
    fields.update(overrides)
    return SimpleNamespace(**fields)


@settings(max_examples=60, deadline=None)
@given(seq=seqs, stamp=stamps, torque=vec8)
def test_torque_round_trip(seq, stamp, torque):
    header, decoded = up.decode(up.encode_torque(seq, stamp, torque))
    assert header == up.Header(up.MessageType.TORQUE, seq, stamp)
    assert decoded.stamp_ns == stamp
    np.testing.assert_array_equal(decoded.torque, torque)


@settings(max_examples=40, deadline=None)
@given(seq=seqs, stamp=stamps, q=vec8, tension=vec8, p=vec3, force=vec3,
       cable=st.integers(0, 8), rot=st.lists(finite, min_size=9, max_size=9))
def test_measurement_round_trip(seq, stamp, q, tension, p, force, cable, rot):
    m = measurement(stamp, cable, q=q, tension_measured=tension, p=p, contact_force=force,
                    R=np.reshape(rot, (3, 3)))
    header, decoded = up.decode(up.encode_measurement(seq, m))
    assert header.msg_type is up.MessageType.MEASUREMENT and header.seq == seq
    assert decoded.stamp_ns == stamp and decoded.contact_cable == cable
    np.testing.assert_array_equal(decoded.q, q)
    np.testing.assert_array_equal(decoded.tension_measured, tension)
    np.testing.assert_array_equal(decoded.R, np.reshape(rot, (3, 3)))
    np.testing.assert_array_equal(decoded.contact_force, force)
    np.testing.assert_array_equal(decoded.cable_lengths, m.cable_lengths)


def test_state_request_round_trip():
    header, payload = up.decode(up.encode_state_request(7, 42))
    assert header == up.Header(up.MessageType.STATE_REQUEST, 7, 42) and payload is None


@settings(max_examples=60, deadline=None)
@given(data=st.binary(max_size=700))
def test_garbage_never_decodes_silently(data):
    with pytest.raises(up.ProtocolError):
        up.decode(data)


@settings(max_examples=60, deadline=None)
@given(position=st.integers(0, 547), bit=st.integers(0, 7))
def test_any_single_bit_flip_is_refused(position, bit):
    good = bytearray(up.encode_measurement(3, measurement()))
    good[position] ^= 1 << bit
    with pytest.raises(up.ProtocolError):
        up.decode(bytes(good))


def reframe(body: bytes) -> bytes:
    """Give ``body`` a valid CRC so the check under test is the one that fires."""
    return body + struct.pack('<I', zlib.crc32(body))


@pytest.mark.parametrize('mutate, error', [
    (lambda d: d[:10], up.BadLengthError),
    (lambda d: d[:-5] + d[-4:], up.BadLengthError),
    (lambda d: reframe(b'XDPR' + d[4:-4]), up.BadMagicError),
    (lambda d: reframe(d[:4] + bytes([2]) + d[5:-4]), up.BadVersionError),
    (lambda d: reframe(d[:5] + bytes([9]) + d[6:-4]), up.UnknownTypeError),
    (lambda d: d[:-1] + bytes([d[-1] ^ 0xFF]), up.BadCrcError),
    (lambda d: reframe(d[:5] + bytes([1]) + d[6:-4]), up.BadLengthError),
])
def test_bad_datagrams_raise_typed_errors(mutate, error):
    with pytest.raises(error):
        up.decode(mutate(up.encode_torque(1, 5, np.ones(8))))


def test_non_finite_torque_is_refused_on_both_ends():
    with pytest.raises(up.NonFiniteError, match=r'torque\[3\]'):
        up.encode_torque(1, 0, [0, 0, 0, np.nan, 0, 0, 0, 0])
    body = struct.pack('<4sBBHQq', b'CDPR', 1, 2, 64, 1, 0) + struct.pack(
        '<8d', 0, 0, 0, 0, 0, np.inf, 0, 0)
    with pytest.raises(up.NonFiniteError, match=r'torque\[5\]'):
        up.decode(reframe(body))


def test_wrong_torque_length_names_the_field():
    with pytest.raises(up.BadLengthError, match='torque: expected 8 values, got 7'):
        up.encode_torque(1, 0, np.ones(7))


def test_sequence_tracker_counts_loss_duplicates_and_reordering():
    tracker = up.SequenceTracker()
    verdicts = [tracker.accept(s) for s in (0, 1, 1, 4, 3, 3, 2, 5, 100, 2)]
    assert verdicts == ['new', 'new', 'duplicate', 'new', 'reordered', 'duplicate',
                        'reordered', 'new', 'new', 'reordered']
    assert tracker.counts == {'new': 5, 'lost': 96, 'duplicate': 2, 'reordered': 3}


@pytest.mark.parametrize('field, value, error, text', [
    ('q', np.ones(9), up.BadLengthError, 'q: expected 8 values, got 9'),
    ('R', np.eye(2), up.BadLengthError, 'R: expected 9 values, got 4'),
    ('contact_point', [0.0, np.inf, 0.0], up.NonFiniteError, r'contact_point\[1\]'),
])
def test_bad_measurement_fields_are_refused_naming_the_field(field, value, error, text):
    with pytest.raises(error, match=text):
        up.encode_measurement(1, measurement(**{field: value}))


def test_non_finite_measurement_is_refused_on_decode():
    good = up.encode_measurement(1, measurement())
    body = bytearray(good[:-4])
    body[up.HEADER_SIZE + 8 * 9:up.HEADER_SIZE + 8 * 10] = struct.pack('<d', np.nan)
    with pytest.raises(up.NonFiniteError, match=r'q_dot\[1\]'):
        up.decode(reframe(bytes(body)))


def test_datagram_sizes_match_the_documented_layout():
    assert len(up.encode_measurement(1, measurement())) == 548
    assert len(up.encode_torque(1, 0, np.zeros(8))) == 92
    assert len(up.encode_state_request(1)) == 28


def test_benchmark_returns_positive_figures():
    figures = up.benchmark_protocol(iterations=50)
    assert set(figures) == {'udp_encode_measurement_us', 'udp_decode_measurement_us',
                            'udp_encode_torque_us', 'udp_decode_torque_us'}
    assert all(value > 0.0 for value in figures.values())
