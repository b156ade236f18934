"""Planner.step: N < K, N = K, N > K, losses, pop-ups, infeasible pairs, holds, timings.

The logic tests use a small fake at the geometry seam (`DubinsOracle`: plain
Dubins paths, infeasible when they come within R_min of a zone) so that they
pin the planner's decisions independently of planner.geometry.avoid; the safety test at
the end uses the real planner.geometry.avoid.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from planner.errors import PlannerError
from planner.geometry.dubins import DubinsPath, dubins_lengths, shortest_path
from planner.planner import STAGES, Planner, PlannerConfig, predict_positions
from planner.rules import RuleSet
from planner.world import ForbiddenZone, Region, Target, Vehicle, World

REGION = Region(0.0, 0.0, 10000.0, 10000.0)


class FakePath(DubinsPath):
    """A Dubins path with the SafePath clearance query the planner uses."""

    def min_clearance_m(self, zones: np.ndarray) -> float:
        x, y, _ = self.sample(5.0)
        d = np.hypot(x[:, None] - zones[None, :, 0], y[:, None] - zones[None, :, 1])
        return float((d - zones[None, :, 2]).min())


def fake_path(start: Any, goal: Any, r: float) -> FakePath:
    p = shortest_path(start, goal, r)
    return FakePath(p.start, p.r_m, p.word, p.seg_lengths_m)


class DubinsOracle:
    """Fake planner.geometry.avoid: Dubins paths, infeasible if a sample is in R_min of a zone."""

    def __init__(self, blocked: set[tuple[int, int]] | None = None) -> None:
        self.blocked = blocked or set()
        self.path_calls = 0

    @staticmethod
    def _clear(path: DubinsPath, zones: np.ndarray, margin: float) -> bool:
        if zones.shape[0] == 0:
            return True
        x, y, _ = path.sample(5.0)
        d = np.hypot(x[:, None] - zones[None, :, 0], y[:, None] - zones[None, :, 1])
        return bool((d >= zones[None, :, 2] + margin).all())

    def lengths(self, starts, r_min, goals_xy, goal_th, zones):  # type: ignore[no-untyped-def]
        n, k = starts.shape[0], goals_xy.shape[0]
        th = np.broadcast_to(goal_th, (n, k))
        out = dubins_lengths(
            starts[:, 0:1],
            starts[:, 1:2],
            starts[:, 2:3],
            goals_xy[None, :, 0],
            goals_xy[None, :, 1],
            th,
            r_min[:, None],
        )
        out = np.array(out, dtype=np.float64)
        for i in range(n):
            for j in range(k):
                p = shortest_path(tuple(starts[i]), (*goals_xy[j], th[i, j]), float(r_min[i]))
                if (i, j) in self.blocked or not self._clear(p, zones, float(r_min[i])):
                    out[i, j] = np.inf
        return out

    def path(self, start, r_min, goal_xy, goal_th, zones):  # type: ignore[no-untyped-def]
        self.path_calls += 1
        p = fake_path(start, (*goal_xy, goal_th), r_min)
        return p if self._clear(p, zones, r_min) else None

    def loiter(self, pose, r_min, zones, turning=0.0):  # type: ignore[no-untyped-def]
        p = FakePath(start=pose, r_m=r_min, word="LSL", seg_lengths_m=(2 * math.pi * r_min, 0, 0))
        return p if self._clear(p, zones, 0.0) else None


def uav(i: int, x: float, y: float, heading_rad: float = 0.0, **kw: Any) -> Vehicle:
    return Vehicle(i, x, y, heading_rad, 25.0, 30.0, **kw)


def tgt(j: int, x: float, y: float, **kw: Any) -> Target:
    return Target(j, x, y, 300.0, **kw)


def world(
    vs: list[Vehicle], ts: list[Target], zs: list[ForbiddenZone] | None = None, t: float = 0.0
) -> World:
    return World(t, REGION, tuple(vs), tuple(ts), tuple(zs or ()))


def planner(**kw: Any) -> Planner:
    """A planner on the fake oracle; the logic cases were built for the 'gain' objective."""
    oracle = kw.pop("oracle", DubinsOracle())
    kw.setdefault("objective", "gain")
    return Planner(PlannerConfig(**kw), oracle=oracle)


def targets_of(res: Any) -> dict[int, int | None]:
    return {d.vehicle_id: d.target_id for d in res.decisions}


# --- configuration -------------------------------------------------------------------


def test_config_from_overrides_accepts_flat_and_nested_rule_keys() -> None:
    cfg = PlannerConfig.from_overrides(
        {"objective": "paper", "rule3": False, "rules": {"horizon_s": 60}, "switch_penalty": 0.2}
    )
    assert cfg.objective == "paper"
    assert cfg.switch_penalty == 0.2
    assert cfg.rules == RuleSet(rule3=False, horizon_s=60)
    assert PlannerConfig.from_overrides({}) == PlannerConfig()
    assert PlannerConfig().objective == "fresh"


@pytest.mark.parametrize(
    ("overrides", "msg"),
    [
        ({"objectiv": "paper"}, "unknown key 'objectiv'"),
        ({"objective": "best"}, "objective"),
        ({"rules": {"rule5": True}}, "unknown key 'rule5'"),
        ({"switch_penalty": -1}, "switch_penalty"),
        ({"switch_penalty": "high"}, "switch_penalty"),
        ({"rule1": 1}, "rule1"),
        ({"rules": [1]}, "mapping"),
    ],
)
def test_config_rejects_unknown_keys_and_bad_values(overrides: dict[str, Any], msg: str) -> None:
    with pytest.raises(PlannerError, match=msg):
        PlannerConfig.from_overrides(overrides)


# --- N < K, N = K, N > K ---------------------------------------------------------------


def test_fewer_uavs_than_targets_each_gets_its_own_nearby_target() -> None:
    p = planner()
    res = p.step(
        world(
            [uav(1, 1000, 1000), uav(2, 9000, 9000, math.pi)],
            [tgt(1, 2500, 1000), tgt(2, 3000, 2500), tgt(3, 7500, 9000), tgt(4, 7000, 7500)],
        )
    )
    got = targets_of(res)
    assert got[1] in {1, 2} and got[2] in {3, 4}
    assert all(d.mode == "target" and d.path is not None for d in res.decisions)


def test_as_many_uavs_as_targets_is_a_perfect_matching() -> None:
    p = planner()
    vs = [uav(i, 1000.0 + 3000 * i, 1000.0, math.pi / 2) for i in range(1, 4)]
    ts = [tgt(j, 1000.0 + 3000 * j, 3000.0) for j in range(1, 4)]
    got = targets_of(p.step(world(vs, ts)))
    assert got == {1: 1, 2: 2, 3: 3}


def test_more_uavs_than_targets_places_every_uav_and_covers_every_target() -> None:
    p = planner()
    vs = [uav(i, 1000.0 * i, 1000.0, math.pi / 2) for i in range(1, 6)]
    ts = [tgt(1, 2000, 5000), tgt(2, 4000, 5000)]
    got = targets_of(p.step(world(vs, ts)))
    assert all(v is not None for v in got.values())
    assert set(got.values()) == {1, 2}
    counts = [list(got.values()).count(j) for j in (1, 2)]
    assert max(counts) - min(counts) <= 1  # each round gives a target one more vehicle


def test_revisit_penalty_auto_applies_only_with_fewer_uavs_than_targets() -> None:
    assert PlannerConfig.from_overrides({"revisit_penalty": False}).revisit_penalty == "off"
    assert PlannerConfig.from_overrides({"revisit_penalty": True}).revisit_penalty == "always"
    with pytest.raises(PlannerError, match="revisit_penalty"):
        PlannerConfig(revisit_penalty="sometimes")
    # One UAV just left target 1 (its own visit); target 2 is farther and equally stale.
    ts = [tgt(1, 5000, 5000, last_visit_s=0.0), tgt(2, 5000, 7500, last_visit_s=0.0)]
    inside = world([uav(1, 5000, 5000, math.pi / 2)], ts, t=0.0)
    out = world([uav(1, 5000, 5400, -math.pi / 2)], ts, t=60.0)
    got = {}
    for obj, mode in (("gain", "auto"), ("rate", "always"), ("rate", "auto")):
        p = planner(objective=obj, revisit_penalty=mode, rules=RuleSet(rule1=False, rule4=False))
        p.step(inside)
        got[obj, mode] = targets_of(p.step(out))[1]
    # N = 1 < K = 2: 'auto' applies eq 15 to 'gain' and sends it on, as 'always' does for
    # 'rate'; 'auto' never applies it to 'rate', which turns back to the near target.
    assert got[("gain", "auto")] == 2
    assert got[("rate", "always")] == 2
    assert got[("rate", "auto")] == 1


def test_extra_uavs_loiter_when_backup_rounds_are_off() -> None:
    p = planner(backup_rounds=False)
    res = p.step(world([uav(1, 1000, 1000), uav(2, 1200, 1000)], [tgt(1, 3000, 3000)]))
    modes = sorted(d.mode for d in res.decisions)
    assert modes == ["loiter", "target"]


def test_greedy_baseline_lets_two_uavs_pick_the_same_target() -> None:
    p = planner(objective="greedy")
    res = p.step(
        world(
            [uav(1, 1000, 1000), uav(2, 1000, 1300)],
            [tgt(1, 3000, 1100), tgt(2, 9000, 9000)],
        )
    )
    assert targets_of(res) == {1: 1, 2: 1}


# --- events ------------------------------------------------------------------------


def test_lost_uav_targets_are_reassigned() -> None:
    p = planner()
    vs = [uav(1, 1000, 1000, math.pi / 2), uav(2, 8000, 8000, math.pi / 2)]
    # Target 2 was just visited (little to gain), target 1 never (full information).
    ts = [tgt(1, 1000, 3000), tgt(2, 8000, 9000, last_visit_s=0.0)]
    assert targets_of(p.step(world(vs, ts, t=0.0))) == {1: 1, 2: 2}
    res = p.step(world([replace(vs[0], alive=False), vs[1]], ts, t=1.0))
    assert "lost 1" in res.events
    assert targets_of(res) == {2: 1}


def test_popup_target_enters_when_it_becomes_active() -> None:
    p = planner()
    vs = [uav(1, 1000, 1000), uav(2, 5000, 1000)]
    ts = [tgt(1, 1000, 4000), tgt(7, 5000, 3000, appears_s=10.0)]
    before = p.step(world(vs, ts, t=0.0))
    assert 7 not in targets_of(before).values()
    after = p.step(world(vs, ts, t=10.0))
    assert "popup 7" in after.events
    assert 7 in targets_of(after).values()


def test_infeasible_pairs_are_never_assigned() -> None:
    # Vehicle row 0 cannot reach target column 0 (its obvious choice).
    p = planner(oracle=DubinsOracle(blocked={(0, 0)}))
    vs = [uav(1, 1000, 1000), uav(2, 8000, 8000)]
    ts = [tgt(1, 2000, 1000), tgt(2, 5000, 5000)]
    for t in range(3):
        got = targets_of(p.step(world(vs, ts, t=float(t))))
        assert got[1] != 1


def test_uav_with_no_feasible_target_loiters_on_a_safe_circle() -> None:
    p = planner(oracle=DubinsOracle(blocked={(0, 0)}))
    res = p.step(world([uav(1, 1000, 1000)], [tgt(1, 4000, 1000)]))
    (d,) = res.decisions
    assert d.mode == "loiter" and d.target_id is None and d.path is not None


def test_a_loiter_is_kept_while_the_vehicle_lags_behind_its_circle() -> None:
    # A slow course loop (or a late link) leaves the vehicle half a turn radius behind
    # where the circle's schedule has it: it is still on its way to that circle, and a
    # new one each period (on whichever side) would fly it straight on instead.
    p = planner(oracle=DubinsOracle(blocked={(0, 0)}))
    (first,) = p.step(world([uav(1, 1000, 1000)], [tgt(1, 4000, 1000)], t=0.0)).decisions
    assert first.mode == "loiter" and first.path is not None
    r = uav(1, 0, 0).r_min_m
    # t = 4 s: the schedule says 100 m along the circle; the vehicle went 80 m straight on
    # and is 0.5 R_min off to the right
    late = uav(1, 1080, 1000 - 0.5 * r)
    (d,) = p.step(world([late], [tgt(1, 4000, 1000)], t=4.0)).decisions
    assert d.mode == "loiter" and d.path is first.path
    # more than R_min from every point of it: a new circle from where the vehicle is
    far = uav(1, 1080, 1000 - 3.0 * r)
    (d2,) = p.step(world([far], [tgt(1, 4000, 1000)], t=5.0)).decisions
    assert d2.mode == "loiter" and d2.path is not first.path


# --- rules inside the planner ---------------------------------------------------------


def test_rule1_holds_heading_while_crossing_its_only_target() -> None:
    p = planner(rules=RuleSet(rule4=False))
    res = p.step(world([uav(1, 5000, 5000, 0.3)], [tgt(1, 5050, 5000)]))
    (d,) = res.decisions
    assert d.mode == "hold" and d.target_id == 1 and d.path is None
    assert d.course_rad == pytest.approx(0.3)


def test_rule1_off_turns_back_into_the_target_instead() -> None:
    p = planner(rules=RuleSet(rule1=False, rule4=False))
    (d,) = p.step(world([uav(1, 5000, 5000, 0.3)], [tgt(1, 5050, 5000)])).decisions
    assert d.mode == "target" and d.path is not None


def test_rule4_keeps_the_heading_after_leaving_then_turns_back() -> None:
    p = planner(rules=RuleSet(rule1=False, reentry_s=15.0))
    inside = world([uav(1, 5000, 5000)], [tgt(1, 5100, 5000)], t=0.0)
    p.step(inside)
    # Left the target at t = 1; re-entry is locked until t = 16.
    out = world([uav(1, 5450, 5000)], [tgt(1, 5100, 5000)], t=1.0)
    assert p.step(out).decisions[0].mode == "hold"
    later = world([uav(1, 5800, 5000)], [tgt(1, 5100, 5000)], t=17.0)
    d = p.step(later).decisions[0]
    assert d.mode == "target" and d.target_id == 1


def test_hold_is_refused_when_the_straight_run_enters_a_zone() -> None:
    zone = ForbiddenZone(1, 5600, 5000, 150)
    p = planner(rules=RuleSet(rule4=False, hold_turn_radii=4.0))
    (d,) = p.step(world([uav(1, 5000, 5000, 0.0)], [tgt(1, 5050, 5000)], [zone])).decisions
    assert d.mode != "hold"


def test_rule2_keeps_the_target_when_the_longer_horizon_disagrees() -> None:
    # Target 1 is close but was just visited by someone else (tau 100 s); target 2 is far
    # and never visited. Now: gain(1) = 1 - e^-1.2 - 0.15 = 0.55 < gain(2) ~ 0.74, so the
    # short horizon switches to 2; 300 s later target 1 would be worth 1 - e^-4.2 - 0.15 =
    # 0.84 > 0.74, so rule 2 keeps the vehicle on target 1.
    rules = {"rule1": False, "rule4": False, "horizon_s": 300.0}
    on = planner(switch_penalty=0.0, rules=RuleSet(**rules))
    off = planner(switch_penalty=0.0, rules=RuleSet(rule2=False, **rules))
    vs = [uav(1, 1000, 1000)]
    fresh = [tgt(1, 4000, 1000), tgt(2, 1000, 6000)]
    visited = [replace(fresh[0], last_visit_s=10.0), fresh[1]]
    for p in (on, off):
        assert targets_of(p.step(world(vs, fresh, t=0.0))) == {1: 1}
    assert targets_of(off.step(world(vs, visited, t=10.0))) == {1: 2}
    assert targets_of(on.step(world(vs, visited, t=10.0))) == {1: 1}


class FlipOracle(DubinsOracle):
    """ETAs that make two vehicles swap their two targets at every call (a ping-pong)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def lengths(self, starts, r_min, goals_xy, goal_th, zones):  # type: ignore[no-untyped-def]
        self.calls += 1
        near, far = 1000.0, 3000.0
        a = np.array([[near, far], [far, near]])
        return a if self.calls % 2 else a[::-1].copy()


