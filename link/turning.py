"""The turn a fixed-wing vehicle really flies, as one radius the planner can use.

The planner plans Dubins paths with a minimum turn radius R_min. Real ArduPlane
takes 1.6-5x the ideal bank-limited time for a 90 degree course change (roll-in,
roll-rate limit, controller lag), so planning with V^2 / (g tan(max_bank)) makes
it cut corners it cannot fly — and forbidden zones are protected only by the
margin the planner thinks it has.

We summarise a 90 degree course change by its *effective radius*: the larger of
the advance (distance gone along the old course) and the transfer (distance
gone along the new one) from the moment the command is given to the moment the
course first comes within `tolerance_deg` of the new course. For an ideal Dubins
vehicle both equal R_min; for a lagging autopilot the advance grows, and that
overshoot is what pushes a vehicle into a zone it meant to skirt.

Two sources, both pure functions here:
- `predicted_turn_radius_m`: fly `planner.kinematics.ArduPlaneLike` (the model
  tuned to the measured SITL turn times) through the manoeuvre offline;
- `turn_radius_from_track`: measure it from telemetry of a real calibration turn
  (what the ArduPlane strategy does at start-up when `calibrate_turn` is set).

The calibration turn is flown before the planner steers, so it is kept clear of the
zones here: `calibration_side` picks the right turn, else the left one, whose
footprint (`turn_is_clear`) keeps CALIBRATION_CLEARANCE_M from every zone, and none
where neither does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.kinematics import ArduPlaneLike, Batch
from planner.units import compass_deg_to_theta

CALIBRATION_SLACK = 1.5
"""The calibration turn's footprint: advance and transfer of up to this many predicted
radii (ArduPlane SITL measured 282-290 m where 235 m was predicted: 1.2-1.25)."""
CALIBRATION_CLEARANCE_M = 100.0
"""Distance the footprint keeps from every zone (the planner's default min_margin_m)."""


@dataclass(frozen=True)
class TrackPoint:
    """One telemetry sample of a calibration turn."""

    t_s: float
    """Vehicle clock, seconds."""
    x_m: float
    """East, metres."""
    y_m: float
    """North, metres."""
    course_deg: float
    """Course over ground, compass degrees."""


@dataclass(frozen=True)
class TurnMeasurement:
    """What a 90 degree calibration turn showed."""

    effective_radius_m: float
    """max(advance, transfer), metres: the radius to give the planner."""
    advance_m: float
    """Distance along the initial course until the new course was reached, metres."""
    transfer_m: float
    """Distance along the new course direction, metres."""
    duration_s: float
    """Vehicle-clock time from command to course reached, seconds."""


def _angle_diff_deg(a_deg: float, b_deg: float) -> float:
    """Smallest signed difference a - b, degrees in [-180, 180)."""
    return (a_deg - b_deg + 180.0) % 360.0 - 180.0


def turn_radius_from_track(
    track: Sequence[TrackPoint],
    initial_course_deg: float,
    target_course_deg: float,
    tolerance_deg: float = 5.0,
) -> TurnMeasurement | None:
    """Measure a course change from telemetry; None if the course was never reached.

    `track[0]` must be the position when the command was sent.
    """
    if len(track) < 2:
        return None
    start = track[0]
    u = compass_deg_to_theta(initial_course_deg)
    v = compass_deg_to_theta(target_course_deg)
    ux, uy = math.cos(float(u)), math.sin(float(u))
    vx, vy = math.cos(float(v)), math.sin(float(v))
    for p in track[1:]:
        if abs(_angle_diff_deg(p.course_deg, target_course_deg)) <= tolerance_deg:
            dx, dy = p.x_m - start.x_m, p.y_m - start.y_m
            advance = dx * ux + dy * uy
            transfer = dx * vx + dy * vy
            return TurnMeasurement(
                effective_radius_m=max(advance, transfer),
                advance_m=advance,
                transfer_m=transfer,
                duration_s=p.t_s - start.t_s,
            )
    return None


def predicted_turn_radius_m(
    speed_mps: float, bank_deg: float, turn_deg: float = 90.0, dt_s: float = 0.1
) -> float:
    """The effective radius of a `turn_deg` course change flown by `ArduPlaneLike`."""
    model = ArduPlaneLike(max_bank_rad=math.radians(bank_deg))
    # Start straight and level heading north (compass 0), command compass `turn_deg`.
    batch = Batch(
        np.zeros(1), np.zeros(1), np.array([math.pi / 2.0]), np.array([speed_mps]), np.zeros(1)
    )
    cmd = np.array([float(compass_deg_to_theta(turn_deg))])
    spd = np.array([speed_mps])
    track = [TrackPoint(0.0, 0.0, 0.0, 0.0)]
    t = 0.0
    for _ in range(int(600.0 / dt_s)):
        batch = model.step_arrays(batch, cmd, spd, dt_s)
        t += dt_s
        theta = float(batch.theta_rad[0])
        course = (90.0 - math.degrees(theta)) % 360.0
        track.append(TrackPoint(t, float(batch.x_m[0]), float(batch.y_m[0]), course))
        if abs(_angle_diff_deg(course, turn_deg)) <= 5.0:
            break
    measured = turn_radius_from_track(track, 0.0, turn_deg % 360.0)
    if measured is None:
        raise ValueError(
            f"model never reached the commanded course ({speed_mps} m/s, {bank_deg} deg)"
        )
    return measured.effective_radius_m


def turn_is_clear(
    x_m: float,
    y_m: float,
    course_deg: float,
    side: int,
    reach_m: float,
    zones_xyr: Sequence[tuple[float, float, float]],
    clearance_m: float,
) -> bool:
    """Whether a 90 degree turn to `side` (+1 right, -1 left) from (x, y) on `course_deg`
    keeps `clearance_m` from every zone (x, y, radius).

    The turn's footprint is the square it can reach: up to `reach_m` along the course
    (its advance) and up to `reach_m` to that side (its transfer), which holds the arc of
    any radius up to `reach_m` and the roll-in before it.
    """
    c = math.radians(course_deg)
    ux, uy = math.sin(c), math.cos(c)  # along the course (compass: x east, y north)
    rx, ry = math.cos(c), -math.sin(c)  # to its right
    for zx, zy, zr in zones_xyr:
        dx, dy = zx - x_m, zy - y_m
        a = dx * ux + dy * uy
        t = side * (dx * rx + dy * ry)
        na, nt = min(max(a, 0.0), reach_m), min(max(t, 0.0), reach_m)
        if math.hypot(a - na, t - nt) < zr + clearance_m:
            return False
    return True


def calibration_side(
    x_m: float,
    y_m: float,
    course_deg: float,
    radius_m: float,
    zones_xyr: Sequence[tuple[float, float, float]],
    clearance_m: float = CALIBRATION_CLEARANCE_M,
) -> int | None:
    """+1 (right) or -1 (left): the side of a calibration turn whose footprint, at
    CALIBRATION_SLACK times `radius_m`, keeps `clearance_m` from every zone; right first.
    None when neither does."""
    reach = CALIBRATION_SLACK * radius_m
    for side in (1, -1):
        if turn_is_clear(x_m, y_m, course_deg, side, reach, zones_xyr, clearance_m):
            return side
    return None
