"""uavplan-sweep without a cluster: sweep files, the task function, the results file, the report."""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from planner.scenario import parse_scenario
from planner.sim import simulator as sim
from planner.sim import sweep, sweep_report
from planner.sim.cli import planner_config
from planner.sim.scenarios_gen import generate_mission
from planner.sim.sweep_task import RunSpec, estimated_cost, flatten_summary, run_mission

SMALL = """\
name: small
duration_s: 60
region: {x_min: 0, y_min: 0, x_max: 4000, y_max: 4000}
uavs:
  - {id: 1, x: 500, y: 500, heading_deg: 45, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 1500, y: 1500, radius_m: 200}
  - {id: 2, x: 3000, y: 1000, radius_m: 200, tau_s: 60}
forbidden:
  - {id: 1, x: 2200, y: 1200, radius_m: 300}
"""


def test_run_mission_row_holds_the_uavplan_sim_summary() -> None:
    spec = RunSpec(SMALL, "paper", duration_s=40.0)
    row = run_mission(spec)
    scenario = parse_scenario(SMALL)
    direct = sim.run(scenario, planner_config(scenario, "paper"), duration_s=40.0).summary
    got = json.loads(row["summary_json"])
    assert row["status"] == "ok" and row["error"] is None
    assert {k: v for k, v in got.items() if k != "plan_time_ms"} == {
        k: v for k, v in direct.items() if k != "plan_time_ms"
    }
    assert row["mean_information"] == direct["mean_information"]
    assert json.loads(row["visits"]) == direct["visits"]
    assert row["plan_time_ms.median"] == got["plan_time_ms"]["median"]
    assert row["run_id"] == spec.run_id and row["mission_id"] == spec.mission_id
    assert row["scenario"] == "small" and row["objective"] == "paper"
    assert row["version.uavplan"] and row["version.numpy"] == np.__version__
    assert row["wall_s"] > 0 and row["cpu_s"] > 0


def test_a_mission_that_raises_is_a_row_with_its_error() -> None:
    bad = SMALL + "planner: {no_such_setting: 1}\n"
    row = run_mission(RunSpec(bad, "rate", duration_s=10.0))
    assert row["status"] == "error"
    assert "no_such_setting" in row["error"] and "\n" not in row["error"]
    assert "mean_information" not in row


def test_run_identity_is_the_parameters_and_the_text() -> None:
    a = RunSpec(SMALL, "paper", duration_s=60.0)
    assert a.run_id == RunSpec(SMALL, "paper", duration_s=60.0, scenario_file="elsewhere").run_id
    others = [
        RunSpec(SMALL, "rate", duration_s=60.0),
        RunSpec(SMALL, "paper", duration_s=61.0),
        RunSpec(SMALL, "paper", "arduplane", duration_s=60.0),
        RunSpec(SMALL + "\n", "paper", duration_s=60.0),
        RunSpec(SMALL, "paper", duration_s=60.0, seed=1),
    ]
    assert len({a.run_id, *(o.run_id for o in others)}) == 6
    assert a.mission_id == others[0].mission_id != others[3].mission_id


def test_estimated_cost_orders_bigger_and_longer_missions_first() -> None:
    two = SMALL.replace("targets:\n", "targets:\n  - {id: 9, x: 900, y: 3000, radius_m: 200}\n")
    assert estimated_cost(RunSpec(SMALL, "rate", duration_s=60.0)) == 1 * 2 * 60.0
    assert estimated_cost(RunSpec(two, "rate", duration_s=60.0)) == 1 * 3 * 60.0
    assert estimated_cost(RunSpec(SMALL, "rate", duration_s=600.0)) == 1 * 2 * 600.0
    assert estimated_cost(RunSpec("not: [a scenario", "rate")) == 0.0


def test_flatten_summary_rules() -> None:
    s = {
        "mean_information": 1.5,
        "plan_time_ms": {"median": 0.2, "p95": None},
        "visits": {"1": 3},
        "visit_sequence": {"2": [1, 2]},
        "per_target": {"1": {"visits": 3, "share": 0.5}},
    }
    flat = flatten_summary(s)
    assert flat["mean_information"] == 1.5
    assert flat["plan_time_ms.median"] == 0.2 and flat["plan_time_ms.p95"] is None
    assert json.loads(flat["visits"]) == {"1": 3}
    assert json.loads(flat["per_target"]) == s["per_target"]
    assert json.loads(flat["summary_json"]) == s


def _write(tmp_path: Path, body: str, name: str = "sweep.yaml") -> str:
    p = tmp_path / name
    p.write_text(body)
    return str(p)


