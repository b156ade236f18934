"""Run every scenario under every objective (and vehicle model) and print the results table.

    .venv/bin/python benchmarks/results_table.py [--scenarios DIR] [--duration S]
        [--objectives paper,gain,greedy] [--models ideal,arduplane] [--jobs N]
        [--json PATH] [--markdown PATH] [--fairness] [--plot PNG]

Each run is `planner.sim.simulator.run` on one scenario file, exactly what `uavplan-sim`
does. Prints JSON lines (one per run) on stdout as runs finish and, at the
end, the Markdown tables used in docs/results.md. `--fairness` prints one
table per objective instead (mean information, coverage, worst idle in s and
tau, Jain, zone seconds, plan-time median/p95: the summary's fairness keys,
DESIGN §5) and the averages over the scenarios; `--plot PNG` draws mean
information against worst idle, one point per scenario and objective and the
objective's average (docs/figures/fairness.png). Both also work on rows read
back with `--from-json`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def run_one(job: tuple[str, str, str, float | None]) -> dict[str, Any]:
    from planner.scenario import load_scenario
    from planner.sim import simulator as sim
    from planner.sim.cli import planner_config

    path, objective, model, duration = job
    scenario = load_scenario(path)
    t0 = time.perf_counter()
    result = sim.run(
        scenario, planner_config(scenario, objective), vehicle_model=model, duration_s=duration
    )
    s = result.summary
    return {
        "scenario": s["scenario"],
        "objective": objective,
        "model": model,
        "mean_information": s["mean_information"],
        "final_information": s["final_information"],
        "fr_violation_s": s["fr_violation_s"],
        "min_fr_clearance_m": s["min_fr_clearance_m"],
        "plan_ms_median": s["plan_time_ms"]["median"],
        "plan_ms_p95": s["plan_time_ms"]["p95"],
        "plan_ms_max": s["plan_time_ms"]["max"],
        "replans": s["replans"],
        "visits": sum(s["visits"].values()),
        "duration_s": s["duration_s"],
        "wall_s": round(time.perf_counter() - t0, 1),
        **{key: s.get(key) for key in FAIRNESS_KEYS},
    }


FAIRNESS_KEYS = ("coverage", "worst_idle_s", "worst_idle_tau", "jain", "min_share")
"""The summary's fairness keys (DESIGN §5) kept in a row (None where a summary lacks them)."""


