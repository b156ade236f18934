"""Wall time of a whole `uavplan-sim` run (default: paper scenario 7, 3000 s), median of repeats.

    .venv/bin/python benchmarks/bench_sim.py [--scenario PATH] [--duration S]
        [--repeats R] [--json PATH|-] [--profile]

Each repeat runs the real command line in a fresh process (interpreter start,
imports, scenario load, the closed loop, the summary), exactly what a user
waits for; the issue-4 target is <= 3 s for scenario 7. The child's CPU
time (user + sys) is reported beside the wall time: on a shared, loaded
machine it is the steadier figure. The summary's own
plan_time_ms (planner cycles inside the run) is reported beside it. With
--profile, one run is made in-process under cProfile instead and the top
functions are printed (to see whether the planner, guidance or the loop
dominates).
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
    cmd = [exe] if exe else [sys.executable, "-m", "planner.cli"]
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


def profile_in_process(scenario: Path, duration: float | None, top: int = 30) -> str:
    from planner import sim
    from planner.cli import planner_config
    from planner.scenario import load_scenario

    scen = load_scenario(scenario)
    config = planner_config(scen, None)
    prof = cProfile.Profile(time.thread_time)  # CPU time: steadier on a shared machine
    prof.enable()
    sim.run(scen, config, duration_s=duration)
    prof.disable()
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out)
    stats.sort_stats("tottime").print_stats(top)
    stats.sort_stats("cumulative").print_stats(top)
    return out.getvalue()


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_sim.py", description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--duration", type=float, default=None, help="mission seconds (file's)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", metavar="PATH|-", default="-")
    p.add_argument("--profile", action="store_true")
    a = p.parse_args(argv)
    if a.profile:
        print(profile_in_process(a.scenario, a.duration))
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
