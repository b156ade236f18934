"""link.turning: the effective turn radius the planner should use for a live vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link.turning import (
    CALIBRATION_SLACK,
    TrackPoint,
    calibration_side,
    predicted_turn_radius_m,
    turn_is_clear,
    turn_radius_from_track,
)
from planner.kinematics import ArduPlaneLike, Batch, IdealDubins, VehicleModel
from planner.units import compass_deg_to_theta, min_turn_radius_m


def fly(model: VehicleModel, speed: float, start_deg: float, target_deg: float) -> list[TrackPoint]:
    b = Batch(
        np.zeros(1),
        np.zeros(1),
        np.array([float(compass_deg_to_theta(start_deg))]),
        np.array([speed]),
        np.zeros(1),
    )
    cmd = np.array([float(compass_deg_to_theta(target_deg))])
    track = [TrackPoint(0.0, 0.0, 0.0, start_deg)]
    for i in range(1, 400):
        b = model.step_arrays(b, cmd, np.array([speed]), 0.1)
        course = (90.0 - math.degrees(float(b.theta_rad[0]))) % 360.0
        track.append(TrackPoint(i * 0.1, float(b.x_m[0]), float(b.y_m[0]), course))
    return track


@pytest.mark.parametrize(("start", "target"), [(0.0, 90.0), (200.0, 110.0), (350.0, 80.0)])
def test_an_ideal_dubins_turn_measures_r_min(start: float, target: float) -> None:
    r_min = float(min_turn_radius_m(25.0, 30.0))
    m = turn_radius_from_track(
        fly(IdealDubins(math.radians(30.0)), 25.0, start, target), start, target
    )
    assert m is not None
    assert m.effective_radius_m == pytest.approx(r_min, rel=0.03)
    assert m.duration_s == pytest.approx(math.pi / 2 * r_min / 25.0, rel=0.1)


def test_a_turn_that_never_completes_measures_nothing() -> None:
    track = [TrackPoint(float(i), 0.0, 25.0 * i, 0.0) for i in range(20)]
    assert turn_radius_from_track(track, 0.0, 90.0) is None


@pytest.mark.parametrize("bank", [20.0, 30.0, 45.0])
def test_the_arduplane_model_flies_wider_than_ideal_dubins(bank: float) -> None:
    ideal = float(min_turn_radius_m(23.5, bank))
    assert predicted_turn_radius_m(23.5, bank) > 1.2 * ideal


# ---- the calibration turn, kept clear of the zones ----------------------------------------


def _local(x: float, y: float, course_deg: float) -> tuple[float, float]:
    """(along the course, to its right) of a point, from the origin."""
    c = math.radians(course_deg)
    return x * math.sin(c) + y * math.cos(c), x * math.cos(c) - y * math.sin(c)


@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("course", [0.0, 135.0, 290.0])
def test_the_flown_calibration_turn_stays_inside_its_footprint(side: int, course: float) -> None:
    """The footprint's premise: the turn ArduPlaneLike flies (SITL's fit), up to the moment
    its course is reached, lies in the square of CALIBRATION_SLACK predicted radii."""
    speed, bank = 25.0, 30.0
    reach = CALIBRATION_SLACK * predicted_turn_radius_m(speed, bank)
    target = (course + side * 90.0) % 360.0
    track = fly(ArduPlaneLike(max_bank_rad=math.radians(bank)), speed, course, target)
    reached = [
        i
        for i, p in enumerate(track)
        if abs((p.course_deg - target + 180.0) % 360.0 - 180.0) <= 5.0
    ]
    assert reached, "never reached the course"
    for p in track[: reached[0] + 1]:
        a, t = _local(p.x_m, p.y_m, course)
        assert -1.0 <= a <= reach and -1.0 <= side * t <= reach, (a, t, reach)


def test_a_zone_to_the_right_blocks_only_the_right_turn() -> None:
    # heading north from the origin; a zone 200 m east and 150 m ahead (r 50)
    zones = [(200.0, 150.0, 50.0)]
    assert not turn_is_clear(0.0, 0.0, 0.0, 1, 300.0, zones, 100.0)
    assert turn_is_clear(0.0, 0.0, 0.0, -1, 300.0, zones, 100.0)
    assert calibration_side(0.0, 0.0, 0.0, 200.0, zones, 100.0) == -1
    # the same zone seen heading south lies to the left
    assert calibration_side(0.0, 300.0, 180.0, 200.0, zones, 100.0) == 1


def test_the_clearance_is_measured_from_the_footprints_edge() -> None:
    # a zone ahead beyond the square: clear only when its edge keeps the clearance
    reach = 300.0
    assert turn_is_clear(0.0, 0.0, 90.0, 1, reach, [(reach + 160.0, 0.0, 50.0)], 100.0)
    assert not turn_is_clear(0.0, 0.0, 90.0, 1, reach, [(reach + 140.0, 0.0, 50.0)], 100.0)
    # behind the start (the square starts at the vehicle)
    assert turn_is_clear(0.0, 0.0, 90.0, 1, reach, [(-160.0, 0.0, 50.0)], 100.0)
    assert not turn_is_clear(0.0, 0.0, 90.0, 1, reach, [(-140.0, 0.0, 50.0)], 100.0)


def test_no_calibration_side_between_zones_on_both_sides() -> None:
    zones = [(250.0, 200.0, 80.0), (-250.0, 200.0, 80.0)]
    assert calibration_side(0.0, 0.0, 0.0, 235.0, zones) is None
    assert calibration_side(0.0, 0.0, 0.0, 235.0, []) == 1
