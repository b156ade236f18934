"""Path tracking on real PX4 SITL: DO_REPOSITION look-ahead points against OFFBOARD setpoints.

One PX4 SITL instance (tests/integration/px4_sitl.py's harness) takes off and calibrates
with the `px4-plane` strategy's own start-up, the GCS's code. It then flies the same
reference path, a slalom of Dubins legs at the radius the planner would use, once per
method and run:

- `course` (`guidance: heading`, until now the only way PX4 vehicles were flown): the
  course of `planner.guidance.course_command` (feed-forward `lookahead_s`), which
  `Px4PlaneStrategy.command_course` turns into a DO_REPOSITION point 500 m ahead, 5 times
  a vehicle second (the GCS's `guidance_per_step`), in Hold;
- `reposition` (`guidance: reposition`): `Px4PlaneStrategy.command_point` to the point
  `lookahead_s` ahead of the vehicle's progress on the path, at the same rate, in Hold;
- `offboard`: SET_POSITION_TARGET_GLOBAL_INT (position only, MAV_FRAME_GLOBAL_INT, AMSL) of
  the point `--offboard-lookahead-s` ahead, streamed at `--offboard-hz` of the vehicle's
  clock, in OFFBOARD (main mode 6).

The cross-track error is the distance of each truth sample (HIL_STATE_QUATERNION, the
simulator's own state, 5 Hz of the vehicle's clock) from the path, from the path's start
to its end; the first `--settle-s` vehicle seconds of each leg are left out (the vehicle
joins the path from wherever the previous leg left it). One JSON line per leg, then one
summary line: medians over the runs of each method's median, p95 and max.

    PX4_SITL=../shared/px4/bin/px4 PYTHONPATH=tests/integration \\
        .venv/bin/python scripts/px4_tracking.py --runs 3 --speedup 8

Written by hand: it drives the project's own strategy; pymavlink builds the frames.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from px4_sitl import Px4Fleet, px4_binary, px4_fleet_entry

from link.autopilots.px4_plane import HOLD, OFFBOARD, Px4PlaneStrategy
from link.config import GcsConfig, VehicleConfig
from link.geo import GeoFrame
from link.hub import LinkHub
from planner.geometry.dubins import PieceTable, shortest_path
from planner.geometry.geodesy import Origin
from planner.guidance import course_command, lookahead_point, project

ORIGIN = Origin(47.397742, 8.545594, 488.0)
WAYPOINTS = ((1500.0, 700.0, 90.0), (2300.0, 2000.0, 0.0), (3800.0, 1300.0, -90.0))
"""The slalom: (ahead m, left m, heading change deg) from the start pose, one per leg end."""
POSITION_ONLY = 0b110111111000
"""SET_POSITION_TARGET type_mask: position bits used, velocity, acceleration, yaw ignored."""
FRAME_GLOBAL_INT = 5


class Slalom:
    """The reference path: Dubins legs at radius r through WAYPOINTS (a Followable)."""

    def __init__(self, x: float, y: float, theta: float, r: float) -> None:
        c, s = math.cos(theta), math.sin(theta)
        pieces: list[Any] = []
        pose = (x, y, theta)
        for ahead, left, dh in WAYPOINTS:
            goal = (x + ahead * c - left * s, y + ahead * s + left * c, theta + math.radians(dh))
            leg = shortest_path(pose, goal, r)
            pieces.extend(leg.pieces)
            pose = leg.end_pose
        self.table = PieceTable(tuple(p for p in pieces if p.length_m > 0.0))
        xs, ys, _ = self.table.sample(2.0)
        self.xy = np.column_stack([xs, ys])

    @property
    def length_m(self) -> float:
        return float(self.table.length_m)

    def distance(self, x: float, y: float) -> float:
        return float(np.hypot(self.xy[:, 0] - x, self.xy[:, 1] - y).min())


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values)
    return {
        "median_m": round(float(np.median(a)), 1),
        "p95_m": round(float(np.percentile(a, 95)), 1),
        "max_m": round(float(a.max()), 1),
        "samples": int(a.size),
    }


async def _fly(
    ap: Px4PlaneStrategy, truth: Any, method: str, lookahead_s: float, args: argparse.Namespace
) -> dict[str, Any]:
    v = ap.vehicle
    s = v.state
    theta = math.radians(90.0 - s.course_deg)
    path = Slalom(s.x_m, s.y_m, theta, ap.planner_turn_radius_m)
    speed = ap.config.speed_mps
    ahead_m = speed * lookahead_s
    period_s = 1.0 / args.offboard_hz if method == "offboard" else 0.2
    progress = 0.0
    t_start = v.vehicle_time_s()
    switched = False

    def point() -> tuple[float, float]:
        nonlocal progress
        progress, _ = project(path, v.state.x_m, v.state.y_m, progress)
        return lookahead_point(path, progress, ahead_m)

    def send_setpoint(x: float, y: float) -> None:
        lat_e7, lon_e7 = v.frame.to_int_e7(x, y)
        boot_ms = int(v.vehicle_time_s() * 1000.0) & 0xFFFFFFFF
        v.send(
            v.mav.set_position_target_global_int_encode(
                boot_ms, v.system_id, v.component_id, FRAME_GLOBAL_INT, POSITION_ONLY,
                lat_e7, lon_e7, ap._amsl(), 0, 0, 0, 0, 0, 0, 0, 0,
            )
        )  # fmt: skip

    deadline = t_start + 3.0 * path.length_m / speed + 60.0
    while progress < path.length_m - 5.0:
        now = v.vehicle_time_s()
        if now > deadline:
            raise TimeoutError(f"{method}: path not finished by vehicle t={now:.0f} s")
        x, y = point()
        if method == "course":
            s = v.state
            course, _ = course_command(path, s.x_m, s.y_m, 0.0, speed, lookahead_s, progress)
            await ap.command_course(90.0 - math.degrees(course))
        elif method == "reposition":
            await ap.command_point(x, y)
        else:
            send_setpoint(x, y)
            if not switched and now - t_start >= 1.0:
                await ap.set_mode(OFFBOARD)
                switched = True
        # One period of the vehicle's clock (PX4 runs in lockstep at the speed factor).
        await asyncio.sleep(max(0.0, now + period_s - v.vehicle_time_s()) / v.clock_rate)
    t_end = v.vehicle_time_s()
    if method == "offboard":
        await ap.set_mode(HOLD)
    await ap.command_point(*lookahead_point(path, path.length_m, 600.0))
    rows = [r for r in truth.rows() if t_start + args.settle_s <= r["t"] <= t_end]
    errors = [path.distance(r["uavs"][0]["x"], r["uavs"][0]["y"]) for r in rows]
    return {
        "method": method,
        "lookahead_m": round(ahead_m),
        "period_s": round(period_s, 3),
        "radius_m": round(ap.planner_turn_radius_m, 1),
        "path_m": round(path.length_m),
        "flight_s": round(t_end - t_start, 1),
        "ideal_s": round(path.length_m / speed, 1),
        **_stats(errors),
    }


async def _session(inst: Any, frame: GeoFrame, args: argparse.Namespace) -> list[dict[str, Any]]:
    # In Hold after start-up, steered by the strategy's DO_REPOSITION methods; the offboard
    # legs stream their setpoints here. 14 s: the look-ahead PX4 fleets flew with before.
    entry = px4_fleet_entry(inst, guidance="reposition", lookahead_s=args.reposition_lookahead_s)
    cfg = VehicleConfig.model_validate(entry)
    out = []
    async with LinkHub(GcsConfig(heartbeat_timeout_s=10.0), frame) as hub:
        v = await hub.add_vehicle(cfg.system_id, cfg.connection)
        ap = Px4PlaneStrategy(cfg, v)
        report = await ap.start()
        print(
            f"px4_tracking: airborne, calibrated radius {report.planner_turn_radius_m:.0f} m",
            file=sys.stderr,
        )
        legs = [("course", cfg.lookahead_s), ("reposition", cfg.lookahead_s)]
        legs += [("offboard", la) for la in args.offboard_lookahead_s]
        for run in range(args.runs):
            for method, lookahead_s in legs:
                row = {"run": run + 1, **await _fly(ap, inst.truth, method, lookahead_s, args)}
                print(json.dumps(row), flush=True)
                out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=3, help="runs of each method (default 3)")
    p.add_argument("--speedup", type=float, default=8.0, help="PX4_SIM_SPEED_FACTOR (default 8)")
    p.add_argument("--offboard-hz", type=float, default=20.0,
                   help="setpoint rate, vehicle clock (default 20; PX4 wants >= 10)")  # fmt: skip
    p.add_argument("--offboard-lookahead-s", type=float, nargs="+", default=[14.0],
                   help="OFFBOARD look-ahead(s), seconds of flight; one leg per value and "
                        "run (default 14)")  # fmt: skip
    p.add_argument("--reposition-lookahead-s", type=float, default=14.0,
                   help="course feed-forward and reposition look-ahead, seconds "
                        "(default 14)")  # fmt: skip
    p.add_argument("--settle-s", type=float, default=15.0,
                   help="vehicle seconds left out at each leg's start (default 15)")  # fmt: skip
    args = p.parse_args(argv)
    binary = px4_binary()
    if binary is None:
        print("px4_tracking: set PX4_SITL to the px4 binary", file=sys.stderr)
        return 2
    frame = GeoFrame(ORIGIN)
    t0 = time.monotonic()
    with (
        tempfile.TemporaryDirectory(prefix="px4-tracking-") as tmp,
        Px4Fleet(binary, Path(tmp), frame, speedup=args.speedup) as fleet,
    ):
        inst = fleet.start([(0.0, 0.0)])[0]
        rows = asyncio.run(_session(inst, frame, args))
    summary: dict[str, Any] = {"wall_s": round(time.monotonic() - t0, 1)}
    for key in sorted({(r["method"], r["lookahead_m"]) for r in rows}):
        mine = [r for r in rows if (r["method"], r["lookahead_m"]) == key]
        summary[f"{key[0]} {key[1]} m"] = {
            k: statistics.median(r[k] for r in mine) for k in ("median_m", "p95_m", "max_m")
        } | {"runs": len(mine), "flight_s": statistics.median(r["flight_s"] for r in mine)}
    print(json.dumps({"summary": summary}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