def test_rule3_breaks_a_ping_pong_between_two_uavs() -> None:
    vs = [uav(1, 1000, 1000), uav(2, 1000, 2000)]
    ts = [tgt(1, 5000, 1000), tgt(2, 5000, 2000)]
    rules = {"rule1": False, "rule2": False, "rule4": False}
    seqs: dict[bool, list[dict[int, int | None]]] = {}
    for on in (True, False):
        p = planner(oracle=FlipOracle(), switch_penalty=0.0, rules=RuleSet(rule3=on, **rules))
        seqs[on] = []
        for t in range(7):
            res = p.step(world(vs, ts, t=float(t)))
            seqs[on].append(targets_of(res))
            if on and t == 3:
                assert "pingpong 1,2" in res.events
    # Without rule 3 the vehicles swap at every step; with it, after three swaps running
    # each is locked to one of the two targets.
    assert all(seqs[False][t] != seqs[False][t + 1] for t in range(6))
    assert seqs[True][:4] == seqs[False][:4]
    assert all(s == seqs[True][3] for s in seqs[True][3:])
    assert sorted(seqs[True][3].values()) == [1, 2]


# --- moving targets ----------------------------------------------------------------


def test_predicted_positions_move_straight_and_fold_at_the_region_edges() -> None:
    xy = np.array([[5000.0, 5000.0], [9900.0, 100.0]])
    pred = predict_positions(
        xy, np.array([10.0, 10.0]), np.array([0.0, -10.0]), np.array([50.0, 30.0]), REGION
    )
    # 500 m east; the second one bounces: 9900 + 300 -> 9800, 100 - 300 -> 200.
    assert pred.tolist() == [[5500.0, 5000.0], [9800.0, 200.0]]


