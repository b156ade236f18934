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

from typing import Protocol

import numpy as np

from planner.dubins import PieceTable
from planner.kinematics import ArduPlaneLike, IdealDubins
from planner.units import wrap_pi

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


def project(
    path: Followable, x: float, y: float, progress_hint_m: float = 0.0, search_m: float = 300.0
) -> tuple[float, float]:
    """(progress_m, signed cross-track metres, left positive) of the nearest point.

    Only pieces overlapping [hint - BACK_SEARCH_M, hint + search_m] are examined.
    """
    t = path.table
    lo = max(0.0, progress_hint_m - BACK_SEARCH_M)
    hi = min(t.length_m, progress_hint_m + search_m)
    i0 = int(t.piece_index(lo))
    i1 = int(t.piece_index(hi))
    idx = np.arange(i0, i1 + 1)
    s0, ln, k = t.s0_m[idx], t.lengths[idx], t.kappa[idx]
    x0, y0, th0 = t.x0[idx], t.y0[idx], t.th0[idx]
    straight = np.abs(k) < 1e-15
    # Straight pieces: clamp the along-track coordinate.
    along = (x - x0) * np.cos(th0) + (y - y0) * np.sin(th0)
    s_line = np.clip(along, 0.0, ln)
    # Arcs: the polar angle of the point about the centre, clamped to the sweep.
    ks = np.where(straight, 1.0, k)
    sgn = np.sign(ks)
    rho = 1.0 / np.abs(ks)
    cx, cy = x0 - np.sin(th0) / ks, y0 + np.cos(th0) / ks
    phi0 = th0 - sgn * np.pi / 2
    rel = np.mod(sgn * (np.arctan2(y - cy, x - cx) - phi0), 2.0 * np.pi)
    sweep = ln / rho
    past_end = rel - sweep
    before_start = 2.0 * np.pi - rel
    s_arc = np.where(rel <= sweep, rel * rho, np.where(past_end < before_start, ln, 0.0))
    s_loc = np.clip(np.where(straight, s_line, s_arc), lo - s0, hi - s0)
    s_loc = np.clip(s_loc, 0.0, ln)
    px, py, _ = t.pose_at(s0 + s_loc)
    d2 = (px - x) ** 2 + (py - y) ** 2
    best = int(np.argmin(d2))
    s_best = float(s0[best] + s_loc[best])
    _, _, th = t.pose_at(s_best)
    e = -(x - float(px[best])) * np.sin(float(th)) + (y - float(py[best])) * np.cos(float(th))
    return s_best, float(e)


def _heading_ahead(path: Followable, s_m: float) -> float:
    t = path.table
    _, _, th = t.pose_at(min(s_m, t.length_m))
    return float(th)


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
    s, e = project(path, x, y, progress_hint_m, window)
    ff = _heading_ahead(path, s + v * max(lookahead_s, 0.0))
    ell = max(v * max(MIN_XTRACK_S, XTRACK_FACTOR * lookahead_s), 1.0)
    course = float(wrap_pi(ff - np.arctan(e / ell)))
    del theta
    return course, s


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
