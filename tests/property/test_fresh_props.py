"""The default objective ('fresh') leaves no target behind: a closed-loop property.

Hypothesis builds random missions (a 2.4 km square, 1-3 zones, 2-3 UAVs, 2-5
targets with tau 40-90 s, pop-ups, a UAV loss), flies them through the real
planner, guidance and vehicle physics (`planner.sim.simulator`, ideal and ArduPlane-like
models) under the default objective, and checks, on the flown positions:

- every target that appears is visited;
- a pop-up target is first visited within its nearest UAV's ETA + 2 tau of appearing;
- after a loss, every target the lost UAV was assigned to or had visited is visited
  again within 3 tau + the longest survivor ETA to it;
- no UAV-second inside a zone.

ETAs are the planner's own safe path lengths (planner.geometry.avoid) from the UAVs' flown poses
at that moment, with the best of eight arrival headings. Targets are generated clear of
the zones' safety circles, so every target is reachable. Missions last until every
bound has passed (a loss at 40-150 s, tau <= 90 s, an ETA well under 200 s across the
square: 640 s of mission time, so no claim is left out for the mission's end; it is
asserted), 5 examples per vehicle model.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.geometry import avoid
from planner.planner import Planner, PlannerConfig
from planner.scenario import Scenario, parse_scenario
from planner.sim import simulator as sim

SIZE_M = 2400.0
DURATION_S = 640.0
HEADINGS = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)


def _clear(x: float, y: float, zones: list[dict[str, float]], gap: float) -> bool:
    return all(math.hypot(x - z["x"], y - z["y"]) >= z["radius_m"] + gap for z in zones)


@st.composite
def missions(draw: st.DrawFn) -> Scenario:
    speed, bank = 25.0, 30.0
    gap = 400.0  # > 2 R_min of the ArduPlane-like model: zones never close a target off
    zones: list[dict[str, float]] = []
    for zid in range(1, draw(st.integers(1, 3)) + 1):
        x, y = draw(st.floats(500, SIZE_M - 500)), draw(st.floats(500, SIZE_M - 500))
        r = draw(st.floats(100, 250))
        if all(math.hypot(x - z["x"], y - z["y"]) >= r + z["radius_m"] + 2 * gap for z in zones):
            zones.append({"id": zid, "x": x, "y": y, "radius_m": r})

    def point(min_gap: float) -> tuple[float, float] | None:
        for _ in range(30):
            x, y = draw(st.floats(100, SIZE_M - 100)), draw(st.floats(100, SIZE_M - 100))
            if _clear(x, y, zones, min_gap):
                return x, y
        return None

    uavs: list[dict[str, Any]] = []
    for uid in range(1, draw(st.integers(2, 3)) + 1):
        p = point(gap)
        if p is not None:
            heading = draw(st.floats(0, 359))
            uavs.append({"id": uid, "x": p[0], "y": p[1], "heading_deg": heading,
                         "speed_mps": speed, "max_bank_deg": bank})  # fmt: skip
    targets: list[dict[str, Any]] = []
    for tid in range(1, draw(st.integers(2, 5)) + 1):
        p = point(gap)
        if p is None:
            continue
        t: dict[str, Any] = {"id": tid, "x": p[0], "y": p[1],
                             "radius_m": draw(st.floats(120, 300)),
                             "tau_s": draw(st.floats(40, 90))}  # fmt: skip
        if draw(st.integers(0, 2)) == 0:
            t["appears_s"] = draw(st.floats(20, 150))
        targets.append(t)
    events = []
    if len(uavs) > 1 and draw(st.booleans()):
        events.append({"t_s": draw(st.floats(40, 150)), "lose_uav": uavs[-1]["id"]})
    doc = {
        "name": "fresh-prop", "duration_s": DURATION_S,
        "region": {"x_min": 0, "y_min": 0, "x_max": SIZE_M, "y_max": SIZE_M},
        "uavs": uavs or [{"id": 1, "x": 50.0, "y": 50.0}],
        "targets": targets or [{"id": 1, "x": SIZE_M / 2, "y": 100.0}],
        "forbidden": zones, "events": events,
    }  # fmt: skip
    return parse_scenario(yaml.safe_dump(doc))


def _visited(h: sim.SimHistory, sc: Scenario) -> dict[int, np.ndarray]:
    """Target id -> (T,) whether a live UAV is inside its disk at each physics step."""
    out = {}
    for j, tg in enumerate(sc.targets):
        d = np.hypot(
            h.uav_xy[:, :, 0] - h.target_xy[:, j, None, 0],
            h.uav_xy[:, :, 1] - h.target_xy[:, j, None, 1],
        )
        out[tg.id] = ((d <= tg.radius_m) & h.uav_alive).any(axis=1) & h.target_active[:, j]
    return out


def _etas_s(h: sim.SimHistory, sc: Scenario, k: int, rows: list[int], r_min: float) -> np.ndarray:
    """(len(rows), K) safe-path ETAs from the flown poses at step k, best arrival heading."""
    dxy = h.uav_xy[k + 1, rows] - h.uav_xy[k, rows]
    starts = np.column_stack([h.uav_xy[k, rows], np.arctan2(dxy[:, 1], dxy[:, 0])])
    zones = np.array([(z.x_m, z.y_m, z.radius_m) for z in sc.forbidden]).reshape(-1, 3)
    goals = np.array([(t.x_m, t.y_m) for t in sc.targets])
    rmin = np.full(len(rows), r_min)
    best = np.full((len(rows), goals.shape[0]), np.inf)
    for th in HEADINGS:
        length = avoid.safe_path_lengths(starts, rmin, goals, np.full(goals.shape[0], th), zones)
        best = np.minimum(best, length)
    return best / sc.uavs[0].speed_mps


def _check(sc: Scenario, model: str) -> None:
    result = sim.run(sc, planner=Planner(PlannerConfig()), vehicle_model=model, objective="fresh")
    h = result.history
    assert result.summary["fr_violation_s"] == 0.0
    assert float(np.min(h.clearance_m)) >= 0.0
    visited = _visited(h, sc)
    t = h.t_s
    r_min = sim.effective_turn_radius_m(model, sc.initial_world().vehicles[0])
    col = {tg.id: j for j, tg in enumerate(sc.targets)}
    for tg in sc.targets:
        assert visited[tg.id].any(), f"target {tg.id} never visited ({model})"
        if tg.appears_s > 0:
            k = int(np.searchsorted(t, tg.appears_s))
            alive = [i for i in range(len(h.uav_ids)) if h.uav_alive[k, i]]
            eta = float(_etas_s(h, sc, k, alive, r_min)[:, col[tg.id]].min())
            first = float(t[np.argmax(visited[tg.id])])
            bound = tg.appears_s + eta + 2.0 * tg.tau_s
            assert first <= bound, f"pop-up {tg.id} first visited at {first:.0f} s > {bound:.0f} s"
    for ev in sc.events:
        if ev.lose_uav is None:
            continue
        k = int(np.searchsorted(t, ev.t_s))
        lost = h.uav_ids.index(ev.lose_uav)
        before = t < ev.t_s
        mine = {int(j) for j in h.uav_target[:k, lost] if j >= 0}
        alive = [i for i in range(len(h.uav_ids)) if h.uav_alive[k, i]]
        etas = _etas_s(h, sc, k, alive, r_min)
        for tid in sorted(mine):
            tg = sc.targets[col[tid]]
            again = visited[tid] & ~before
            bound = ev.t_s + 3.0 * tg.tau_s + float(etas[:, col[tid]].max())
            assert bound < t[-1], f"mission too short for target {tid}'s bound {bound:.0f} s"
            assert again.any(), f"target {tid} of lost UAV {ev.lose_uav} never visited again"
            when = float(t[np.argmax(again)])
            assert when <= bound, f"target {tid}: visited again at {when:.0f} s > {bound:.0f} s"


_SETTINGS = settings(
    max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


@_SETTINGS
@given(missions())
def test_fresh_visits_every_target_within_its_bounds_ideal(sc: Scenario) -> None:
    _check(sc, "ideal")


@_SETTINGS
@given(missions())
def test_fresh_visits_every_target_within_its_bounds_arduplane(sc: Scenario) -> None:
    _check(sc, "arduplane")
