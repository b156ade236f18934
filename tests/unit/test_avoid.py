"""Forbidden-zone-safe paths: pinned geometry, infeasible pairs, near-zone rules, batching."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.geometry.avoid import (
    ORBIT_SLACK_M,
    ORBIT_SNAP_FRACTION,
    PREFER_TURNING_M,
    AvoidanceMap,
    SafePath,
    pose_is_recoverable,
    relaxed_margin,
    safe_loiter,
    safe_path,
    safe_path_lengths,
)
from planner.geometry.dubins import dubins_lengths, shortest_path
from planner.geometry.primitives import point_clearance, turning_centres

R = 100.0


def _sampled_clearance(path: SafePath, zones: np.ndarray, step: float = 1.0) -> np.ndarray:
    xs, ys, _ = path.sample(step)
    return point_clearance(xs, ys, zones).min(axis=0)  # per zone


def _loiter_ok(pose: tuple[float, float, float], r: float, zones: np.ndarray) -> bool:
    for d in (1.0, -1.0):
        cx, cy = turning_centres(pose[0], pose[1], pose[2], r, d)
        if (np.hypot(cx - zones[:, 0], cy - zones[:, 1]) - zones[:, 2] - r).min() > 0:
            return True
    return False


def test_without_zones_the_safe_length_is_the_dubins_length() -> None:
    starts = np.array([[0.0, 0.0, 0.3], [500.0, -200.0, 2.0]])
    goals = np.array([[1000.0, 400.0], [-300.0, 50.0], [20.0, 10.0]])
    th = np.array([0.0, 1.0, -2.0])
    got = safe_path_lengths(starts, np.full(2, R), goals, th, np.zeros((0, 3)))
    want = dubins_lengths(
        starts[:, None, 0], starts[:, None, 1], starts[:, None, 2], goals[:, 0], goals[:, 1], th, R
    )
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_detour_around_one_zone_is_the_tangent_arc_tangent_geodesic() -> None:
    # Start and goal on the tangent lines of the inflated circle (radius R_z + margin),
    # headed along them: the optimum is tangent + arc + tangent, with no end turns.
    rz, d = 300.0, 2000.0
    rho = rz + R + ORBIT_SLACK_M
    alpha = math.asin(rho / d)
    zones = np.array([[0.0, 0.0, rz]])
    start, goal = (-d, 0.0, alpha), (d, 0.0, -alpha)
    p = safe_path(start, R, goal[:2], goal[2], zones)
    assert p is not None
    tangent = math.sqrt(d * d - rho * rho)
    geodesic = 2 * tangent + rho * (math.pi - 2 * math.acos(rho / d))
    assert p.length_m == pytest.approx(geodesic, rel=1e-9)
    assert p.min_clearance_m(zones) == pytest.approx(R + ORBIT_SLACK_M, abs=1e-6)
    assert shortest_path(start, goal, R).length_m < geodesic  # the direct path was shorter


def test_detour_passes_several_zones_and_keeps_the_margin() -> None:
    zones = np.array([[1000.0, 0.0, 200.0], [2000.0, 50.0, 250.0], [3000.0, -40.0, 200.0]])
    p = safe_path((0.0, 0.0, 0.0), R, (4000.0, 0.0), 0.0, zones)
    assert p is not None and len(p.pieces) > 1
    assert _sampled_clearance(p, zones).min() >= R - 1e-6
    assert p.min_clearance_m(zones) >= R - 1e-6
    assert p.length_m > 4000.0


def test_overlapping_zones_are_passed_round_their_union() -> None:
    # Two zones overlapping across the straight line; the gap "between" them is inside both.
    zones = np.array([[1000.0, 150.0, 200.0], [1000.0, -150.0, 200.0]])
    p = safe_path((0.0, 0.0, 0.0), R, (2000.0, 0.0), 0.0, zones)
    assert p is not None
    cl = _sampled_clearance(p, zones, 0.5)
    assert cl.min() >= R - 1e-6
    xs, ys, _ = p.sample(1.0)
    at_zone = np.abs(xs - 1000.0) < 5.0
    assert (np.abs(ys[at_zone]) > 350.0).all()  # round the union's top or bottom, not through


def test_pair_infeasible_when_goal_or_start_inside_a_zone() -> None:
    zones = np.array([[1000.0, 0.0, 200.0]])
    starts = np.array([[0.0, 0.0, 0.0], [1000.0, 100.0, 0.0]])  # second starts inside
    goals = np.array([[1050.0, 0.0], [3000.0, 0.0]])  # first goal inside
    out = safe_path_lengths(starts, np.full(2, R), goals, np.zeros(2), zones)
    assert np.isinf(out[0, 0]) and np.isfinite(out[0, 1])
    assert np.isinf(out[1]).all()
    assert safe_path((0.0, 0.0, 0.0), R, (1050.0, 0.0), 0.0, zones) is None


def test_goal_without_a_clear_loiter_circle_is_never() -> None:
    # Goal heading east between two zones that its left and right turning circles both
    # cut: arriving there could not be held safely, though the lane itself is clear.
    zones = np.array([[2000.0, 250.0, 60.0], [2000.0, -250.0, 60.0]])
    out = safe_path_lengths(np.array([[0.0, 0.0, 0.0]]), [R], [[2000.0, 0.0]], [0.0], zones)
    assert np.isinf(out[0, 0])
    # Heading north instead, its turning circles lie east and west, clear of both.
    out2 = safe_path_lengths(
        np.array([[0.0, 0.0, 0.0]]), [R], [[2000.0, 0.0]], [math.pi / 2], zones
    )
    assert np.isfinite(out2[0, 0])


def test_target_close_to_a_zone_uses_the_relaxed_margin_and_stays_outside() -> None:
    zones = np.array([[1500.0, 0.0, 300.0]])
    c = 30.0  # goal 30 m from the zone edge, inside the 100 m margin
    goal = (1500.0, -300.0 - c)
    p = safe_path((0.0, -600.0, 0.0), R, goal, 0.0, zones)
    assert p is not None
    need = float(relaxed_margin(c, R))
    assert need == pytest.approx(15.0)
    cl = _sampled_clearance(p, zones, 0.5).min()
    assert cl > 0.0
    assert p.min_clearance_m(zones) >= need - 1e-6
    assert np.hypot(p.end_pose[0] - goal[0], p.end_pose[1] - goal[1]) < 1e-6
    assert _loiter_ok(p.end_pose, R, zones)


def test_start_inside_the_margin_can_still_leave() -> None:
    zones = np.array([[0.0, 0.0, 300.0]])
    start = (0.0, 340.0, 0.0)  # 40 m from the edge, flying tangentially
    p = safe_path(start, R, (2000.0, 2000.0), 0.5, zones)
    assert p is not None
    assert p.min_clearance_m(zones) >= float(relaxed_margin(40.0, R)) - 1e-6


def test_batch_lengths_equal_single_paths() -> None:
    rng = np.random.default_rng(11)
    zones = np.c_[rng.uniform(0, 3000, (6, 2)), rng.uniform(80, 300, 6)]
    amap = AvoidanceMap(zones)
    starts = np.c_[rng.uniform(-500, 3500, (4, 2)), rng.uniform(-3, 3, 4)]
    goals = rng.uniform(-500, 3500, (7, 2))
    th = rng.uniform(-3, 3, (4, 7))
    r = np.array([80.0, 100.0, 100.0, 120.0])
    margin = np.array([80.0, 100.0, 50.0, 150.0])
    out = amap.lengths(starts, r, goals, th, margin)
    assert out.shape == (4, 7)
    for i in range(4):
        for k in range(7):
            p = amap.path(starts[i], r[i], goals[k], th[i, k], margin[i])
            if p is None:
                assert np.isinf(out[i, k])
            else:
                assert p.length_m == pytest.approx(out[i, k], rel=1e-9)
    # A shared (K,) goal heading broadcasts over the UAVs; the module function agrees.
    out_k = safe_path_lengths(starts, r, goals, th[0], zones, margin)
    np.testing.assert_array_equal(out_k[0], out[0])


def test_min_clearance_is_exact_against_sampling() -> None:
    zones = np.array([[600.0, 90.0, 120.0], [1200.0, -400.0, 50.0]])
    p = SafePath((shortest_path((0.0, 0.0, 0.0), (1500.0, -300.0, -1.0), R),))
    sampled = _sampled_clearance(p, zones, 0.05).min()
    assert p.min_clearance_m(zones) == pytest.approx(sampled, abs=1e-3)
    assert p.min_clearance_m(zones) <= sampled + 1e-12


def test_safe_loiter_circles_clear_and_recoverability() -> None:
    zones = np.array([[0.0, 2 * R, 0.5 * R], [0.0, -2 * R, 0.5 * R], [2 * R, 0.0, 0.5 * R]])
    pose = (0.0, 0.0, 0.0)
    assert safe_loiter(pose, R, zones) is None  # both circles and every escape blocked
    assert not pose_is_recoverable(pose, R, zones)
    free = (0.0, 0.0, math.pi)  # facing away: straight back then circle is clear
    loiter = safe_loiter(free, R, zones)
    assert loiter is not None and pose_is_recoverable(free, R, zones)
    assert _sampled_clearance(loiter, zones).min() > 0.0
    ex, ey, _ = loiter.end_pose
    one = safe_loiter((5000.0, 0.0, 1.0), R, zones)
    assert one is not None and one.length_m == pytest.approx(2 * math.pi * R)
    assert np.hypot(*(np.array(one.end_pose[:2]) - (5000.0, 0.0))) < 1e-6
    assert np.isfinite(ex) and np.isfinite(ey)


def test_safe_loiter_keeps_the_side_the_vehicle_already_turns_to() -> None:
    # A zone ahead-left: the right circle has more clearance, the left one 2 R of it.
    zones = np.array([[1.5 * R, 4.5 * R, R]])
    pose = (0.0, 0.0, 0.0)

    def side(turning: float) -> float:
        p = safe_loiter(pose, R, zones, turning)
        assert p is not None and _sampled_clearance(p, zones).min() > 0.0
        return math.copysign(1.0, p.pieces[-1].kappa_per_m)

    assert side(0.0) == -1.0  # level: the clearer (right) circle
    assert side(-0.05) == -1.0
    assert side(+0.05) == +1.0  # already turning left: the left circle, clear enough
    # ... but not a side that leaves less than PREFER_TURNING_M while the other has more
    tight = np.array([[0.0, 2 * R + 0.5 * PREFER_TURNING_M, R]])
    p = safe_loiter(pose, R, tight, +0.05)
    assert p is not None and p.pieces[-1].kappa_per_m < 0.0


def test_bad_input_is_rejected() -> None:
    with pytest.raises(ValueError):
        AvoidanceMap(np.array([[0.0, 0.0, -1.0]]))
    with pytest.raises(ValueError):
        safe_path_lengths(np.zeros((1, 3)), [0.0], np.ones((1, 2)), [0.0], np.zeros((0, 3)))


def _orbit_detours(start: tuple[float, float, float], goal: tuple[float, float, float],
                   zone: np.ndarray, rho: float) -> float:  # fmt: skip
    """Shortest safe 'Dubins to the orbit, orbit arc, Dubins to the goal' over 2-degree steps.

    An upper bound built independently of the tangent graph, in the spirit of the
    paper's waypoint detour: every composite whose two Dubins legs keep the margin
    outside the orbit (exact clearance, tested against sampling above) is a safe path, so the
    planner's optimum may not be longer than the best of them.
    """
    phis = np.radians(np.arange(0.0, 360.0, 2.0))
    best = math.inf
    for d in (1.0, -1.0):
        px, py = zone[0] + rho * np.cos(phis), zone[1] + rho * np.sin(phis)
        heading = phis + d * math.pi / 2
        legs_in = np.full(phis.size, np.inf)
        legs_out = np.full(phis.size, np.inf)
        for i in range(phis.size):
            pose = (float(px[i]), float(py[i]), float(heading[i]))
            a = shortest_path(start, pose, R)
            if SafePath((a,)).min_clearance_m(zone[None, :]) >= rho - zone[2] - 1e-6:
                legs_in[i] = a.length_m
            b = shortest_path(pose, goal, R)
            if SafePath((b,)).min_clearance_m(zone[None, :]) >= rho - zone[2] - 1e-6:
                legs_out[i] = b.length_m
        sweep = np.mod(d * (phis[None, :] - phis[:, None]), 2 * math.pi)  # entry i -> exit j
        best = min(best, float((legs_in[:, None] + rho * sweep + legs_out[None, :]).min()))
    return best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_graph_detour_is_no_longer_than_sampled_orbit_detours(seed: int) -> None:
    rng = np.random.default_rng(seed)
    zone = np.array([0.0, 0.0, rng.uniform(150.0, 400.0)])
    a, b = rng.uniform(-0.4, 0.4, 2)
    start = (-1500.0 * math.cos(a), 1500.0 * math.sin(a), float(rng.uniform(-1, 1)))
    goal = (1500.0 * math.cos(b), 1500.0 * math.sin(b), float(rng.uniform(-1, 1)))
    p = safe_path(start, R, goal[:2], goal[2], zone[None, :])
    assert p is not None
    bound = _orbit_detours(start, goal, zone, zone[2] + R + ORBIT_SLACK_M)
    assert np.isfinite(bound)
    assert p.length_m <= bound + 1e-6


def test_planner_oracle_keeps_its_margin_floor_for_a_tight_turning_vehicle() -> None:
    # A 50 m turn radius would, by avoid's default (margin = R_min), pass 50 m from the
    # zone; the planner's floor keeps 100 m, the same path length or longer.
    from planner.tracks import AvoidOracle

    zones = np.array([[1000.0, 0.0, 300.0]])
    start, goal = (0.0, 0.0, 0.0), (2000.0, 0.0)
    plain = AvoidOracle(None, 0.0).path(start, 50.0, goal, 0.0, zones)
    kept = AvoidOracle(None, 100.0).path(start, 50.0, goal, 0.0, zones)
    assert plain is not None and kept is not None
    assert plain.min_clearance_m(zones) < 75.0
    assert kept.min_clearance_m(zones) >= 100.0 - 1e-6
    starts = np.array([start])
    lengths = AvoidOracle(None, 100.0).lengths(
        starts, np.array([50.0]), np.array([goal]), np.array([0.0]), zones
    )
    assert lengths[0, 0] == pytest.approx(kept.length_m)
    # a vehicle that turns wider than the floor keeps avoid's own default (R_min)
    wide = AvoidOracle(None, 100.0).path(start, 150.0, goal, 0.0, zones)
    ref = safe_path(start, 150.0, goal, 0.0, zones)
    assert wide is not None and ref is not None and wide.length_m == ref.length_m


SITL_ZONES = np.array([[2000.0, 3000.0, 700.0], [8000.0, 3000.0, 700.0]])
"""Scenario 1's zones; with R_MIN_SITL the orbit of zone 2 has radius 700 + 281 + 1 m."""
R_MIN_SITL = 281.0
TARGET_3 = (8000.0, 4800.0)


