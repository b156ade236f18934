"""planner.sim.simulator closed loop (events, replans, trace) and the uavplan-sim command line."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from planner.reward import OBJECTIVES
from planner.scenario import parse_scenario
from planner.sim import cli
from planner.sim import simulator as sim
from planner.sim.metrics import summary_from_trace
from planner.world import World


@dataclass(frozen=True)
class Decision:
    vehicle_id: int
    target_id: int | None
    path: Any
    course_rad: float
    mode: str = "target"


@dataclass(frozen=True)
class Plan:
    decisions: tuple[Decision, ...]


@dataclass
class NearestStandIn:
    """Test-only stand-in planner: each UAV heads straight for the nearest active target."""

    calls: list[float] = field(default_factory=list)
    alive_seen: list[tuple[float, tuple[int, ...]]] = field(default_factory=list)

    def step(self, world: World) -> Plan:
        self.calls.append(world.t_s)
        self.alive_seen.append((world.t_s, tuple(v.id for v in world.alive_vehicles())))
        out = []
        for v in world.alive_vehicles():
            active = world.active_targets()
            if not active:
                out.append(Decision(v.id, None, None, v.theta_rad, "hold"))
                continue
            best = min(active, key=lambda t: math.hypot(t.x_m - v.x_m, t.y_m - v.y_m))
            course = math.atan2(best.y_m - v.y_m, best.x_m - v.x_m)
            out.append(Decision(v.id, best.id, None, course))
        return Plan(tuple(out))


SCEN = """\
name: loop
duration_s: 60
step_s: 1.0
region: {x_min: 0, y_min: 0, x_max: 3000, y_max: 3000}
uavs:
  - {id: 1, x: 100, y: 100, heading_deg: 90, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 100, y: 2900, heading_deg: 90, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 600, y: 100, radius_m: 100}
  - {id: 2, x: 2500, y: 1500, radius_m: 100, appears_s: 10.55}
  - {id: 3, x: 1500, y: 1500, radius_m: 100, speed_mps: 5, heading_deg: 0}
forbidden:
  - {id: 1, x: 1500, y: 2500, radius_m: 200}
events:
  - {t_s: 20.05, lose_uav: 2}
