"""End-of-mission loiter circles: tangent to the vehicle's path and clear of the zones."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from planner.geometry.loiter import exit_loiter_circle


def test_circle_is_tangent_to_the_pose_and_turns_away_from_a_zone_ahead_left() -> None:
    # Flying east at the origin, a zone up and to the left: the circle must turn right.
    zones = np.array([[300.0, 250.0, 150.0]])
    c = exit_loiter_circle((0.0, 0.0, 0.0), 180.0, zones, margin_m=50.0)
    assert c is not None and not c.ccw
    assert np.isclose(np.hypot(c.x_m, c.y_m), c.radius_m)  # the vehicle is on the circle
    assert np.isclose(c.x_m, 0.0, atol=1e-9) and c.y_m < 0  # centre to the right of east


@given(
    st.floats(-2000, 2000),
    st.floats(-2000, 2000),
    st.floats(-np.pi, np.pi),
    st.lists(
        st.tuples(st.floats(-3000, 3000), st.floats(-3000, 3000), st.floats(50, 800)),
        min_size=1,
        max_size=6,
    ),
)
def test_returned_circle_keeps_the_margin_or_at_least_clears_every_zone(
    x: float, y: float, th: float, zone_list: list[tuple[float, float, float]]
) -> None:
    zones = np.array(zone_list)
    if (np.hypot(zones[:, 0] - x, zones[:, 1] - y) - zones[:, 2]).min() <= 1.0:
        return  # starting inside a zone: nothing to hand over
    c = exit_loiter_circle((x, y, th), 150.0, zones, margin_m=40.0)
    if c is None:
        return
    centre_d = np.hypot(zones[:, 0] - c.x_m, zones[:, 1] - c.y_m)
    # Closest approach of the whole circle to each zone's edge (a zone wholly inside the
    # circle counts by its distance to the circle too).
    clearance = np.abs(centre_d - c.radius_m) - zones[:, 2]
    assert np.all(clearance > 0.0)


def test_loiter_mode_is_clear_only_two_turn_radii_plus_margin_from_every_zone() -> None:
    from planner.geometry.loiter import loiter_mode_is_clear

    zones = np.array([[1000.0, 0.0, 200.0]])  # edge 800 m east of the origin
    assert loiter_mode_is_clear(0.0, 0.0, 350.0, zones, 50.0)  # needs 750 m
    assert not loiter_mode_is_clear(0.0, 0.0, 380.0, zones, 50.0)  # needs 810 m
    assert loiter_mode_is_clear(0.0, 0.0, 1e6, np.empty((0, 3)), 50.0)