def test_intercept_aims_at_where_the_moving_target_will_be() -> None:
    mover = tgt(1, 5000, 5000, speed_mps=10.0, theta_rad=math.pi / 2)
    vs = [uav(1, 1000, 5000)]
    # 'rate': the intercept flag of the assignment (the default 'fresh' may hand a lone
    # target to the patrol tours at once, whose legs always aim ahead).
    cfg = PlannerConfig(objective="rate")
    now = Planner(cfg, oracle=DubinsOracle()).step(world(vs, [mover])).decisions[0]
    ahead = Planner(replace(cfg, intercept=True), oracle=DubinsOracle()).step(world(vs, [mover]))
    d = ahead.decisions[0]
    assert now.path.end_pose[:2] == pytest.approx((5000.0, 5000.0))
    ex, ey, _ = d.path.end_pose
    # Arrival after ~160 s of flight: the target is ~1600 m further north by then.
    assert ex == pytest.approx(5000.0)
    assert 1400.0 < ey - 5000.0 < 1900.0


# --- timings and paths ------------------------------------------------------------------


def test_timings_come_from_the_injected_clock_for_every_stage() -> None:
    ticks = iter(np.arange(0.0, 1.0, 0.001))
    # The patrol guard off: one tick per stage of the assignment step.
    cfg = PlannerConfig(patrol_guard=0.0)
    p = Planner(cfg, oracle=DubinsOracle(), clock=lambda: float(next(ticks)))
    assert p.config.objective == "fresh"
    res = p.step(world([uav(1, 1000, 1000)], [tgt(1, 3000, 3000)]))
    assert set(res.timings_ms) == set(STAGES)
    for stage in STAGES[:-1]:
        assert res.timings_ms[stage] == pytest.approx(1.0)
    assert res.timings_ms["total"] == pytest.approx(6.0)


