"""Run every scenario under every objective (and vehicle model) and print the results table.

    .venv/bin/python benchmarks/results_table.py [--scenarios DIR] [--duration S]
        [--objectives paper,gain,greedy] [--models ideal,arduplane] [--jobs N]
        [--json PATH] [--markdown PATH]

Each run is `planner.sim.run` on one scenario file, exactly what `uavplan-sim`
does. Prints JSON lines (one per run) on stdout as runs finish and, at the
end, the Markdown tables used in docs/results.md.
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
    from planner import sim
    from planner.cli import planner_config
    from planner.scenario import load_scenario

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
    }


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
    args = p.parse_args()
    objectives = args.objectives.split(",")
    models = args.models.split(",")
    if args.from_json:
        rows_in: list[dict[str, Any]] = []
        for f in args.from_json:
            rows_in += json.loads(Path(f).read_text())
        print(markdown(rows_in, objectives, models))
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
    table = markdown(rows, objectives, models)
    print(table)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
