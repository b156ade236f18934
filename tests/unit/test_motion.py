"""planner.sim.motion: moving targets fly straight and bounce off the region's edges."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from planner.sim.motion import advance_target, advance_targets
from planner.world import Region, Target

REGION = Region(0.0, 0.0, 1000.0, 500.0)


def test_straight_line_inside_region() -> None:
    t = Target(1, 100.0, 100.0, 50.0, speed_mps=10.0, theta_rad=0.0)
    moved = advance_target(t, REGION, 5.0)
    assert math.isclose(moved.x_m, 150.0) and math.isclose(moved.y_m, 100.0)
    assert math.isclose(moved.theta_rad, 0.0, abs_tol=1e-12)


def test_reflects_off_east_edge_and_reverses() -> None:
    t = Target(1, 990.0, 100.0, 50.0, speed_mps=10.0, theta_rad=0.0)
    moved = advance_target(t, REGION, 3.0)  # 30 m: 10 to the wall, 20 back
    assert math.isclose(moved.x_m, 980.0)
    assert math.isclose(abs(moved.theta_rad), math.pi)


def test_reflects_in_corner_both_axes() -> None:
    t = Target(1, 995.0, 495.0, 10.0, speed_mps=math.sqrt(200.0), theta_rad=math.pi / 4)
    moved = advance_target(t, REGION, 1.0)  # +10, +10 -> 5 past each wall
    assert math.isclose(moved.x_m, 995.0) and math.isclose(moved.y_m, 495.0)
    assert math.isclose(moved.theta_rad, -3 * math.pi / 4)


def test_stationary_and_pop_up_targets_stay() -> None:
    still = Target(1, 10.0, 10.0, 5.0)
    later = Target(2, 10.0, 10.0, 5.0, speed_mps=5.0, appears_s=100.0)
    a, b = advance_targets((still, later), REGION, 1.0, t_s=50.0)
    assert a == still and b == later
    (b2,) = advance_targets((later,), REGION, 1.0, t_s=100.0)
    assert b2.y_m == 15.0


@given(
    x=st.floats(0.0, 1000.0),
    y=st.floats(0.0, 500.0),
    theta=st.floats(-math.pi, math.pi),
    speed=st.floats(0.1, 50.0),
    dt=st.floats(0.01, 500.0),
)
def test_targets_never_leave_region_and_keep_speed(
    x: float, y: float, theta: float, speed: float, dt: float
) -> None:
    t = Target(1, x, y, 10.0, speed_mps=speed, theta_rad=theta)
    moved = advance_target(t, REGION, dt)
    assert REGION.contains(moved.x_m, moved.y_m)
    assert moved.speed_mps == speed
    # Reflection only mirrors the velocity components.
    assert math.isclose(abs(math.cos(moved.theta_rad)), abs(math.cos(theta)), abs_tol=1e-9)
    assert math.isclose(abs(math.sin(moved.theta_rad)), abs(math.sin(theta)), abs_tol=1e-9)


def test_targets_bounce_off_forbidden_zones() -> None:
    from planner.world import ForbiddenZone

    zone = ForbiddenZone(1, 500.0, 250.0, 100.0)
    t = Target(1, 200.0, 250.0, 50.0, speed_mps=10.0, theta_rad=0.0)
    closest = math.inf
    for _ in range(300):  # 30 s at 0.1 s: would reach x = 500 (the zone centre)
        (t,) = advance_targets((t,), REGION, 0.1, zones=(zone,))
        closest = min(closest, math.hypot(t.x_m - zone.x_m, t.y_m - zone.y_m))
    assert closest >= zone.radius_m + 50.0 - 1.0  # the disk never runs over the zone
    assert t.x_m < 300.0 and math.isclose(abs(t.theta_rad), math.pi)  # came back west
    # Without zones it flies straight through.
    moving = Target(1, 200.0, 250.0, 50.0, speed_mps=10.0, theta_rad=0.0)
    (free,) = advance_targets((moving,), REGION, 30.0)
    assert free.x_m == 500.0
