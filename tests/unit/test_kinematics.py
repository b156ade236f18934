"""The two vehicle models: the ideal Dubins vehicle and the ArduPlane-like one."""

from __future__ import annotations

import numpy as np
import pytest

from planner.kinematics import AirState, ArduPlaneLike, Command, IdealDubins
from planner.units import G_MPS2, min_turn_radius_m

SPEED = 23.5


def time_to_course(model, target_rad: float, dt: float = 0.05) -> float:
    state, t = AirState(0.0, 0.0, 0.0, SPEED), 0.0
    while abs(np.degrees(target_rad - state.theta_rad)) > 5.0:
        state = model.step(state, Command(target_rad), dt)
        t += dt
        assert t < 120.0, "never reached the commanded course"
    return t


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


# ArduPlane SITL, plane model, ~23.5 m/s, GUIDED_CHANGE_HEADING: measured seconds for 90 deg.
MEASURED_ARDUPLANE_S = {20.0: 16.0, 30.0: 13.0, 45.0: 11.0, 65.0: 8.5}


@pytest.mark.parametrize(("bank_deg", "measured_s"), MEASURED_ARDUPLANE_S.items())
def test_arduplane_like_90_degree_turn_matches_sitl_within_30_percent(
    bank_deg: float, measured_s: float
) -> None:
    t = time_to_course(ArduPlaneLike(np.radians(bank_deg)), -np.pi / 2)
    assert t == pytest.approx(measured_s, rel=0.30)


def test_arduplane_like_respects_the_bank_limit() -> None:
    model, s = ArduPlaneLike(np.radians(30)), AirState(0.0, 0.0, 0.0, SPEED)
    for _ in range(300):
        s = model.step(s, Command(np.pi), 0.1)
        assert abs(s.bank_rad) <= np.radians(30) + 1e-12
