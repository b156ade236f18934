"""The exit-heading rule (paper, the Figure 2 discussion).

The heading a UAV should have when it reaches target j is unknown; the paper
points it at the nearest target that is not already assigned to a vehicle, and
if that one is taken, at the next nearest. The target-to-target distance
ordering is static while targets do not move or pop up, so it is computed once
(`distance_order`) and reused every planning period (`exit_headings`).

Angles are radians CCW from east (planner.units).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def distance_order(targets_xy: F64) -> I64:
    """(K, K-1) indices: row j lists the other targets, nearest first (ties by index).

    `targets_xy` is (K, 2) metres. Computed once per target layout and cached
    by the planner; O(K^2 log K).
    """
    xy = np.asarray(targets_xy, dtype=np.float64).reshape(-1, 2)
    k = xy.shape[0]
    if k < 2:
        return np.zeros((k, 0), dtype=np.int64)
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    np.fill_diagonal(d, np.inf)
    order = np.argsort(d, axis=1, kind="stable")[:, : k - 1]
    return np.asarray(order, dtype=np.int64)


def next_targets(order: I64, taken: NDArray[np.bool_]) -> I64:
    """(K,) for each target j, the nearest other target not in `taken`.

    If every other target is taken, the nearest one is used anyway (a heading
    is needed); -1 when there is no other target at all (K = 1).
    """
    k = order.shape[0]
    if order.shape[1] == 0:
        return np.full(k, -1, dtype=np.int64)
    taken = np.asarray(taken, dtype=bool)
    out = order[:, 0].copy()
    # The nearest is usually free, or one of the next few: walk the first columns for the
    # rows still looking, then finish the stragglers in one pass.
    todo = np.flatnonzero(taken[out])
    col = 1
    while todo.size and col < min(order.shape[1], 4):
        cand = order[todo, col]
        free = ~taken[cand]
        out[todo[free]] = cand[free]
        todo = todo[~free]
        col += 1
    if todo.size and col < order.shape[1]:
        rest = order[todo, col:]
        free = ~taken[rest]
        has = free.any(axis=1)
        first = np.argmax(free, axis=1)
        out[todo[has]] = rest[has, first[has]]
    # Rows with every other target taken keep their nearest (order[:, 0]).
    return np.asarray(out, dtype=np.int64)


def next_headings(targets_xy: F64, order: I64, taken: NDArray[np.bool_]) -> F64:
    """(K,) heading at each target towards `next_targets(order, taken)`, radians.

    Needs K >= 2 (every target has a next one); it is `exit_headings` for every vehicle.
    """
    xy = np.asarray(targets_xy, dtype=np.float64).reshape(-1, 2)
    nxt = next_targets(order, taken)
    return np.asarray(np.arctan2(xy[nxt, 1] - xy[:, 1], xy[nxt, 0] - xy[:, 0]), dtype=np.float64)


def exit_headings(targets_xy: F64, order: I64, taken: NDArray[np.bool_], vehicles_xy: F64) -> F64:
    """(N, K) goal headings at each target for each vehicle, radians.

    Heading at target j points from j to `next_targets(order, taken)[j]`. With
    no other target the heading continues the vehicle's line of approach
    (vehicle -> target), which is why the result is per vehicle.
    """
    xy = np.asarray(targets_xy, dtype=np.float64).reshape(-1, 2)
    vxy = np.asarray(vehicles_xy, dtype=np.float64).reshape(-1, 2)
    nxt = next_targets(order, taken)
    has_next = nxt >= 0
    safe_next = np.where(has_next, nxt, 0)
    th_next = np.arctan2(xy[safe_next, 1] - xy[:, 1], xy[safe_next, 0] - xy[:, 0])
    th_approach = np.arctan2(xy[None, :, 1] - vxy[:, None, 1], xy[None, :, 0] - vxy[:, None, 0])
    return np.asarray(np.where(has_next[None, :], th_next[None, :], th_approach), dtype=np.float64)
