"""Rectangular assignment: N < K, N = K, N > K, infeasible pairs, backup rounds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from planner.assign import assign, assign_rounds
from planner.errors import MatrixError
from planner.reward import NEVER


def test_square_assignment_maximises_total_reward() -> None:
    r = np.array([[1.0, 0.9], [0.95, 0.1]])
    # Greedy by row would give 0 -> 0, 1 -> 1 (1.1); optimal is 0 -> 1, 1 -> 0 (1.85).
    assert assign(r).tolist() == [1, 0]


def test_fewer_vehicles_than_targets_every_vehicle_gets_a_target() -> None:
    r = np.array([[0.1, 0.5, 0.3, -0.2], [0.6, 0.7, -1.0, 0.0]])
    out = assign(r)
    assert out.tolist() == [1, 0]  # 0.5 + 0.6 = 1.1 > 0.3 + 0.7


def test_more_vehicles_than_targets_one_round_leaves_extras_free() -> None:
    r = np.array([[0.1], [0.9], [0.5]])
    assert assign(r).tolist() == [-1, 0, -1]


def test_infeasible_pairs_are_never_assigned_even_when_they_pay_most_in_total() -> None:
    r = np.array([[NEVER, 0.2], [0.1, NEVER], [NEVER, NEVER]])
    assert assign(r).tolist() == [1, 0, -1]
    # A vehicle whose only feasible target is taken by a better-placed one gets nothing
    # rather than an infeasible pair, but cardinality is preferred over total reward.
    r2 = np.array([[1.0, NEVER], [-0.9, -1.0]])
    assert assign(r2).tolist() == [0, 1]


def test_empty_and_all_infeasible_matrices() -> None:
    assert assign(np.zeros((0, 3))).tolist() == []
    assert assign(np.zeros((2, 0))).tolist() == [-1, -1]
    assert assign(np.full((2, 2), NEVER)).tolist() == [-1, -1]


def test_bad_reward_matrices_raise() -> None:
    with pytest.raises(MatrixError, match="NaN"):
        assign(np.array([[np.nan]]))
    with pytest.raises(MatrixError, match=r"\+inf"):
        assign(np.array([[np.inf]]))
    with pytest.raises(MatrixError, match="float"):
        assign(np.array([[1]]))


def test_backup_rounds_place_every_extra_vehicle_with_repriced_rewards() -> None:
    r = np.array([[0.9, 0.1], [0.8, 0.2], [0.7, 0.3], [0.1, 0.0]])
    seen: list[tuple[list[int], list[int]]] = []

    def backup(rows: np.ndarray, current: np.ndarray) -> np.ndarray:
        seen.append((rows.tolist(), current.tolist()))
        # Re-priced: a target already covered is worth half.
        covered = np.isin(np.arange(2), current[current >= 0])
        return np.where(covered[None, :], 0.5, 1.0) * r[rows]

    out = assign_rounds(r, backup)
    assert (out >= 0).all()
    # Round 1: 0.9 + 0.3 is the best pair; the backup round sees that assignment.
    assert seen == [([1, 3], [0, -1, 1, -1])]
    # Backups re-priced at half: 1 -> 0 (0.4) + 3 -> 1 (0.0) beats 0.1 + 0.05.
    assert out.tolist() == [0, 0, 1, 1]


def test_backup_rounds_stop_when_nothing_is_feasible() -> None:
    r = np.array([[0.5], [0.4]])

    def backup(rows: np.ndarray, current: np.ndarray) -> np.ndarray:
        return np.full((rows.size, 1), NEVER)

    assert assign_rounds(r, backup).tolist() == [0, -1]


def _reference(r: np.ndarray) -> tuple[int, float]:
    """(feasible pairs, their total) of scipy's solve over every column, infeasible priced
    far below any feasible total: what `assign` must reach."""
    feasible = np.isfinite(r)
    if not feasible.any():
        return 0, 0.0
    vals = r[feasible]
    sentinel = vals.min() - (np.ptp(vals) + np.abs(vals).max() + 1.0) * (min(r.shape) + 1)
    rows, cols = linear_sum_assignment(np.where(feasible, r, sentinel), maximize=True)
    ok = feasible[rows, cols]
    return int(ok.sum()), float(r[rows[ok], cols[ok]].sum())


def test_rows_that_agree_on_the_columns_each_get_one_of_the_best() -> None:
    # Every row sees the same column values (a shared bonus with no spread between rows):
    # exactly the N best columns are needed, and each row must get one of them.
    n, k = 10, 40
    r = np.tile(np.arange(k, dtype=np.float64), (n, 1)) + 1e-3 * np.arange(n)[:, None]
    out = assign(r)
    assert sorted(out.tolist()) == list(range(k - n, k))


@settings(max_examples=300, deadline=None)
@given(
    n=st.integers(1, 12),
    extra=st.integers(0, 60),
    seed=st.integers(0, 2**32 - 1),
    bonus=st.sampled_from([0.0, 1.0, 30.0]),
    infeasible=st.sampled_from([0.0, 0.1, 0.5]),
)
def test_wide_matrices_reach_the_optimum_of_a_solve_over_every_column(
    n: int, extra: int, seed: int, bonus: float, infeasible: float
) -> None:
    # Wide matrices drop the columns no optimal matching needs before scipy's solve. With
    # a column bonus every row shares ('fresh''s staleness term) most columns are dropped;
    # the matching must still be optimal, in feasible pairs first and then in total.
    # Sizes span both sides of FILTER_MIN_ENTRIES.
    rng = np.random.default_rng(seed)
    k = n + extra
    r = rng.normal(size=(n, k)) + bonus * rng.random(k)[None, :]
    r = np.round(r, 1)  # ties, where a careless strict/non-strict filter would slip
    r[rng.random((n, k)) < infeasible] = NEVER
    out = assign(r)
    used = out[out >= 0]
    assert len(set(used.tolist())) == used.size
    assert all(np.isfinite(r[i, c]) for i, c in enumerate(out.tolist()) if c >= 0)
    pairs, total = _reference(r)
    assert used.size == pairs
    assert sum(r[i, c] for i, c in enumerate(out.tolist()) if c >= 0) == pytest.approx(total)