"""


def run_standin(**kw: Any) -> tuple[sim.SimResult, NearestStandIn]:
    standin = NearestStandIn()
    result = sim.run(parse_scenario(SCEN), planner=standin, objective="standin", **kw)
    return result, standin


def test_events_and_visits_trigger_immediate_replans() -> None:
    result, standin = run_standin()
    calls = standin.calls
    grid = [c for c in calls if math.isclose(c, round(c), abs_tol=1e-9)]
    assert len(grid) == 60  # every planning period
    # Pop-up at 10.55 s -> first physics step at or after it (10.6 s).
    assert any(math.isclose(c, 10.6) for c in calls)
    # Loss at 20.05 s -> replan at 20.1 s without UAV 2.
    t_loss, alive = next((t, a) for t, a in standin.alive_seen if t >= 20.05)
    assert math.isclose(t_loss, 20.1) and alive == (1,)
    # UAV 1 enters target 1 (500 m away, r = 100, 25 m/s) at 16 s; the loop replans at once.
    first = result.history.visits[0]
    assert (first.uav_id, first.target_id) == (1, 1) and math.isclose(first.t_s, 16.0)
    assert result.summary["replans"] == len(calls)
    assert ("lost UAV 2" in [e for _, e in result.history.events]) and any(
        "pop-up target 2" in e for _, e in result.history.events
    )


def test_lost_uav_stops_and_is_marked_dead() -> None:
    result, _ = run_standin()
    h = result.history
    i = h.uav_ids.index(2)
    k_loss = round(20.1 / 0.1)
    assert h.uav_alive[k_loss - 1, i] and not h.uav_alive[k_loss:, i].any()
    assert (h.uav_xy[k_loss:, i] == h.uav_xy[k_loss, i]).all()


def test_moving_target_moves_and_pop_up_stays_put() -> None:
    result, _ = run_standin()
    h = result.history
    j3, j2 = h.target_ids.index(3), h.target_ids.index(2)
    assert math.isclose(h.target_xy[-1, j3, 1] - h.target_xy[0, j3, 1], 5.0 * 60.0, rel_tol=1e-9)
    assert (h.target_xy[:, j2] == h.target_xy[0, j2]).all()
    assert not h.target_active[100, j2] and h.target_active[106, j2]


def test_run_is_deterministic_and_trace_recomputes_summary(tmp_path: Path) -> None:
    rows: list[dict[str, Any]] = []
    a, _ = run_standin(trace=rows.append)
    b, _ = run_standin()
    strip = {"plan_time_ms"}
    assert {k: v for k, v in a.summary.items() if k not in strip} == {
        k: v for k, v in b.summary.items() if k not in strip
    }
    assert len(rows) == 601 and rows[0]["t"] == 0.0 and rows[-1]["t"] == 60.0
    assert set(rows[5]["uavs"][0]) == {"id", "x", "y", "heading_deg", "alive", "target"}
    assert set(rows[5]["targets"][0]) == {"id", "x", "y", "radius_m", "active"}
    trace = tmp_path / "t.jsonl"
    trace.write_text("".join(json.dumps(r) + "\n" for r in rows))
    again = summary_from_trace(trace, parse_scenario(SCEN), "standin")
    strip |= {"replans"}
    assert {k: v for k, v in again.items() if k not in strip} == {
        k: v for k, v in a.summary.items() if k not in strip
    }


def test_physics_step_divides_planning_period() -> None:
    assert sim.physics_step_s(1.0, 0.1) == pytest.approx(0.1)
    assert sim.physics_step_s(1.0, 0.3) == pytest.approx(0.1)
    assert sim.physics_step_s(1.0, 0.03) == pytest.approx(1.0 / 34)
    assert sim.physics_step_s(0.25, 0.1) == pytest.approx(0.25 / 3)


def test_history_clearance_matches_summary() -> None:
    result, _ = run_standin(vehicle_model="arduplane")
    assert result.summary["min_fr_clearance_m"] == pytest.approx(
        float(result.history.clearance_m.min()), abs=1e-3
    )


# ---- command line (bad input never reaches the planner) ----


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_missing_file_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_main(["/nonexistent.yaml"], capsys)
    assert code == 2 and err.count("\n") == 1 and "/nonexistent.yaml" in err


def test_cli_bad_scenario_names_entry_and_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCEN.replace("radius_m: 200", "radius_m: -2"))
    code, _, err = run_main([str(bad)], capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"{bad}: forbidden[0] (id 1), radius_m" in err


def test_cli_bad_option_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_main(["x.yaml", "--objective", "nope"], capsys)
    assert code == 2 and err.count("\n") == 1 and "--objective" in err
    assert all(name in err for name in OBJECTIVES)  # the valid ones are listed
    code, _, err = run_main(["x.yaml", "--duration", "-5"], capsys)
    assert code == 2 and "--duration" in err
    code, _, err = run_main(["x.yaml", "--vehicle-model", "px4"], capsys)
    assert code == 2 and "--vehicle-model" in err


def test_figures_are_written_as_pngs(tmp_path: Path) -> None:
    from planner.sim import plot

    result, _ = run_standin()
    written = plot.write_figures(parse_scenario(SCEN), result, tmp_path / "figs")
    names = sorted(p.name for p in written)
    # The scenario has events, so the before/after split is drawn too.
    assert names == ["information.png", "paths-after.png", "paths-before.png", "paths.png"]
    for p in written:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


# ---- command line, end to end with the real planner ----


def test_cli_runs_writes_json_trace_and_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = tmp_path / "s.yaml"
    scen.write_text(SCEN.replace("duration_s: 60", "duration_s: 25"))
    out_json, trace, figs = tmp_path / "o.json", tmp_path / "t.jsonl", tmp_path / "figs"
    argv = [str(scen), "--json", str(out_json), "--trace", str(trace), "--plot", str(figs)]
    code, out, err = run_main([*argv, "--objective", "greedy", "--seed", "3"], capsys)
    assert code == 0, err
    summary = json.loads(out_json.read_text())
    assert summary["scenario"] == "loop" and summary["objective"] == "greedy"
    assert summary["duration_s"] == 25.0 and summary["fr_violation_s"] == 0.0
    assert summary["replans"] >= 25 and summary["plan_time_ms"]["median"] > 0
    assert "mean_information" in out and f"coverage {summary['coverage']}," in out
    assert (figs / "paths.png").exists() and (figs / "information.png").exists()
    rows = trace.read_text().splitlines()
    assert len(rows) == 251 and max(json.loads(r)["t"] for r in rows) == 25.0
    again = summary_from_trace(trace, parse_scenario(SCEN), "greedy")
    fairness = ["coverage", "worst_idle_s", "worst_idle_tau", "jain", "min_share", "per_target"]
    for key in ["mean_information", "final_information", "visits", "visit_sequence", *fairness]:
        assert again[key] == summary[key], key
    # every target that appeared in the 25 s (the pop-up at 10.55 s too) has its entry
    assert set(summary["per_target"]) == {"1", "2", "3"}
    assert summary["per_target"]["2"]["worst_idle_s"] <= 25.0 - 10.55
    # Deterministic: the same run again gives the same summary (timings aside).
    code, _, _ = run_main(
        [str(scen), "--json", str(tmp_path / "b.json"), "--objective", "greedy"], capsys
    )
    other = json.loads((tmp_path / "b.json").read_text())
    assert code == 0
    assert {k: v for k, v in other.items() if k != "plan_time_ms"} == {
        k: v for k, v in summary.items() if k != "plan_time_ms"
    }


def test_cli_json_to_stdout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scen = tmp_path / "s.yaml"
    scen.write_text(SCEN)
    code, out, _ = run_main([str(scen), "--duration", "3", "--json", "-"], capsys)
    assert code == 0 and json.loads(out)["duration_s"] == 3.0


def test_cli_unknown_planner_key_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = tmp_path / "s.yaml"
    scen.write_text(SCEN + "planner: {objektive: gain}\n")
    code, _, err = run_main([str(scen), "--duration", "2"], capsys)
    assert code == 2 and err.count("\n") == 1 and f"{scen}: planner" in err and "objektive" in err


def test_cli_unknown_objective_in_the_file_exits_2_listing_the_valid_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = tmp_path / "s.yaml"
    scen.write_text(SCEN + "planner: {objective: fastest}\n")
    code, _, err = run_main([str(scen), "--duration", "2"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"{scen}: planner, objective: unknown 'fastest'" in err
    assert all(name in err for name in OBJECTIVES)
    # --objective overrides the file's, but the file itself must be right
    code, _, err = run_main([str(scen), "--duration", "2", "--objective", "gain"], capsys)
    assert code == 2 and "fastest" in err


def test_arduplane_runs_plan_with_the_radius_the_model_really_turns_at() -> None:
    from planner.world import Vehicle

    v = Vehicle(1, 0.0, 0.0, 0.0, 25.0, 30.0)
    assert sim.effective_turn_radius_m("ideal", v) == pytest.approx(v.r_min_m)
    # The ArduPlane-like model needs ~1.6x R_min for a 90 deg turn (roll-in, course loop).
    r_ardu = sim.effective_turn_radius_m("arduplane", v)
    assert 1.3 * v.r_min_m < r_ardu < 2.5 * v.r_min_m
    seen: dict[str, set[float | None]] = {}
    for model in ("ideal", "arduplane"):
        standin = NearestStandIn()
        radii: set[float | None] = set()
        orig = standin.step

        def spy(world: World, orig: Any = orig, radii: set[float | None] = radii) -> Plan:
            radii.update(v.turn_radius_m for v in world.vehicles)
            return orig(world)

        standin.step = spy  # type: ignore[method-assign]
        sim.run(parse_scenario(SCEN), planner=standin, vehicle_model=model, duration_s=2.0)
        seen[model] = radii
    assert seen["ideal"] == {None}
    (r_seen,) = seen["arduplane"]
    assert r_seen == pytest.approx(r_ardu)
