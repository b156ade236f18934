"""The two vehicle models: the ideal Dubins vehicle and the ArduPlane-like one."""

from __future__ import annotations

import numpy as np
import pytest

from planner.kinematics import AirState, ArduPlaneLike, Command, IdealDubins
from planner.units import G_MPS2, min_turn_radius_m

SPEED = 23.5


def fly_to_course(
    model, target_rad: float, theta0: float = 0.0, speed: float = SPEED, dt: float = 0.05
) -> tuple[float, AirState]:
    """Seconds to within 5 deg of `target_rad` from straight flight at `theta0`, and the state."""
    state, t = AirState(0.0, 0.0, theta0, speed), 0.0
    while abs(np.degrees(target_rad - state.theta_rad)) > 5.0:
        state = model.step(state, Command(target_rad), dt)
        t += dt
        assert t < 120.0, "never reached the commanded course"
    return t, state


def time_to_course(model, target_rad: float) -> float:
    return fly_to_course(model, target_rad)[0]


def test_ideal_straight_line_keeps_speed_and_course() -> None:
    s = AirState(0.0, 0.0, np.pi / 4, 20.0)
    for _ in range(100):
        s = IdealDubins(np.radians(30)).step(s, Command(np.pi / 4), 0.1)
    assert np.isclose(s.x_m, 200 * np.cos(np.pi / 4)) and np.isclose(s.y_m, 200 * np.sin(np.pi / 4))


def test_ideal_turn_flies_a_circle_of_r_min() -> None:
    bank = np.radians(30)
    r_min = float(min_turn_radius_m(SPEED, 30.0))
    model, s = IdealDubins(bank), AirState(0.0, 0.0, 0.0, SPEED)
    pts = []
    for _ in range(200):  # keep commanding a course 170 deg to the left: a steady left turn
        s = model.step(s, Command(s.theta_rad + np.radians(170)), 0.1)
        pts.append((s.x_m, s.y_m))
    d = np.hypot(np.array(pts)[:, 0] - 0.0, np.array(pts)[:, 1] - r_min)
    assert np.allclose(d, r_min, rtol=1e-6)


@pytest.mark.parametrize("bank_deg", [20.0, 30.0, 45.0, 65.0])
def test_ideal_90_degree_turn_takes_the_bank_limited_time(bank_deg: float) -> None:
    omega = G_MPS2 * np.tan(np.radians(bank_deg)) / SPEED
    expected = np.radians(85.0) / omega  # to within 5 deg of the new course
    assert time_to_course(IdealDubins(np.radians(bank_deg)), -np.pi / 2) == pytest.approx(
        expected, rel=0.05, abs=0.1
    )


SITL_SPEED_MPS = 26.6
"""ArduPlane SITL's ground speed at a demanded airspeed of 25 m/s (no wind) in the turns below."""
SITL_TURNS = {20.0: (18.2, 280.0, 320.0), 30.0: (14.1, 197.0, 270.0), 45.0: (11.7, 144.0, 239.0)}
"""Bank limit -> (seconds, advance m, transfer m) of a 90 deg GUIDED_CHANGE_HEADING turn on
ArduPlane SITL (V4.7.0-dev, vehicle clock, to within 5 deg of the new course), 18 Dec 2026.
At 65 deg SITL took 9.7 s where the model takes 10.9 s; missions fly at 30 deg."""


@pytest.mark.parametrize(("bank_deg", "measured"), SITL_TURNS.items())
def test_arduplane_like_90_degree_turn_matches_sitl(
    bank_deg: float, measured: tuple[float, float, float]
) -> None:
    # a right turn from north to east: advance is northing, transfer easting
    model = ArduPlaneLike(np.radians(bank_deg))
    t, end = fly_to_course(model, 0.0, theta0=np.pi / 2, speed=SITL_SPEED_MPS)
    advance, transfer = end.y_m, end.x_m
    assert t == pytest.approx(measured[0], abs=0.5)
    assert advance == pytest.approx(measured[1], abs=10.0)
    assert transfer == pytest.approx(measured[2], abs=10.0)


def test_arduplane_like_follows_a_course_ramp_as_far_behind_as_sitl() -> None:
    """SITL followed a course command advancing 5 deg/s (resent each second) 22 deg behind."""
    model, s, t = ArduPlaneLike(np.radians(30)), AirState(0.0, 0.0, 0.0, SITL_SPEED_MPS), 0.0
    while t < 60.0:
        s = model.step(s, Command(np.radians(5.0 * np.floor(t))), 0.05)
        t += 0.05
    lag = np.degrees(np.radians(5.0 * np.floor(t)) - s.theta_rad) % 360.0
    assert lag == pytest.approx(22.0, abs=3.0)


def test_arduplane_like_90_degree_turn_is_slower_than_the_ideal_one() -> None:
    for bank_deg in (20.0, 30.0, 45.0):
        ideal = time_to_course(IdealDubins(np.radians(bank_deg)), -np.pi / 2)
        assert time_to_course(ArduPlaneLike(np.radians(bank_deg)), -np.pi / 2) > 1.5 * ideal


def test_arduplane_like_respects_the_bank_limit() -> None:
    model, s = ArduPlaneLike(np.radians(30)), AirState(0.0, 0.0, 0.0, SPEED)
    for _ in range(300):
        s = model.step(s, Command(np.pi), 0.1)
        assert abs(s.bank_rad) <= np.radians(30) + 1e-12
