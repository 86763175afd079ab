"""Tests of the human-cable contact model (pure geometry, no simulator)."""

import math
from types import SimpleNamespace

from cdpr_hw_bridge.contact import (
    active_contacts, contact_geometry, depth_for_force, extra_length_and_slope,
    hand_force_magnitude, level, push_normal
)
import numpy as np
import pytest

ANCHOR = np.array([0.0, 0.0, 0.0])
LEAVE = np.array([0.0, 0.0, 3.0])


def _contact(start=1.0, duration=2.0, rise=0.5):
    return SimpleNamespace(start=start, duration=duration, rise=rise)


@pytest.mark.parametrize('t, expected', [
    (0.9, 0.0), (1.25, 0.5), (1.5, 1.0), (2.0, 1.0), (2.75, 0.5), (3.0, 0.0), (3.5, 0.0)])
def test_trapezoid_level(t, expected):
    assert level(_contact(), t) == pytest.approx(expected)


def test_active_contacts_are_those_in_their_window_overlaps_included():
    contacts = (_contact(1.0, 1.0, 0.0), _contact(5.0, 1.0, 0.0), _contact(5.2, 2.0, 0.0))
    assert active_contacts(contacts, 0.5) == []
    assert active_contacts(contacts, 5.1) == [1]
    assert active_contacts(contacts, 5.5) == [1, 2]
    assert active_contacts(contacts, 6.5) == [2]


def test_push_normal_removes_the_along_cable_component():
    normal = push_normal(ANCHOR, LEAVE, np.array([1.0, 0.0, 1.0]))
    np.testing.assert_allclose(normal, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='direction'):
        push_normal(ANCHOR, LEAVE, np.array([0.0, 0.0, 2.0]))


def test_two_segment_geometry_and_hand_force_direction():
    normal = np.array([1.0, 0.0, 0.0])
    geom = contact_geometry(ANCHOR, LEAVE, 0.25, normal, 0.1)
    np.testing.assert_allclose(geom.point, [0.1, 0.0, 0.75])
    expected_extra = math.hypot(0.75, 0.1) + math.hypot(2.25, 0.1) - 3.0
    assert geom.extra_length == pytest.approx(expected_extra)
    extra, slope = extra_length_and_slope(3.0, 0.25, 0.1)
    assert extra == pytest.approx(expected_extra)
    step = 1e-6
    assert slope == pytest.approx(
        (extra_length_and_slope(3.0, 0.25, 0.1 + step)[0] - extra) / step, rel=1e-4)
    np.testing.assert_allclose(geom.unit_platform, np.array([0.1, 0.0, 0.75]) / math.hypot(
        0.75, 0.1))
    # The cable resists the hand: the force of the hand on the cable is along +normal.
    hand = -20.0 * geom.unit_sum
    assert hand @ normal > 0.0
    assert np.linalg.norm(hand) == pytest.approx(hand_force_magnitude(3.0, 0.25, 0.1, 20.0))


@pytest.mark.parametrize('force', [2.0, 10.0, 40.0])
def test_depth_for_force_solves_the_monotone_equation(force):
    stiffness, base = 4.0e4 / 3.0, 1.5e-3          # ES / l_u [N/m], stretch [m] (20 N)
    depth = depth_for_force(force, 3.0, 0.5, base, stiffness, 0.01, 8, 1.0)
    extra, _ = extra_length_and_slope(3.0, 0.5, depth)
    tension = stiffness * (base + extra)
    assert hand_force_magnitude(3.0, 0.5, depth, tension) == pytest.approx(force, rel=1e-3)


@pytest.mark.parametrize('guess', [1e-4, 0.01, 0.9])
def test_depth_for_force_balances_a_cable_that_hangs_slack_without_the_push(guess):
    """A cable that hangs slack without the push still ends the tick balanced.

    Base stretch < 0 (the drive gave way under the push): below the taut depth the cable pulls
    nothing back, the Newton step has no slope; the tick still ends balanced.
    """
    stiffness, base = 4.0e4 / 3.0, -2.0e-3
    depth = depth_for_force(4.5, 3.0, 0.5, base, stiffness, guess, 6, 1.35)
    extra, _ = extra_length_and_slope(3.0, 0.5, depth)
    tension = max(stiffness * (base + extra), 0.0)
    assert hand_force_magnitude(3.0, 0.5, depth, tension) == pytest.approx(4.5, rel=0.01)


def test_depth_for_force_is_zero_without_force_and_capped():
    assert depth_for_force(0.0, 3.0, 0.5, 1e-3, 1e4, 0.05, 6, 1.0) == 0.0
    assert depth_for_force(1e6, 3.0, 0.5, 1e-3, 1e4, 0.05, 6, 0.2) <= 0.2
