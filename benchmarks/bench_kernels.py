"""Where the ETA stage's time goes: each compiled kernel timed alone, serial and parallel.

    .venv/bin/python benchmarks/bench_kernels.py [--uavs N --targets K --forbidden M]
        [--reps R] [--seed S] [--json PATH|-]

A bench mission (planner.sim.bench.random_world, as `uavplan-bench` draws it) is
flown for a few cycles; the arguments of every kernel call of the next cycle
are recorded, and each kernel is then re-run on them R times: `first_pass`
(every pair's shortest Dubins word and its clearance) and `detour_group` (the
tangent-graph detours of the unsafe pairs), each in its serial and parallel
build, plus `lengths_fused` (both in one call: the planner's path, its exit
headings being shared by every UAV), serial and parallel.
Prints JSON: per kernel the median wall and process-CPU milliseconds per cycle,
the pairs, the unsafe pairs and the groups. Needs numba (not UAVPLAN_NO_JIT).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from planner.geometry import _compiled
from planner.planner import Planner
from planner.sim.bench import Mission, environment, random_world


def record(uavs: int, targets: int, forbidden: int, seed: int) -> dict[str, list[tuple[Any, ...]]]:
    """The kernel calls of one warm planning cycle, by kernel name."""
    kernels = _compiled._kernels
    mission = Mission(random_world(uavs, targets, forbidden, seed))
    planner = Planner()
    world = mission.world
    for _ in range(3):
        world = mission.advance(planner.step(world).decisions)
    names = ("first_pass", "first_pass_parallel", "detour_group", "detour_group_parallel",
             "lengths_fused", "lengths_fused_parallel")  # fmt: skip
    calls: dict[str, list[tuple[Any, ...]]] = {n: [] for n in names}
    saved = {n: getattr(kernels, n) for n in names}

    def spy(name: str) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            # Recorded without the parallel kernels' trailing thread count.
            calls[name].append(args[:-1] if name.endswith("_parallel") else args)
            return saved[name](*args)

        return call

    try:
        for n in names:
            setattr(kernels, n, spy(n))
        planner.step(world)
    finally:
        for n, f in saved.items():
            setattr(kernels, n, f)
    return calls


def _time(f: Callable[..., Any], calls: Sequence[tuple[Any, ...]], reps: int) -> dict[str, float]:
    for args in calls:
        f(*args)  # loaded and warm
    wall, cpu = [], []
    for _ in range(reps):
        w, c = time.perf_counter(), time.process_time()
        for args in calls:
            f(*args)
        wall.append((time.perf_counter() - w) * 1e3)
        cpu.append((time.process_time() - c) * 1e3)
    return {
        "wall_ms": round(statistics.median(wall), 4),
        "cpu_ms": round(statistics.median(cpu), 4),
    }


def run(uavs: int, targets: int, forbidden: int, reps: int, seed: int) -> dict[str, Any]:
    kernels = _compiled._kernels
    calls = record(uavs, targets, forbidden, seed)
    fused = calls["lengths_fused"] + calls["lengths_fused_parallel"]
    first = calls["first_pass"] + calls["first_pass_parallel"]
    if fused:  # the fused call's own first pass, for the split
        first = [a[:6] for a in fused]
    detour = calls["detour_group"] + calls["detour_group_parallel"]
    out: dict[str, Any] = {
        "case": f"{uavs}x{targets}x{forbidden}",
        "pairs": uavs * targets,
        "path": "fused" if fused else "grouped",
        "kernels_ms_per_cycle": {},
    }
    ms = out["kernels_ms_per_cycle"]
    threads = _compiled.threads()["threads"]
    if fused:
        ms["lengths_fused"] = _time(kernels.lengths_fused, fused, reps)
        ms["lengths_fused_parallel"] = _time(
            kernels.lengths_fused_parallel, [(*a, threads) for a in fused], reps
        )
    ms["first_pass"] = _time(kernels.first_pass, first, reps)
    ms["first_pass_parallel"] = _time(
        kernels.first_pass_parallel, [(*a, threads) for a in first], reps
    )
    if detour:
        out["unsafe_pairs"] = int(sum(a[5].size for a in detour))
        out["groups"] = len(detour)
        ms["detour_group"] = _time(kernels.detour_group, detour, reps)
        ms["detour_group_parallel"] = _time(
            kernels.detour_group_parallel, [(*a, threads) for a in detour], reps
        )
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--uavs", type=int, default=8)
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--forbidden", type=int, default=6)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="-", metavar="PATH|-")
    a = ap.parse_args(argv)
    if not _compiled.ENABLED:
        print("bench_kernels: the compiled kernels are off (UAVPLAN_NO_JIT?)", file=sys.stderr)
        return 2
    report = {"environment": environment(), **run(a.uavs, a.targets, a.forbidden, a.reps, a.seed)}
    text = json.dumps(report, indent=1)
    if a.json == "-":
        print(text)
    else:
        with open(a.json, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
