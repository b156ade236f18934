"""Missions per second of uavplan-sweep's LocalCluster against one process, and the task overhead.

    .venv/bin/python benchmarks/bench_sweep.py [--missions N] [--duration S]
        [--workers W] [--family F] [--objective O] [--json PATH|-]

The same N generated missions (seeds 0..N-1 of the family) are flown both
ways, R times alternating (medians reported): one after the other in this
process (`run_mission`, what a hand-run loop of `uavplan-sim` does without the
interpreter start-ups), then as Dask tasks on a `LocalCluster` of W
single-threaded worker processes, exactly as
`uavplan-sweep` submits them. Both sides are warmed first (imports and the
compiled kernels loaded in every process), so the ratio is the steady state.
The CPU seconds per mission of both sides are printed too: equal figures mean
the tasks themselves cost the same in a worker, whatever the wall times did.

Per-task overhead, two ways: the round trip of an empty task (submit ->
result, one at a time, median), and the sweep's own loss: (cluster wall x W
- the tasks' own wall time) / N, which also counts idle workers at the end.
The machine's load average (os.getloadavg) is printed with the figures: on a
shared machine the speed-up is only as good as the cores that were free.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any

from planner.sim.scenarios_gen import generate_mission
from planner.sim.sweep_task import RunSpec, estimated_cost, run_mission


def _noop(x: int) -> int:
    return x


def _warm() -> None:
    spec = RunSpec(generate_mission("surveillance", 10**6), "rate", duration_s=5.0)
    run_mission(spec)


def measure(
    missions: int, duration_s: float, workers: int, family: str, objective: str, repeats: int
) -> dict[str, Any]:
    import dask
    from distributed import Client, LocalCluster

    dask.config.set({"distributed.worker.profile.enabled": False})  # as uavplan-sweep does

    specs = [
        RunSpec(generate_mission(family, s), objective, duration_s=duration_s, family=family)
        for s in range(missions)
    ]
    load_before = os.getloadavg()
    _warm()
    singles, clusters, task_sums, cpu_single, cpu_cluster = [], [], [], [], []
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        client.run(_warm)
        trips = []
        for i in range(30):
            t = time.perf_counter()
            client.submit(_noop, i, pure=False).result()
            trips.append(time.perf_counter() - t)
        # Alternate the two sides so that a change in the machine's load hits both.
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            for sp in specs:
                assert run_mission(sp)["status"] == "ok"
            singles.append(time.perf_counter() - t0)
            cpu_single.append(time.process_time() - c0)
            t0 = time.perf_counter()
            futures = [
                client.submit(run_mission, sp, pure=False, priority=int(estimated_cost(sp)))
                for sp in specs
            ]  # as uavplan-sweep submits them: the longest first
            rows = client.gather(futures)
            clusters.append(time.perf_counter() - t0)
            assert all(r["status"] == "ok" for r in rows)
            task_sums.append(sum(r["wall_s"] for r in rows))
            cpu_cluster.append(sum(r["cpu_s"] for r in rows))
    single_s = statistics.median(singles)
    cluster_s = statistics.median(clusters)
    task_s = statistics.median(task_sums)
    return {
        "missions": missions,
        "duration_s": duration_s,
        "family": family,
        "objective": objective,
        "workers": workers,
        "single_process_s": round(single_s, 2),
        "cluster_s": round(cluster_s, 2),
        "single_missions_per_s": round(missions / single_s, 3),
        "cluster_missions_per_s": round(missions / cluster_s, 3),
        "speedup": round(single_s / cluster_s, 2),
        "repeats": repeats,
        "single_process_s_each": [round(v, 2) for v in singles],
        "cluster_s_each": [round(v, 2) for v in clusters],
        "single_cpu_s_per_mission": round(statistics.median(cpu_single) / missions, 3),
        "cluster_task_cpu_s_per_mission": round(statistics.median(cpu_cluster) / missions, 3),
        "empty_task_round_trip_ms": round(1000 * statistics.median(trips), 2),
        "overhead_per_task_ms": round(1000 * (cluster_s * workers - task_s) / missions, 1),
        "loadavg_before": [round(v, 2) for v in load_before],
        "loadavg_after": [round(v, 2) for v in os.getloadavg()],
        "cpus": os.cpu_count(),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", type=int, default=8)
    p.add_argument("--duration", type=float, default=240.0)
    p.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    p.add_argument("--family", default="surveillance")
    p.add_argument("--objective", default="rate")
    p.add_argument("--repeats", type=int, default=3, help="alternating repeats (median)")
    p.add_argument("--json", metavar="PATH|-", default="-")
    a = p.parse_args(argv)
    result = measure(a.missions, a.duration, a.workers, a.family, a.objective, a.repeats)
    text = json.dumps(result, indent=2)
    if a.json == "-":
        sys.stdout.write(text + "\n")
    else:
        with open(a.json, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
