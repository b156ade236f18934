"""Path following: the course to command so a vehicle flies a planned SafePath.

Pure functions of the path and the vehicle's state. `course_command` returns
the course to command now and the vehicle's progress along the path:

- progress: the arc length of the nearest path point, searched forward from a
  hint (the previous progress), over a bounded window -- O(1) per call;
- feed-forward: the path's heading `lookahead_s` of flight ahead of that point.
  A vehicle whose course loop turns to a command over a time T flies a
  constant-curvature piece exactly when commanded the heading the path will
  have T seconds ahead, so `lookahead_s` should be the vehicle's course
  response time: the physics step for `IdealDubins` (it reaches the command
  within one step, turning at most at its rate limit) and the course time
  constant for `ArduPlaneLike` (see `recommended_lookahead_s`);
- cross-track correction: -atan(e / l), e the signed lateral offset (left
  positive) and l = speed * max(1 s, lookahead_s), slow enough not to fight
  the vehicle's own course loop.

`lookahead_point` is the look-ahead target for autopilots steered by position
(MAV_CMD_DO_REPOSITION).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import Protocol

import numpy as np

from planner.dubins import PieceTable
from planner.kinematics import ArduPlaneLike, IdealDubins
from planner.units import TWO_PI

DEFAULT_LOOKAHEAD_S = 0.1
"""The ideal vehicle's course response at the simulator's 0.1 s physics step."""
MIN_XTRACK_S = 1.0
"""Lower bound of the cross-track length l, in seconds of flight."""
XTRACK_FACTOR = 1.0
"""l in units of the lookahead: the cross-track loop is slower than the course loop."""
BACK_SEARCH_M = 5.0
"""How far behind the hint the projection may look, metres."""


class Followable(Protocol):
    """Anything with a PieceTable (planner.avoid.SafePath, planner.dubins.DubinsPath)."""

    @property
    def table(self) -> PieceTable: ...


def recommended_lookahead_s(model: IdealDubins | ArduPlaneLike, dt_s: float) -> float:
    """The lookahead matching a vehicle model's course response (see the module doc)."""
    if isinstance(model, ArduPlaneLike):
        return float(model.course_time_constant_s)
    return float(dt_s)


_Row = tuple[float, float, float, float]
"""(x0, y0, th0, kappa) of one piece."""


def _scalar_rows(t: PieceTable) -> tuple[list[float], list[float], list[_Row]]:
    """The table's piece starts, lengths and (x0, y0, th0, kappa) rows as plain floats."""
    return t.float_rows


def _pose(
    s0: list[float], lengths: list[float], rows: list[_Row], total: float, s: float
) -> tuple[float, float, float]:
    """PieceTable.pose_at for one arc length in plain floats (same formulas as dubins.advance)."""
    s = min(max(s, 0.0), total)
    i = min(max(bisect_right(s0, s) - 1, 0), len(s0) - 1)
    ds = min(max(s - s0[i], 0.0), lengths[i])
    x, y, th, k = rows[i]
    th1 = th + k * ds
    wrapped = (th1 + math.pi) % TWO_PI - math.pi
    if abs(k) < 1e-15:
        return x + ds * math.cos(th), y + ds * math.sin(th), wrapped
    return x + (math.sin(th1) - math.sin(th)) / k, y - (math.cos(th1) - math.cos(th)) / k, wrapped


def project(
    path: Followable, x: float, y: float, progress_hint_m: float = 0.0, search_m: float = 300.0
) -> tuple[float, float]:
    """(progress_m, signed cross-track metres, left positive) of the nearest point.

    Only pieces overlapping [hint - BACK_SEARCH_M, hint + search_m] are examined
    (usually one to three). Plain-float maths: this runs for every vehicle at
    every physics step, where numpy's per-call cost would dominate.
    """
    t = path.table
    s0, lengths, rows = _scalar_rows(t)
    total = t.length_m
    lo = max(0.0, progress_hint_m - BACK_SEARCH_M)
    hi = min(total, progress_hint_m + search_m)
    last = len(s0) - 1
    i0 = min(max(bisect_right(s0, lo) - 1, 0), last)
    i1 = min(max(bisect_right(s0, hi) - 1, 0), last)
    best_d2 = math.inf
    s_best, bx, by = 0.0, 0.0, 0.0
    for i in range(i0, i1 + 1):
        x0, y0, th0, k = rows[i]
        ln = lengths[i]
        if abs(k) < 1e-15:
            # Straight piece: clamp the along-track coordinate.
            s_loc = min(max((x - x0) * math.cos(th0) + (y - y0) * math.sin(th0), 0.0), ln)
        else:
            # Arc: the polar angle of the point about the centre, clamped to the sweep.
            sgn = 1.0 if k > 0.0 else -1.0
            rho = 1.0 / abs(k)
            cx, cy = x0 - math.sin(th0) / k, y0 + math.cos(th0) / k
            rel = (sgn * (math.atan2(y - cy, x - cx) - (th0 - sgn * math.pi / 2))) % TWO_PI
            sweep = ln / rho
            if rel <= sweep:
                s_loc = rel * rho
            elif rel - sweep < TWO_PI - rel:
                s_loc = ln
            else:
                s_loc = 0.0
        s_loc = min(max(min(max(s_loc, lo - s0[i]), hi - s0[i]), 0.0), ln)
        px, py, _ = _pose(s0, lengths, rows, total, s0[i] + s_loc)
        d2 = (px - x) ** 2 + (py - y) ** 2
        if d2 < best_d2:
            best_d2, s_best, bx, by = d2, s0[i] + s_loc, px, py
    _, _, th = _pose(s0, lengths, rows, total, s_best)
    return s_best, -(x - bx) * math.sin(th) + (y - by) * math.cos(th)


def _heading_ahead(path: Followable, s_m: float) -> float:
    t = path.table
    s0, lengths, rows = _scalar_rows(t)
    return _pose(s0, lengths, rows, t.length_m, min(s_m, t.length_m))[2]


def course_command(
    path: Followable,
    x: float,
    y: float,
    theta: float,
    speed_mps: float,
    lookahead_s: float = DEFAULT_LOOKAHEAD_S,
    progress_hint_m: float = 0.0,
    search_m: float | None = None,
) -> tuple[float, float]:
    """(commanded course rad, progress m) for a vehicle at (x, y, theta) following `path`.

    `theta` is accepted for symmetry with the vehicle state; the command is an
    absolute course, so the vehicle's own course loop closes the heading error.
    Beyond the end of the path the end heading is held.
    """
    v = max(float(speed_mps), 0.0)
    window = search_m if search_m is not None else max(300.0, 20.0 * v)
    s, e = project(path, float(x), float(y), float(progress_hint_m), window)
    ff = _heading_ahead(path, s + v * max(lookahead_s, 0.0))
    ell = max(v * max(MIN_XTRACK_S, XTRACK_FACTOR * lookahead_s), 1.0)
    del theta
    return (ff - math.atan(e / ell) + math.pi) % TWO_PI - math.pi, s


def lookahead_point(path: Followable, progress_m: float, distance_m: float) -> tuple[float, float]:
    """The point `distance_m` ahead of `progress_m` on the path (extended straight past its end)."""
    t = path.table
    s = progress_m + distance_m
    if s <= t.length_m:
        px, py, _ = t.pose_at(s)
        return float(px), float(py)
    ex, ey, eth = t.end_pose()
    extra = s - t.length_m
    return ex + extra * float(np.cos(eth)), ey + extra * float(np.sin(eth))