def test_timings_of_a_step_the_patrol_guard_hands_to_the_tours() -> None:
    # A lone target 2.8 km off: its ETA exceeds 0.7 x a one-target tour (one loiter
    # circle), so the guard fires at once; 'world' also holds the ETAs it was judged on.
    ticks = iter(np.arange(0.0, 1.0, 0.001))
    p = Planner(PlannerConfig(), oracle=DubinsOracle(), clock=lambda: float(next(ticks)))
    res = p.step(world([uav(1, 1000, 1000)], [tgt(1, 3000, 3000)]))
    assert any(e.startswith("guard ") for e in res.events)
    assert set(res.timings_ms) == set(STAGES)
    assert res.timings_ms["world"] == pytest.approx(3.0)
    assert res.timings_ms["total"] == pytest.approx(sum(res.timings_ms[s] for s in STAGES[:-1]))


def test_unchanged_assignment_reuses_the_previous_path_object() -> None:
    oracle = DubinsOracle()
    p = planner(oracle=oracle)
    ts = [tgt(1, 4000, 1000), tgt(2, 9000, 9000)]
    a = p.step(world([uav(1, 1000, 1000)], ts, t=0.0)).decisions[0]
    # Flown 25 m along the path (straight east) in 1 s: same goal, on the path -> reuse.
    b = p.step(world([uav(1, 1025, 1000)], ts, t=1.0)).decisions[0]
    assert b.path is a.path and oracle.path_calls == 1
    # Knocked 200 m off the path: a new one is planned from where the vehicle is.
    c = p.step(world([uav(1, 1050, 1200)], ts, t=2.0)).decisions[0]
    assert c.path is not a.path and c.path.start[:2] == (1050.0, 1200.0)


