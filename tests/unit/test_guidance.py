"""Path following: vehicles commanded by course_command stay on random safe paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from link.turning import predicted_turn_radius_m
from planner.geometry.avoid import AvoidanceMap, SafePath
from planner.geometry.dubins import Piece, shortest_path
from planner.guidance import (
    course_command,
    lookahead_point,
    project,
    recommended_lookahead_s,
)
from planner.kinematics import AirState, ArduPlaneLike, Command, IdealDubins
from planner.units import min_turn_radius_m

SPEED = 25.0
BANK = math.radians(30.0)
R_MIN = float(min_turn_radius_m(SPEED, 30.0))
R_ARDUPLANE = predicted_turn_radius_m(SPEED, 30.0)
"""The radius the GCS plans an ArduPlane with before its calibration turn."""
ARDUPLANE_BOUND_M = 20.0
"""Measured: ArduPlaneLike following paths planned with R_ARDUPLANE deviates up to 11 m
(roll-in lag at arcs the ideal vehicle enters instantly); the bound leaves margin. With
paths planned at R_MIN it leaves them by 66-80 m: it cannot fly R_MIN."""


def _random_paths(seed: int, count: int, r_m: float = R_MIN) -> list[SafePath]:
    rng = np.random.default_rng(seed)
    out: list[SafePath] = []
    while len(out) < count:
        zones = np.c_[rng.uniform(500, 2500, (3, 2)), rng.uniform(100, 300, 3)]
        start = np.r_[rng.uniform(0, 3000, 2), rng.uniform(-np.pi, np.pi)]
        p = AvoidanceMap(zones).path(start, r_m, rng.uniform(0, 3000, 2), rng.uniform(-3, 3))
        if p is not None:
            out.append(p)
    return out


def _fly(path: SafePath, model: IdealDubins | ArduPlaneLike, dt: float, lookahead: float) -> float:
    """Max distance from the path while flying it with course_command."""
    x, y, th = path.start_pose
    state = AirState(x, y, th, SPEED)
    xs, ys, _ = path.sample(0.5)
    prog, worst = 0.0, 0.0
    for _ in range(int(1.2 * path.length_m / (SPEED * dt)) + 100):
        course, prog = course_command(
            path, state.x_m, state.y_m, state.theta_rad, SPEED, lookahead, progress_hint_m=prog
        )
        if prog >= path.length_m - SPEED * dt:
            break
        state = model.step(state, Command(course), dt)
        worst = max(worst, float(np.hypot(xs - state.x_m, ys - state.y_m).min()))
    assert prog >= path.length_m - 2 * SPEED * dt  # it got to the end
    return worst


def test_ideal_vehicle_flies_random_safe_paths_within_a_metre() -> None:
    model = IdealDubins(BANK)
    dt = 0.1
    for path in _random_paths(1, 4):
        assert _fly(path, model, dt, recommended_lookahead_s(model, dt)) < 1.0


def test_ideal_vehicle_with_finer_physics_step_still_within_a_metre() -> None:
    model = IdealDubins(BANK)
    for path in _random_paths(2, 1):
        assert _fly(path, model, 0.05, 0.1) < 1.0


def test_arduplane_like_vehicle_tracks_within_measured_bound() -> None:
    model = ArduPlaneLike(BANK)
    for path in _random_paths(3, 2, R_ARDUPLANE):
        assert _fly(path, model, 0.1, recommended_lookahead_s(model, 0.1)) < ARDUPLANE_BOUND_M


def test_ideal_vehicle_recovers_from_an_offset_start() -> None:
    path = SafePath((shortest_path((0.0, 0.0, 0.0), (3000.0, 0.0, 0.0), R_MIN),))
    state = AirState(0.0, 40.0, 0.0, SPEED)  # 40 m left of a straight path
    model = IdealDubins(BANK)
    prog = 0.0
    for _ in range(600):
        course, prog = course_command(path, state.x_m, state.y_m, state.theta_rad, SPEED, 0.1, prog)
        state = model.step(state, Command(course), 0.1)
    assert abs(state.y_m) < 0.5
    assert course == pytest.approx(0.0, abs=0.02)


def test_projection_progress_and_signed_cross_track() -> None:
    path = SafePath((shortest_path((0.0, 0.0, 0.0), (0.0, 2 * R_MIN, math.pi), R_MIN),))
    # A left semicircle centred (0, R): a point 10 m outside it at the quarter turn.
    s, e = project(path, R_MIN + 10.0, R_MIN, 0.0)
    assert s == pytest.approx(math.pi * R_MIN / 2, rel=1e-9)
    assert e == pytest.approx(-10.0, abs=1e-9)  # outside a left turn is to the right
    s_in, e_in = project(path, R_MIN - 10.0, R_MIN, 0.0)
    assert s_in == pytest.approx(s, rel=1e-9) and e_in == pytest.approx(10.0, abs=1e-9)


def test_projection_searches_forward_from_the_hint() -> None:
    # A full left circle back through the origin, then straight on: (0, 0) is on the
    # path twice, at s = 0 and at s = 2 pi R; the hint decides which one is meant.
    loop = Piece(0.0, 0.0, 0.0, 1.0 / R_MIN, 2 * math.pi * R_MIN)
    path = SafePath((loop, Piece(0.0, 0.0, 0.0, 0.0, 300.0)))
    s_early, _ = project(path, 0.0, -1.0, progress_hint_m=0.0)
    assert s_early == pytest.approx(0.0, abs=1e-9)
    s_late, e_late = project(path, 0.0, -1.0, progress_hint_m=2 * math.pi * R_MIN - 10.0)
    assert s_late == pytest.approx(2 * math.pi * R_MIN, abs=1e-6)
    assert e_late == pytest.approx(-1.0, abs=1e-6)


def test_lookahead_point_on_and_beyond_the_path() -> None:
    path = SafePath((shortest_path((0.0, 0.0, 0.0), (500.0, 0.0, 0.0), R_MIN),))
    assert lookahead_point(path, 100.0, 50.0) == pytest.approx((150.0, 0.0))
    assert lookahead_point(path, 480.0, 70.0) == pytest.approx((550.0, 0.0))


def test_replanning_every_second_while_following_never_enters_a_zone() -> None:
    # Closed loop as in the planner: a new safe path from the current pose each second
    # (towards goals in turn), followed with course_command in between.
    rng = np.random.default_rng(5)
    model = IdealDubins(BANK)
    zones = np.c_[rng.uniform(500, 3500, (5, 2)), rng.uniform(100, 400, 5)]
    amap = AvoidanceMap(zones)
    goals = [np.array(p) for p in ((400.0, 400.0), (2400.0, 2000.0), (3600.0, 800.0))]
    goals = [g for g in goals if (np.hypot(*(g - zones[:, :2]).T) - zones[:, 2]).min() > R_MIN]
    state = AirState(2000.0, -300.0, 1.0, SPEED)
    gi, prog, worst = 0, 0.0, np.inf
    path: SafePath | None = None
    for step in range(3000):
        if step % 10 == 0:
            goal, nxt = goals[gi % len(goals)], goals[(gi + 1) % len(goals)]
            new = amap.path(
                (state.x_m, state.y_m, state.theta_rad),
                R_MIN,
                goal,
                math.atan2(nxt[1] - goal[1], nxt[0] - goal[0]),
            )
            assert new is not None  # a safe path exists from every pose flown
            path, prog = new, 0.0
        assert path is not None
        course, prog = course_command(
            path, state.x_m, state.y_m, state.theta_rad, SPEED, 0.1, progress_hint_m=prog
        )
        state = model.step(state, Command(course), 0.1)
        worst = min(
            worst,
            float((np.hypot(state.x_m - zones[:, 0], state.y_m - zones[:, 1]) - zones[:, 2]).min()),
        )
        goal = goals[gi % len(goals)]
        if math.hypot(state.x_m - goal[0], state.y_m - goal[1]) < 150.0:  # inside a target disk
            gi += 1
    assert gi >= 2  # it got somewhere
    assert worst >= R_MIN - 1.0  # the margin held (within tracking error)
