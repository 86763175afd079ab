"""Tests of the mock-hardware sensors (encoders, dynamometers)."""

import numpy as np

from cdpr_hw_bridge.sensors import Dynamometers, Encoders


def test_encoder_rate_follows_a_constant_speed():
    encoders = Encoders(131072, 250.0, 1e-3)
    encoders.reset(np.zeros(8))
    speed = np.linspace(-2.0, 2.0, 8)                 # [rad/s]
    for k in range(1, 200):
        angle, rate = encoders.read(speed * k * 1e-3)
    np.testing.assert_allclose(rate, speed, atol=0.05)
    np.testing.assert_allclose(angle, speed * 0.199, atol=2 * np.pi / 131072)


def test_dynamometers_are_seeded_and_unbiased_without_bias():
    tension = np.full(8, 20.0)
    first = Dynamometers(np.random.default_rng(4), 0.6, 0.0)
    second = Dynamometers(np.random.default_rng(4), 0.6, 0.0)
    readings = np.array([first.read(tension) for _ in range(3000)])
    np.testing.assert_array_equal(readings[-1], [second.read(tension) for _ in range(3000)][-1])
    assert abs(readings.mean() - 20.0) < 0.05
    assert 0.55 < readings.std() < 0.65
    biased = Dynamometers(np.random.default_rng(4), 0.0, 1.0)
    offsets = biased.read(tension) - tension
    assert np.all(offsets != 0.0)
    np.testing.assert_array_equal(biased.read(tension) - tension, offsets)
