"""Planner cycle benchmark: `uavplan-bench` from a checkout, plus an optional profile.

    .venv/bin/python benchmarks/bench_planner.py [uavplan-bench options]
    .venv/bin/python benchmarks/bench_planner.py --profile [--uavs N --targets K
        --forbidden M] [--reps R] [--top T]
    .venv/bin/python benchmarks/bench_planner.py --table REPORT.json
    .venv/bin/python benchmarks/bench_planner.py --compare NUMPY.json NUMBA.json

--table renders a saved `uavplan-bench --sweep --json` report as the Markdown
tables of docs/performance.md; --compare puts two such reports (the numpy and
the numba ETA backends) side by side.

Without --profile this is exactly `uavplan-bench` (planner/sim/bench.py). With
--profile it runs R warm planning cycles of one case under cProfile and prints
the T functions with the most own time, then by cumulative time (what
docs/performance.md quotes).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from planner.sim import bench


def profile(uavs: int, targets: int, forbidden: int, reps: int, top: int, seed: int = 0) -> str:
    """cProfile text of `reps` warm cycles (the cold first cycle is not profiled)."""
    mission = bench.Mission(bench.random_world(uavs, targets, forbidden, seed))
    planner = bench._make_planner()
    world = mission.advance(planner.step(mission.world).decisions)
    prof = cProfile.Profile(time.thread_time)  # CPU time: steadier on a shared machine
    for _ in range(reps):
        prof.enable()
        res = planner.step(world)
        prof.disable()
        world = mission.advance(res.decisions)
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out)
    stats.sort_stats("tottime").print_stats(top)
    stats.sort_stats("cumulative").print_stats(top)
    return out.getvalue()


def _row(r: dict[str, Any]) -> str:
    st = r["stages_ms"]
    cells = [
        r["case"],
        str(r["repetitions"]),
        *(f"{r['cycle_ms'][q]:.3f}" for q in ("median", "p95", "max")),
        f"{r.get('cycle_cpu_ms', {}).get('median', float('nan')):.3f}",
        *(f"{st[s]['median']:.3f}" for s in bench.STAGES),
        f"{r['cold_cycle_ms']:.1f}",
        f"{r.get('memory', {}).get('tracemalloc_peak_mb', float('nan')):.1f}",
    ]
    return "| " + " | ".join(cells) + " |"


def table(report: dict[str, Any]) -> str:
    """Markdown: target cases with their targets, the scaling fit, then the sweep."""
    head = (
        "| case NxKxM | reps | cycle median ms | p95 | max | CPU median | "
        + " | ".join(bench.STAGES)
        + " | cold ms | tracemalloc MB |"
    )
    rule = "|" + "---|" * (head.count("|") - 1)
    out = ["### Target cases (whole cycle, medians)", ""]
    out.append("| case | median ms (wall) | CPU median ms | target ms | met |")
    out.append("|---|---|---|---|---|")
    for c in report.get("targets", []):
        met = "yes" if c["met"] else "**no**"
        cpu = c.get("cpu_median_ms", float("nan"))
        out.append(f"| {c['case']} | {c['median_ms']:.3f} | {cpu:.3f} | {c['target_ms']} | {met} |")
    out += ["", "### Per stage (medians, ms)", "", head, rule]
    out += [_row(r) for r in report.get("cases", [])]
    sc = report.get("scaling", {})
    if sc:
        out += ["", "### Scaling fit: cycle_ms = a (N K)^b", "", "| points | b | a (ms) | R^2 |"]
        out.append("|---|---|---|---|")
        for name, f in sc.items():
            out.append(f"| {name} | {f['exponent']} | {f['coefficient_ms']} | {f['r2']} |")
    if report.get("sweep"):
        out += ["", "### Sweep: N = 1..50 UAVs, 20 targets, 6 zones (paper Figure 32)", ""]
        out.append("| N | reps | median ms | p95 | max | CPU median ms | etas median ms |")
        out.append("|---|---|---|---|---|---|---|")
        for r in report["sweep"]:
            c = r["cycle_ms"]
            cpu = r.get("cycle_cpu_ms", {}).get("median", float("nan"))
            out.append(
                f"| {r['uavs']} | {r['repetitions']} | {c['median']:.3f} | {c['p95']:.3f} | "
                f"{c['max']:.3f} | {cpu:.3f} | {r['stages_ms']['etas']['median']:.3f} |"
            )
    env = report.get("environment", {})
    if env:
        out += ["", "Machine: " + ", ".join(f"{k} {v}" for k, v in env.items())]
    return "\n".join(out)


def compare(reference: dict[str, Any], other: dict[str, Any]) -> str:
    """Markdown: two sweep reports (e.g. numpy and numba backends) case by case."""
    rb = reference.get("environment", {}).get("eta_backend", "reference")
    ob = other.get("environment", {}).get("eta_backend", "other")

    def by_case(rep: dict[str, Any]) -> dict[str, dict[str, Any]]:
        return {r["case"]: r for r in rep.get("sweep", []) + rep.get("cases", [])}

    ra, oa = by_case(reference), by_case(other)
    shown = [c for c in ("1x20x6", "8x20x6", "20x20x6", "50x20x6", "50x200x20", "100x500x20")
             if c in ra and c in oa]  # fmt: skip
    out = [
        f"| case | wall median ms, {rb} | wall median ms, {ob} | CPU median ms, {rb} | "
        f"CPU median ms, {ob} | speed-up (wall) | etas ms, {rb} | etas ms, {ob} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in shown:
        a, b = ra[c], oa[c]
        wa, wb = a["cycle_ms"]["median"], b["cycle_ms"]["median"]
        ca, cb = a["cycle_cpu_ms"]["median"], b["cycle_cpu_ms"]["median"]
        ea, eb = a["stages_ms"]["etas"]["median"], b["stages_ms"]["etas"]["median"]
        out.append(
            f"| {c} | {wa:.3f} | {wb:.3f} | {ca:.3f} | {cb:.3f} | {wa / wb:.1f}x | "
            f"{ea:.3f} | {eb:.3f} |"
        )
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["--table"] and len(args) == 2:
        print(table(json.loads(Path(args[1]).read_text())))
        return 0
    if args[:1] == ["--compare"] and len(args) == 3:
        reports = [json.loads(Path(a).read_text()) for a in args[1:]]
        print(compare(reports[0], reports[1]))
        return 0
    if "--profile" not in args:
        return bench.main(args)
    p = argparse.ArgumentParser(prog="bench_planner.py --profile")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--uavs", type=int, default=8)
    p.add_argument("--targets", type=int, default=20)
    p.add_argument("--forbidden", type=int, default=6)
    p.add_argument("--reps", type=int, default=50)
    p.add_argument("--top", type=int, default=25)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(args)
    print(profile(a.uavs, a.targets, a.forbidden, a.reps, a.top, a.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
