"""What the planner caches between periods is what it would compute afresh.

`WorldArrays` reuses target columns while the Target objects are the same and
R_min while speeds and banks are; the planner tests visits by a sorted-x band
for large fleets. Each must agree exactly with the plain computation, through
replaced, moved, popping-up and lost objects.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import planner.planner as planner_module
from planner.planner import Planner
from planner.sim.bench import Mission, random_world
from planner.units import min_turn_radius_m
from planner.world import Target, World, WorldArrays


def fresh(world: World) -> dict[str, np.ndarray]:
    """The snapshot arrays straight from the objects."""
    vs = [v for v in world.vehicles if v.alive]
    ts = [x for x in world.targets if x.active(world.t_s)]
    rmin = min_turn_radius_m(
        np.array([v.speed_mps for v in vs]), np.array([v.max_bank_deg for v in vs])
    )
    rmin = np.array(
        [r if v.turn_radius_m is None else v.turn_radius_m for v, r in zip(vs, rmin, strict=True)]
    )
    return {
        "vid": np.array([v.id for v in vs]),
        "starts": np.array([(v.x_m, v.y_m, v.theta_rad) for v in vs]).reshape(-1, 3),
        "v": np.array([v.speed_mps for v in vs]),
        "rmin": rmin,
        "tid": np.array([x.id for x in ts]),
        "txy": np.array([(x.x_m, x.y_m) for x in ts]).reshape(-1, 2),
        "trad": np.array([x.radius_m for x in ts]),
        "tau": np.array([x.tau_s for x in ts]),
        "t_last": np.array([math.nan if x.last_visit_s is None else x.last_visit_s for x in ts]),
        "tvx": np.array([x.speed_mps * math.cos(x.theta_rad) for x in ts]),
    }


def check(arrays: WorldArrays, world: World) -> int:
    snap = arrays.snapshot(world)
    for name, want in fresh(world).items():
        np.testing.assert_array_equal(getattr(snap, name), want, err_msg=name)
    assert snap.tids == tuple(int(j) for j in fresh(world)["tid"])
    return snap.targets_version


def test_snapshots_follow_every_kind_of_change() -> None:
    world = random_world(6, 12, 4, seed=3)
    extra = Target(99, 500.0, 500.0, 200.0, appears_s=world.t_s + 2.0)
    world = replace(world, targets=(*world.targets, extra))
    arrays = WorldArrays()
    v0 = check(arrays, world)
    # Same objects, later: same version (nothing to recompute), t_last a fresh copy.
    assert check(arrays, world.with_time(world.t_s + 1.0)) == v0
    arrays.snapshot(world).t_last[:] = -1.0
    check(arrays, world)
    # A visit replaces one target: new t_last, same version.
    ts = list(world.targets)
    ts[2] = replace(ts[2], last_visit_s=world.t_s)
    world = replace(world, targets=tuple(ts))
    assert check(arrays, world) == v0
    # The pop-up becomes active: a new version.
    world = world.with_time(world.t_s + 2.0)
    v1 = check(arrays, world)
    assert v1 != v0
    # A target moves: a new version.
    ts = list(world.targets)
    ts[0] = replace(ts[0], x_m=ts[0].x_m + 5.0, speed_mps=3.0)
    world = replace(world, targets=tuple(ts))
    assert check(arrays, world) != v1
    # A vehicle is lost, another gets an effective turn radius, a third changes speed.
    vs = list(world.vehicles)
    vs[0] = replace(vs[0], alive=False)
    vs[1] = replace(vs[1], turn_radius_m=321.0)
    vs[2] = replace(vs[2], speed_mps=vs[2].speed_mps + 3.0)
    check(arrays, replace(world, vehicles=tuple(vs)))
    check(arrays, world)


def run(n: int, k: int, m: int, cycles: int) -> list[tuple]:
    mission = Mission(random_world(n, k, m, seed=5))
    planner, world, out = Planner(), mission.world, []
    for _ in range(cycles):
        res = planner.step(world)
        out.append(
            (res.events, [(d.vehicle_id, d.target_id, d.mode, d.course_rad) for d in res.decisions])
        )
        world = mission.advance(res.decisions)
    return out


def test_band_search_for_visits_finds_what_the_full_test_finds(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(planner_module, "_SMALL_PAIRS", 10**9)
    every_pair = run(20, 120, 6, 40)
    monkeypatch.setattr(planner_module, "_SMALL_PAIRS", 0)
    band = run(20, 120, 6, 40)
    assert band == every_pair
    assert any(e.startswith("visit") for events, _ in band for e in events)
