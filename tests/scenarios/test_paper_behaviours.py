"""The paper's scenario behaviours, flown in closed loop on configs/scenarios/ (planner.sim).

Durations are shortened to where each behaviour shows, and in scenarios 7 and
8 the event (loss, pop-up) is moved earlier, same geometry, to keep the suite
fast. Each test names the objective that reproduces the paper's behaviour
(docs/results.md has which objectives do); every run also checks that no UAV
entered a forbidden zone.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from planner.scenario import Event, Scenario, load_scenario
from planner.sim import simulator as sim
from planner.sim.cli import planner_config

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"


def fly(
    name: str, duration_s: float, objective: str, scenario: Scenario | None = None
) -> sim.SimResult:
    scenario = scenario or load_scenario(SCENARIOS / f"{name}.yaml")
    result = sim.run(scenario, planner_config(scenario, objective), duration_s=duration_s)
    assert result.summary["fr_violation_s"] == 0.0
    assert float(result.history.clearance_m.min()) > 0.0
    return result


def visited_by(result: sim.SimResult, t_from_s: float = 0.0) -> dict[int, set[int]]:
    """UAV id -> targets it entered at or after t_from_s."""
    out: dict[int, set[int]] = {uid: set() for uid in result.history.uav_ids}
    for v in result.history.visits:
        if v.t_s >= t_from_s:
            out[v.uav_id].add(v.target_id)
    return out


def test_scenario_1_one_uav_serves_1_2_the_other_3_4() -> None:
    result = fly("scenario-1", 500.0, "gain")
    served = visited_by(result)
    assert sorted(map(frozenset, served.values()), key=min) == [{1, 2}, {3, 4}]


def test_scenario_3_each_uav_keeps_to_its_own_target() -> None:
    result = fly("scenario-3", 400.0, "greedy")
    served = visited_by(result)
    assert all(len(s) == 1 for s in served.values()), served
    own = [next(iter(s)) for s in served.values()]
    assert sorted(own) == [1, 2, 3, 4, 5]
    # ... and keeps coming back to it.
    counts = result.summary["visits"]
    assert all(counts[str(t)] >= 3 for t in own)


def _turn_to_6_after_5(result: sim.SimResult) -> float:
    """Seconds from UAV 4's first entry into target 5 to its first assignment to target 6."""
    h = result.history
    i = h.uav_ids.index(4)
    t5 = next(v.t_s for v in h.visits if v.uav_id == 4 and v.target_id == 5)
    # Right after 5, UAV 4 sets off for another target (7), not straight back to 6.
    k5 = int(np.searchsorted(h.t_s, t5)) + 2
    assert h.uav_target[k5, i] not in (5, 6)
    after = (h.t_s >= t5) & (h.uav_target[:, i] == 6)
    return float(h.t_s[int(np.argmax(after))] - t5) if after.any() else float("inf")


def test_scenario_5_uav4_turns_to_target_6_earlier_with_smaller_tau() -> None:
    t55 = _turn_to_6_after_5(fly("scenario-5-tau55", 300.0, "gain"))
    t70 = _turn_to_6_after_5(fly("scenario-5-tau70", 300.0, "gain"))
    assert t55 < 150.0 and t55 < t70


LOSS_S = 300.0
"""Scenario 7's loss moved from 1000 s to 300 s for the test (same geometry, same UAVs)."""


def test_scenario_7_lost_uavs_targets_are_taken_over() -> None:
    scenario = load_scenario(SCENARIOS / "scenario-7.yaml")
    assert {e.lose_uav for e in scenario.events} == {2, 4}
    early = replace(scenario, events=(Event(LOSS_S, 2), Event(LOSS_S, 4)))
    result = fly("scenario-7", LOSS_S + 500.0, "gain", early)
    h = result.history
    # The targets UAVs 2 and 4 were flying to when lost (the paper: "UAV 1 takes target 1,
    # which was assigned to UAV 2 before its loss") ...
    k = int(np.searchsorted(h.t_s, LOSS_S)) - 1
    orphans = {int(h.uav_target[k, h.uav_ids.index(u)]) for u in (2, 4)} - {-1}
    assert orphans
    # ... are taken over and visited again by the survivors.
    after = set().union(*(s for u, s in visited_by(result, LOSS_S).items() if u in (1, 3, 5)))
    assert orphans <= after, (orphans, after)
    # The lost UAVs visit nothing after the loss and stop moving.
    h = result.history
    for uid in (2, 4):
        i = h.uav_ids.index(uid)
        assert not h.uav_alive[h.t_s >= LOSS_S, i].any()
        assert not any(v.uav_id == uid and v.t_s > LOSS_S for v in h.visits)


POPUP_S = 300.0
"""Scenario 8's pop-ups moved from 1000 s to 300 s for the test (same geometry)."""


def test_scenario_8_pop_up_targets_are_visited_soon_after_they_appear() -> None:
    scenario = load_scenario(SCENARIOS / "scenario-8.yaml")
    popups = [t for t in scenario.targets if t.appears_s > 0]
    assert sorted((t.id, t.appears_s) for t in popups) == [(7, 1000.0), (8, 1000.0)]
    early = replace(
        scenario,
        targets=tuple(
            replace(t, appears_s=POPUP_S) if t.appears_s else t for t in scenario.targets
        ),
    )
    result = fly("scenario-8", POPUP_S + 300.0, "gain", early)
    assert any(POPUP_S <= t < POPUP_S + 0.2 and "pop-up" in e for t, e in result.history.events)
    for target in (7, 8):
        firsts = [v.t_s for v in result.history.visits if v.target_id == target]
        assert firsts and min(firsts) >= POPUP_S
        # Within 5 minutes (the region is 10 km x 8 km; a UAV flies 7.5 km in 300 s).
        assert min(firsts) - POPUP_S < 300.0
