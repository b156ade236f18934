"""The plain-float fast paths of planner.guidance agree with the vectorised path maths.

guidance evaluates paths with `math` instead of numpy (it runs for every
vehicle at every physics step); these pin it to PieceTable.pose_at and to a
brute-force nearest point, so a speed-up can never change where a UAV flies.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from planner import guidance
from planner.geometry.dubins import Piece, PieceTable

curv = st.sampled_from([0.0, 1e-16, 1 / 80.0, -1 / 80.0, 1 / 300.0, -1 / 1500.0])
pieces_spec = st.lists(
    st.tuples(curv, st.floats(1.0, 800.0)).filter(lambda p: abs(p[0]) * p[1] < 6.0),
    min_size=1,
    max_size=6,
)
"""Arcs shorter than a full turn (a full-turn arc's start and end coincide)."""


class _Path:
    def __init__(self, table: PieceTable) -> None:
        self.table = table


def _table(spec: list[tuple[float, float]]) -> PieceTable:
    pieces, x, y, th = [], 10.0, -20.0, 0.3
    for k, ln in spec:
        pieces.append(Piece(x, y, th, k, ln))
        x, y, th = pieces[-1].end_pose()
    return PieceTable(tuple(pieces))


@settings(max_examples=100, deadline=None)
@given(pieces_spec, st.lists(st.floats(-50.0, 5000.0), min_size=1, max_size=20))
def test_scalar_pose_matches_pose_at(spec: list[tuple[float, float]], queries: list[float]) -> None:
    t = _table(spec)
    s0, lengths, rows = guidance._scalar_rows(t)
    # Piece boundaries are where an off-by-one would show.
    for s in [*queries, *s0, t.length_m]:
        vx, vy, vth = (float(np.asarray(v)) for v in t.pose_at(s))
        sx, sy, sth = guidance._pose(s0, lengths, rows, t.length_m, s)
        assert math.isclose(sx, vx, rel_tol=1e-12, abs_tol=1e-9)
        assert math.isclose(sy, vy, rel_tol=1e-12, abs_tol=1e-9)
        assert abs(math.remainder(sth - vth, 2 * math.pi)) < 1e-12


@settings(max_examples=100, deadline=None)
@given(
    pieces_spec,
    st.floats(0.0, 1.0),
    st.floats(-60.0, 60.0),
    st.floats(-60.0, 60.0),
)
# Nearly closed arcs (about 0.93 of a turn), the vehicle beside their start: the arc's
# far end is the nearest point of the whole arc, but outside the window.
@example(spec=[(0.0125, 465.0)], frac=0.0, dx=-19.0, dy=0.0)
@example(spec=[(-0.0125, 468.0)], frac=0.0, dx=-13.0, dy=-12.0)
def test_projection_finds_the_nearest_point_near_the_hint(
    spec: list[tuple[float, float]], frac: float, dx: float, dy: float
) -> None:
    t = _table(spec)
    s_true = frac * t.length_m
    px, py, _ = (float(np.asarray(v)) for v in t.pose_at(s_true))
    x, y = px + dx, py + dy
    hint = max(s_true - 2.0, 0.0)
    s, e = guidance.project(_Path(t), x, y, hint, 300.0)
    lo, hi = max(0.0, hint - guidance.BACK_SEARCH_M), min(t.length_m, hint + 300.0)
    assert lo - 1e-9 <= s <= hi + 1e-9
    # No sampled point of the searched window is nearer than the projection.
    grid = np.linspace(lo, hi, 4001)
    gx, gy, _ = t.pose_at(grid)
    nearest = float(np.min(np.hypot(gx - x, gy - y)))
    qx, qy, qth = (float(np.asarray(v)) for v in t.pose_at(s))
    assert math.hypot(qx - x, qy - y) <= nearest + 1e-6
    # The cross-track error is the signed lateral offset from that point.
    assert e == pytest.approx(-(x - qx) * math.sin(qth) + (y - qy) * math.cos(qth), abs=1e-9)
