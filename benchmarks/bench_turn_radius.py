"""What the planner's turn radius does to forbidden-zone clearance (JSON).

    .venv/bin/python benchmarks/bench_turn_radius.py [SCENARIO.yaml ...] [--duration S]

Flies each scenario offline (`planner.sim.simulator`) with the ArduPlane-like vehicle
physics (the turn real ArduPlane flies), twice:

- `ideal`: the planner plans with R_min = V^2 / (g tan(max_bank)) (eq 13);
- `effective`: the planner plans with the effective radius of that same
  physics (`link.turning.predicted_turn_radius_m`, what `VehicleConfig
  .planner_turn_radius_m` gives a live vehicle without a calibration turn;
  the calibration turn measures the same quantity from telemetry).

and prints fr_violation_s, min_fr_clearance_m and mean_information for both.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from link.turning import predicted_turn_radius_m
from planner.planner import Planner, PlannerConfig
from planner.scenario import load_scenario
from planner.sim import simulator as sim
from planner.world import World

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ["scenario-1.yaml", "scenario-3.yaml", "scenario-6.yaml"]


class RadiusPlanner:
    """The real planner, told to plan every vehicle with a given turn radius."""

    def __init__(self, inner: Planner, radius_m: dict[int, float]) -> None:
        self.inner = inner
        self.radius_m = radius_m

    def step(self, world: World) -> Any:
        vs = tuple(
            dataclasses.replace(v, turn_radius_m=self.radius_m.get(v.id)) for v in world.vehicles
        )
        return self.inner.step(dataclasses.replace(world, vehicles=vs))


def run_one(path: Path, duration_s: float | None) -> dict[str, Any]:
    scen = load_scenario(path)
    out: dict[str, Any] = {"scenario": scen.name}
    eff = {u.id: predicted_turn_radius_m(u.speed_mps, u.max_bank_deg) for u in scen.uavs}
    out["effective_radius_m"] = {str(k): round(v, 1) for k, v in eff.items()}
    for label, radius in (("ideal", {}), ("effective", eff)):
        cfg = PlannerConfig()
        planner = RadiusPlanner(Planner(cfg), radius)
        res = sim.run(scen, cfg, vehicle_model="arduplane", duration_s=duration_s, planner=planner)
        s = res.summary
        out[label] = {k: s[k] for k in ("fr_violation_s", "min_fr_clearance_m", "mean_information")}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="*")
    ap.add_argument("--duration", type=float, default=None)
    a = ap.parse_args(argv)
    paths = [Path(p) for p in a.scenarios] or [ROOT / "configs" / "scenarios" / n for n in DEFAULT]
    print(json.dumps([run_one(p, a.duration) for p in paths], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
