"""Benchmark of planner.geometry.avoid.safe_path_lengths, the per-cycle hot path, printing JSON.

    .venv/bin/python benchmarks/bench_paths.py [--reps R] [--seed S] [--json PATH|-]

Cases (N UAVs x K targets x M zones):

- `realistic`: planner.sim.bench.random_world (the mission generator of
  uavplan-bench: three airframe speeds so three R_min graphs, targets kept
  clear of the zones, region growing with K);
- `dense`: uniform random zones (100-500 m) in a fixed region, targets and UAVs
  anywhere outside the zones -- many more pairs need a detour.

Goal headings are the exit-heading rule's shape: towards each target's nearest
other target, one (K,) row shared by all UAVs. Each timed call uses fresh UAV
poses (as after a second of flight) on one reused AvoidanceMap; `cold_ms` is
the first call (graph build + goal legs), `median_ms`/`p95_ms` the warm ones
(wall clock), `median_cpu_ms` their process CPU time (steadier on a loaded machine).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from planner.geometry.avoid import AvoidanceMap
from planner.geometry.primitives import point_clearance
from planner.sim import bench
from planner.units import min_turn_radius_m

Case = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(zones (M,3), starts (N,3), r_min (N,), goals (K,2), goal_th (K,))."""


def _exit_headings(goals: np.ndarray) -> np.ndarray:
    d = np.hypot(goals[:, None, 0] - goals[None, :, 0], goals[:, None, 1] - goals[None, :, 1])
    np.fill_diagonal(d, np.inf)
    j = np.argmin(d, axis=1) if len(goals) > 1 else np.zeros(len(goals), dtype=int)
    return np.arctan2(goals[j, 1] - goals[:, 1], goals[j, 0] - goals[:, 0])


def realistic(n: int, k: int, m: int, seed: int) -> Case:
    w = bench.random_world(n, k, m, seed)
    zones = np.asarray(w.zone_array)
    starts = np.array([(v.x_m, v.y_m, v.theta_rad) for v in w.vehicles])
    r = np.array([v.r_min_m for v in w.vehicles])
    goals = np.array([(t.x_m, t.y_m) for t in w.targets])
    return zones, starts, r, goals, _exit_headings(goals)


def dense(n: int, k: int, m: int, seed: int) -> Case:
    rng = np.random.default_rng(seed)
    side = 3000.0 * math.sqrt(max(m, 1) / 6.0)
    zones = np.c_[rng.uniform(0, side, (m, 2)), rng.uniform(100, 500, m)]

    def outside(count: int) -> np.ndarray:
        pts = np.empty((0, 2))
        while len(pts) < count:
            p = rng.uniform(0, side, (4 * count, 2))
            ok = point_clearance(p[:, 0], p[:, 1], zones).min(axis=1) > 1.0
            pts = np.vstack([pts, p[ok]])
        return pts[:count]

    starts = np.c_[outside(n), rng.uniform(-np.pi, np.pi, n)]
    r = min_turn_radius_m(rng.choice([22.0, 25.0, 28.0], n), 30.0)
    goals = outside(k)
    return zones, starts, r, goals, _exit_headings(goals)


def run_case(make: Callable[[int, int, int, int], Case], n: int, k: int, m: int, reps: int,
             seed: int) -> dict[str, Any]:  # fmt: skip
    zones, starts, r, goals, th = make(n, k, m, seed)
    amap = AvoidanceMap(zones)
    rng = np.random.default_rng(seed + 1)
    times, cpu = [], []
    out = np.zeros(0)
    for i in range(reps + 1):
        # Fly every UAV a second forward (25 m) with a small heading change.
        moved = starts.copy()
        moved[:, 0] += 25.0 * i * np.cos(starts[:, 2])
        moved[:, 1] += 25.0 * i * np.sin(starts[:, 2])
        moved[:, 2] += rng.uniform(-0.05, 0.05, n)
        t0, c0 = time.perf_counter(), time.process_time()
        out = amap.lengths(moved, r, goals, th)
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    warm = np.array(times[1:])
    return {
        "uavs": n,
        "targets": k,
        "zones": m,
        "cold_ms": round(times[0], 3),
        "median_ms": round(float(np.median(warm)), 3),
        "p95_ms": round(float(np.percentile(warm, 95)), 3),
        "median_cpu_ms": round(float(np.median(cpu[1:])), 3),
        "reps": reps,
        "infeasible_fraction": round(float(np.isinf(out).mean()), 4),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="-", help="output path, or - for stdout")
    args = ap.parse_args(argv)
    report: dict[str, Any] = {"benchmark": "safe_path_lengths", "cases": []}
    for name, make in (("realistic", realistic), ("dense", dense)):
        for n, k, m in ((8, 20, 6), (100, 500, 20)):
            reps = args.reps if n * k <= 1000 else max(3, args.reps // 4)
            row = run_case(make, n, k, m, reps, args.seed)
            report["cases"].append({"world": name, **row})
            print(f"{name} {n}x{k}x{m}: median {row['median_ms']} ms", file=sys.stderr)
    text = json.dumps(report, indent=2)
    if args.json == "-":
        print(text)
    else:
        with open(args.json, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
