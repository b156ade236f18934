"""The planner's fast rule paths decide exactly what the plain formulas decide.

- `hold_due_s` (one vehicle, Python floats) equals max(0, rule 1, rule 4) of the
  vectorised functions;
- `hold_is_safe` and `hold_is_far` accept a far hold without the full test: the
  answer equals the full test's (straight run at R_min from every zone, a clear turning circle);
- `rule2_confirm` keeps the result a matching exactly as the one-by-one rule does;
- `next_targets` is the first untaken target in distance order.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.exits import distance_order, exit_headings, next_headings, next_targets
from planner.geometry.primitives import segment_point_distance, turning_centres
from planner.rules import (
    RuleSet,
    hold_due_s,
    hold_is_far,
    hold_is_safe,
    rule1_hold_s,
    rule2_confirm,
    rule4_hold_s,
)

seeds = st.integers(0, 2**32 - 1)


def full_hold_test(x, y, course, speed, hold, r_min, z):
    """hold_is_safe written with the planner.geometry.primitives helpers (its definition)."""
    length = speed * hold
    bx, by = x + length * np.cos(course), y + length * np.sin(course)
    seg = segment_point_distance(
        x[:, None], y[:, None], bx[:, None], by[:, None], z[None, :, 0], z[None, :, 1]
    ) - (z[None, :, 2] + r_min[:, None])
    circle = np.zeros(x.shape[0], dtype=bool)
    for side in (1.0, -1.0):
        cx, cy = turning_centres(bx, by, course, r_min, side)
        d = np.hypot(cx[:, None] - z[None, :, 0], cy[:, None] - z[None, :, 1])
        circle |= (d >= z[None, :, 2] + r_min[:, None]).all(axis=1)
    return (seg >= 0.0).all(axis=1) & circle


@settings(max_examples=300, deadline=None)
@given(seeds, st.sampled_from([800.0, 3000.0, 20000.0]))
def test_hold_is_safe_equals_the_full_test(seed, span) -> None:
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 7)), int(rng.integers(1, 8))
    args = (
        rng.uniform(0, span, n),
        rng.uniform(0, span, n),
        rng.uniform(-4, 4, n),
        rng.uniform(15, 30, n),
        rng.uniform(0, 40, n) * (rng.random(n) > 0.1),
        rng.uniform(40, 120, n),
    )
    z = np.column_stack([rng.uniform(0, span, m), rng.uniform(0, span, m), rng.uniform(50, 500, m)])
    np.testing.assert_array_equal(hold_is_safe(*args, z), full_hold_test(*args, z))


def test_a_hold_into_a_zone_is_refused_and_one_far_away_accepted() -> None:
    zones = np.array([[1000.0, 0.0, 200.0]])
    one = np.ones(1)
    towards = hold_is_safe(
        np.zeros(1), np.zeros(1), np.zeros(1), 25 * one, 30 * one, 60 * one, zones
    )
    away = hold_is_safe(
        np.zeros(1), np.zeros(1), math.pi * one, 25 * one, 30 * one, 60 * one, zones
    )
    assert towards.tolist() == [False] and away.tolist() == [True]


@settings(max_examples=400, deadline=None)
@given(
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.one_of(st.just(math.nan), st.floats(-1.0, 60.0)),
    st.floats(0.0, 40.0),
    st.floats(10.0, 200.0),
    st.floats(0.0, 4.0),
    st.floats(0.0, 30.0),
)
def test_hold_due_s_is_the_max_of_rules_1_and_4(
    r1, r4, inside, since, v, r, radii, reentry
) -> None:
    rs = RuleSet(rule1=r1, rule4=r4, hold_turn_radii=radii, reentry_s=reentry)
    a, ins, si = np.array([3]), np.array([inside]), np.array([since])
    hold = np.zeros(1)
    if r1:
        hold = np.maximum(hold, rule1_hold_s(a, a, ins, si, np.array([v]), np.array([r]), radii))
    if r4:
        hold = np.maximum(hold, rule4_hold_s(a, a, ins, si, reentry))
    assert hold_due_s(inside, since, v, r, rs) == float(hold[0])


def rule2_one_by_one(prev, short, long):
    out = short.copy()
    for i in np.flatnonzero((prev >= 0) & (short != prev) & (long == prev)):
        if not (out == prev[i]).any():
            out[i] = prev[i]
    return out


@settings(max_examples=300, deadline=None)
@given(seeds)
def test_rule2_confirm_matches_the_one_by_one_rule(seed) -> None:
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(1, 8)), int(rng.integers(1, 6))
    prev, short, long = (rng.integers(-1, k, n).astype(np.int64) for _ in range(3))
    np.testing.assert_array_equal(
        rule2_confirm(prev, short, long), rule2_one_by_one(prev, short, long)
    )


@settings(max_examples=300, deadline=None)
@given(seeds, st.booleans())
def test_next_targets_is_the_first_untaken_in_distance_order(seed, grid) -> None:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 40))
    xy = rng.uniform(0, 1000, (k, 2))
    if grid:
        xy = np.round(xy / 300.0) * 300.0  # equal distances: ties by index
    order = distance_order(xy)
    taken = rng.random(k) < rng.random()
    got = next_targets(order, taken)
    for j in range(k):
        others = [int(c) for c in order[j]]
        free = [c for c in others if not taken[c]]
        assert got[j] == (free[0] if free else others[0] if others else -1)
    if k >= 2:
        vxy = rng.uniform(0, 1000, (3, 2))
        full = exit_headings(xy, order, taken, vxy)
        np.testing.assert_array_equal(
            np.broadcast_to(next_headings(xy, order, taken), full.shape), full
        )


@settings(max_examples=300, deadline=None)
@given(seeds, st.sampled_from([800.0, 3000.0, 20000.0]))
def test_hold_is_far_only_accepts_holds_the_full_test_accepts(seed, span) -> None:
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 7)), int(rng.integers(0, 8))
    x, y = rng.uniform(0, span, n), rng.uniform(0, span, n)
    course, v = rng.uniform(-4, 4, n), rng.uniform(15, 30, n)
    hold, r = rng.uniform(0, 40, n), rng.uniform(40, 120, n)
    z = np.column_stack([rng.uniform(0, span, m), rng.uniform(0, span, m), rng.uniform(50, 500, m)])
    full = full_hold_test(x, y, course, v, hold, r, z) if m else np.ones(n, dtype=bool)
    for i in range(n):
        if hold_is_far(float(x[i]), float(y[i]), float(v[i] * hold[i]), float(r[i]), z.tolist()):
            assert full[i]