def _best_to_target_3(pose: tuple[float, float, float]) -> SafePath:
    heads = [math.radians(a) for a in range(0, 360, 15)]
    paths = [safe_path(pose, R_MIN_SITL, TARGET_3, h, SITL_ZONES) for h in heads]
    return min((p for p in paths if p is not None), key=lambda p: p.length_m)


def test_a_start_just_inside_an_orbit_joins_it_instead_of_looping_round_the_zone() -> None:
    # Flying zone 2's orbit north on ArduPlane SITL, 0.6 m inside it (t = 147 s of a CI
    # run): the shortest path was a 237 degree loop the other way round, 5.9 km, and the
    # vehicle never reached target 3. 15 m outside it, the path follows the orbit.
    theta = math.radians(60.0)  # compass 30
    inside = _best_to_target_3((8835.0, 2484.0, theta))
    outside = _best_to_target_3((8845.0, 2467.0, theta))
    assert inside.length_m < 1.05 * outside.length_m < 3000.0
    assert _sampled_clearance(inside, SITL_ZONES).min() >= R_MIN_SITL - 1.0  # the margin
    x0, y0, _ = inside.start_pose
    d = math.hypot(x0 - 8000.0, y0 - 3000.0)
    assert d == pytest.approx(700.0 + R_MIN_SITL + ORBIT_SLACK_M + 1.0)  # moved out onto it


def test_only_starts_near_an_orbit_are_moved_and_lengths_agree_with_paths() -> None:
    amap = AvoidanceMap(SITL_ZONES)
    rho = 700.0 + R_MIN_SITL + ORBIT_SLACK_M
    band = ORBIT_SNAP_FRACTION * R_MIN_SITL
    for gap, moved in ((0.5, True), (band - 1.0, True), (band + 1.0, False), (-5.0, False)):
        start = np.array([[8000.0 + rho - gap, 3000.0, math.pi / 2]])
        out = amap.onto_orbits(start, [R_MIN_SITL], [R_MIN_SITL])
        assert (out[0, 0] != start[0, 0]) == moved, gap
        assert out[0, 1] == start[0, 1] and out[0, 2] == start[0, 2]
        length = amap.lengths(start, [R_MIN_SITL], [TARGET_3], [[math.pi / 2]])[0, 0]
        path = amap.path(start[0], R_MIN_SITL, TARGET_3, math.pi / 2)
        assert path is not None and path.length_m == pytest.approx(length, abs=1e-6)
