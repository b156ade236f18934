"""planner.sim.metrics: eq 7 information, visits, zone clearance, and recomputation from a trace."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from planner.scenario import parse_scenario
from planner.sim.metrics import MissionMetrics, TargetSample, UavSample, summary_from_trace
from planner.world import ForbiddenZone

T1 = TargetSample(1, 0.0, 0.0, 10.0)
T2 = TargetSample(2, 100.0, 0.0, 10.0)


def test_unvisited_targets_give_no_information() -> None:
    m = MissionMetrics([], {1: (1.0, 100.0)})
    for t in range(5):
        m.update(float(t), [UavSample(1, 50.0, 50.0)], [T1])
    assert m.information == 0.0 and m.mean_information == 0.0 and m.last_visit_s == {}


def test_visit_then_exact_exponential_decay() -> None:
    m = MissionMetrics([], {1: (2.0, 50.0)})
    m.update(0.0, [UavSample(1, 0.0, 0.0)], [T1])  # inside: visited at 0
    m.update(100.0, [UavSample(1, 500.0, 0.0)], [T1])
    assert math.isclose(m.information, 2.0 * math.exp(-2.0))
    # integral of 2 exp(-t/50) over [0, 100] / 100
    assert math.isclose(m.mean_information, 2.0 * 50.0 * (1 - math.exp(-2.0)) / 100.0)


def test_information_stays_full_while_inside() -> None:
    m = MissionMetrics([], {1: (1.0, 100.0)})
    for k in range(11):
        m.update(k * 0.1, [UavSample(1, 0.0, 0.0)], [T1])
    assert m.information == 1.0
    assert math.isclose(m.mean_information, 100.0 * (1 - math.exp(-0.001)) / 0.1)


def test_visits_count_entries_and_sequence_per_uav() -> None:
    m = MissionMetrics([])
    path = [(0.0, 0.0), (50.0, 0.0), (100.0, 0.0), (100.0, 5.0), (50.0, 0.0), (0.0, 0.0)]
    got = []
    for k, (x, y) in enumerate(path):
        got += m.update(float(k), [UavSample(7, x, y), UavSample(8, 500.0, 0.0)], [T1, T2])
    assert [(v.t_s, v.uav_id, v.target_id) for v in got] == [(0.0, 7, 1), (2.0, 7, 2), (5.0, 7, 1)]
    s = m.summary("x", "paper")
    assert s["visits"] == {"1": 2, "2": 1}
    assert s["visit_sequence"] == {"7": [1, 2, 1]}


def test_inactive_targets_and_dead_uavs_do_not_count() -> None:
    m = MissionMetrics([])
    popup = TargetSample(1, 0.0, 0.0, 10.0, active=False)
    assert m.update(0.0, [UavSample(1, 0.0, 0.0)], [popup]) == []
    assert m.update(1.0, [UavSample(1, 0.0, 0.0, alive=False)], [T1]) == []
    assert m.update(2.0, [UavSample(1, 0.0, 0.0)], [T1])[0].target_id == 1


def test_zone_violation_seconds_and_clearance() -> None:
    zone = ForbiddenZone(1, 0.0, 0.0, 100.0)
    m = MissionMetrics([zone])
    m.update(0.0, [UavSample(1, 300.0, 0.0), UavSample(2, 0.0, 250.0)], [])
    assert m.fr_violation_s == 0.0 and m.min_fr_clearance_m == pytest.approx(150.0)
    m.update(0.5, [UavSample(1, 50.0, 0.0), UavSample(2, 0.0, 90.0)], [])
    m.update(1.0, [UavSample(1, 50.0, 0.0), UavSample(2, 0.0, 200.0, alive=False)], [])
    assert m.fr_violation_s == pytest.approx(1.5)  # 2 x 0.5 s + 1 x 0.5 s
    assert m.min_fr_clearance_m == pytest.approx(-50.0)


def test_no_zones_gives_null_clearance() -> None:
    m = MissionMetrics([])
    m.update(0.0, [UavSample(1, 0.0, 0.0)], [])
    assert m.summary("x", "gain")["min_fr_clearance_m"] is None


def test_samples_out_of_order_are_rejected() -> None:
    m = MissionMetrics([])
    m.update(1.0, [], [])
    with pytest.raises(ValueError, match="time order"):
        m.update(0.5, [], [])


def test_summary_shape_and_plan_times() -> None:
    m = MissionMetrics([ForbiddenZone(1, 0.0, 0.0, 1.0)])
    m.update(0.0, [UavSample(1, 5.0, 0.0)], [T2])
    m.update(2.0, [UavSample(1, 5.0, 0.0)], [T2])
    s = m.summary("scenario-x", "gain", plan_times_ms=[1.0, 2.0, 3.0, 10.0], replans=4)
    assert set(s) == {
        "scenario", "duration_s", "objective", "mean_information", "final_information",
        "fr_violation_s", "min_fr_clearance_m", "visits", "visit_sequence", "plan_time_ms",
        "replans", "coverage", "worst_idle_s", "worst_idle_tau", "jain", "min_share",
        "per_target",
    }  # fmt: skip
    assert s["per_target"] == {"2": {"visits": 0, "share": 0.0, "worst_idle_s": 2.0}}
    assert s["plan_time_ms"]["median"] == 2.5 and s["plan_time_ms"]["max"] == 10.0
    assert s["duration_s"] == 2.0 and s["replans"] == 4
    json.dumps(s, allow_nan=False)


SCEN = """\
name: tr
duration_s: 10
region: {x_min: 0, y_min: 0, x_max: 1000, y_max: 1000}
uavs: [{id: 1, x: 10, y: 10, speed_mps: 20, max_bank_deg: 30}]
targets: [{id: 1, x: 100, y: 10, radius_m: 20, info: 2.0, tau_s: 30}]
forbidden: [{id: 1, x: 500, y: 500, radius_m: 50}]
"""


def test_summary_from_trace_matches_live_accumulator(tmp_path: Path) -> None:
    scenario = parse_scenario(SCEN)
    live = MissionMetrics.for_scenario(scenario)
    rows = []
    for k in range(100):
        t = k * 0.1
        x = 10.0 + 20.0 * t
        row = {
            "t": t,
            "uavs": [{"id": 1, "x": x, "y": 10.0, "heading_deg": 90.0, "alive": True, "target": 1}],
            "targets": [{"id": 1, "x": 100.0, "y": 10.0, "radius_m": 20.0, "active": True}],
        }
        rows.append(json.dumps(row))
        live.update(t, [UavSample(1, x, 10.0)], [TargetSample(1, 100.0, 10.0, 20.0)])
    trace = tmp_path / "trace.jsonl"
    trace.write_text("\n".join(rows) + "\n")
    again = summary_from_trace(trace, scenario, "paper")
    assert again == live.summary("tr", "paper")
    assert again["visits"] == {"1": 1} and again["mean_information"] > 0


def test_summary_from_trace_without_targets_uses_scenario(tmp_path: Path) -> None:
    scenario = parse_scenario(SCEN)
    rows = [
        {"t": float(t), "uavs": [{"id": 1, "x": 100.0, "y": 10.0, "alive": True}], "targets": []}
        for t in range(3)
    ]
    trace = tmp_path / "mock.jsonl"
    trace.write_text("".join(json.dumps(r) + "\n" for r in rows))
    s = summary_from_trace(trace, scenario)
    assert s["visits"] == {"1": 1} and s["final_information"] == 2.0
