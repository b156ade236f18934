"""`objective: patrol` on the paper's scenarios 1-9: every target visited, no zone entered.

Each mission is flown for a little more than the time its patrol needs to reach
every target once (measured, docs/patrol.md); the loss and pop-ups of scenarios
7-9 are moved to 150 s, same geometry, to keep the suite fast. A target that
pops up must be reached after it appears, and the survivors of a loss must
reach every target after the loss.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from planner.scenario import Event, Scenario, load_scenario
from planner.sim import simulator as sim
from planner.sim.cli import planner_config

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
OBJECTIVE = "patrol"
EVENT_S = 150.0
"""Where the loss and pop-ups of scenarios 7-9 are moved."""

CASES = {
    "scenario-1": 300.0,
    "scenario-2": 330.0,
    "scenario-3": 80.0,
    "scenario-4": 450.0,
    "scenario-5-tau100": 450.0,
    "scenario-6": 450.0,
    "scenario-7": 800.0,
    "scenario-8": 700.0,
    "scenario-9": 800.0,
}


def early(scenario: Scenario) -> Scenario:
    """The scenario's losses and pop-ups moved to EVENT_S."""
    events = tuple(Event(EVENT_S, e.lose_uav) for e in scenario.events)
    targets = tuple(replace(t, appears_s=EVENT_S) if t.appears_s else t for t in scenario.targets)
    return replace(scenario, events=events, targets=targets)


@pytest.mark.parametrize(("name", "duration_s"), CASES.items())
def test_patrol_visits_every_target_and_enters_no_zone(name: str, duration_s: float) -> None:
    scenario = early(load_scenario(SCENARIOS / f"{name}.yaml"))
    result = sim.run(scenario, planner_config(scenario, OBJECTIVE), duration_s=duration_s)
    assert result.summary["objective"] == OBJECTIVE
    assert result.summary["fr_violation_s"] == 0.0
    assert float(result.history.clearance_m.min()) > 0.0
    last_event = max((e.t_s for e in scenario.events), default=0.0)
    for t in scenario.targets:
        since = max(t.appears_s, last_event)
        seen = [v.t_s for v in result.history.visits if v.target_id == t.id and v.t_s >= since]
        assert seen, f"{name}: target {t.id} not visited after {since:.0f} s"
