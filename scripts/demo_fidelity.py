"""Closed-loop fidelity: mean_information of uavplan-gcs + uavplan-mock against uavplan-sim.

For each scenario: `uavplan-sim` offline (ideal Dubins vehicles, and the
ArduPlane-like model the mock flies), then the live loop — `uavplan-mock` at
`--speedup`, `uavplan-gcs` against it for the whole mission — and the mean
information of the mock's ground-truth trace (planner.sim.metrics, the same
accounting as the simulator) and of the GCS's own telemetry summary.

    .venv/bin/python scripts/demo_fidelity.py [--speedup 20] [--out out/fidelity]
        [--ideal-radius] [1 4 7]

Prints one JSON object per scenario and a final table; exit 1 if a process fails.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from planner.scenario import Scenario, load_scenario
from planner.sim.metrics import MissionMetrics, TargetSample, UavSample, read_trace
from planner.sim.motion import advance_targets
from sitl_mock.ports import free_base_port

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def truth_summary(trace: Path, sc: Scenario) -> dict[str, Any]:
    """The mock's ground truth through planner.sim.metrics, targets moved as the scenario says."""
    metrics = MissionMetrics.for_scenario(sc)
    targets = sc.initial_world().targets
    t_prev = 0.0
    for row in read_trace(trace):
        t = float(row["t"])
        targets = advance_targets(targets, sc.region, t - t_prev, t_s=t_prev)
        t_prev = t
        uavs = [UavSample(int(u["id"]), u["x"], u["y"], bool(u["alive"])) for u in row["uavs"]]
        metrics.update(
            t, uavs, [TargetSample(g.id, g.x_m, g.y_m, g.radius_m, g.active(t)) for g in targets]
        )
    return metrics.summary(sc.name, "")


def sim(scenario: Path, model: str, out: Path) -> dict[str, Any]:
    path = out / f"sim-{model}.json"
    subprocess.run(
        [sys.executable, "-m", "planner.sim.cli", str(scenario), "--vehicle-model", model,
         "--json", str(path)],
        check=True, stdout=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    return dict(json.loads(path.read_text()))


def live(scenario_path: Path, speedup: float, out: Path, ideal_radius: bool) -> dict[str, Any]:
    sc = load_scenario(scenario_path)
    n = len(sc.uavs)
    base = free_base_port(10 * n)
    fleet = {
        "mission": str(scenario_path.resolve()),
        "gcs": {"heartbeat_timeout_s": 3.0},
        "vehicles": [
            {"id": u.id, "connection": f"tcp:127.0.0.1:{base + 10 * i}", "speed_mps": u.speed_mps,
             "max_bank_deg": u.max_bank_deg, "altitude_m": 100, "calibrate_turn": False,
             **({"effective_bank_deg": u.max_bank_deg} if ideal_radius else {})}
            for i, u in enumerate(sc.uavs)
        ],
    }  # fmt: skip
    fleet_path = out / "fleet.yaml"
    fleet_path.write_text(yaml.safe_dump(fleet))
    truth = out / "truth.jsonl"
    log_dir = out / "gcs"
    t0 = time.monotonic()
    with (out / "mock.log").open("wb") as mlog, (out / "gcs.log").open("wb") as glog:
        mock = subprocess.Popen(
            [str(BIN / "uavplan-mock"), "--scenario", str(scenario_path), "--speedup",
             str(speedup), "--base-port", str(base), "--trace", str(truth)],
            stdout=subprocess.DEVNULL, stderr=mlog, cwd=ROOT,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 30
            for i in range(n):
                while True:
                    try:
                        socket.create_connection(("127.0.0.1", base + 10 * i), 1.0).close()
                        break
                    except OSError:
                        if time.monotonic() > deadline or mock.poll() is not None:
                            raise RuntimeError("uavplan-mock did not start") from None
                        time.sleep(0.05)
            gcs = subprocess.run(
                [str(BIN / "uavplan-gcs"), "--fleet", str(fleet_path), "--log-dir", str(log_dir),
                 "--progress", "500", "--no-figures"],
                stdout=glog, stderr=subprocess.STDOUT, cwd=ROOT,
                timeout=3 * sc.duration_s / speedup + 120,
            )  # fmt: skip
        finally:
            mock.terminate()
            mock.wait(20)
    if gcs.returncode != 0:
        raise RuntimeError(f"uavplan-gcs exited {gcs.returncode}; see {out / 'gcs.log'}")
    gcs_summary = json.loads((log_dir / "summary.json").read_text())
    return {
        "truth": truth_summary(truth, sc),
        "gcs": gcs_summary,
        "wall_s": round(time.monotonic() - t0, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["1", "4", "7"])
    ap.add_argument("--speedup", type=float, default=20.0)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "fidelity")
    ap.add_argument(
        "--ideal-radius",
        action="store_true",
        help="plan live with the ideal V^2/(g tan bank) radius, as uavplan-sim does, instead "
        "of the ArduPlane effective radius (isolates the radius from the loop's own effects)",
    )
    args = ap.parse_args()
    rows = []
    for n in args.scenarios:
        path = ROOT / "configs" / "scenarios" / f"scenario-{n}.yaml"
        out = args.out / (f"scenario-{n}" + ("-ideal-radius" if args.ideal_radius else ""))
        out.mkdir(parents=True, exist_ok=True)
        ideal, arduplane = sim(path, "ideal", out), sim(path, "arduplane", out)
        lv = live(path, args.speedup, out, args.ideal_radius)
        row = {
            "scenario": f"scenario-{n}",
            "sim_ideal": ideal["mean_information"],
            "sim_arduplane": arduplane["mean_information"],
            "live_truth": lv["truth"]["mean_information"],
            "live_gcs": lv["gcs"]["mean_information"],
            "live_fr_violation_s": lv["truth"]["fr_violation_s"],
            "live_min_clearance_m": lv["truth"]["min_fr_clearance_m"],
            "sim_ideal_min_clearance_m": ideal["min_fr_clearance_m"],
            "live_wall_s": lv["wall_s"],
        }
        row["live_vs_sim_ideal"] = round(row["live_truth"] / row["sim_ideal"] - 1.0, 4)
        row["live_vs_sim_arduplane"] = round(row["live_truth"] / row["sim_arduplane"] - 1.0, 4)
        print(json.dumps(row), flush=True)
        rows.append(row)
    head = ("scenario", "sim ideal", "sim ardu", "live", "vs ideal", "vs ardu")
    print(f"{head[0]:<12} " + " ".join(f"{h:>9}" for h in head[1:]))
    for r in rows:
        print(
            f"{r['scenario']:<12} {r['sim_ideal']:>9.3f} {r['sim_arduplane']:>9.3f} "
            f"{r['live_truth']:>9.3f} {r['live_vs_sim_ideal']:>+9.1%} "
            f"{r['live_vs_sim_arduplane']:>+9.1%}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