def test_load_sweep_expands_the_grid(tmp_path: Path) -> None:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "a.yaml").write_text(SMALL)
    path = _write(
        tmp_path,
        "families: [dynamic]\nseeds: [3, 4]\nscenarios: ['m/*.yaml']\n"
        "objectives: [paper, rate]\nvehicle_models: [ideal, arduplane]\nduration_s: 120\n",
    )
    specs = sweep.load_sweep(path)
    assert len(specs) == 3 * 2 * 2
    assert len({s.run_id for s in specs}) == len(specs)
    gen = [s for s in specs if s.family == "dynamic"]
    assert {s.mission_seed for s in gen} == {3, 4}
    assert gen[0].scenario_text in (generate_mission("dynamic", 3), generate_mission("dynamic", 4))
    files = [s for s in specs if s.scenario_file]
    assert files and all(s.scenario_text == SMALL and s.mission_seed is None for s in files)
    assert all(s.duration_s == 120.0 for s in specs)
    # without duration_s each file's own applies
    path2 = _write(tmp_path, "scenarios: ['m/a.yaml']\nobjectives: [rate]\n", "s2.yaml")
    assert [s.duration_s for s in sweep.load_sweep(path2)] == [60.0]


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("families: [swarm]\nobjectives: [rate]\n", "unknown family 'swarm'"),
        ("families: [dynamic]\nobjectives: [fastest]\n", "objectives: planner objective 'fastest'"),
        ("families: [dynamic]\nobjective: [rate]\n", "objective: unknown key"),
        ("families: [dynamic]\n", "objectives: required key missing"),
        ("objectives: [rate]\n", "give families"),
        ("scenarios: ['nothing/*.yaml']\nobjectives: [rate]\n", "matches no file"),
        ("families: [dynamic]\nobjectives: [rate]\nvehicle_models: [glider]\n", "vehicle_models.0"),
        ("families: [dynamic\n", "YAML syntax error"),
        ("- just a list\n", "YAML mapping"),
    ],
)
def test_bad_sweep_file_exits_2_with_one_line(
    tmp_path: Path, body: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, body)
    assert sweep.main([path, "--out", str(tmp_path / "r.parquet")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert needle in err and err.startswith("uavplan-sweep: ")
    assert not (tmp_path / "r.parquet").exists()


def test_unreachable_scheduler_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    path = _write(tmp_path, "families: [dynamic]\nseeds: 1\nobjectives: [rate]\n")
    args = [path, "--out", str(tmp_path / "r.parquet"), "--scheduler", f"tcp://127.0.0.1:{port}"]
    assert sweep.main([*args, "--connect-timeout", "2"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert f"--scheduler tcp://127.0.0.1:{port}: cannot connect" in err


def _row(run_id: str, **kw: Any) -> dict[str, Any]:
    return {"run_id": run_id, "status": "ok", **kw}


def test_results_file_resumes_and_never_keeps_a_run_twice(tmp_path: Path) -> None:
    path = tmp_path / "r.parquet"
    r = sweep.ResultsFile(path)
    assert r.add(_row("a", mean_information=1.0)) and r.add(_row("b", error="x", status="error"))
    assert not r.add(_row("a", mean_information=2.0))
    r.flush()
    again = sweep.ResultsFile(path)
    assert again.done == {"a", "b"}
    assert not again.add(_row("b"))
    assert again.add(_row("c", mean_information=3.0, coverage=0.5))
    again.flush()
    rows = pq.read_table(path).to_pylist()
    assert [x["run_id"] for x in rows] == ["a", "b", "c"]
    assert rows[0]["mean_information"] == 1.0 and rows[0]["coverage"] is None
    assert not list(tmp_path.glob(".*tmp"))


def test_results_file_that_is_not_parquet_is_bad_input(tmp_path: Path) -> None:
    path = tmp_path / "r.parquet"
    path.write_text("not parquet")
    with pytest.raises(sweep.BadInput, match="not a readable Parquet file"):
        sweep.ResultsFile(path)


def test_bootstrap_interval_is_seeded_and_brackets_the_mean() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(2.0, 1.0, 60).tolist()
    m, lo, hi = sweep_report.mean_ci(x)
    assert lo < m < hi and (lo, hi) == sweep_report.mean_ci(x)[1:]
    assert hi - lo == pytest.approx(2 * 1.96 / np.sqrt(60), rel=0.3)
    assert sweep_report.mean_ci([3.0, 3.0]) == (3.0, 3.0, 3.0)


def _report_rows() -> list[dict[str, Any]]:
    rows = []
    for fam in ("surveillance", "dynamic"):
        for i in range(6):
            for obj, bonus in (("paper", 0.0), ("rate", 0.25)):
                rows.append(
                    {
                        "run_id": f"{fam}{i}{obj}",
                        "mission_id": f"{fam}{i}",
                        "family": fam,
                        "objective": obj,
                        "vehicle_model": "ideal",
                        "duration_s": 600.0,
                        "physics_dt_s": 0.1,
                        "seed": 0,
                        "status": "ok",
                        "mean_information": 1.0 + 0.1 * i + bonus,
                        "coverage": 1.0,
                        "worst_idle_s": 300.0 - 10 * i,
                        "fr_violation_s": 2.0 if (fam, i, obj) == ("dynamic", 1, "paper") else 0.0,
                        "jain": 0.9,
                    }
                )
    rows.append(
        {
            "run_id": "e",
            "mission_id": "x",
            "family": "dynamic",
            "objective": "rate",
            "vehicle_model": "ideal",
            "status": "error",
            "error": "boom",
        }
    )
    return rows


def test_report_tables_and_paired_differences(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    r = sweep.ResultsFile(tmp_path / "r.parquet")
    for row in _report_rows():
        r.add(row)
    r.flush()
    assert sweep.main(["report", str(tmp_path / "r.parquet"), "--plot", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("25 runs, 1 with errors.")
    assert "## dynamic" in out and "## surveillance" in out
    # paper on surveillance: information 1.0..1.5 (mean 1.25), coverage all 1.0
    assert "| paper | 6 | 1.250 [" in out and "| 1.000 [1.000, 1.000] |" in out
    assert out.count("| 0.900 [0.900, 0.900] | 0 |") == 3  # Jain, then no run in a zone
    assert out.count("| 0.900 [0.900, 0.900] | 1 |") == 1  # dynamic, paper: one run
    # the paired difference is exactly 0.25 on every mission: a zero-width interval, marked
    assert "| rate - paper | 6 | 0.250 [0.250, 0.250]* | 0.000 [0.000, 0.000] |" in out
    names = sorted(p.name for p in (tmp_path / "fig").iterdir())
    assert "information_vs_worst_idle.png" in names and "box_mean_information.png" in names


def test_report_of_a_missing_file_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert sweep.main(["report", str(tmp_path / "none.parquet")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "no such file" in err
