"""planner.patrol: exact tours against brute force, OR-Tools' tours, shapes, placement.

The tour solvers are pinned on cost tables they are given (brute force over every
order and every entry heading decides what "exact" means); the planner-level
tests (re-plans on a loss, a pop-up, the paper scenarios) fly real missions in
tests/unit/test_patrol_planner.py and tests/scenarios/.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import patrol as P


def random_costs(seed: int, k: int, h: int) -> np.ndarray:
    """(K, H, K, H) asymmetric leg costs, inf on each target's own legs."""
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1.0, 100.0, (k, h, k, h))
    idx = np.arange(k)
    cost[idx, :, idx, :] = np.inf
    return cost


def planar_costs(seed: int, k: int, h: int, spread_m: float = 10_000.0) -> np.ndarray:
    """Legs between random points at 25 m/s, plus a heading-dependent turn cost."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, spread_m, (k, 2))
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) / 25.0
    cost = d[:, None, :, None] + rng.uniform(0.0, 30.0, (k, h, k, h))
    idx = np.arange(k)
    cost[idx, :, idx, :] = np.inf
    return cost


def tour_cost(cost: np.ndarray, order: tuple[int, ...], hd: tuple[int, ...]) -> float:
    k = len(order)
    return float(sum(cost[order[i], hd[i], order[(i + 1) % k], hd[(i + 1) % k]] for i in range(k)))


def brute_tour(cost: np.ndarray) -> float:
    k, h = cost.shape[:2]
    return min(
        tour_cost(cost, (0, *perm), hd)
        for perm in itertools.permutations(range(1, k))
        for hd in itertools.product(range(h), repeat=k)
    )


def assert_is_tour_of(tour: P.Tour, cost: np.ndarray, targets: set[int]) -> None:
    assert sorted(tour.targets) == sorted(targets), "every target exactly once per cycle"
    assert len(tour.headings) == len(tour.targets)
    if len(tour.targets) > 1:
        assert math.isclose(tour.cycle_s, tour_cost(cost, tour.targets, tour.headings))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 5), st.integers(1, 3))
def test_held_karp_equals_brute_force(seed: int, k: int, h: int) -> None:
    cost = random_costs(seed, k, h)
    tour = P.held_karp(cost)
    assert_is_tour_of(tour, cost, set(range(k)))
    assert math.isclose(tour.cycle_s, brute_tour(cost), rel_tol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 5), st.integers(1, 3))
def test_every_subset_tour_equals_brute_force(seed: int, k: int, h: int) -> None:
    cost = random_costs(seed, k, h)
    closed, tables = P.subset_tours(cost, loiter_s=7.0)
    for mask in range(1, 1 << k):
        members = [j for j in range(k) if mask >> j & 1]
        tour = P.subset_tour(cost, tables, mask, 7.0)
        assert_is_tour_of(tour, cost, set(members))
        if len(members) == 1:
            assert closed[mask] == tour.cycle_s == 7.0
            continue
        sub = cost[np.ix_(members, range(h), members, range(h))]
        assert math.isclose(closed[mask], brute_tour(sub), rel_tol=1e-12)
        assert math.isclose(tour.cycle_s, closed[mask], rel_tol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 6), st.integers(1, 4))
def test_min_max_partition_equals_brute_force(seed: int, k: int, parts: int) -> None:
    closed, _ = P.subset_tours(random_costs(seed, k, 2), loiter_s=5.0)
    worst, masks = P.min_max_partition(closed, parts)
    assert 1 <= len(masks) <= parts
    union = 0
    for m in masks:
        assert m and not union & m, "the subsets are disjoint"
        union |= m
    assert union == (1 << k) - 1, "every target is in one sub-tour"
    assert math.isclose(worst, max(closed[m] for m in masks))
    best = math.inf
    for label in itertools.product(range(parts), repeat=k):
        groups = [sum(1 << j for j in range(k) if label[j] == g) for g in range(parts)]
        best = min(best, max(closed[g] for g in groups if g))
    assert math.isclose(worst, best, rel_tol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 6), st.integers(1, 3))
def test_cycle_headings_is_best_for_its_order(seed: int, k: int, h: int) -> None:
    cost = random_costs(seed, k, h)
    order = tuple(int(x) for x in np.random.default_rng(seed).permutation(k))
    tour = P.cycle_headings(cost, order, 3.0)
    assert tour.targets == order
    best = min(tour_cost(cost, order, hd) for hd in itertools.product(range(h), repeat=k))
    assert math.isclose(tour.cycle_s, best, rel_tol=1e-12)


def test_ortools_tour_is_valid_and_close_to_the_exact_one() -> None:
    for seed, k in itertools.product(range(3), (6, 8, 10)):
        cost = planar_costs(seed, k, 4)
        exact = P.held_karp(cost)
        got = P.cycle_headings(cost, P.ortools_cycle(P.cheapest_legs(cost)), 0.0)
        assert_is_tour_of(got, cost, set(range(k)))
        assert got.cycle_s >= exact.cycle_s - 1e-9
        assert got.cycle_s <= 1.1 * exact.cycle_s, (seed, k, got.cycle_s, exact.cycle_s)


def test_ortools_subtours_cover_every_target_once_and_balance() -> None:
    cost = planar_costs(4, 30, 4)
    arcs = P.cheapest_legs(cost)
    cycle = P.ortools_cycle(arcs)
    routes = P.ortools_subtours(arcs, 3, cycle)
    flat = [j for r in routes for j in r]
    assert sorted(flat) == list(range(30)), "every target once"
    assert len(routes) == 3
    tours = [P.cycle_headings(cost, r, 0.0) for r in routes]
    single = P.cycle_headings(cost, cycle, 0.0).cycle_s
    # Three balanced sub-tours each take well under the one cycle through everything.
    assert max(t.cycle_s for t in tours) < 0.6 * single


def test_split_cycle_gives_runs_of_about_equal_length() -> None:
    arcs = np.ones((9, 9))
    runs = P.split_cycle(arcs, list(range(9)), 3)
    assert [len(r) for r in runs] == [3, 3, 3]
    assert sorted(j for r in runs for j in r) == list(range(9))


def ring(k: int, radius_m: float = 3000.0) -> np.ndarray:
    a = np.arange(k) * 2 * math.pi / k
    return np.column_stack([radius_m * np.cos(a), radius_m * np.sin(a)])


def euclid_costs(xy: np.ndarray, h: int = 2) -> np.ndarray:
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) / 25.0
    cost = np.repeat(np.repeat(d[:, None, :, None], h, axis=1), h, axis=3)
    idx = np.arange(xy.shape[0])
    cost[idx, :, idx, :] = np.inf
    return cost


def joins(vxy: np.ndarray, txy: np.ndarray, h: int = 2) -> np.ndarray:
    d = np.hypot(*(vxy[:, None, :] - txy[None, :, :]).transpose(2, 0, 1)) / 25.0
    return np.repeat(d[:, :, None], h, axis=2)


def test_place_on_tour_spaces_the_vehicles_evenly_in_time() -> None:
    txy = ring(12)
    cost = euclid_costs(txy)
    tour = P.held_karp(cost)
    vxy = np.zeros((3, 2))  # all three start at the centre
    stops, worst, steady = P.place_on_tour(tour, joins(vxy, txy)[:, tour.targets, tour.headings])
    assert len(set(stops.tolist())) == 3
    # Every join is the same 120 s, so even spacing is reachable: the gaps are C / 3,
    # and the last stop is first reached a join plus about a third of the tour later.
    assert math.isclose(steady, tour.cycle_s / 3, rel_tol=1e-6)
    assert worst <= 120.0 + tour.cycle_s / 3 + 1e-6


def test_plan_keeps_the_shape_with_the_smaller_worst_idle() -> None:
    # Two far-apart clusters, one UAV at each: one sub-tour per UAV beats one long cycle.
    clusters = np.vstack([ring(4, 600.0), ring(4, 600.0) + np.array([20_000.0, 0.0])])
    vxy = np.array([[0.0, -1000.0], [20_000.0, -1000.0]])
    cost = euclid_costs(clusters)
    plan = P.plan_patrol(cost, joins(vxy, clusters), loiter_s=30.0)
    cyc = P.place([P.held_karp(cost, 30.0)], joins(vxy, clusters), "cycle")
    assert plan.shape == "subtours" and plan.worst_idle_s < cyc.worst_idle_s
    assert plan.steady_idle_s < cyc.steady_idle_s
    assert sorted(plan.tour) == [0, 1], "one UAV per sub-tour"
    for i, g in enumerate(plan.tour):
        near = {j for j in range(8) if (clusters[j, 0] > 10_000) == (vxy[i, 0] > 10_000)}
        assert set(plan.tours[g].targets) == near, "each UAV patrols the cluster it is at"
    # A ring with both UAVs at its centre: the shared cycle, spaced half a cycle apart.
    txy = ring(8)
    vxy = np.zeros((2, 2))
    cost = euclid_costs(txy)
    plan = P.plan_patrol(cost, joins(vxy, txy), loiter_s=30.0)
    closed, _ = P.subset_tours(cost, 30.0)
    split, _ = P.min_max_partition(closed, 2)
    assert plan.shape == "cycle" and plan.steady_idle_s < split
    assert math.isclose(plan.steady_idle_s, plan.tours[0].cycle_s / 2, rel_tol=1e-6)


def test_a_replan_serves_the_stalest_target_first() -> None:
    txy = ring(6)
    cost = euclid_costs(txy)
    tour = P.held_karp(cost)
    vxy = np.zeros((1, 2))
    join = joins(vxy, txy)[:, tour.targets, tour.headings]
    for stale in range(6):
        age = np.zeros(6)
        age[tour.targets.index(stale)] = 500.0
        stops, worst, _ = P.place_on_tour(tour, join, age)
        assert tour.targets[int(stops[0])] == stale, "joins the tour at the stale target"
        assert math.isclose(worst, max(tour.cycle_s, 500.0 + join[0, stops[0]]))


def test_tour_gaps_counts_the_way_back() -> None:
    tour = P.Tour((0, 1, 2), (0, 0, 0), (10.0, 20.0, 30.0))
    assert P.tour_gaps(tour, np.array([5.0])) == 60.0
    assert P.tour_gaps(tour, np.array([0.0, 10.0])) == 50.0


def test_leg_table_is_exact_near_and_a_lower_bound_far() -> None:
    from planner.tracks import AvoidOracle

    rng = np.random.default_rng(5)
    txy = rng.uniform(0.0, 8000.0, (14, 2))
    zones = np.array([[4000.0, 4000.0, 500.0]])
    txy = txy[np.hypot(txy[:, 0] - 4000.0, txy[:, 1] - 4000.0) > 900.0]
    th = P.entry_headings()
    oracle = AvoidOracle()
    full = P.leg_costs(oracle, txy, th, 25.0, 110.0, zones)
    table = P.LegTable(oracle, txy, th, 25.0, 110.0, zones, near=3)
    near = table.exact
    assert near.sum(axis=1).min() >= 4  # itself and its 3 nearest (or more: symmetric)
    np.testing.assert_allclose(table.cost[near[:, None, :, None].repeat(4, 1).repeat(4, 3)],
                               full[near[:, None, :, None].repeat(4, 1).repeat(4, 3)])  # fmt: skip
    far = ~near
    assert (table.cost.transpose(0, 2, 1, 3)[far] <= full.transpose(0, 2, 1, 3)[far] + 1e-9).all()
    table.price([(0, j) for j in range(1, txy.shape[0])])
    np.testing.assert_allclose(table.cost[0], full[0])


def test_ortools_subtours_with_more_vehicles_than_runs() -> None:
    cost = planar_costs(7, 14, 2)
    arcs = P.cheapest_legs(cost)
    routes = P.ortools_subtours(arcs, 14, P.ortools_cycle(arcs))
    assert sorted(j for r in routes for j in r) == list(range(14))
    plan = P.plan_patrol(cost, np.full((20, 14, 2), 50.0), loiter_s=10.0)
    assert sorted(j for t in plan.tours for j in t.targets) == list(range(14))
    assert all(g >= 0 for g in plan.tour), "every UAV has a tour"
