"""The assignment is optimal against brute force on small random matrices, both ways."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.assign import assign
from planner.reward import NEVER


@st.composite
def reward_matrices(draw: st.DrawFn) -> np.ndarray:
    n = draw(st.integers(1, 5))
    k = draw(st.integers(1, 5))
    vals = draw(
        st.lists(
            st.one_of(st.floats(-1.5, 1.0, allow_nan=False), st.just(NEVER)),
            min_size=n * k,
            max_size=n * k,
        )
    )
    return np.array(vals, dtype=np.float64).reshape(n, k)


def brute_force(r: np.ndarray) -> tuple[int, float]:
    """Best (number of feasible pairs, total reward) over every matching, lexicographically."""
    n, k = r.shape
    best = (0, 0.0)
    m = min(n, k)
    for rows in itertools.combinations(range(n), m):
        for cols in itertools.permutations(range(k), m):
            pairs = [(i, j) for i, j in zip(rows, cols, strict=True) if np.isfinite(r[i, j])]
            score = (len(pairs), sum(r[i, j] for i, j in pairs))
            if score[0] > best[0] or (score[0] == best[0] and score[1] > best[1] + 1e-12):
                best = score
    return best


@settings(max_examples=150, deadline=None)
@given(reward_matrices())
def test_assignment_equals_brute_force(r: np.ndarray) -> None:
    out = assign(r)
    assert out.shape == (r.shape[0],)
    chosen = [(i, int(j)) for i, j in enumerate(out) if j >= 0]
    # A matching: no column twice, never an infeasible pair.
    assert len({j for _, j in chosen}) == len(chosen)
    assert all(np.isfinite(r[i, j]) for i, j in chosen)
    count, total = brute_force(r)
    assert len(chosen) == count
    assert abs(sum(r[i, j] for i, j in chosen) - total) < 1e-9
