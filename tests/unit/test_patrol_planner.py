"""`objective: patrol` in the planner, flown in closed loop (planner.sim, the real geometry.avoid).

Re-plans on a loss, a pop-up, a rejoin and a drifting moving target; the tours
are the ones the vehicles actually fly; the command line takes the objective.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planner.patrol import DRIFT_SHARE, PatrolState
from planner.planner import Planner, PlannerConfig
from planner.scenario import parse_scenario
from planner.sim import cli
from planner.sim import simulator as sim
from planner.world import Region, Target, Vehicle, World

TWO_CLUSTERS = """
name: two-clusters
duration_s: 420
region: {x_min: 0, y_min: 0, x_max: 5000, y_max: 4000}
uavs:
  - {id: 1, x: 1000, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 3400, y: 300, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 800, y: 1500, radius_m: 200}
  - {id: 2, x: 800, y: 2900, radius_m: 200}
  - {id: 3, x: 3600, y: 1500, radius_m: 200}
  - {id: 4, x: 3600, y: 2900, radius_m: 200}
forbidden:
  - {id: 1, x: 2200, y: 2200, radius_m: 400}
events:
  - {t_s: 60, lose_uav: 2}
"""


def patrol_planner() -> Planner:
    return Planner(PlannerConfig(objective="patrol"))


def test_after_a_loss_the_survivor_patrols_the_lost_uavs_targets() -> None:
    scenario = parse_scenario(TWO_CLUSTERS)
    p = patrol_planner()
    result = sim.run(scenario, planner=p, objective="patrol")
    assert result.summary["fr_violation_s"] == 0.0
    before = {v.target_id for v in result.history.visits if v.uav_id == 1 and v.t_s < 60}
    after = {v.target_id for v in result.history.visits if v.uav_id == 1 and v.t_s >= 60}
    assert before <= {1, 2}, "before the loss UAV 1 keeps to its own cluster"
    assert after == {1, 2, 3, 4}, "after it, UAV 1 serves the lost UAV's cluster too"
    plan = p._patrol.plan
    assert plan is not None and p._patrol.replans == 2
    assert sorted(plan.tours[0].targets) == [0, 1, 2, 3] and plan.tour == (0,)


def test_before_the_loss_each_uav_has_its_own_cluster() -> None:
    scenario = parse_scenario(TWO_CLUSTERS.replace("t_s: 60", "t_s: 1000"))
    p = patrol_planner()
    result = sim.run(scenario, planner=p, objective="patrol", duration_s=300.0)
    plan = p._patrol.plan
    assert plan is not None and plan.shape == "subtours"
    served = {u: {v.target_id for v in result.history.visits if v.uav_id == u} for u in (1, 2)}
    assert served == {1: {1, 2}, 2: {3, 4}}
    # Each target is revisited within its sub-tour's computed cycle (plus the join).
    for j in (1, 2, 3, 4):
        times = [v.t_s for v in result.history.visits if v.target_id == j]
        assert len(times) >= 2
        assert max(np.diff(times)) <= plan.steady_idle_s * 1.1 + 5.0


def test_a_popup_target_is_put_on_the_tour_and_visited() -> None:
    text = TWO_CLUSTERS.replace("events:\n  - {t_s: 60, lose_uav: 2}\n", "")
    text = text.replace(
        "forbidden:",
        "  - {id: 5, x: 2200, y: 3600, radius_m: 200, appears_s: 40}\nforbidden:",
    )
    p = patrol_planner()
    result = sim.run(parse_scenario(text), planner=p, objective="patrol", duration_s=400.0)
    assert p._patrol.replans == 2
    plan = p._patrol.plan
    assert plan is not None
    assert sorted(j for t in plan.tours for j in t.targets) == [0, 1, 2, 3, 4]
    assert any(v.target_id == 5 and v.t_s > 40 for v in result.history.visits)
    assert result.summary["fr_violation_s"] == 0.0


def world(t: float, vehicles: list[Vehicle], targets: list[Target]) -> World:
    return World(t, Region(0.0, 0.0, 6000.0, 6000.0), tuple(vehicles), tuple(targets), ())


def test_a_rejoining_uav_is_given_a_place_on_the_tours_again() -> None:
    targets = [Target(j, 1000.0 + 1500.0 * (j % 3), 1000.0 + 2000.0 * (j // 3), 200.0)
               for j in range(1, 7)]  # fmt: skip
    a, b = Vehicle(1, 500.0, 500.0, 0.0, 25.0, 30.0), Vehicle(2, 5500.0, 500.0, 0.0, 25.0, 30.0)
    p = patrol_planner()
    first = p.step(world(0.0, [a, b], targets))
    assert all(d.target_id is not None for d in first.decisions)
    lost = p.step(world(1.0, [a, Vehicle(2, 5500.0, 525.0, 0.0, 25.0, 30.0, alive=False)],
                        targets))  # fmt: skip
    assert [d.vehicle_id for d in lost.decisions] == [1]
    back = p.step(world(2.0, [a, b], targets))
    assert p._patrol.replans == 3
    assert {d.vehicle_id: d.target_id is not None for d in back.decisions} == {1: True, 2: True}
    assert any(e.startswith("patrol ") for e in back.events)
    # Nothing changed at the next period: the plan is kept.
    p.step(world(3.0, [a, b], targets))
    assert p._patrol.replans == 3


def test_a_moving_target_that_drifts_far_triggers_a_replan() -> None:
    state = PatrolState()
    state.plan = None
    vids, tids = (1,), (1, 2)
    txy = np.array([[0.0, 0.0], [3000.0, 0.0]])
    moving = np.array([False, True])
    trad = np.full(2, 100.0)
    assert state.due(vids, tids, txy, moving, trad, 25.0)  # no plan yet
    from planner.patrol import PatrolPlan, Tour

    tour = Tour((0, 1), (0, 0), (120.0, 120.0))
    state.plan = PatrolPlan((tour,), (0,), (0,), 300.0, 240.0, "cycle")
    state._key, state._plan_xy = (vids, tids), txy.copy()
    bound = max(100.0, DRIFT_SHARE * 240.0 * 25.0)
    near = txy + np.array([[0.0, 0.0], [0.9 * bound, 0.0]])
    far = txy + np.array([[0.0, 0.0], [1.1 * bound, 0.0]])
    assert not state.due(vids, tids, near, moving, trad, 25.0)
    assert state.due(vids, tids, far, moving, trad, 25.0)
    assert not state.due(vids, tids, far, np.array([False, False]), trad, 25.0)
    assert state.due((1, 2), tids, txy, moving, trad, 25.0), "a rejoin re-plans"
    assert state.due(vids, (1, 2, 3), txy, moving, trad, 25.0), "a pop-up re-plans"


def test_moving_targets_are_patrolled_where_they_will_be() -> None:
    text = """