# --- safety with the real planner.geometry.avoid ------------------------------------------------


def _advance(d: Any, v: Vehicle, dt: float) -> Vehicle:
    """Move a vehicle dt seconds along its decision (path start or held course)."""
    if d.path is not None:
        x, y, th = d.path.pose_at(np.array([min(v.speed_mps * dt, d.path.length_m)]))
        return replace(v, x_m=float(x[0]), y_m=float(y[0]), theta_rad=float(th[0]))
    return replace(
        v,
        x_m=v.x_m + v.speed_mps * dt * math.cos(d.course_rad),
        y_m=v.y_m + v.speed_mps * dt * math.sin(d.course_rad),
        theta_rad=d.course_rad,
    )


@st.composite
def risky_worlds(draw: st.DrawFn) -> World:
    """Several (often overlapping) zones, targets hugging them, vehicles outside them."""
    coord = st.floats(1500.0, 8500.0)
    zones = []
    for i in range(draw(st.integers(1, 4))):
        zones.append(ForbiddenZone(i + 1, draw(coord), draw(coord), draw(st.floats(200.0, 900.0))))
    z = np.array([(q.x_m, q.y_m, q.radius_m) for q in zones])

    def clear(x: float, y: float, need: float) -> bool:
        return bool((np.hypot(z[:, 0] - x, z[:, 1] - y) - z[:, 2] >= need).all())

    targets = []
    for j in range(draw(st.integers(1, 5))):
        zi = zones[draw(st.integers(0, len(zones) - 1))]
        ang = draw(st.floats(0.0, 2 * math.pi))
        gap = draw(st.floats(50.0, 600.0))
        x = zi.x_m + (zi.radius_m + gap) * math.cos(ang)
        y = zi.y_m + (zi.radius_m + gap) * math.sin(ang)
        targets.append(tgt(j + 1, x, y, appears_s=draw(st.sampled_from([0.0, 0.0, 2.0]))))
    vehicles = []
    for i in range(draw(st.integers(1, 4))):
        x, y = draw(coord), draw(coord)
        if draw(st.booleans()):
            # Start inside a target (rules 1 and 4 hold headings there), near its zone.
            tj = targets[draw(st.integers(0, len(targets) - 1))]
            x, y = tj.x_m, tj.y_m
        if not clear(x, y, 250.0):
            continue
        vehicles.append(uav(i + 1, x, y, draw(st.floats(-math.pi, math.pi))))
    assume(vehicles)
    return world(vehicles, targets, zones)


