"""The frozen objectives fly scenarios 1-9 exactly as they always have.

`paper`, `rate`, `gain` and `greedy` are frozen: their summaries on every
configs/scenarios/scenario-*.yaml, flown offline for DURATION_S mission seconds
with the ideal vehicle model, must equal the golden files in golden/ bit for bit
(every key but the host-timing `plan_time_ms`). 600 s is the shortest duration at
which every scenario has visits under every frozen objective, so the reward, the
rules and the revisit logic are exercised, not only the ETAs. The default objective
is not frozen here: it is meant to change.

The golden files were written by `scripts/check_identical.py --duration 600
--write-golden`, which also showed them identical to the revision before the
planner's modules were moved; change one only on purpose, saying why. Changed since:
scenario-9 paper and gain, when the planner's clearance margin got its 100 m floor
(`PlannerConfig.min_margin_m`): that scenario's UAV 4 turns at 87 m. And 17 of the 44
(paper in 8 files, gain in 7, rate and greedy in 1 each) when a start a little inside a
zone's orbit came to be planned from the orbit (`AvoidanceMap.onto_orbits`): from inside
it no tangent joins the orbit, and a vehicle 0.6 m inside flew a loop the other way
round the zone (on ArduPlane SITL it then never reached its target).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from planner.scenario import load_scenario
from planner.sim import simulator
from planner.sim.cli import planner_config

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).resolve().parent / "golden"
FROZEN = ("paper", "rate", "gain", "greedy")
DURATION_S = 600.0
HOST_TIMING_KEYS = ("plan_time_ms",)
SCENARIOS = sorted(
    (ROOT / "configs" / "scenarios").glob("scenario-*.yaml"),
    key=lambda p: (int(p.stem.split("-")[1]), p.stem),
)
CASES = [(s, o) for s in SCENARIOS for o in FROZEN]


def test_every_scenario_and_frozen_objective_has_a_golden_file() -> None:
    expected = {f"{s.stem}__{o}.json" for s, o in CASES}
    assert len(SCENARIOS) == 11
    assert {p.name for p in GOLDEN.glob("*.json")} == expected


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "objective"), CASES, ids=[f"{s.stem}-{o}" for s, o in CASES])
def test_frozen_objective_summary_is_unchanged(scenario: Path, objective: str) -> None:
    golden = json.loads((GOLDEN / f"{scenario.stem}__{objective}.json").read_text("utf-8"))
    s = load_scenario(scenario)
    summary = simulator.run(s, planner_config(s, objective), duration_s=DURATION_S).summary
    got = {k: v for k, v in summary.items() if k not in HOST_TIMING_KEYS}
    # Through JSON, as the golden file was written (string keys, lists, floats by repr).
    got = json.loads(json.dumps(got, allow_nan=False))
    assert sum(golden["visits"].values()) > 0
    assert got == golden
