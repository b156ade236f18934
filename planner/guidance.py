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
import weakref
from bisect import bisect_right
from typing import Protocol

import numpy as np

from planner.geometry.dubins import PieceTable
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
    """Anything with a PieceTable (avoid.SafePath, dubins.DubinsPath of planner.geometry)."""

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


class _Track:
    """A PieceTable's pieces as plain floats with the per-piece constants `project` needs.

    Built once per table (weakly cached); the same expressions as the per-call
    maths they replace, so the results are bit-for-bit those of the plain code.
    """

    __slots__ = ("__weakref__", "arc", "cos0", "last", "lengths", "rows", "s0", "sin0", "total")

    def __init__(self, t: PieceTable) -> None:
        self.s0, self.lengths, self.rows = _scalar_rows(t)
        self.total = t.length_m
        self.last = len(self.s0) - 1
        self.cos0 = [math.cos(r[2]) for r in self.rows]
        self.sin0 = [math.sin(r[2]) for r in self.rows]
        # Arcs: (sgn, rho, cx, cy, start angle about the centre, sweep); None for a line.
        self.arc: list[tuple[float, float, float, float, float, float] | None] = []
        for (x0, y0, th0, k), ln in zip(self.rows, self.lengths, strict=True):
            if abs(k) < 1e-15:
                self.arc.append(None)
                continue
            sgn = 1.0 if k > 0.0 else -1.0
            rho = 1.0 / abs(k)
            cx, cy = x0 - math.sin(th0) / k, y0 + math.cos(th0) / k
            self.arc.append((sgn, rho, cx, cy, th0 - sgn * math.pi / 2, ln / rho))

    # The builtins min/max are spelled out below as conditional expressions with their
    # exact semantics (max(a, b) is `b if b > a else a`, min(a, b) is `b if b < a else a`,
    # NaN and signed zeros included): the same values, without a call each.

    def pose(self, s: float) -> tuple[float, float, float]:
        """`_pose` of this table."""
        s = 0.0 if s < 0.0 else s
        total = self.total
        s = total if total < s else s
        s0 = self.s0
        i = bisect_right(s0, s) - 1
        i = 0 if i < 0 else i
        last = self.last
        i = last if last < i else i
        ds = s - s0[i]
        ds = 0.0 if ds < 0.0 else ds
        ln = self.lengths[i]
        ds = ln if ln < ds else ds
        x, y, th, k = self.rows[i]
        th1 = th + k * ds
        wrapped = (th1 + math.pi) % TWO_PI - math.pi
        if abs(k) < 1e-15:
            return x + ds * self.cos0[i], y + ds * self.sin0[i], wrapped
        return (
            x + (math.sin(th1) - self.sin0[i]) / k,
            y - (math.cos(th1) - self.cos0[i]) / k,
            wrapped,
        )

    def heading(self, s: float) -> float:
        """The heading of `pose(s)` alone."""
        s = 0.0 if s < 0.0 else s
        total = self.total
        s = total if total < s else s
        s0 = self.s0
        i = bisect_right(s0, s) - 1
        i = 0 if i < 0 else i
        last = self.last
        i = last if last < i else i
        ds = s - s0[i]
        ds = 0.0 if ds < 0.0 else ds
        ln = self.lengths[i]
        ds = ln if ln < ds else ds
        row = self.rows[i]
        th1 = row[2] + row[3] * ds
        return (th1 + math.pi) % TWO_PI - math.pi


_TRACKS: weakref.WeakKeyDictionary[PieceTable, _Track] = weakref.WeakKeyDictionary()


def _track(path: Followable) -> _Track:
    t = path.table
    tr = _TRACKS.get(t)
    if tr is None:
        tr = _TRACKS[t] = _Track(t)
    return tr


def project(
    path: Followable, x: float, y: float, progress_hint_m: float = 0.0, search_m: float = 300.0
) -> tuple[float, float]:
    """(progress_m, signed cross-track metres, left positive) of the nearest point.

    Only pieces overlapping [hint - BACK_SEARCH_M, hint + search_m] are examined
    (usually one to three). Plain-float maths: this runs for every vehicle at
    every physics step, where numpy's per-call cost would dominate.
    """
    return _project(_track(path), x, y, progress_hint_m, search_m)


