"""Rectangular linear sum assignment (paper eqs 16-19) with scipy, direction: MAXIMISE.

`assign(r)` solves one round: every row (vehicle) gets at most one column
(target), every column at most one row, the total reward is maximal, and an
infeasible pair (reward -inf, `reward.NEVER`) is never chosen. Among all
matchings it first maximises the number of feasible pairs (eq 18 asks every
vehicle to be assigned when it can be) and then the total reward: infeasible
entries are replaced by a sentinel far below any feasible total and the pairs
that land on it are dropped.

N > K (more vehicles than targets): `assign_rounds` runs further rounds for
the vehicles left over. Each round re-prices the targets as seen by a backup
vehicle: a target already covered is assumed visited at the covering
vehicle's arrival time, so a backup is worth only the information it adds
after that (the planner passes a callback that recomputes the reward with
t_last := t + ETA of the earlier vehicle). Backups therefore go to the targets
whose information will be stalest when they get there, usually the ones the
primary vehicles reach last, and the covering order of eq 18 is preserved. A
vehicle no round can place gets -1 (the planner loiters it safely).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from planner.errors import MatrixError
from planner.reward import validate_matrix

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def assign(r: F64, *, validate: bool = True) -> I64:
    """(N,) column assigned to each row of reward matrix `r` (N, K), -1 for none.

    Maximises sum r_ij x_ij over matchings, never using a -inf entry.
    `validate=False` skips the entry checks (float, 2-D, no NaN, no +inf) for a
    matrix the caller built itself (the planner, several times a step).
    """
    if validate:
        m = validate_matrix("reward", r)
        if (m == np.inf).any():
            raise MatrixError("reward: contains +inf")
    else:
        m = r
    n, k = m.shape
    if n == 0 or k == 0:
        return np.full(n, -1, dtype=np.int64)
    lo, hi = float(m.min()), float(m.max())
    if math.isfinite(lo) and math.isfinite(hi):  # every pair feasible: nothing to drop
        rows, cols = _solve(m)
        if n <= k:  # every row assigned, rows = arange(n) (scipy sorts them)
            return np.asarray(cols, dtype=np.int64)
        out = np.full(n, -1, dtype=np.int64)
        out[rows] = cols
        return out
    out = np.full(n, -1, dtype=np.int64)
    feasible = np.isfinite(m)
    vals = m[feasible]
    if vals.size == 0:
        return out
    lo, hi = float(vals.min()), float(vals.max())
    spread = (hi - lo) + max(abs(lo), abs(hi)) + 1.0
    # One infeasible pair must cost more than any difference in feasible totals.
    sentinel = lo - spread * (min(n, k) + 1)
    work = np.where(feasible, m, sentinel)
    rows, cols = _solve(work)
    ok = feasible[rows, cols]
    out[rows[ok]] = cols[ok]
    return out


FILTER_MIN_ENTRIES = 256
"""Smallest wide matrix (N x K entries, K > 2N) that `_solve` filters before solving."""


def _solve(m: F64) -> tuple[I64, I64]:
    """scipy's maximising assignment of finite `m` (N, K), on the columns it can need.

    Where K > N, a column j whose best entry is below the worst entry of N other columns
    is in no optimal matching: in every row those N columns each pay more than j, and
    N - 1 other rows cannot take them all, so a row on j could move to a free one and
    gain. Dropping such columns keeps the optimum. It matters where a few columns carry
    a bonus every row sees (the 'fresh' staleness term): the rows then agree on the
    same columns, and the augmenting paths over all K columns are what costs (100 x
    500: 5.3 ms whole, 1.3 ms on the ~105 columns kept). scipy has no such filter, so it
    is done here; the solve itself is scipy's. Below FILTER_MIN_ENTRIES (the paper's
    8 x 20) the filter costs more than it saves.
    """
    n, k = m.shape
    if k > 2 * n and n * k > FILTER_MIN_ENTRIES:
        floor = np.partition(m.min(axis=0), k - n)[k - n]  # N-th largest column minimum
        keep = np.flatnonzero(m.max(axis=0) >= floor)
        if keep.size < k:
            rows, sub = linear_sum_assignment(m[:, keep], maximize=True)
            return rows, keep[sub]
    return linear_sum_assignment(m, maximize=True)


BackupReward = Callable[[I64, I64], F64]
"""(rows still free, current assignment (N,)) -> reward matrix (len(rows), K) for them."""


def assign_rounds(r: F64, backup: BackupReward | None = None, max_rounds: int = 8) -> I64:
    """Round 1 = `assign(r)`; while rows are unassigned and `backup` is given, re-price and
    assign them in further rounds (N > K). Returns (N,) columns, -1 for none.

    In a backup round a column may receive a second (third...) vehicle, but
    each round still gives a column to at most one new vehicle.
    """
    out = assign(r)
    if backup is None:
        return out
    for _ in range(max_rounds):
        free = np.flatnonzero(out < 0)
        if free.size == 0:
            break
        rb = validate_matrix("backup reward", backup(free, out.copy()))
        if rb.shape != (free.size, r.shape[1]):
            raise MatrixError(f"backup reward: expected shape {(free.size, r.shape[1])}")
        sub = assign(rb)
        if (sub < 0).all():
            break
        out[free] = sub
    return out
