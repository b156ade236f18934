"""The cyclic patrol baseline (`objective: patrol`): closed tours over the targets.

The classic answer of the multi-robot patrolling literature, and the anchor a
default objective has to beat on idleness: instead of re-assigning every
period, the vehicles fly fixed closed tours over the targets, so every target
is revisited once per tour.

Costs are the planner's own: a *stop* is a target entered with one of
`HEADINGS` entry headings (evenly spaced), and the leg from stop (i, a) to
stop (j, b) costs the safe Dubins path length (planner.geometry.avoid, detours round
the forbidden zones included) from the pose (centre of i, heading a) to
(centre of j, heading b), divided by the speed (`leg_costs`). A visit is
reaching the target's disk, which the vehicle does on the way to its centre.

Tours:

- K <= `DP_MAX_TARGETS`: exact. `held_karp` solves the closed tour over
  subsets x last target x entry heading, for every first stop heading, one
  popcount layer of subsets at a time (numpy); run from every lowest target it
  gives the best closed tour of *every* subset, and `min_max_partition` splits
  the targets into at most m sub-tours minimising the longest (exact DP over
  subsets of those closed-tour costs).
- Larger K: OR-Tools routing (`ortools_cycle`, `ortools_subtours`) over the
  targets with the cheapest heading pair per leg, then `cycle_headings` picks
  the entry headings along each tour exactly (a cyclic Viterbi pass). Sub-tours
  use N vehicles from a zero-cost depot and a global span cost (min-max), so
  each route is an open path whose closing leg is added after; their search
  starts from the cycle cut into N runs of equal length.

Shapes (`plan_patrol`): one cycle flown by all N vehicles, spaced evenly in
time (worst idle about cycle / N), or one sub-tour per vehicle (worst idle =
the longest sub-tour). Both are placed (`place_on_tour`, linear_sum_assignment
on the join ETAs) and the one whose computed worst idle is smaller is kept:
the worst idle of a tour is the largest gap, in time along the tour, between
successive vehicles on it (the whole tour for a vehicle alone, coming back
included), or, if larger, a target's age now plus the wait for its first visit
from where the vehicles join (so a re-plan does not leave a stale target for
last).

`PatrolState` flies a plan: each vehicle heads for its next stop and moves on
to the following one as soon as it is inside that stop's disk. It re-plans on
a pop-up (or a target gone), a loss or a rejoin, and when a moving target has
drifted by more than `DRIFT_SHARE` of the plan's worst idle times the speed
from where the plan put it (its legs are then that much off); such a re-plan
keeps the tours being flown, re-priced, unless new ones idle `KEEP_GAIN` less.

Written by hand: the Held-Karp and partition DPs with entry headings (no
library solves this generalised, heading-dependent tour exactly); the routing
search itself is OR-Tools', the assignment scipy's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

HEADINGS = 4
"""Entry headings per target (0, 90, 180, 270 degrees of course)."""
DP_MAX_TARGETS = 12
"""Up to this many targets the tours are exact (Held-Karp); above, OR-Tools routing."""
ORTOOLS_TIME_LIMIT_S = 1.0
"""Wall-clock cap of one OR-Tools search (a re-plan runs two: the cycle, the sub-tours).
A re-plan runs inside a planning period (the GCS's planning loop waits for it), so one
period of 1 s is the most a search may take; the descent it runs normally ends well
before (at a local optimum, deterministically), the cap only binds on a starved CPU."""
DRIFT_SHARE = 0.025
"""Re-plan once a moving target is farther than DRIFT_SHARE x worst idle x speed from
where the plan saw it: its two legs are then up to 5 % of the worst idle off."""
KEEP_GAIN = 0.05
"""A re-plan for moving targets alone keeps the tours being flown unless the new ones
cut the worst idle by more than this share."""
NEIGHBOURS = 16
"""Above DP_MAX_TARGETS, legs are exact from each target to its 16 nearest (LegTable)."""
_COST_SCALE = 1000.0
"""OR-Tools takes integer arc costs: milliseconds."""
_BIG_S = 1.0e6
"""Stand-in cost of an infeasible leg inside OR-Tools (11 days: never worth taking)."""


# --- legs ------------------------------------------------------------------------------


def entry_headings(count: int = HEADINGS) -> F64:
    """(H,) evenly spaced entry headings, radians CCW from east."""
    return np.arange(count, dtype=np.float64) * (2.0 * math.pi / count)


def leg_costs(
    oracle: object, txy: F64, headings: F64, speed_mps: float, r_min_m: float, zones: F64
) -> F64:
    """(K, H, K, H) seconds from stop (i, a) to stop (j, b): safe path length / speed.

    `oracle` is a planner.tracks.PathOracle (its `lengths`); inf where no safe path
    exists and between two stops of the same target.
    """
    return LegTable(oracle, txy, headings, speed_mps, r_min_m, zones, near=txy.shape[0]).cost


class LegTable:
    """Leg costs (`leg_costs`), exact between each target and its `near` nearest others.

    All (K H)^2 safe paths would cost minutes at K = 500, and a good tour's legs join
    near targets. The other legs hold the straight-line time, a lower bound of every
    safe path (so a search is never put off them), and `price` makes the ones a tour
    takes exact before the tour is costed.
    """

    def __init__(
        self, oracle: object, txy: F64, headings: F64, speed_mps: float, r_min_m: float,
        zones: F64, near: int = NEIGHBOURS,
    ) -> None:  # fmt: skip
        self._oracle, self._txy, self._headings = oracle, txy, headings
        self._v, self._r, self._zones = max(speed_mps, 1e-9), r_min_m, zones
        k, h = txy.shape[0], headings.size
        dist = np.hypot(*(txy[:, None, :] - txy[None, :, :]).transpose(2, 0, 1))
        self.cost = np.repeat(np.repeat((dist / self._v)[:, None, :, None], h, 1), h, 3)
        self.exact = np.zeros((k, k), dtype=bool)
        np.fill_diagonal(self.exact, True)
        idx = np.arange(k)
        self.cost[idx, :, idx, :] = np.inf
        if near >= k - 1:
            self._all()
        else:
            order = np.argsort(dist, axis=1, kind="stable")[:, 1 : near + 1]
            pairs = {(int(i), int(j)) for i in range(k) for j in order[i]}
            self.price(sorted(pairs | {(j, i) for i, j in pairs}))

    def _all(self) -> None:
        k, h = self._txy.shape[0], self._headings.size
        th = self._headings
        starts = np.column_stack([np.repeat(self._txy[:, 0], h), np.repeat(self._txy[:, 1], h),
                                  np.tile(th, k)])  # fmt: skip
        goal_th = np.ascontiguousarray(np.broadcast_to(np.tile(th, k), (k * h, k * h)))
        length = self._oracle.lengths(  # type: ignore[attr-defined]
            starts, np.full(k * h, self._r), np.repeat(self._txy, h, axis=0), goal_th,
            self._zones,
        )  # fmt: skip
        cost = np.asarray(length, dtype=np.float64).reshape(k, h, k, h) / self._v
        idx = np.arange(k)
        cost[idx, :, idx, :] = np.inf
        self.cost = cost
        self.exact[:] = True

    def price(self, pairs: Sequence[tuple[int, int]]) -> None:
        """Make the legs i -> j of `pairs` exact (one oracle call per source target)."""
        by_source: dict[int, list[int]] = {}
        for i, j in pairs:
            if not self.exact[i, j]:
                by_source.setdefault(i, []).append(j)
        h, th = self._headings.size, self._headings
        for i, js in by_source.items():
            goals = np.repeat(self._txy[js], h, axis=0)
            starts = np.column_stack([np.full(h, self._txy[i, 0]), np.full(h, self._txy[i, 1]), th])
            goal_th = np.ascontiguousarray(np.broadcast_to(np.tile(th, len(js)), (h, h * len(js))))
            length = self._oracle.lengths(  # type: ignore[attr-defined]
                starts, np.full(h, self._r), goals, goal_th, self._zones
            )
            self.cost[i][:, js, :] = np.asarray(length).reshape(h, len(js), h) / self._v
            self.exact[i, js] = True


# --- exact tours (Held-Karp) -----------------------------------------------------------


@dataclass(frozen=True)
class Tour:
    """A closed tour: stops in flying order; it closes from the last back to the first."""

    targets: tuple[int, ...]
    """Target indices (columns) in order."""
    headings: tuple[int, ...]
    """Entry heading index at each stop."""
    legs_s: tuple[float, ...]
    """legs_s[i]: seconds from stop i to stop i + 1 (the last: back to the first)."""

    @property
    def cycle_s(self) -> float:
        return float(sum(self.legs_s))

    def arrival_s(self) -> F64:
        """(L,) seconds from stop 0 to each stop along the tour."""
        return np.concatenate([[0.0], np.cumsum(self.legs_s[:-1])])


def tour_of(cost: F64, targets: Sequence[int], headings: Sequence[int], loiter_s: float) -> Tour:
    """A Tour with its legs priced from `cost` (a single stop costs one loiter circle)."""
    t, hd = tuple(int(x) for x in targets), tuple(int(x) for x in headings)
    if len(t) == 1:
        return Tour(t, hd, (float(loiter_s),))
    legs = tuple(
        float(cost[t[i], hd[i], t[(i + 1) % len(t)], hd[(i + 1) % len(t)]]) for i in range(len(t))
    )
    return Tour(t, hd, legs)


@dataclass(frozen=True)
class _Tables:
    """Held-Karp tables from one base target over the subsets of the targets after it."""

    base: int
    others: tuple[int, ...]
    dp: F64
    """(2^m, m, H, H0): cheapest path base(a0) -> every stop of the subset, ending at (j, b)."""
    parent: I64
    """Same shape: the previous stop i * H + a (-1 at the first leg)."""
    closed: F64
    """(2^m,) cheapest closed tour over {base} + subset (the base alone: 0)."""
    close_arg: I64
    """(2^m,) argmin (j, b, a0) of the closing leg, flattened."""


def _held_karp(cost: F64, base: int, others: Sequence[int]) -> _Tables:
    h = cost.shape[1]
    oth = list(others)
    m = len(oth)
    size = 1 << m
    dp = np.full((size, max(m, 1), h, h), np.inf)
    parent = np.full((size, max(m, 1), h, h), -1, dtype=np.int64)
    if m == 0:
        return _Tables(base, (), dp, parent, np.zeros(1), np.full(1, -1, dtype=np.int64))
    o = np.asarray(oth, dtype=np.int64)
    sub = cost[np.ix_(o, np.arange(h), o, np.arange(h))]  # (m, H, m, H)
    first = cost[base][:, o, :]  # (H0, m, H)
    for j in range(m):
        dp[1 << j, j] = first[:, j, :].T
    pc = np.asarray([int(x).bit_count() for x in range(size)], dtype=np.int64)
    flat_sub = sub.reshape(m * h, m, h)
    for s in range(2, m + 1):
        masks = np.flatnonzero(pc == s)
        bits = (masks[:, None] >> np.arange(m)[None, :]) & 1
        mi, jj = np.nonzero(bits)
        sm = masks[mi]
        prev = sm ^ (1 << jj)
        before = dp[prev].reshape(prev.size, m * h, 1, h)  # (P, mH, 1, H0)
        step = flat_sub[:, jj, :].transpose(1, 0, 2)[:, :, :, None]  # (P, mH, H, 1)
        total = before + step  # (P, mH, H, H0)
        arg = np.argmin(total, axis=1)  # (P, H, H0)
        dp[sm, jj] = np.take_along_axis(total, arg[:, None], axis=1)[:, 0]
        parent[sm, jj] = arg
    back = cost[o][:, :, base, :]  # (m, H, H0): (j, b) -> (base, a0)
    closing = dp + back[None]
    flat = closing.reshape(size, -1)
    close_arg = np.argmin(flat, axis=1)
    closed = flat[np.arange(size), close_arg]
    closed[0] = 0.0
    return _Tables(base, tuple(oth), dp, parent, closed, close_arg)


def _recover(tab: _Tables, mask: int, loiter_s: float, cost: F64) -> Tour:
    h = cost.shape[1]
    if mask == 0:
        return tour_of(cost, [tab.base], [0], loiter_s)
    j, b, a0 = (int(x) for x in np.unravel_index(int(tab.close_arg[mask]), tab.dp.shape[1:]))
    stops: list[tuple[int, int]] = []
    while True:
        stops.append((tab.others[j], b))
        p = int(tab.parent[mask, j, b, a0])
        mask ^= 1 << j
        if p < 0:
            break
        j, b = p // h, p % h
    stops.append((tab.base, a0))
    stops.reverse()
    return tour_of(cost, [s[0] for s in stops], [s[1] for s in stops], loiter_s)


def held_karp(cost: F64, loiter_s: float = 0.0) -> Tour:
    """The exact shortest closed tour over all K targets of `cost` (K, H, K, H)."""
    k = cost.shape[0]
    tab = _held_karp(cost, 0, range(1, k))
    return _recover(tab, (1 << (k - 1)) - 1, loiter_s, cost)


def subset_tours(cost: F64, loiter_s: float) -> tuple[F64, list[_Tables]]:
    """(2^K,) the shortest closed tour over every subset of the targets (inf where none;
    0 for the empty set, `loiter_s` for one target alone) and the tables that recover
    them."""
    k = cost.shape[0]
    out = np.zeros(1 << k)
    tables = []
    for base in range(k):
        tab = _held_karp(cost, base, range(base + 1, k))
        local = np.arange(tab.closed.size, dtype=np.int64)
        out[(local << (base + 1)) | (1 << base)] = tab.closed
        out[1 << base] = loiter_s
        tables.append(tab)
    return out, tables


def subset_tour(cost: F64, tables: list[_Tables], mask: int, loiter_s: float) -> Tour:
    """The tour `subset_tours` priced for the subset `mask` (nonzero)."""
    base = (mask & -mask).bit_length() - 1
    return _recover(tables[base], mask >> (base + 1), loiter_s, cost)


def _submask_pairs(k: int) -> tuple[I64, I64]:
    """All (S, T) with T a subset of S holding S's lowest element, sorted by S."""
    s = np.zeros(1, dtype=np.int64)
    t = np.zeros(1, dtype=np.int64)
    for b in range(k):
        bit = 1 << b
        s = np.concatenate([s, s | bit, s | bit])
        t = np.concatenate([t, t, t | bit])
    keep = (s != 0) & ((t & (s & -s)) != 0)
    s, t = s[keep], t[keep]
    order = np.argsort(s, kind="stable")
    return s[order], t[order]


def min_max_partition(closed: F64, parts: int) -> tuple[float, list[int]]:
    """Split all K targets into at most `parts` subsets minimising the largest closed tour.

    `closed` is `subset_tours`' (2^K,) table (a lone target's own value counts as given).
    Returns (the largest tour, the subsets as bit masks). Exact DP over subsets.
    """
    size = closed.size
    k = size.bit_length() - 1
    full = size - 1
    s, t = _submask_pairs(k)
    starts = np.flatnonzero(np.r_[True, s[1:] != s[:-1]])
    group_s = s[starts]
    best = closed.copy()
    choice = [np.where(np.arange(size) > 0, np.arange(size), 0)]
    for _ in range(parts - 1):
        val = np.maximum(closed[t], best[s ^ t])
        mins = np.minimum.reduceat(val, starts)
        # the first T reaching the minimum in each group
        hit = val == np.repeat(mins, np.diff(np.r_[starts, val.size]))
        first = np.maximum.reduceat(np.where(hit, -np.arange(val.size), -val.size), starts)
        arg = t[-first]
        nb = best.copy()
        nb[group_s] = mins
        nc = choice[-1].copy()
        nc[group_s] = arg
        best = nb
        choice.append(nc)
    masks = []
    rest, level = full, len(choice) - 1
    while rest:
        tt = int(choice[level][rest])
        masks.append(tt)
        rest ^= tt
        level = max(level - 1, 0)
    return float(best[full]), masks


# --- headings along a fixed order, and OR-Tools routing for larger K -------------------


def cycle_headings(cost: F64, order: Sequence[int], loiter_s: float) -> Tour:
    """The closed tour visiting `order` as given, with the best entry heading at each stop
    (exact: a cyclic Viterbi pass for every first heading)."""
    o = [int(x) for x in order]
    if len(o) == 1:
        return tour_of(cost, o, [0], loiter_s)
    h = cost.shape[1]
    f = cost[o[0], :, o[1], :].copy()  # (H0, H): first heading a0 -> heading at stop 1
    parents = []
    for i in range(1, len(o) - 1):
        total = f[:, :, None] + cost[o[i], :, o[i + 1], :][None]  # (H0, H, H')
        arg = np.argmin(total, axis=1)
        parents.append(arg)
        f = np.take_along_axis(total, arg[:, None, :], axis=1)[:, 0]
    close = f + cost[o[-1], :, o[0], :].T  # (H0, H): back to (o0, a0)
    a0, b = divmod(int(np.argmin(close)), h)
    hd = [b]
    for arg in reversed(parents):
        b = int(arg[a0, b])
        hd.append(b)
    hd.append(a0)
    hd.reverse()
    return tour_of(cost, o, hd, loiter_s)


def cheapest_legs(cost: F64) -> F64:
    """(K, K) seconds: each leg at its cheapest pair of entry headings (OR-Tools' arcs)."""
    return np.asarray(cost.min(axis=(1, 3)), dtype=np.float64)


def _routing(
    arcs: F64, vehicles: int, span: bool, initial: list[list[int]] | None = None
) -> list[list[int]]:
    """OR-Tools routes over the K nodes of `arcs` (K, K) seconds.

    One vehicle (span False): a closed tour from node 0. Several (span True): an extra
    depot with zero-cost arcs, a time dimension and a global span cost, so the longest
    route is minimised; routes are returned without the depot, empty ones dropped.
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    k = arcs.shape[0]
    a = np.where(np.isfinite(arcs), arcs, _BIG_S)
    np.fill_diagonal(a, 0.0)
    if span:
        a = np.pad(a, ((0, 1), (0, 1)))  # the depot: node k, free to leave and to reach
    matrix = np.rint(a * _COST_SCALE).astype(np.int64).tolist()
    depot = k if span else 0
    manager = pywrapcp.RoutingIndexManager(len(matrix), vehicles, depot)
    model = pywrapcp.RoutingModel(manager)
    transit = model.RegisterTransitMatrix(matrix)
    model.SetArcCostEvaluatorOfAllVehicles(transit)
    if span:
        horizon = int(np.rint(a.sum(axis=1).max() * _COST_SCALE * 2)) + 1
        model.AddDimension(transit, 0, horizon, True, "time")
        model.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(100)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    # Plain descent to a local optimum of every OR-Tools neighbourhood: it ends by itself
    # (deterministic), where guided local search only ends at the time limit.
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GREEDY_DESCENT
    params.time_limit.FromMilliseconds(int(ORTOOLS_TIME_LIMIT_S * 1000))
    start = None
    if initial is not None:
        model.CloseModelWithParameters(params)
        routes_in = [list(r) for r in initial] + [[] for _ in range(vehicles - len(initial))]
        start = model.ReadAssignmentFromRoutes(routes_in, True)
    if start is None:
        found = model.SolveWithParameters(params)
    else:
        found = model.SolveFromAssignmentWithParameters(start, params)
    if found is None:
        raise RuntimeError("OR-Tools found no route")  # cannot happen: every arc exists
    routes = []
    for v in range(vehicles):
        idx = model.Start(v)
        route = []
        while not model.IsEnd(idx):
            node = manager.IndexToNode(idx)
            if node != depot or not span:
                route.append(int(node))
            idx = found.Value(model.NextVar(idx))
        if route:
            routes.append(route)
    return routes


def ortools_cycle(arcs: F64) -> list[int]:
    """One closed tour over all targets (OR-Tools, one vehicle), starting at target 0."""
    return _routing(arcs, 1, span=False)[0]


def ortools_subtours(arcs: F64, parts: int, cycle: Sequence[int]) -> list[list[int]]:
    """At most `parts` routes covering every target, the longest minimised (OR-Tools),
    searched from `cycle` cut into `parts` runs of about equal length (`split_cycle`)."""
    return _routing(arcs, parts, span=True, initial=split_cycle(arcs, cycle, parts))


def split_cycle(arcs: F64, cycle: Sequence[int], parts: int) -> list[list[int]]:
    """`cycle` cut into `parts` consecutive runs of about equal open length (every run
    non-empty while there are targets enough), the cut placed where the longest leg is."""
    o = [int(x) for x in cycle]
    k = len(o)
    legs = np.array([arcs[o[i], o[(i + 1) % k]] for i in range(k)])
    legs = np.where(np.isfinite(legs), legs, _BIG_S)
    cut = (int(np.argmax(legs)) + 1) % k  # start after the longest leg
    o = o[cut:] + o[:cut]
    inner = np.concatenate([[0.0], np.cumsum(np.roll(legs, -cut)[:-1])])
    total = inner[-1] if k > 1 else 0.0
    runs: list[list[int]] = [[] for _ in range(parts)]
    for i, node in enumerate(o):
        g = min(int(inner[i] / total * parts) if total > 0 else i * parts // k, parts - 1)
        runs[g].append(node)
    return [r for r in runs if r]


# --- placing the vehicles ----------------------------------------------------------------


def tour_gaps(tour: Tour, phases: F64) -> float:
    """Worst idle on a tour flown by vehicles at `phases` (seconds along it): the largest
    gap between successive vehicles, the whole cycle for one vehicle alone."""
    c = tour.cycle_s
    if phases.size <= 1:
        return c
    p = np.sort(np.mod(phases, c))
    return float(max(np.diff(p).max(initial=0.0), c - p[-1] + p[0]))


def first_visits(tour: Tour, stops: I64, eta_s: F64) -> F64:
    """(L,) seconds until each stop is first reached: vehicle i joins at stops[i] after
    eta_s[i] and flies on along the tour (visits on the way to the join not counted)."""
    arrival, c = tour.arrival_s(), tour.cycle_s
    ahead = np.mod(arrival[None, :] - arrival[stops][:, None], c) if c > 0 else 0.0
    return np.asarray((eta_s[:, None] + ahead).min(axis=0), dtype=np.float64)


def _score(tour: Tour, stops: I64, eta_s: F64, phases: F64, age_s: F64) -> tuple[float, float]:
    """(worst idle, steady-state gap): the larger of the steady gap and each stop's age
    now plus the time until it is first reached."""
    gap = tour_gaps(tour, phases)
    return max(gap, float((age_s + first_visits(tour, stops, eta_s)).max())), gap


def place_on_tour(tour: Tour, join_s: F64, age_s: F64 | None = None) -> tuple[I64, float, float]:
    """Where each of n vehicles gets on a tour: (join stops, worst idle, steady gap).

    `join_s` (n, L): each vehicle's ETA to each stop (with the stop's entry heading);
    `age_s` (L,): how long each stop's target has gone unvisited now (0 if omitted).
    A vehicle that reaches stop s at ETA e flies the tour at phase arrival(s) - e; in
    steady state the n phases should be C / n apart. Candidates: for a few offsets phi
    of the evenly spaced slots phi + i C / n, linear_sum_assignment pairs vehicles with
    slots (each vehicle at its stop nearest the slot, cost the squared phase error);
    and every vehicle at its nearest stop. A lone vehicle may join at any stop. The
    candidate with the smallest worst idle (`_score`: the steady gap, or a target's
    age plus the wait for its first visit, whichever is larger) is kept.
    """
    n, stops = join_s.shape
    c = tour.cycle_s
    age = np.zeros(stops) if age_s is None else np.asarray(age_s, dtype=np.float64)
    finite = np.where(np.isfinite(join_s), join_s, 1.0e12)
    arrival = tour.arrival_s()
    rows = np.arange(n)
    if not math.isfinite(c) or c <= 0.0:
        best = np.argmin(finite, axis=1).astype(np.int64)
        return best, math.inf, math.inf
    candidates: list[I64] = [np.argmin(finite, axis=1).astype(np.int64)]
    if n == 1:
        candidates = [np.array([s], dtype=np.int64) for s in range(stops)]
    else:
        phase = np.mod(arrival[None, :] - finite, c)  # (n, L)
        gap = c / n
        tries = int(max(1, min(16, 2_000_000 // max(n * n * stops, 1))))
        phis = np.unique(np.quantile(np.mod(phase, gap), np.linspace(0.0, 1.0, tries)))
        slots = np.arange(n) * gap
        for phi in phis.tolist():
            d = np.abs(np.mod(phase[:, :, None] - (phi + slots)[None, None, :] + c / 2, c) - c / 2)
            d = np.where(np.isfinite(join_s)[:, :, None], d, 1.0e12)
            arg = np.argmin(d, axis=1)  # (n, slots): the stop nearest each slot
            err = np.take_along_axis(d, arg[:, None, :], axis=1)[:, 0]
            r, slot = linear_sum_assignment(err**2)
            stop = np.empty(n, dtype=np.int64)
            stop[r] = arg[r, slot]
            candidates.append(stop)
    best_stop, best = candidates[0], (math.inf, math.inf, math.inf)
    for stop in candidates:
        eta = finite[rows, stop]
        worst, steady = _score(tour, stop, eta, arrival[stop] - eta, age)
        key = (worst, steady, float(eta.sum()))
        if key < best:
            best_stop, best = stop, key
    return best_stop, best[0], best[1]


@dataclass(frozen=True)
class PatrolPlan:
    """Tours and where each vehicle (a row of the join matrix) flies them."""

    tours: tuple[Tour, ...]
    tour: tuple[int, ...]
    """Per vehicle row: its tour."""
    stop: tuple[int, ...]
    """Per vehicle row: the stop it joins its tour at."""
    worst_idle_s: float
    """Computed worst idle: each target's age plus the wait for its first visit, or the
    steady-state gap between the vehicles on its tour, whichever is larger."""
    steady_idle_s: float
    """The steady-state part: the largest gap between successive vehicles on any tour."""
    shape: str
    """'cycle' (one tour, the vehicles spaced evenly in time) or 'subtours' (one each)."""


def place(tours: Sequence[Tour], join_s: F64, shape: str, age_s: F64 | None = None) -> PatrolPlan:
    """Vehicles onto tours: each tour gets one (extras go where cycle / count is largest),
    linear_sum_assignment on the nearest-stop join ETAs, then `place_on_tour` per tour.

    `join_s` (N, K, H) each vehicle's ETA to each stop; `age_s` (K,) how long each
    target has gone unvisited now."""
    n, k = join_s.shape[0], join_s.shape[1]
    age = np.zeros(k) if age_s is None else np.asarray(age_s, dtype=np.float64)
    count = [1] * len(tours) if len(tours) <= n else [0] * len(tours)
    for _ in range(n - sum(count)):
        g = max(range(len(tours)), key=lambda i: tours[i].cycle_s / max(count[i], 1e-9))
        count[g] += 1
    cols = [g for g, c in enumerate(count) for _ in range(c)]
    near = np.stack(
        [join_s[:, tours[g].targets, tours[g].headings].min(axis=1) for g in cols], axis=1
    )
    r, col = linear_sum_assignment(np.where(np.isfinite(near), near, 1.0e12))
    tour_row = np.full(n, -1, dtype=np.int64)
    tour_row[r] = np.asarray(cols)[col]
    stop = np.zeros(n, dtype=np.int64)
    worst, steady = 0.0, 0.0
    for g, tr in enumerate(tours):
        members = np.flatnonzero(tour_row == g)
        if members.size == 0:
            worst = steady = math.inf
            continue
        got, w, st = place_on_tour(
            tr, join_s[members][:, tr.targets, tr.headings], age[list(tr.targets)]
        )
        stop[members] = got
        worst, steady = max(worst, w), max(steady, st)
    return PatrolPlan(
        tuple(tours), tuple(tour_row.tolist()), tuple(stop.tolist()), worst, steady, shape
    )


def candidate_tours(
    cost: F64, parts: int, loiter_s: float, legs: LegTable | None = None
) -> tuple[Tour, list[Tour]]:
    """The two shapes' tours: one cycle over every target, and at most `parts` min-max
    sub-tours (empty list for parts < 2). Exact for K <= DP_MAX_TARGETS, else OR-Tools.

    `legs`: the table `cost` is from, when not every leg is exact (`LegTable.price` is
    asked for the legs of each tour before it is costed)."""

    def exact(order: Sequence[int]) -> Sequence[int]:
        if legs is not None:
            legs.price([(order[i], order[(i + 1) % len(order)]) for i in range(len(order))])
        return order

    k = cost.shape[0]
    parts = min(parts, k)
    subs: list[Tour] = []
    if k <= DP_MAX_TARGETS and parts < 2:
        cycle = held_karp(cost, loiter_s)  # the one cycle needs only the tables from target 0
    elif k <= DP_MAX_TARGETS:
        closed, tables = subset_tours(cost, loiter_s)
        cycle = subset_tour(cost, tables, (1 << k) - 1, loiter_s)
        if parts > 1:
            _, masks = min_max_partition(closed, parts)
            subs = [subset_tour(cost, tables, mk, loiter_s) for mk in masks]
    else:
        arcs = cheapest_legs(cost)
        cycle = cycle_headings(cost, exact(ortools_cycle(arcs)), loiter_s)
        if parts > 1:
            routes = ortools_subtours(arcs, parts, cycle.targets)
            subs = [cycle_headings(cost, exact(r), loiter_s) for r in routes]
    return cycle, subs


def choose_plan(
    cycle: Tour, subs: Sequence[Tour], join_s: F64, age_s: F64 | None = None
) -> PatrolPlan:
    """Both shapes placed; the one with the smaller computed worst idle (the cycle on a
    tie). `join_s` (N, K, H): each vehicle's ETA to each stop; `age_s` (K,) how long
    each target has gone unvisited now."""
    best = place([cycle], join_s, "cycle", age_s)
    if len(subs) > 1:
        alt = place(subs, join_s, "subtours", age_s)
        if alt.worst_idle_s < best.worst_idle_s:
            best = alt
    return best


def plan_patrol(cost: F64, join_s: F64, loiter_s: float, age_s: F64 | None = None) -> PatrolPlan:
    """The plan with the smaller computed worst idle of the two shapes (module doc).

    `cost` (K, H, K, H) legs, `join_s` (N, K, H) each vehicle's ETA to each stop,
    `loiter_s` the cost of a tour of one target (one loiter circle), `age_s` (K,) how
    long each target has gone unvisited now.
    """
    cycle, subs = candidate_tours(cost, join_s.shape[0], loiter_s)
    return choose_plan(cycle, subs, join_s, age_s)


# --- flying a plan -------------------------------------------------------------------------


class PatrolState:
    """A patrol plan being flown: each vehicle's tour and next stop, re-planned on events.

    Deterministic and free of I/O like the planner that holds it; `oracle` (a
    planner.tracks.PathOracle) prices legs and joins with the planner's safe paths.
    """

    def __init__(self, headings: int = HEADINGS) -> None:
        self.headings = entry_headings(headings)
        self.plan: PatrolPlan | None = None
        self.replans = 0
        self._key: tuple[tuple[int, ...], tuple[int, ...]] | None = None
        self._plan_xy: F64 = np.zeros((0, 2))
        self._legs_key: tuple[bytes, ...] | None = None
        self._legs: F64 = np.zeros((0, 0, 0, 0))
        self._table: LegTable | None = None
        self._tours: dict[int, tuple[Tour, list[Tour]]] = {}
        """Tours per vehicle count, kept while the legs are the same (a loss, a rejoin)."""
        self._at: dict[int, tuple[int, int]] = {}
        """Vehicle id -> (tour, stop it is heading for)."""

    def due(self, vids: tuple[int, ...], tids: tuple[int, ...], txy: F64, moving: F64,
            trad: F64, speed_mps: float) -> bool:  # fmt: skip
        """Whether to re-plan: the fleet or the targets changed, or a moving target drifted
        (`moving` (K,) True for a moving target) farther than the module doc's bound."""
        if self.plan is None or (vids, tids) != self._key:
            return True
        if not moving.any() or not math.isfinite(self.plan.steady_idle_s):
            return False
        far = np.hypot(*(txy - self._plan_xy).T)
        bound = np.maximum(trad, DRIFT_SHARE * self.plan.steady_idle_s * speed_mps)
        return bool((moving & (far > bound)).any())

    def replan(
        self, oracle: object, vids: tuple[int, ...], tids: tuple[int, ...], starts: F64,
        rmin: F64, speed: F64, txy: F64, zones: F64, recent: I64 | None = None,
        age_s: F64 | None = None,
    ) -> PatrolPlan:  # fmt: skip
        """New tours and places for the alive vehicles (rows of `starts`) over `txy`.

        The fleet is priced with its median speed and largest turn radius (the paths
        actually flown are each vehicle's own: these only order the tours). `recent`
        (N,): the target column each vehicle is in or last left (-1 none); it does not
        join its tour there (it would circle back to a target it has just served, and a
        vehicle re-planned every few stops would never get round its tour). `age_s` (K,):
        how long each target has gone unvisited now (the placement serves stale ones
        first).
        """
        v = float(np.median(speed))
        r = float(rmin.max())
        h = self.headings.size
        key = (txy.tobytes(), zones.tobytes(), np.float64(v).tobytes(), np.float64(r).tobytes())
        if key != self._legs_key:
            k = txy.shape[0]
            near = k if k <= DP_MAX_TARGETS else NEIGHBOURS
            self._table = LegTable(oracle, txy, self.headings, v, r, zones, near=near)
            self._legs = self._table.cost
            self._legs_key = key
            self._tours = {}
        k = txy.shape[0]
        goal_th = np.ascontiguousarray(
            np.broadcast_to(np.tile(self.headings, k), (len(vids), k * h))
        )
        join = oracle.lengths(  # type: ignore[attr-defined]
            starts, rmin, np.repeat(txy, h, axis=0), goal_th, zones
        )
        join_s = np.asarray(join, dtype=np.float64).reshape(len(vids), k, h)
        join_s = join_s / np.maximum(speed, 1e-9)[:, None, None]
        if recent is not None and k > 1:
            has = np.flatnonzero(recent >= 0)
            join_s[has, recent[has], :] = np.inf
        n = len(vids)
        loiter = 2.0 * math.pi * r / max(v, 1e-9)
        if n not in self._tours:
            self._tours[n] = candidate_tours(self._legs, n, loiter, self._table)
        plan = choose_plan(*self._tours[n], join_s, age_s)
        old = self.plan
        if old is not None and (vids, tids) == self._key:
            # Only targets moved: the tours flown so far, re-priced, are kept with every
            # vehicle's progress unless the new ones idle clearly less (a new plan would
            # send each vehicle to its nearest stop again, and a vehicle re-planned every
            # few stops, in whichever direction the new tour runs, could starve a target).
            for t in old.tours:
                if self._table is not None:
                    o = t.targets
                    self._table.price([(o[i], o[(i + 1) % len(o)]) for i in range(len(o))])
            tours = tuple(cycle_headings(self._legs, t.targets, loiter) for t in old.tours)
            on = np.bincount(np.asarray(old.tour)[np.asarray(old.tour) >= 0], minlength=len(tours))
            idle = max(t.cycle_s / max(int(c), 1) for t, c in zip(tours, on, strict=True))
            if not plan.worst_idle_s < (1.0 - KEEP_GAIN) * idle:
                self.plan = PatrolPlan(tours, old.tour, old.stop, idle, idle, old.shape)
                self._plan_xy = txy.copy()
                self.replans += 1
                return self.plan
        self.plan, self._key, self._plan_xy = plan, (vids, tids), txy.copy()
        self._at = {
            vid: (plan.tour[i], plan.stop[i]) for i, vid in enumerate(vids) if plan.tour[i] >= 0
        }
        self.replans += 1
        return plan

    def advance(
        self, vids: tuple[int, ...], x: F64, y: F64, txy: F64, trad: F64
    ) -> tuple[I64, F64]:
        """(N,) target column each vehicle flies to (-1 none) and (N,) its entry heading.

        A vehicle inside the disk of the stop it was heading for moves on to the next.
        """
        n = len(vids)
        choice = np.full(n, -1, dtype=np.int64)
        heading = np.zeros(n)
        plan = self.plan
        if plan is None:
            return choice, heading
        for i, vid in enumerate(vids):
            at = self._at.get(vid)
            if at is None:
                continue
            g, s = at
            tour = plan.tours[g]
            c = tour.targets[s]
            if len(tour.targets) > 1 and math.hypot(x[i] - txy[c, 0], y[i] - txy[c, 1]) <= trad[c]:
                s = (s + 1) % len(tour.targets)
                self._at[vid] = (g, s)
                c = tour.targets[s]
            choice[i] = c
            heading[i] = self.headings[tour.headings[s]]
        return choice, heading
