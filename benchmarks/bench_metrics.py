"""CPU time of the simulator's per-step accounting alone (`MissionMetrics.update_arrays`).

    .venv/bin/python benchmarks/bench_metrics.py [--scenario PATH] [--repeats R]
        [--metrics FILE.py]

Flies the scenario once (default: paper scenario 7, 3000 s, 30 001 physics steps),
then replays its history through a fresh accumulator per repeat, exactly as
`planner.sim.simulator` feeds it (the disk test skipped by a motion bound, zones left to the
end), and prints the thread CPU time of each replay (steadier than wall time on a
shared machine). `--metrics` replays through another copy of planner/sim/metrics.py
instead (e.g. `git show REV:planner/sim/metrics.py > /tmp/old.py`), to measure a change;
the summary keys both produce are compared.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = ROOT / "configs" / "scenarios" / "scenario-7.yaml"


def _load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location("metrics_under_test", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--metrics", type=Path, help="another planner/sim/metrics.py to replay through")
    args = p.parse_args()

    from planner.scenario import load_scenario
    from planner.sim import metrics
    from planner.sim import simulator as sim
    from planner.sim.cli import planner_config

    sc = load_scenario(args.scenario)
    h = sim.run(sc, planner_config(sc, None)).history
    radius = np.array([t.radius_m for t in sc.initial_world().targets])
    dt = float(h.t_s[1] - h.t_s[0])
    vmax = max(u.speed_mps for u in sc.uavs) + max((t.speed_mps for t in sc.targets), default=0.0)
    max_move = vmax * dt * (1.0 + 1e-6) + 1e-6

    def replay(mod: Any) -> tuple[float, dict[str, Any]]:
        m = mod.MissionMetrics.for_scenario(sc)
        ids, tids = h.uav_ids, h.target_ids
        t0 = time.thread_time()
        for s in range(len(h.t_s)):
            m.update_arrays(
                float(h.t_s[s]), ids, h.uav_xy[s, :, 0], h.uav_xy[s, :, 1], h.uav_alive[s],
                tids, h.target_xy[s, :, 0], h.target_xy[s, :, 1], radius, h.target_active[s],
                max_move_m=max_move, account_zones=False,
            )  # fmt: skip
        return time.thread_time() - t0, m.summary(sc.name, "")

    mods = {"current": metrics}
    if args.metrics is not None:
        mods["other"] = _load(args.metrics)
    cpu: dict[str, list[float]] = {name: [] for name in mods}
    summaries: dict[str, dict[str, Any]] = {}
    for _ in range(max(args.repeats, 1)):
        for name, mod in mods.items():
            took, summaries[name] = replay(mod)
            cpu[name].append(round(took, 4))
    out: dict[str, Any] = {
        "scenario": sc.name,
        "samples": len(h.t_s),
        "cpu_s": {name: {"median": statistics.median(v), "min": min(v), "runs": v}
                  for name, v in cpu.items()},
    }  # fmt: skip
    if "other" in summaries:
        a, b = summaries["current"], summaries["other"]
        out["shared_keys_equal"] = all(a[k] == b[k] for k in a.keys() & b.keys())
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
