"""uavplan-bench: the random missions are realistic, the benchmark runs and reports sane numbers.

No timing is asserted (speed lives in benchmarks/ and docs/performance.md).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from planner.sim import bench
from planner.world import World


def _arrays(w: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    uxy = np.array([(v.x_m, v.y_m) for v in w.vehicles])
    txy = np.array([(t.x_m, t.y_m, t.radius_m) for t in w.targets])
    return uxy, txy, w.zone_array


def test_random_world_is_seeded_and_sized() -> None:
    a = bench.random_world(6, 15, 4, seed=3)
    b = bench.random_world(6, 15, 4, seed=3)
    c = bench.random_world(6, 15, 4, seed=4)
    assert a == b
    assert a != c
    assert (len(a.vehicles), len(a.targets), len(a.zones)) == (6, 15, 4)
    assert len({v.id for v in a.vehicles}) == 6 and len({t.id for t in a.targets}) == 15


def test_zones_do_not_cover_targets_and_uavs_start_clear_and_spread() -> None:
    w = bench.random_world(20, 40, 8, seed=1)
    uxy, txy, z = _arrays(w)
    r_min = max(v.r_min_m for v in w.vehicles)
    dt = np.hypot(txy[:, None, 0] - z[None, :, 0], txy[:, None, 1] - z[None, :, 1])
    # Target disk, plus a loiter circle beside it, clear of every zone.
    assert (dt - z[None, :, 2] - txy[:, None, 2] > 2 * r_min).all()
    du = np.hypot(uxy[:, None, 0] - z[None, :, 0], uxy[:, None, 1] - z[None, :, 1])
    assert (du - z[None, :, 2] > 2 * r_min).all()
    gaps = [math.dist(p, q) for p, q in itertools.combinations(uxy.tolist(), 2)]
    assert min(gaps) > 4 * r_min
    assert all(w.region.contains(x, y) for x, y in uxy)


def test_some_targets_recently_visited_some_long_ago_some_never() -> None:
    w = bench.random_world(4, 60, 3, seed=2)
    ages = [(w.t_s - t.last_visit_s) / t.tau_s for t in w.targets if t.last_visit_s is not None]
    never = sum(t.last_visit_s is None for t in w.targets)
    assert never > 0
    assert any(0.0 <= a < 1.0 for a in ages)
    assert any(a >= 2.0 for a in ages)


def test_impossible_layout_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    # 200 zones in the paper-sized region leave no room for the targets.
    assert bench.main(["--uavs", "2", "--targets", "5", "--forbidden", "200", "--reps", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavplan-bench:") and "\n" not in err


def test_mission_moves_vehicles_along_their_paths() -> None:
    mission = bench.Mission(bench.random_world(5, 10, 3, seed=0))
    planner = bench._make_planner()
    w0 = mission.world
    res = planner.step(w0)
    w1 = mission.advance(res.decisions)
    assert w1.t_s == pytest.approx(w0.t_s + bench.PERIOD_S)
    for v0, v1 in zip(w0.vehicles, w1.vehicles, strict=True):
        step = math.hypot(v1.x_m - v0.x_m, v1.y_m - v0.y_m)
        # Flown along the path: a chord of at most V dt, barely shorter on a turn.
        assert 0.9 * v0.speed_mps <= step <= v0.speed_mps + 1e-6


def test_run_case_reports_sane_numbers() -> None:
    r = bench.run_case(bench.Case(3, 6, 2), reps=4, seed=1)
    assert r["case"] == "3x6x2" and r["repetitions"] == 4
    stats = [r["cycle_ms"], r["cycle_cpu_ms"], *r["stages_ms"].values()]
    assert set(r["stages_ms"]) == set(bench.STAGES)
    for s in stats:
        assert 0.0 < s["median"] <= s["p95"] <= s["max"] < 60_000.0
    # Every stage runs inside the timed call, so no stage can outlast the slowest cycle.
    assert all(s["max"] <= r["cycle_ms"]["max"] + 1e-3 for s in r["stages_ms"].values())
    assert r["cold_cycle_ms"] > 0.0
    assert sum(r["decision_modes"].values()) == 3 * 4
    assert 0.0 < r["memory"]["tracemalloc_peak_mb"] < r["memory"]["ru_maxrss_mb"]
    assert r["mission_s"][1] == pytest.approx(bench.T0_S + 5 * bench.PERIOD_S)


def test_cycle_time_comes_from_the_injected_clock() -> None:
    ticks = itertools.count()
    r = bench.run_case(bench.Case(2, 4, 1), reps=3, memory=False, clock=lambda: next(ticks) * 1e-3)
    # Two clock reads per timed cycle, one tick (1 ms) apart.
    assert r["cycle_ms"] == {"median": 1.0, "p95": 1.0, "max": 1.0}


def test_adaptive_repetitions_stay_within_bounds() -> None:
    r = bench.run_case(bench.Case(2, 4, 1), budget_s=1e-6, memory=False)
    assert r["repetitions"] == 10


def test_fit_exponent_recovers_a_power_law() -> None:
    rows = [
        {"uavs": n, "targets": 20, "cycle_ms": {"median": 0.02 * (20 * n) ** 1.5}}
        for n in (1, 2, 5, 10, 50)
    ]
    fit = bench.fit_exponent(rows)
    assert fit["exponent"] == pytest.approx(1.5, abs=1e-3)
    assert fit["coefficient_ms"] == pytest.approx(0.02, rel=1e-3)
    assert fit["r2"] == pytest.approx(1.0) and fit["points"] == 5
    assert math.isnan(bench.fit_exponent(rows[:1])["exponent"])


def test_sweep_runs_every_case_and_checks_targets(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(bench, "SWEEP_UAVS", (1, 2, 3))
    monkeypatch.setattr(bench, "SWEEP_TARGETS", 4)
    monkeypatch.setattr(bench, "SWEEP_ZONES", 1)
    monkeypatch.setattr(bench, "TARGET_CASES", ((2, 5, 1, 1e9),))
    out = bench.sweep(reps=2)
    assert [r["case"] for r in out["sweep"]] == ["1x4x1", "2x4x1", "3x4x1"]
    assert [c["case"] for c in out["targets"]] == ["2x5x1"]
    assert out["targets"][0]["met"] is True
    assert math.isfinite(out["scaling"]["sweep_n_1_50_k_20"]["exponent"])
    assert out["scaling"]["all_cases"]["points"] == 4
    assert out["scaling"]["all_cases_cpu"]["points"] == 4


def test_cli_prints_json_with_environment(capsys: pytest.CaptureFixture[str]) -> None:
    code = bench.main(["--uavs", "2", "--targets", "3", "--forbidden", "1", "--reps", "2"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    env = report["environment"]
    assert env["numpy"] == np.__version__ and env["python"] and env["scipy"] and env["cpu"]
    (case,) = report["cases"]
    assert (case["uavs"], case["targets"], case["forbidden"]) == (2, 3, 1)
    assert "tracemalloc" in report["memory_note"] and "ru_maxrss" in report["memory_note"]


def test_cli_writes_json_file_and_prints_a_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b.json"
    args = ["--uavs", "1", "--targets", "2", "--forbidden", "0", "--reps", "2", "--no-memory"]
    assert bench.main([*args, "--json", str(out)]) == 0
    assert json.loads(out.read_text())["cases"][0]["case"] == "1x2x0"
    assert "1x2x0" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["--uavs", "0"],
        ["--targets", "many"],
        ["--forbidden", "-1"],
        ["--sweep", "--uavs", "3"],
        ["--json", "/nonexistent-dir/x.json"],
        ["--budget", "0"],
        ["--bogus"],
    ],
)
def test_bad_input_exits_2_with_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert bench.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavplan-bench:") and "\n" not in err


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        bench.main(["--help"])
    assert exc.value.code == 0
    assert "--sweep" in capsys.readouterr().out


def test_markdown_table_lists_every_case_and_the_fit(
    repo_root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "bench_planner", repo_root / "benchmarks" / "bench_planner.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(bench, "SWEEP_UAVS", (1, 2))
    monkeypatch.setattr(bench, "SWEEP_TARGETS", 3)
    monkeypatch.setattr(bench, "SWEEP_ZONES", 1)
    monkeypatch.setattr(bench, "TARGET_CASES", ((2, 4, 1, 1e-9),))
    report = {"environment": bench.environment(), **bench.sweep(reps=2)}
    md = mod.table(report)
    assert "| 2x4x1 |" in md and "**no**" in md  # an impossible target is reported missed
    assert "\n| 1 | 2 |" in md and "\n| 2 | 2 |" in md  # sweep rows: N, repetitions
    assert "sweep_n_1_50_k_20" in md and "Machine:" in md