name: movers
duration_s: 1000
region: {x_min: 0, y_min: 0, x_max: 5000, y_max: 5000}
uavs:
  - {id: 1, x: 500, y: 500, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 1000, y: 4000, radius_m: 200, speed_mps: 4, heading_deg: 90}
  - {id: 2, x: 4000, y: 1000, radius_m: 200, speed_mps: 4, heading_deg: 0}
  - {id: 3, x: 4000, y: 4000, radius_m: 200}
"""
    p = patrol_planner()
    result = sim.run(parse_scenario(text), planner=p, objective="patrol")
    assert p._patrol.replans >= 2, "the movers drifted far enough to re-plan"
    first = p._patrol.plan
    assert first is not None
    for j in (1, 2, 3):
        times = [0.0] + [v.t_s for v in result.history.visits if v.target_id == j] + [1000.0]
        assert len(times) >= 4, (j, times)
        # No target starves while the tour is re-priced: about one cycle between visits.
        assert max(np.diff(times)) < 500.0, (j, times)


def test_cli_flies_patrol_and_names_it(
    tmp_path: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = tmp_path / "s.yaml"  # type: ignore[operator]
    scen.write_text(TWO_CLUSTERS)
    code = cli.main([str(scen), "--objective", "patrol", "--duration", "30", "--json", "-"])
    out = capsys.readouterr().out
    assert code == 0
    summary = json.loads(out[: out.rindex("}") + 1])
    assert summary["objective"] == "patrol" and summary["fr_violation_s"] == 0.0
    assert math.isfinite(summary["mean_information"])


def test_scenario_file_selects_patrol() -> None:
    cfg = PlannerConfig.from_overrides({"objective": "patrol"})
    assert cfg.objective == "patrol"


def test_bench_times_the_objective_it_is_given(capsys: pytest.CaptureFixture[str]) -> None:
    from planner.sim import bench

    argv = ["--uavs", "2", "--targets", "5", "--forbidden", "1", "--reps", "3", "--no-memory"]
    assert bench.main([*argv, "--objective", "patrol"]) == 0
    (case,) = json.loads(capsys.readouterr().out)["cases"]
    assert case["objective"] == "patrol" and case["repetitions"] == 3
    assert case["decision_modes"].get("target", 0) > 0
    assert bench.main([*argv, "--objective", "tour"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "patrol" in err and "rate" in err
