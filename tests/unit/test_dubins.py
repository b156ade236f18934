"""Dubins paths: pinned cases (CCC included), batching, sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.geometry.dubins import (
    WORDS,
    DubinsPath,
    dubins_lengths,
    dubins_shortest,
    dubins_word_lengths,
    shortest_path,
)


def test_straight_ahead_goal_is_a_straight_line() -> None:
    p = shortest_path((0.0, 0.0, 0.0), (500.0, 0.0, 0.0), 50.0)
    assert p.length_m == pytest.approx(500.0, abs=1e-9)
    assert p.seg_lengths_m[0] == pytest.approx(0.0, abs=1e-9)
    assert p.seg_lengths_m[2] == pytest.approx(0.0, abs=1e-9)


def test_half_turn_to_parallel_lane_is_one_semicircle() -> None:
    # Goal 2r to the left, facing back: a single left semicircle (LSL with S = 0).
    r = 40.0
    p = shortest_path((0.0, 0.0, 0.0), (0.0, 2 * r, math.pi), r)
    assert p.length_m == pytest.approx(math.pi * r, rel=1e-12)
    assert p.word[0] == "L"


def test_rsl_hand_computed_length() -> None:
    # Heading north from the origin to (4r, 2r) heading north: a right quarter turn
    # (centre (r, 0)), 2r straight east, a left quarter turn (centre (3r, 2r)).
    r = 10.0
    q = shortest_path((0.0, 0.0, math.pi / 2), (4 * r, 2 * r, math.pi / 2), r)
    assert q.word == "RSL"
    assert q.length_m == pytest.approx(math.pi * r + 2 * r, rel=1e-12)
    assert q.seg_lengths_m == pytest.approx((math.pi * r / 2, 2 * r, math.pi * r / 2))


def test_lrl_pinned_close_goal_with_opposite_heading() -> None:
    # Start and goal 0.5r apart, heading east and west: a CCC word is optimal.
    r = 1.0
    start = (0.0, 0.0, 0.0)
    goal = (0.5, 0.0, math.pi)
    lengths = dubins_word_lengths(*start, *goal, r)
    k = int(np.argmin(lengths))
    assert WORDS[k] in ("RLR", "LRL")
    # Hand computation for RLR: right circles at (0,-1) and (0.5, 1); D = sqrt(0.25 + 4).
    d = math.sqrt(0.25 + 4.0)
    delta = math.acos(d / 4.0)
    # RLR length = r * (t + p + q) with middle arc p = pi + 2 delta and t + q = p - pi
    # (heading changes by -t + p - q = pi mod 2pi, here exactly pi: t + q = p - pi).
    p_mid = math.pi + 2.0 * delta
    rlr = r * (p_mid + (p_mid - math.pi))
    assert lengths[WORDS.index("RLR")] == pytest.approx(rlr, rel=1e-9)
    assert lengths[WORDS.index("LRL")] == pytest.approx(rlr, rel=1e-9)  # mirror image
    assert lengths.min() == pytest.approx(rlr, rel=1e-9)
    assert lengths[:4].min() > rlr + 0.1  # every CSC word is clearly longer


def test_ccc_is_chosen_and_absent_when_circles_far() -> None:
    r = 100.0
    lengths = dubins_word_lengths(0.0, 0.0, 0.0, 5000.0, 0.0, 0.0, r)
    assert np.isinf(lengths[4]) and np.isinf(lengths[5])
    assert np.isfinite(lengths[:4]).all()
    p = shortest_path((0.0, 0.0, 0.0), (30.0, 10.0, math.pi), r)
    assert p.word in ("RLR", "LRL")


def test_batched_lengths_broadcast_and_match_scalar() -> None:
    rng = np.random.default_rng(7)
    starts = rng.uniform(-500, 500, (5, 1, 3))
    goals = rng.uniform(-500, 500, (1, 9, 3))
    r = np.full((5, 1), 60.0)
    lengths = dubins_lengths(
        starts[..., 0],
        starts[..., 1],
        starts[..., 2],
        goals[..., 0],
        goals[..., 1],
        goals[..., 2],
        r,
    )
    assert lengths.shape == (5, 9)
    for i in range(5):
        for j in range(9):
            p = shortest_path(starts[i, 0], goals[0, j], 60.0)
            assert lengths[i, j] == pytest.approx(p.length_m, rel=1e-12)


def test_fast_shortest_agrees_with_all_word_table() -> None:
    rng = np.random.default_rng(3)
    s = rng.uniform(-200, 200, (400, 3))
    g = s + rng.uniform(-150, 150, (400, 3))
    length, word, seg = dubins_shortest(*s.T, *g.T, 50.0)
    table = dubins_word_lengths(*s.T, *g.T, 50.0)
    np.testing.assert_allclose(length, table.min(axis=-1), rtol=1e-9)
    np.testing.assert_allclose(seg.sum(axis=-1), length, rtol=1e-9)
    assert (table[np.arange(400), word] <= table.min(axis=-1) + 1e-9).all()


def test_sample_includes_both_ends_and_rejects_bad_step() -> None:
    p = DubinsPath((0.0, 0.0, 0.0), 10.0, "LSR", (5.0, 7.0, 3.0))
    xs, ys, ths = p.sample(1.0)
    assert (xs[0], ys[0], ths[0]) == (0.0, 0.0, 0.0)
    end = p.end_pose
    assert (xs[-1], ys[-1]) == pytest.approx(end[:2])
    with pytest.raises(ValueError):
        p.sample(0.0)


def test_pose_at_curvature_signs() -> None:
    p = DubinsPath((0.0, 0.0, 0.0), 10.0, "LSR", (5.0, 7.0, 3.0))
    assert p.curvature_at(1.0) == pytest.approx(0.1)
    assert p.curvature_at(8.0) == 0.0
    assert p.curvature_at(14.0) == pytest.approx(-0.1)
