"""Dubins invariants over hypothesis-generated poses (STYLE 13).

The independent reference is the classic closed form of Shkel & Lumelsky
(normalised distance d and angles alpha, beta), written here from the paper's
formulas rather than from planner.geometry.dubins' turning-circle construction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from planner.geometry.dubins import (
    WORDS,
    DubinsPath,
    dubins_word_lengths,
    dubins_word_segments,
    shortest_path,
)


def _m2p(a: float) -> float:
    m = a % (2 * math.pi)
    return 0.0 if m > 2 * math.pi - 1e-9 else m  # a full turn is no turn


def classic_word_lengths(
    x0: float, y0: float, th0: float, x1: float, y1: float, th1: float, r: float
) -> dict[str, float]:
    d = math.hypot(x1 - x0, y1 - y0) / r
    phi = math.atan2(y1 - y0, x1 - x0)
    a, b = _m2p(th0 - phi), _m2p(th1 - phi)
    sa, sb, ca, cb, cab = math.sin(a), math.sin(b), math.cos(a), math.cos(b), math.cos(a - b)
    out: dict[str, float] = {}
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= 0:
        t1 = math.atan2(cb - ca, d + sa - sb)
        out["LSL"] = _m2p(t1 - a) + math.sqrt(p2) + _m2p(b - t1)
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= 0:
        t1 = math.atan2(ca - cb, d - sa + sb)
        out["RSR"] = _m2p(a - t1) + math.sqrt(p2) + _m2p(t1 - b)
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        t0 = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2, p)
        out["LSR"] = _m2p(t0 - a) + p + _m2p(t0 - b)
    p2 = -2 + d * d + 2 * cab - 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        t0 = math.atan2(ca + cb, d - sa - sb) - math.atan2(2, p)
        out["RSL"] = _m2p(a - t0) + p + _m2p(b - t0)
    tmp = (6 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8
    if abs(tmp) <= 1:
        ph = math.atan2(ca - cb, d - sa + sb)
        p = _m2p(2 * math.pi - math.acos(tmp))
        t = _m2p(a - ph + _m2p(p / 2))
        out["RLR"] = t + p + _m2p(a - b - t + _m2p(p))
    tmp = (6 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8
    if abs(tmp) <= 1:
        ph = math.atan2(ca - cb, d + sa - sb)
        p = _m2p(2 * math.pi - math.acos(tmp))
        t = _m2p(-a - ph + p / 2)
        out["LRL"] = t + p + _m2p(_m2p(b) - a - t + _m2p(p))
    return {k: v * r for k, v in out.items()}


coord = st.floats(-400.0, 400.0, allow_nan=False)
near = st.floats(-120.0, 120.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
radius = st.floats(10.0, 150.0, allow_nan=False)


@st.composite
def pose_pairs(draw: st.DrawFn) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    x0, y0, th0 = draw(coord), draw(coord), draw(angle)
    if draw(st.booleans()):  # close pairs, where the CCC words live
        x1, y1 = x0 + draw(near), y0 + draw(near)
    else:
        x1, y1 = draw(coord), draw(coord)
    return (x0, y0, th0), (x1, y1, draw(angle))


def _angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


@settings(max_examples=150, deadline=None)
@given(pose_pairs(), radius)
def test_path_starts_and_ends_at_requested_poses(
    pair: tuple[tuple[float, float, float], tuple[float, float, float]], r: float
) -> None:
    start, goal = pair
    p = shortest_path(start, goal, r)
    x, y, th = p.pose_at(0.0)
    assert math.hypot(float(x) - start[0], float(y) - start[1]) < 1e-9
    assert _angle_diff(float(th), start[2]) < 1e-9
    ex, ey, eth = p.end_pose
    assert math.hypot(ex - goal[0], ey - goal[1]) < 1e-6 * max(1.0, r)
    assert _angle_diff(eth, goal[2]) < 1e-7


@settings(max_examples=150, deadline=None)
@given(pose_pairs(), radius)
def test_every_existing_word_reaches_the_goal(
    pair: tuple[tuple[float, float, float], tuple[float, float, float]], r: float
) -> None:
    start, goal = pair
    table = dubins_word_lengths(*start, *goal, r)
    segs = dubins_word_segments(*start, *goal, r)
    for k, word in enumerate(WORDS):
        if not np.isfinite(table[k]):
            continue
        p = DubinsPath(start, r, word, (float(segs[k, 0]), float(segs[k, 1]), float(segs[k, 2])))
        ex, ey, eth = p.end_pose
        assert math.hypot(ex - goal[0], ey - goal[1]) < 1e-6 * max(1.0, r), word
        assert _angle_diff(eth, goal[2]) < 1e-7, word


@settings(max_examples=150, deadline=None)
@given(pose_pairs(), radius, st.floats(0.5, 5.0))
def test_sampled_length_equals_computed_length(
    pair: tuple[tuple[float, float, float], tuple[float, float, float]], r: float, step: float
) -> None:
    start, goal = pair
    p = shortest_path(start, goal, r)
    xs, ys, _ = p.sample(step)
    chord_sum = float(np.hypot(np.diff(xs), np.diff(ys)).sum())
    # Chords under-measure arcs by at most L * step^2 / (24 r^2).
    tol = 1e-9 + p.length_m * step * step / (24.0 * r * r)
    assert p.length_m - tol - 1e-9 <= chord_sum <= p.length_m + 1e-9


@settings(max_examples=200, deadline=None)
@given(pose_pairs(), radius)
def test_no_word_shorter_than_chosen_and_matches_classic_formulas(
    pair: tuple[tuple[float, float, float], tuple[float, float, float]], r: float
) -> None:
    start, goal = pair
    p = shortest_path(start, goal, r)
    table = dubins_word_lengths(*start, *goal, r)
    assert p.length_m <= table.min() + 1e-9
    assert p.length_m == table[WORDS.index(p.word)]
    # The closed form's frame (angle of the start-goal line) is undefined for
    # coincident points; compare only where it is well conditioned.
    assume(math.hypot(goal[0] - start[0], goal[1] - start[1]) > 1e-3)
    classic = classic_word_lengths(*start, *goal, r)
    # Independent closed form: same optimum, and no classic word beats ours.
    assert p.length_m == pytest.approx(min(classic.values()), rel=1e-9, abs=1e-7)
    for word, length in classic.items():
        assert table[WORDS.index(word)] <= length + 1e-6 * max(1.0, length), word
