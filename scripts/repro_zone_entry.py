"""Replay the closed-loop zone entry the safety property found (ArduPlane-like vehicle).

    .venv/bin/python scripts/repro_zone_entry.py [ideal|arduplane] [OBJECTIVE] [--ideal-radius]

Found by tests/property/test_safety_props.py (hypothesis). Three UAVs start
together at the origin (25 m/s, 40 deg bank, ideal R_min = 76 m), 424 m from
the centre of a 150 m zone. With `--ideal-radius` the planner is told the ideal
R_min although the vehicle is ArduPlane-like (the simulator's behaviour before
commit 2f56076): `arduplane paper --ideal-radius` puts UAV 2 49 m inside zone 1
at t = 15.2 s. Without the flag the simulator plans with the radius the model
really turns at (169 m) and every UAV stays clear. Prints the worst clearance
and, per planning step, each UAV's decision, zone clearance and planned path's
clearance. Exit status 1 if a UAV entered a zone.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace

import numpy as np

from planner.planner import Planner, PlannerConfig
from planner.scenario import parse_scenario
from planner.sim import simulator as sim
from planner.world import World

MISSION = """
name: repro-zone-entry
duration_s: 20
region: {x_min: 0, y_min: 0, x_max: 2000, y_max: 2000}
uavs:
  - {id: 1, x: 0, y: 0, heading_deg: 58, speed_mps: 25, max_bank_deg: 40}
  - {id: 2, x: 0, y: 0, heading_deg: 0, speed_mps: 25, max_bank_deg: 40}
  - {id: 3, x: 0, y: 0, heading_deg: 0, speed_mps: 25, max_bank_deg: 40}
targets:
  - {id: 1, x: 501, y: 61, radius_m: 80}
  - {id: 2, x: 0, y: 0, radius_m: 80, appears_s: 1}
  - {id: 3, x: 0, y: 504, radius_m: 80}
forbidden:
  - {id: 1, x: 300, y: 300, radius_m: 150}
  - {id: 2, x: 354.6088886105207, y: 1583.6012108068942, radius_m: 225.9835430438671}
"""


class Recorder:
    """Wraps the real planner and keeps every (world, result) for printing."""

    def __init__(self, objective: str, ideal_radius: bool) -> None:
        self.planner = Planner(PlannerConfig(objective=objective))
        self.ideal_radius = ideal_radius
        self.log: list[tuple[World, object]] = []

    def step(self, world: World):  # type: ignore[no-untyped-def]
        if self.ideal_radius:
            vehicles = tuple(replace(v, turn_radius_m=None) for v in world.vehicles)
            world = replace(world, vehicles=vehicles)
        result = self.planner.step(world)
        self.log.append((world, result))
        return result


def main() -> int:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    model = args[0] if args else "arduplane"
    objective = args[1] if len(args) > 1 else "paper"
    scenario = parse_scenario(MISSION)
    rec = Recorder(objective, "--ideal-radius" in sys.argv)
    result = sim.run(scenario, planner=rec, vehicle_model=model, objective=objective)
    h = result.history
    k = int(np.argmin(h.clearance_m))
    print(f"{model}/{objective}: worst clearance {h.clearance_m[k]:.1f} m at t = {h.t_s[k]:.1f} s")
    zones = np.array([(z.x_m, z.y_m, z.radius_m) for z in scenario.forbidden])
    for world, res in rec.log:
        for d in res.decisions:  # type: ignore[attr-defined]
            v = next(v for v in world.vehicles if v.id == d.vehicle_id)
            clear = min(math.hypot(v.x_m - z[0], v.y_m - z[1]) - z[2] for z in zones)
            path_clear = "-" if d.path is None else f"{d.path.min_clearance_m(zones):6.1f}"
            print(
                f"t={world.t_s:5.1f} uav {d.vehicle_id} target={d.target_id} mode={d.mode:8s} "
                f"heading={math.degrees(v.theta_rad):7.1f} zone clearance={clear:6.1f} "
                f"path clearance={path_clear} course={math.degrees(d.course_rad):7.1f}"
            )
    return 0 if h.clearance_m[k] >= 0 else 1


if __name__ == "__main__":
    sys.exit(main())
