"""Wall time of a whole `uavplan-sim` run (default: paper scenario 7, 3000 s), median of repeats.

    .venv/bin/python benchmarks/bench_sim.py [--scenario PATH] [--duration S]
        [--repeats R] [--json PATH|-] [--profile | --breakdown] [--vehicle-model M]

Each repeat runs the real command line in a fresh process (interpreter start,
imports, scenario load, the closed loop, the summary), exactly what a user
waits for; the issue-4 target is <= 3 s for scenario 7. The child's CPU
time (user + sys) is reported beside the wall time: on a shared, loaded
machine it is the steadier figure. The summary's own
plan_time_ms (planner cycles inside the run) is reported beside it. With
--profile, one run is made in-process under cProfile instead and the top
functions are printed (to see whether the planner, guidance or the loop
dominates). With --breakdown, each repeat is a fresh process that times its own
stages without a profiler's overhead: interpreter start and imports, the first
planning cycle (which loads the compiled ETA kernels), the other planning
cycles, and the closed loop around them (physics, guidance, metrics, history).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import resource
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = ROOT / "configs" / "scenarios" / "scenario-7.yaml"


def sim_command(scenario: Path, duration: float | None) -> list[str]:
    exe = shutil.which("uavplan-sim", path=str(Path(sys.executable).parent))
    cmd = [exe] if exe else [sys.executable, "-m", "planner.sim.cli"]
    cmd += [str(scenario), "--json", "-"]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    return cmd


def run_once(cmd: list[str]) -> tuple[float, float, dict[str, Any]]:
    """(wall s, child CPU s (user + sys), summary) of one run of the command."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT, check=False)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr.strip()}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, json.loads(proc.stdout)


def profile_in_process(
    scenario: Path, duration: float | None, top: int = 30, model: str = "ideal"
) -> str:
    from planner.scenario import load_scenario
    from planner.sim import simulator as sim
    from planner.sim.cli import planner_config

    scen = load_scenario(scenario)
    config = planner_config(scen, None)
    prof = cProfile.Profile(time.thread_time)  # CPU time: steadier on a shared machine
    prof.enable()
    sim.run(scen, config, vehicle_model=model, duration_s=duration)
    prof.disable()
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out)
    stats.sort_stats("tottime").print_stats(top)
    stats.sort_stats("cumulative").print_stats(top)
    return out.getvalue()


_BREAKDOWN_CHILD = """
import json, sys, time
t_start = time.perf_counter()
from planner.sim import simulator as sim
from planner.sim.cli import planner_config
from planner.scenario import load_scenario
import planner.planner
t_imported = time.perf_counter()
scenario = load_scenario(sys.argv[1])
config = planner_config(scenario, None)
inner = planner.planner.Planner(config)
cycles = []

class Timed:
    def step(self, world):
        t0 = time.perf_counter()
        out = inner.step(world)
        cycles.append(time.perf_counter() - t0)
        return out

duration = None if sys.argv[2] == "-" else float(sys.argv[2])
t0 = time.perf_counter()
result = sim.run(scenario, config, vehicle_model=sys.argv[3], duration_s=duration, planner=Timed())
t_run = time.perf_counter() - t0
print(json.dumps({
    "imports_s": t_imported - t_start,
    "run_s": t_run,
    "first_cycle_s": cycles[0],
    "other_cycles_s": sum(cycles[1:]),
    "cycles": len(cycles),
    "loop_s": t_run - sum(cycles),
    "cpu_s": time.process_time(),
    "summary": result.summary,
}))
"""


def breakdown(scenario: Path, duration: float | None, model: str, repeats: int) -> dict[str, Any]:
    """Median per stage over fresh processes (see the module doc)."""
    cmd = [
        sys.executable, "-c", _BREAKDOWN_CHILD,
        str(scenario), "-" if duration is None else str(duration), model,
    ]  # fmt: skip
    runs = []
    for _ in range(max(repeats, 1)):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"breakdown child exited {proc.returncode}: {proc.stderr.strip()}")
        row = json.loads(proc.stdout)
        row["wall_s"] = wall
        runs.append(row)
    keys = ["wall_s", "cpu_s", "imports_s", "first_cycle_s", "other_cycles_s", "loop_s"]
    last = runs[-1]["summary"]
    return {
        "scenario": last.get("scenario"),
        "vehicle_model": model,
        "repeats": len(runs),
        "median_s": {k: round(statistics.median(r[k] for r in runs), 3) for k in keys},
        "runs": [{k: round(r[k], 3) for k in keys} for r in runs],
        "cycles": runs[-1]["cycles"],
        "mean_information": last.get("mean_information"),
        "load_avg_1m": round(os.getloadavg()[0], 2),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_sim.py", description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--duration", type=float, default=None, help="mission seconds (file's)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", metavar="PATH|-", default="-")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--breakdown", action="store_true", help="time the stages of fresh runs")
    p.add_argument("--vehicle-model", default="ideal", help="with --breakdown/--profile")
    a = p.parse_args(argv)
    if a.profile:
        print(profile_in_process(a.scenario, a.duration, model=a.vehicle_model))
        return 0
    if a.breakdown:
        text = json.dumps(breakdown(a.scenario, a.duration, a.vehicle_model, a.repeats), indent=1)
        if a.json == "-":
            print(text)
        else:
            Path(a.json).write_text(text + "\n")
        return 0
    cmd = sim_command(a.scenario, a.duration)
    walls: list[float] = []
    cpus: list[float] = []
    summary: dict[str, Any] = {}
    for _ in range(max(a.repeats, 1)):
        wall, cpu, summary = run_once(cmd)
        walls.append(wall)
        cpus.append(cpu)
    report = {
        "command": cmd,
        "scenario": summary.get("scenario"),
        "duration_s": summary.get("duration_s"),
        "repeats": len(walls),
        "wall_s": {
            "median": round(statistics.median(walls), 3),
            "min": round(min(walls), 3),
            "max": round(max(walls), 3),
            "runs": [round(w, 3) for w in walls],
        },
        "cpu_s": {
            "median": round(statistics.median(cpus), 3),
            "runs": [round(c, 3) for c in cpus],
        },
        "target_wall_s": 3.0,
        "met": statistics.median(walls) <= 3.0,
        "plan_time_ms": summary.get("plan_time_ms"),
        "replans": summary.get("replans"),
        "mean_information": summary.get("mean_information"),
        "load_avg_1m": round(os.getloadavg()[0], 2),
    }
    text = json.dumps(report, indent=1)
    if a.json == "-":
        print(text)
    else:
        Path(a.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
