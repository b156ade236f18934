"""Planner cycle benchmark: `uavplan-bench` from a checkout, plus an optional profile.

    .venv/bin/python benchmarks/bench_planner.py [uavplan-bench options]
    .venv/bin/python benchmarks/bench_planner.py --profile [--uavs N --targets K
        --forbidden M] [--reps R] [--top T]

Without --profile this is exactly `uavplan-bench` (planner/bench.py). With
--profile it runs R warm planning cycles of one case under cProfile and prints
the T functions with the most own time, then by cumulative time (what
docs/performance.md quotes).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
from collections.abc import Sequence

from planner import bench


def profile(uavs: int, targets: int, forbidden: int, reps: int, top: int, seed: int = 0) -> str:
    """cProfile text of `reps` warm cycles (the cold first cycle is not profiled)."""
    mission = bench.Mission(bench.random_world(uavs, targets, forbidden, seed))
    planner = bench._make_planner()
    world = mission.advance(planner.step(mission.world).decisions)
    prof = cProfile.Profile()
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


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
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
