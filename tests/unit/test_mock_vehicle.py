"""Pure parts of sitl_mock: parameters, fault parsing, loiter guidance, autopilot rules, clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_mock.clock import SimClock
from sitl_mock.enums import DISARM_FORCE_MAGIC, LandedState, MavResult, ParamType, PlaneMode
from sitl_mock.faults import FaultPlan, FaultSpecError, Outage, parse_kill, parse_outage
from sitl_mock.params import ParamTable
from sitl_mock.vehicle import (
    ARDUPLANE_SITL_AIRFRAME,
    IDEAL_AIRFRAME,
    Airframe,
    Fleet,
    MockVehicle,
    Spawn,
    loiter_course,
)


def _vehicle(
    airborne: bool = True, airframe: Airframe = IDEAL_AIRFRAME, **params: float
) -> MockVehicle:
    spawn = Spawn(1, 0.0, 0.0, 0.0, 22.0, 45.0, airborne=airborne)
    return MockVehicle(0, spawn, ParamTable(params), airframe)


def test_param_table_indices_are_dense_and_integers_saturate() -> None:
    table = ParamTable()
    names = [table.entry(i)[0] for i in range(len(table))]
    assert len(set(names)) == len(names)
    assert all(table.index_of(n) == i for i, n in enumerate(names))
    assert table.set("WP_LOITER_RAD", 1e9) == 32767  # INT16
    assert table.set("WP_LOITER_RAD", 80.6) == 81
    assert table.entry(table.index_of("TKOFF_ALT"))[2] == ParamType.REAL32
    with pytest.raises(KeyError):
        table.set("NOT_A_PARAM", 1)
    with pytest.raises(ValueError):
        table.set("TKOFF_ALT", math.nan)


def test_fault_options_parse_and_schedule() -> None:
    assert parse_kill("2@120") == (2, 120.0)
    assert parse_outage("1@30-45.5") == Outage(1, 30.0, 45.5)
    for bad in ("2", "x@1", "2@"):
        with pytest.raises(FaultSpecError):
            parse_kill(bad)
    with pytest.raises(FaultSpecError):
        parse_outage("1@40-30")
    plan = FaultPlan(kills={2: 10.0}, outages=(Outage(1, 5.0, 8.0),))
    assert not plan.link_down(2, 9.99) and plan.link_down(2, 10.0) and plan.killed(2, 99)
    assert [plan.link_down(1, t) for t in (4.9, 5.0, 7.9, 8.0)] == [False, True, True, False]


def test_loiter_course_is_tangent_on_the_circle_and_points_home_from_afar() -> None:
    course, omega = loiter_course(100.0, 0.0, 0.0, 0.0, 100.0, ccw=True, speed_mps=20.0)
    assert course == pytest.approx(math.pi / 2) and omega == pytest.approx(0.2)
    course, _ = loiter_course(100.0, 0.0, 0.0, 0.0, 100.0, ccw=False, speed_mps=20.0)
    assert course == pytest.approx(-math.pi / 2)
    course, omega = loiter_course(50_000.0, 0.0, 0.0, 0.0, 100.0, ccw=False, speed_mps=20.0)
    assert abs(abs(course) - math.pi) < 0.01 and omega == 0.0  # straight at the centre


@pytest.mark.parametrize("ideal", [True, False])
def test_fleet_loiters_on_the_requested_radius(ideal: bool) -> None:
    v = _vehicle()
    fleet = Fleet([v], ideal=ideal, dt_s=0.05)
    v.set_mode(PlaneMode.GUIDED)
    v.guided_point(1500.0, 0.0, 100.0, 200.0, ccw=True)
    radii = []
    for i in range(int(400 / 0.05)):
        fleet.step()
        if i * 0.05 > 300:
            radii.append(math.hypot(v.x_m - 1500.0, v.y_m))
    assert np.mean(radii) == pytest.approx(200.0, rel=0.03)
    assert np.ptp(radii) < 10.0


def test_arduplane_refuses_to_disarm_in_flight_unless_forced() -> None:
    v = _vehicle(airborne=True)
    assert v.arm(False, 0) == MavResult.FAILED and v.armed
    assert v.arm(False, DISARM_FORCE_MAGIC) == MavResult.ACCEPTED and not v.armed
    g = _vehicle(airborne=False)
    assert g.arm(True, 0) == MavResult.ACCEPTED and g.arm(False, 0) == MavResult.ACCEPTED


def test_takeoff_needs_takeoff_mode_and_arming() -> None:
    v = _vehicle(airborne=False)
    fleet = Fleet([v], ideal=False, dt_s=0.05)
    v.arm(True, 0)
    for _ in range(200):  # armed in MANUAL: stays put
        fleet.step()
    assert v.on_ground and v.speed_mps == 0.0 and (v.x_m, v.y_m) == (0.0, 0.0)
    v.set_mode(PlaneMode.TAKEOFF)
    states = set()
    for _ in range(int(60 / 0.05)):
        fleet.step()
        states.add(v.landed_state)
    assert states == {LandedState.ON_GROUND, LandedState.TAKEOFF, LandedState.IN_AIR}
    assert v.alt_rel_m == pytest.approx(50.0, abs=1.0)


@pytest.mark.parametrize(
    ("airframe", "takeoff_mps", "guided_mps", "speed_mps"),
    [(IDEAL_AIRFRAME, 5.0, 5.0, 22.0), (ARDUPLANE_SITL_AIRFRAME, 9.8, 3.6, 22.0 * 1.06)],
)
def test_airframe_sets_the_climb_rates_and_the_ground_speed(
    airframe: Airframe, takeoff_mps: float, guided_mps: float, speed_mps: float
) -> None:
    """TECS_CLMB_MAX 5 (the default) either way; ArduPlane SITL's airframe climbs faster in
    TAKEOFF, slower in GUIDED, and flies 1.06 times its airspeed over ground."""
    v = _vehicle(airborne=False, airframe=airframe, TKOFF_ALT=100.0)
    fleet = Fleet([v], ideal=False, dt_s=0.05)
    v.arm(True, 0)
    v.set_mode(PlaneMode.TAKEOFF)
    top = 0.0
    for _ in range(int(60 / 0.05)):
        fleet.step()
        top = max(top, v.climb_mps)
    assert top == pytest.approx(takeoff_mps, abs=0.01)
    assert v.speed_mps == pytest.approx(speed_mps, rel=0.01)
    assert v.airspeed_mps == pytest.approx(22.0, rel=0.01)
    v.set_mode(PlaneMode.GUIDED)
    v.guided_point(0.0, 0.0, 300.0, 300.0, ccw=True)
    top = 0.0
    for _ in range(int(20 / 0.05)):
        fleet.step()
        top = max(top, v.climb_mps)
    assert top == pytest.approx(guided_mps, abs=0.01)


def test_far_guided_point_is_flown_at_directly_then_loitered_round() -> None:
    """ArduPlane's update_loiter: a point never reached and over 3 loiter radii away is a
    waypoint (fly straight at it); from the first time within that, a loiter."""
    v = _vehicle()  # heading north at (0, 0)
    fleet = Fleet([v], ideal=False, dt_s=0.05)
    v.set_mode(PlaneMode.GUIDED)
    v.guided_point(0.0, 2000.0, 100.0, 100.0, ccw=True)
    xs = []
    while math.hypot(v.x_m, v.y_m - 2000.0) > 300.0:
        fleet.step()
        xs.append(v.x_m)
    assert max(abs(x) for x in xs) < 1.0  # straight at it, no bend toward a circle
    for _ in range(int(200 / 0.05)):
        fleet.step()
    assert math.hypot(v.x_m, v.y_m - 2000.0) == pytest.approx(100.0, rel=0.1)


def test_guided_heading_accel_limit_sets_the_bank_limit() -> None:
    v = _vehicle(ROLL_LIMIT_DEG=60.0)
    v.set_mode(PlaneMode.GUIDED)
    v.change_heading(90.0, 9.80665 * math.tan(math.radians(20.0)))
    assert math.degrees(v.bank_limit_rad()) == pytest.approx(20.0)
    v.change_heading(90.0, 1000.0)
    assert math.degrees(v.bank_limit_rad()) == pytest.approx(60.0)  # ROLL_LIMIT_DEG wins


def test_sim_clock_runs_at_the_speedup_and_slips_when_behind() -> None:
    now = [100.0]
    clock = SimClock(10.0, monotonic=lambda: now[0])
    now[0] += 2.0
    assert clock.due_s() == pytest.approx(20.0)
    assert clock.real_delay_s(25.0) == pytest.approx(0.5)
    clock.slip_to(5.0)
    assert clock.due_s() == pytest.approx(5.0)
    assert clock.achieved_speedup(5.0) == pytest.approx(2.5)