@settings(max_examples=25, deadline=None)
@given(risky_worlds(), st.sampled_from(["gain", "paper", "rate", "greedy"]))
def test_planner_never_returns_a_decision_that_enters_a_zone(w: World, objective: str) -> None:
    p = Planner(PlannerConfig(objective=objective))
    zones = w.zone_array
    vs = list(w.vehicles)
    for step in range(4):
        if step == 2 and len(vs) > 1:
            vs[0] = replace(vs[0], alive=False)  # a loss mid-run
        res = p.step(World(float(step), w.region, tuple(vs), w.targets, w.zones))
        by_id = {d.vehicle_id: d for d in res.decisions}
        for d in res.decisions:
            if d.path is not None:
                assert d.path.min_clearance_m(zones) > 0.0, d
            else:
                v = next(q for q in vs if q.id == d.vehicle_id)
                ex = v.x_m + v.speed_mps * math.cos(d.course_rad) * np.linspace(0, 1, 11)
                ey = v.y_m + v.speed_mps * math.sin(d.course_rad) * np.linspace(0, 1, 11)
                dist = np.hypot(ex[:, None] - zones[:, 0], ey[:, None] - zones[:, 1])
                assert (dist > zones[:, 2]).all(), d
        vs = [_advance(by_id[v.id], v, 1.0) if v.id in by_id else v for v in vs]