def _project(
    tr: _Track, x: float, y: float, progress_hint_m: float, search_m: float
) -> tuple[float, float]:
    s0, lengths, rows, arcs = tr.s0, tr.lengths, tr.rows, tr.arc
    lo = progress_hint_m - BACK_SEARCH_M
    lo = lo if lo > 0.0 else 0.0
    hi = progress_hint_m + search_m
    total = tr.total
    hi = hi if hi < total else total
    last = tr.last
    i0 = bisect_right(s0, lo) - 1
    i0 = 0 if i0 < 0 else i0
    i0 = last if last < i0 else i0
    i1 = bisect_right(s0, hi) - 1
    i1 = 0 if i1 < 0 else i1
    i1 = last if last < i1 else i1
    best_d2 = math.inf
    s_best, bx, by, bth = 0.0, 0.0, 0.0, 0.0
    pose = tr.pose
    for i in range(i0, i1 + 1):
        ln = lengths[i]
        arc = arcs[i]
        if arc is None:
            # Straight piece: clamp the along-track coordinate.
            x0, y0, _, _ = rows[i]
            s_loc = (x - x0) * tr.cos0[i] + (y - y0) * tr.sin0[i]
            s_loc = 0.0 if s_loc < 0.0 else s_loc
            s_loc = ln if ln < s_loc else s_loc
        else:
            # Arc: the polar angle of the point about the centre, clamped to the part of the
            # sweep inside the window [lo, hi] (on a circle, the nearer point is the one
            # nearer in angle; clamping to the whole sweep first would pick the far end of
            # a nearly closed arc and then the window's edge, not its near start).
            sgn, rho, cx, cy, start, _ = arc
            rel = (sgn * (math.atan2(y - cy, x - cx) - start)) % TWO_PI
            a_s = lo - s0[i]  # the window on this piece, [a_s, b_s] metres of arc
            a_s = 0.0 if a_s < 0.0 else a_s
            b_s = hi - s0[i]
            b_s = ln if ln < b_s else b_s
            a, b = a_s / rho, b_s / rho
            if a <= rel <= b:
                s_loc = rel * rho
            elif (rel - b) % TWO_PI < (a - rel) % TWO_PI:
                s_loc = b_s
            else:
                s_loc = a_s
        # min(max(min(max(s_loc, lo - s0), hi - s0), 0), ln)
        start_i = s0[i]
        bound = lo - start_i
        s_loc = bound if bound > s_loc else s_loc
        bound = hi - start_i
        s_loc = bound if bound < s_loc else s_loc
        s_loc = 0.0 if s_loc < 0.0 else s_loc
        s_loc = ln if ln < s_loc else s_loc
        px, py, pth = pose(start_i + s_loc)
        d2 = (px - x) ** 2 + (py - y) ** 2
        if d2 < best_d2:
            best_d2, s_best, bx, by, bth = d2, start_i + s_loc, px, py, pth
    if best_d2 == math.inf:  # empty window (a hint past the end) or a NaN position
        bth = tr.heading(s_best)
    return s_best, -(x - bx) * math.sin(bth) + (y - by) * math.cos(bth)


def _heading_ahead(path: Followable, s_m: float) -> float:
    tr = _track(path)
    return tr.heading(min(s_m, tr.total))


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
    v = float(speed_mps)
    v = 0.0 if v < 0.0 else v
    if search_m is None:
        window = 20.0 * v
        window = window if window > 300.0 else 300.0
    else:
        window = search_m
    tr = _track(path)
    s, e = _project(tr, float(x), float(y), float(progress_hint_m), window)
    la = 0.0 if lookahead_s < 0.0 else lookahead_s
    ahead = s + v * la
    ahead = tr.total if tr.total < ahead else ahead
    ff = tr.heading(ahead)
    xt = XTRACK_FACTOR * lookahead_s
    xt = xt if xt > MIN_XTRACK_S else MIN_XTRACK_S
    ell = v * xt
    ell = 1.0 if ell < 1.0 else ell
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
