"""Angle conventions and R_min (DESIGN §3)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from planner.units import (
    compass_deg_to_theta,
    min_turn_radius_m,
    theta_to_compass_deg,
    wrap_pi,
)


def test_compass_cardinal_points() -> None:
    assert np.isclose(compass_deg_to_theta(0.0), np.pi / 2)  # north
    assert np.isclose(compass_deg_to_theta(90.0), 0.0)  # east
    assert np.isclose(abs(compass_deg_to_theta(270.0)), np.pi)  # west
    assert np.isclose(theta_to_compass_deg(-np.pi / 2), 180.0)  # south


@given(st.floats(min_value=0.0, max_value=359.999, allow_nan=False))
def test_compass_round_trip(heading_deg: float) -> None:
    back = float(theta_to_compass_deg(compass_deg_to_theta(heading_deg)))
    assert 0.0 <= back < 360.0
    assert min(abs(back - heading_deg), 360.0 - abs(back - heading_deg)) < 1e-9


@given(st.floats(min_value=-100.0, max_value=100.0, allow_nan=False))
def test_wrap_pi_range(angle: float) -> None:
    w = float(wrap_pi(angle))
    assert -np.pi <= w < np.pi
    assert np.isclose(np.cos(w), np.cos(angle)) and np.isclose(np.sin(w), np.sin(angle))


def test_min_turn_radius_matches_eq13() -> None:
    # 25 m/s at 30 deg bank: 625 / (9.80665 * tan 30) = 110.388 m.
    assert np.isclose(min_turn_radius_m(25.0, 30.0), 110.3875, atol=1e-3)