def _num(v: Any, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def fairness_markdown(rows: list[dict[str, Any]], objectives: list[str], model: str) -> str:
    """One table per objective: the issue-12 columns for every scenario, then the averages."""
    by = {(r["scenario"], r["objective"], r["model"]): r for r in rows}
    scenarios = sorted({r["scenario"] for r in rows}, key=_scenario_key)
    out: list[str] = []
    summary = ["| objective | mean info | coverage (min) | worst idle s | worst idle tau "
               "| Jain (min) | zone s (max) |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for o in objectives:
        got = [by[(sc, o, model)] for sc in scenarios if (sc, o, model) in by]
        if not got:
            continue
        out.append(f"\n### `{o}` (vehicle model `{model}`)\n")
        out.append("| scenario | mean info | coverage | worst idle s | worst idle tau | Jain "
                   "| zone s | plan ms median | plan ms p95 |")  # fmt: skip
        out.append("|---" * 9 + "|")
        for r in got:
            cov = _num(r.get("coverage"), ".2f")
            out.append(
                f"| {r['scenario']} | {r['mean_information']:.3f} | {cov}"
                f" | {_num(r.get('worst_idle_s'), '.0f')} | {_num(r.get('worst_idle_tau'), '.2f')}"
                f" | {_num(r.get('jain'), '.3f')} | {r['fr_violation_s']:.1f}"
                f" | {r['plan_ms_median']:.2f} | {r['plan_ms_p95']:.2f} |"
            )

        def vals(key: str, got: list[dict[str, Any]] = got) -> list[float]:
            return [r[key] for r in got if r.get(key) is not None]

        def mean(key: str) -> float | None:
            v = vals(key)
            return sum(v) / len(v) if v else None

        def low(key: str) -> float | None:
            v = vals(key)
            return min(v) if v else None

        summary.append(
            f"| {o} | {_num(mean('mean_information'), '.3f')} | {_num(low('coverage'), '.2f')}"
            f" | {_num(mean('worst_idle_s'), '.0f')} | {_num(mean('worst_idle_tau'), '.2f')}"
            f" | {_num(low('jain'), '.3f')} | {max(r['fr_violation_s'] for r in got):.1f} |"
        )
    out.append(f"\n### Averages over the {len(scenarios)} scenario files (`{model}`)\n")
    out += summary
    return "\n".join(out)


def fairness_plot(rows: list[dict[str, Any]], objectives: list[str], model: str, png: str) -> None:
    """Mean information against worst idle: a small dot per scenario, a large one per average."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, o in enumerate(objectives):
        got = [r for r in rows if r["objective"] == o and r["model"] == model]
        pts = [(r["worst_idle_s"], r["mean_information"]) for r in got if r.get("worst_idle_s")]
        if not pts:
            continue
        colour = f"C{i}"
        ax.scatter(*zip(*pts, strict=True), s=12, color=colour, alpha=0.45)
        mx = sum(p[0] for p in pts) / len(pts)
        my = sum(p[1] for p in pts) / len(pts)
        ax.scatter([mx], [my], s=90, color=colour, edgecolor="black", label=o, zorder=3)
    ax.set_xscale("log")
    ax.set_xlabel("worst idle time of any target, s (log)")
    ax.set_ylabel("mean information")
    ax.set_title(f"mean information against worst idle per objective ({model} vehicle)")
    ax.legend(title="objective (large: average over scenarios)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    Path(png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    plt.close(fig)


def markdown(rows: list[dict[str, Any]], objectives: list[str], models: list[str]) -> str:
    by = {(r["scenario"], r["objective"], r["model"]): r for r in rows}
    scenarios = sorted({r["scenario"] for r in rows}, key=_scenario_key)
    out: list[str] = []
    for model in models:
        out.append(f"\n### Vehicle model `{model}`\n")
        head = "| scenario | " + " | ".join(
            f"{o}: mean info | {o}: fr_violation_s | {o}: plan ms (median)" for o in objectives
        )
        out.append(head + " |")
        out.append("|---" * (1 + 3 * len(objectives)) + "|")
        for sc in scenarios:
            cells = [sc]
            for o in objectives:
                r = by.get((sc, o, model))
                if r is None:
                    cells += ["-", "-", "-"]
                else:
                    cells += [
                        f"{r['mean_information']:.3f}",
                        f"{r['fr_violation_s']:.1f}",
                        f"{r['plan_ms_median']:.2f}",
                    ]
            out.append("| " + " | ".join(cells) + " |")
        sums = []
        for o in objectives:
            vals = [
                by[(sc, o, model)]["mean_information"] for sc in scenarios if (sc, o, model) in by
            ]
            sums.append(f"{o}: {sum(vals) / max(1, len(vals)):.3f}")
        out.append(f"\nAverage mean_information over the scenarios: {', '.join(sums)}\n")
    return "\n".join(out)


def _scenario_key(name: str) -> tuple[int, str]:
    digits = "".join(ch for ch in name.split("-")[1] if ch.isdigit()) if "-" in name else ""
    return (int(digits) if digits else 0, name)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", default=str(ROOT / "configs" / "scenarios"))
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--objectives", default="paper,gain,greedy")
    p.add_argument("--models", default="ideal")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--json", default=None, help="write all rows as a JSON list here")
    p.add_argument("--markdown", default=None, help="write the Markdown tables here")
    p.add_argument("--from-json", nargs="+", default=None, help="only re-render these row files")
    p.add_argument("--files", nargs="+", default=None, help="these scenario files, in this order")
    p.add_argument("--fairness", action="store_true", help="the per-objective fairness tables")
    p.add_argument("--plot", default=None, help="write the information/worst-idle figure here")
    args = p.parse_args()
    objectives = args.objectives.split(",")
    models = args.models.split(",")

    def render(rows: list[dict[str, Any]]) -> str:
        if args.plot:
            fairness_plot(rows, objectives, models[0], args.plot)
        if args.fairness:
            return "\n".join(fairness_markdown(rows, objectives, m) for m in models)
        return markdown(rows, objectives, models)

    if args.from_json:
        rows_in: list[dict[str, Any]] = []
        for f in args.from_json:
            rows_in += json.loads(Path(f).read_text())
        print(render(rows_in))
        return 0
    files = (
        [Path(f) for f in args.files]
        if args.files
        else sorted(Path(args.scenarios).glob("scenario-*.yaml"))
    )
    jobs = [(str(f), o, m, args.duration) for m in models for f in files for o in objectives]
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for row in pool.map(run_one, jobs):
            rows.append(row)
            print(json.dumps(row), flush=True)
    table = render(rows)
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
