"""The closed-loop safety property: no UAV ever enters a forbidden zone.

Hypothesis builds random missions (several zones, overlapping zones, targets
near zones, pop-ups, losses, any objective), runs them through the real planner, guidance and
vehicle physics (`planner.sim.simulator`, ideal and ArduPlane-like models), and checks the
UAVs' clearance from every zone at every physics step.

With the ArduPlane-like model the planner plans with the radius that model
really turns at (planner.sim.simulator.effective_turn_radius_m); with the ideal R_min it
cannot follow its paths, and this property found UAVs entering zones
(scripts/repro_zone_entry.py replays that mission).

Starts are generated recoverable: a UAV begins at least `START_CLEARANCE_RMIN`
turn radii clear of every zone (a vehicle already committed into a zone is no
planner's fault). Missions are short (20-30 s, a 2 km square) and small to keep the suite fast;
120 + 80 examples per run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.planner import Planner, PlannerConfig
from planner.reward import OBJECTIVES
from planner.scenario import Scenario, parse_scenario
from planner.sim import simulator as sim
from planner.units import min_turn_radius_m

SIZE_M = 2000.0
START_CLEARANCE_RMIN = 3.0


def _clear(x: float, y: float, zones: list[dict[str, float]], gap: float) -> bool:
    return all(math.hypot(x - z["x"], y - z["y"]) >= z["radius_m"] + gap for z in zones)


@st.composite
def missions(
    draw: st.DrawFn, objectives: tuple[str, ...] = OBJECTIVES
) -> tuple[Scenario, float, str]:
    n_zones = draw(st.integers(2, 5))
    zones: list[dict[str, float]] = []
    for zid in range(1, n_zones + 1):
        if zones and draw(st.booleans()):
            # Overlap an existing zone.
            base = draw(st.sampled_from(zones))
            ang = draw(st.floats(0, 2 * math.pi))
            sep = base["radius_m"] * draw(st.floats(0.3, 1.2))
            x, y = base["x"] + sep * math.cos(ang), base["y"] + sep * math.sin(ang)
        else:
            x = draw(st.floats(300, SIZE_M - 300))
            y = draw(st.floats(300, SIZE_M - 300))
        zones.append({"id": zid, "x": x, "y": y, "radius_m": draw(st.floats(150, 450))})
    speed = draw(st.sampled_from([18.0, 25.0]))
    bank = draw(st.sampled_from([25.0, 30.0, 40.0]))
    r_min = float(min_turn_radius_m(speed, bank))
    uavs: list[dict[str, Any]] = []
    for uid in range(1, draw(st.integers(1, 3)) + 1):
        for _ in range(40):
            x, y = draw(st.floats(0, SIZE_M)), draw(st.floats(0, SIZE_M))
            if _clear(x, y, zones, START_CLEARANCE_RMIN * r_min):
                break
        else:
            continue
        uavs.append(
            {
                "id": uid,
                "x": x,
                "y": y,
                "heading_deg": draw(st.floats(0, 359.9)),
                "speed_mps": speed,
                "max_bank_deg": bank,
            }
        )
    targets: list[dict[str, Any]] = []
    for tid in range(1, draw(st.integers(1, 4)) + 1):
        radius = draw(st.floats(80, 300))
        for _ in range(40):
            if draw(st.booleans()):
                # Near a zone: centre just outside its edge.
                z = draw(st.sampled_from(zones))
                ang = draw(st.floats(0, 2 * math.pi))
                d = z["radius_m"] + draw(st.floats(5, 250))
                x, y = z["x"] + d * math.cos(ang), z["y"] + d * math.sin(ang)
            else:
                x, y = draw(st.floats(0, SIZE_M)), draw(st.floats(0, SIZE_M))
            if 0 <= x <= SIZE_M and 0 <= y <= SIZE_M and _clear(x, y, zones, 1.0):
                break
        else:
            continue
        t: dict[str, Any] = {"id": tid, "x": x, "y": y, "radius_m": radius}
        if draw(st.booleans()):
            t["appears_s"] = draw(st.floats(1, 15))
        if draw(st.integers(0, 3)) == 0:
            t["speed_mps"] = draw(st.floats(0.5, 5))
            t["heading_deg"] = draw(st.floats(0, 359))
        targets.append(t)
    if not uavs:
        uavs.append({"id": 1, "x": 0.0, "y": 0.0, "speed_mps": speed, "max_bank_deg": bank})
        zones = [z for z in zones if _clear(0.0, 0.0, [z], START_CLEARANCE_RMIN * r_min)]
    events = []
    if len(uavs) > 1 and draw(st.booleans()):
        events.append({"t_s": draw(st.floats(3, 15)), "lose_uav": uavs[-1]["id"]})
    doc = {
        "name": "prop",
        "duration_s": 30,
        "region": {"x_min": 0, "y_min": 0, "x_max": SIZE_M, "y_max": SIZE_M},
        "uavs": uavs,
        "targets": targets,
        "forbidden": zones,
        "events": events,
    }
    duration = draw(st.sampled_from([20.0, 30.0]))
    objective = draw(st.sampled_from(objectives))
    return parse_scenario(yaml.safe_dump(doc)), duration, objective


def _assert_never_inside(scenario: Scenario, model: str, duration: float, objective: str) -> None:
    result = sim.run(
        scenario,
        planner=Planner(PlannerConfig(objective=objective)),
        vehicle_model=model,
        duration_s=duration,
        objective=objective,
    )
    h = result.history
    worst = float(np.min(h.clearance_m))
    k = int(np.argmin(h.clearance_m))
    assert worst >= 0.0, (
        f"{model}/{objective}: a UAV is {-worst:.1f} m inside a zone at t = {h.t_s[k]:.1f} s"
    )
    assert result.summary["fr_violation_s"] == 0.0


@settings(max_examples=120, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(missions())
def test_no_uav_enters_a_forbidden_zone_ideal(case: tuple[Scenario, float, str]) -> None:
    _assert_never_inside(case[0], "ideal", case[1], case[2])


@settings(max_examples=80, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(missions())
def test_no_uav_enters_a_forbidden_zone_arduplane(case: tuple[Scenario, float, str]) -> None:
    _assert_never_inside(case[0], "arduplane", case[1], case[2])
