"""Forbidden-zone safety over hypothesis-generated zone fields (STYLE 13).

Fields have several zones, overlapping clusters, and targets and starts placed
close to zone edges (inside the inflation margin). For every pair: the batch
length is finite exactly when a path is returned, and equals its length; the
path, sampled every metre, never enters a true zone and keeps the required
clearance; it starts at the start pose (or, a little inside an orbit, at the orbit
point straight out from it); it ends at the goal pose with a clear loiter circle; and no safe
path is shorter than the unconstrained Dubins optimum from where it starts.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from planner.geometry.avoid import (
    ORBIT_SNAP_FRACTION,
    ORBIT_SNAP_OUT_M,
    AvoidanceMap,
    relaxed_margin,
    safe_loiter,
)
from planner.geometry.dubins import dubins_lengths
from planner.geometry.primitives import point_clearance, turning_centres

R = 80.0
coord = st.floats(0.0, 2500.0, allow_nan=False)
unit = st.floats(0.0, 1.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@st.composite
def zone_fields(draw: st.DrawFn) -> np.ndarray:
    rows = []
    for _ in range(draw(st.integers(1, 4))):
        x, y, rad = draw(coord), draw(coord), draw(st.floats(40.0, 300.0))
        rows.append((x, y, rad))
        if draw(st.booleans()):  # an overlapping neighbour
            a, frac = draw(angle), draw(st.floats(0.3, 1.1))
            rad2 = draw(st.floats(40.0, 250.0))
            rows.append(
                (x + frac * (rad + rad2) * math.cos(a), y + frac * (rad + rad2) * math.sin(a), rad2)
            )
    return np.array(rows)


def _push_out(p: tuple[float, float], zones: np.ndarray) -> tuple[float, float]:
    """Move a point radially out of the zones that contain it (a few passes)."""
    x, y = p
    for _ in range(12):
        cl = point_clearance(x, y, zones)
        j = int(np.argmin(cl))
        if cl[j] > 1.0:
            break
        dx, dy = x - zones[j, 0], y - zones[j, 1]
        n = math.hypot(dx, dy) or 1.0
        x = zones[j, 0] + (zones[j, 2] + 2.0) * (dx / n if n > 1e-9 else 1.0)
        y = zones[j, 1] + (zones[j, 2] + 2.0) * (dy / n if n > 1e-9 else 0.0)
    return x, y


@st.composite
def points(draw: st.DrawFn, zones: np.ndarray, count: int) -> np.ndarray:
    """Points outside the zones; some placed just outside a zone edge (within the margin)."""
    out: list[tuple[float, float]] = []
    for _ in range(count):
        if draw(st.booleans()):
            z = zones[draw(st.integers(0, len(zones) - 1))]
            a, gap = draw(angle), draw(st.floats(2.0, 2.5 * R))
            p = (z[0] + (z[2] + gap) * math.cos(a), z[1] + (z[2] + gap) * math.sin(a))
        else:
            p = (draw(coord), draw(coord))
        out.append(_push_out(p, zones))
    pts = np.array(out)
    assume((point_clearance(pts[:, 0], pts[:, 1], zones) > 1.0).all())
    return pts


@st.composite
def worlds(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    zones = draw(zone_fields())
    starts_xy = draw(points(zones, 2))
    starts = np.c_[starts_xy, [draw(angle), draw(angle)]]
    goals = draw(points(zones, 3))
    th = np.array([[draw(angle) for _ in range(3)] for _ in range(2)])
    return zones, starts, goals, th


def _required(c_start: np.ndarray, c_goal: np.ndarray) -> np.ndarray:
    """The weakest clearance the rules allow anywhere on a path, per zone."""
    return np.minimum(R, np.minimum(relaxed_margin(c_start, R), relaxed_margin(c_goal, R)))


@settings(max_examples=60, deadline=None)
@given(worlds())
def test_safe_paths_never_enter_zones_and_match_batch_lengths(
    world: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    zones, starts, goals, th = world
    amap = AvoidanceMap(zones)
    lengths = amap.lengths(starts, np.full(2, R), goals, th)
    planned = amap.onto_orbits(starts, np.full(2, R), np.full(2, R))  # where paths start
    free = dubins_lengths(
        planned[:, None, 0], planned[:, None, 1], planned[:, None, 2], goals[:, 0], goals[:, 1],
        th, R,
    )  # fmt: skip
    assert (lengths >= free - 1e-6).all()  # never shorter than the unconstrained optimum
    for i in range(2):
        for k in range(3):
            path = amap.path(starts[i], R, goals[k], th[i, k])
            assert (path is None) == np.isinf(lengths[i, k])
            if path is None:
                continue
            assert math.isclose(path.length_m, lengths[i, k], rel_tol=1e-6, abs_tol=1e-6)
            xs, ys, _ = path.sample(1.0)
            cl = point_clearance(xs, ys, zones).min(axis=0)
            assert (cl > 0.0).all()
            need = _required(
                point_clearance(starts[i, 0], starts[i, 1], zones),
                point_clearance(goals[k, 0], goals[k, 1], zones),
            )
            assert (cl >= need - 1e-6).all()
            assert path.min_clearance_m(zones) >= need.min() - 1e-6
            ex, ey, eth = path.end_pose
            assert math.hypot(ex - goals[k, 0], ey - goals[k, 1]) < 1e-6
            assert abs(math.remainder(eth - th[i, k], 2 * math.pi)) < 1e-6
            # It starts at the start pose, or, for a start a little inside an orbit, at the
            # orbit point straight out from it (`onto_orbits`), with the same heading.
            sx, sy, sth = path.start_pose
            fx, fy, fth = planned[i]
            assert math.hypot(sx - fx, sy - fy) < 1e-9 and fth == starts[i, 2]
            assert abs(math.remainder(sth - fth, 2 * math.pi)) < 1e-9
            moved = math.hypot(fx - starts[i, 0], fy - starts[i, 1])
            assert moved <= ORBIT_SNAP_FRACTION * R + ORBIT_SNAP_OUT_M + 1e-9
            # Loiter invariant at the end pose: a turning circle clear of every zone.
            gaps = [
                (np.hypot(cx - zones[:, 0], cy - zones[:, 1]) - zones[:, 2] - R).min()
                for cx, cy in (turning_centres(ex, ey, eth, R, d) for d in (1.0, -1.0))
            ]
            assert max(gaps) > 0.0


@settings(max_examples=40, deadline=None)
@given(worlds())
def test_paths_are_continuous_and_flyable(
    world: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    zones, starts, goals, th = world
    amap = AvoidanceMap(zones)
    path = amap.path(starts[0], R, goals[0], th[0, 0])
    if path is None:
        return
    xs, ys, ths = path.sample(0.5)
    steps = np.hypot(np.diff(xs), np.diff(ys))
    assert steps.max(initial=0.0) <= 0.5 + 1e-6  # no jumps between pieces
    turn = np.abs(np.angle(np.exp(1j * np.diff(ths))))
    assert turn.max(initial=0.0) <= 0.5 / R + 1e-6  # curvature never above 1 / r_min
    assert (np.abs(path.curvature_at(np.linspace(0, path.length_m, 200))) <= 1 / R + 1e-12).all()


@settings(max_examples=40, deadline=None)
@given(zone_fields(), coord, coord, angle)
def test_safe_loiter_is_clear_whenever_returned(
    zones: np.ndarray, x: float, y: float, th: float
) -> None:
    if point_clearance(x, y, zones).min() <= 0.0:
        assert safe_loiter((x, y, th), R, zones) is None
        return
    loiter = safe_loiter((x, y, th), R, zones)
    if loiter is not None:
        xs, ys, _ = loiter.sample(1.0)
        assert point_clearance(xs, ys, zones).min() > 0.0
        assert loiter.min_clearance_m(zones) > 0.0
