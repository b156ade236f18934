"""'fresh''s patrol guard (PlannerConfig.patrol_guard), flown in closed loop (planner.sim).

One UAV, two targets close together and two far ones: the staleness bonus alone lets
the far pair wait long while the near pair pays most per second of flight; the guard
hands the fleet to the patrol tours once a target would miss the tours' idle.
"""

from __future__ import annotations

import dataclasses

import pytest

from planner.errors import PlannerError
from planner.planner import Planner, PlannerConfig
from planner.scenario import parse_scenario
from planner.sim import simulator as sim

NEAR_AND_FAR = """
name: near-and-far
duration_s: 1500
region: {x_min: 0, y_min: 0, x_max: 6000, y_max: 3000}
uavs:
  - {id: 1, x: 500, y: 300, heading_deg: 90, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 600, y: 1000, radius_m: 200}
  - {id: 2, x: 600, y: 2000, radius_m: 200}
  - {id: 3, x: 5400, y: 1000, radius_m: 200, tau_s: 200}
  - {id: 4, x: 5400, y: 2000, radius_m: 200, tau_s: 200}
forbidden:
  - {id: 1, x: 3000, y: 1500, radius_m: 300}
"""


def _fly(guard: float) -> tuple[dict[str, object], Planner]:
    scenario = parse_scenario(NEAR_AND_FAR)
    p = Planner(dataclasses.replace(PlannerConfig(), patrol_guard=guard))
    return sim.run(scenario, planner=p, objective="fresh").summary, p


def test_the_guard_caps_the_worst_idle_near_the_tours_and_off_it_does_not() -> None:
    on, p_on = _fly(1.0)
    off, p_off = _fly(0.0)
    assert p_on._guard is not None, "the guard fired and holds (no fleet or target change)"
    assert p_off._guard is None
    plan = p_on._patrol.plan
    assert plan is not None
    tour_idle = plan.steady_idle_s
    for s in (on, off):
        assert s["coverage"] == 1.0 and s["fr_violation_s"] == 0.0
    # Fired when a target, reached at once, would pass 1 x the tours' idle: it is then
    # within the tour of its deadline, and the tours hold it there.
    assert on["worst_idle_s"] <= 1.25 * tour_idle
    assert off["worst_idle_s"] > 1.25 * tour_idle, "without the guard the far pair waits"


def test_the_guard_must_be_a_number_at_least_zero() -> None:
    with pytest.raises(PlannerError, match="patrol_guard"):
        PlannerConfig(patrol_guard=-1.0)
    with pytest.raises(PlannerError, match="patrol_guard"):
        PlannerConfig.from_overrides({"patrol_guard": "high"})
