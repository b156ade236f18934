"""How long a patrol re-plan takes (planner.patrol), cold and warm, on bench missions.

    .venv/bin/python benchmarks/bench_patrol.py [--uavs N --targets K --forbidden M]
        [--worlds W] [--json PATH|-]

For W seeded missions (planner.sim.bench.random_world, as `uavplan-bench` draws them)
a fresh `PatrolState.replan` is timed twice on the same planner oracle: cold (the
first plan on that layout: the legs' goal poses enter the oracle's cache) and
warm (the same layout again: what a pop-up's untouched legs, a loss or a rejoin
pay beyond the tours). K <= 12 runs the exact DPs, larger K OR-Tools. Prints
JSON: the median and every time, the shapes chosen, the environment.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any

from planner.patrol import PatrolState
from planner.planner import Planner, PlannerConfig
from planner.sim.bench import environment, random_world
from planner.world import WorldArrays


def replan_ms(uavs: int, targets: int, zones: int, worlds: int) -> dict[str, Any]:
    warmup = WorldArrays().snapshot(random_world(2, 3, 1, 999))
    Planner().oracle.lengths(warmup.starts, warmup.rmin, warmup.txy,
                             warmup.starts[:, 2:3].repeat(3, 1), warmup.zones)  # fmt: skip
    cold, warm, shapes = [], [], []
    for seed in range(worlds):
        snap = WorldArrays().snapshot(random_world(uavs, targets, zones, seed))
        oracle = Planner(PlannerConfig(objective="patrol")).oracle
        args = (oracle, snap.vids, snap.tids, snap.starts, snap.rmin, snap.v, snap.txy,
                snap.zones)  # fmt: skip
        for out in (cold, warm):
            t0 = time.perf_counter()
            plan = PatrolState().replan(*args)
            out.append(round((time.perf_counter() - t0) * 1000.0, 1))
        shapes.append(f"{plan.shape} x{len(plan.tours)}")
    return {
        "case": f"{uavs}x{targets}x{zones}",
        "cold_ms": {"median": statistics.median(cold), "all": cold},
        "warm_ms": {"median": statistics.median(warm), "all": warm},
        "shapes": shapes,
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--uavs", type=int, default=8)
    p.add_argument("--targets", type=int, default=12)
    p.add_argument("--forbidden", type=int, default=6)
    p.add_argument("--worlds", type=int, default=5)
    p.add_argument("--json", default="-", metavar="PATH|-")
    a = p.parse_args(argv)
    report = {"environment": environment(),
              **replan_ms(a.uavs, a.targets, a.forbidden, a.worlds)}  # fmt: skip
    text = json.dumps(report, indent=1)
    if a.json == "-":
        print(text)
    else:
        with open(a.json, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
