"""Figures of a flown mission: the GCS trace turned into a `planner.sim.simulator.SimHistory`.

`planner.sim.plot` draws from a simulator history; a live mission has a trace
(DESIGN §5 rows, one per planning period) instead. `history_from_trace` replays
the trace through `planner.sim.metrics.MissionMetrics` to get the same arrays
(positions, assignments, targets, eq 7 information, clearance, visits), and
`draw_figures` hands them to `planner.sim.plot.write_figures`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.scenario import Scenario
from planner.sim.metrics import MissionMetrics, TargetSample, UavSample, Visit, read_trace
from planner.sim.simulator import SimHistory, SimResult


def history_from_trace(
    rows: Sequence[dict[str, Any]], scenario: Scenario, events: Sequence[tuple[float, str]] = ()
) -> tuple[SimHistory, dict[str, Any]]:
    """A SimHistory and the summary from trace rows (UAVs missing from a row keep NaN)."""
    uav_ids = tuple(sorted({int(u["id"]) for r in rows for u in r["uavs"]}))
    target_ids = tuple(t.id for t in scenario.targets)
    ui = {v: i for i, v in enumerate(uav_ids)}
    ti = {v: i for i, v in enumerate(target_ids)}
    n, k, steps = len(uav_ids), len(target_ids), len(rows)
    xy = np.full((steps, n, 2), np.nan)
    alive = np.zeros((steps, n), dtype=bool)
    tgt = np.full((steps, n), -1, dtype=np.int64)
    txy = np.tile(
        np.array([(t.x_m, t.y_m) for t in scenario.targets]).reshape(1, k, 2), (steps, 1, 1)
    )
    tact = np.zeros((steps, k), dtype=bool)
    info = np.zeros(steps)
    clear = np.full(steps, math.inf)
    zones = np.array([(z.x_m, z.y_m, z.radius_m) for z in scenario.forbidden]).reshape(-1, 3)
    metrics = MissionMetrics.for_scenario(scenario)
    visits: list[Visit] = []
    ts = np.zeros(steps)
    for s, row in enumerate(rows):
        t = float(row["t"])
        ts[s] = t
        uavs = [
            UavSample(int(u["id"]), float(u["x"]), float(u["y"]), bool(u["alive"]))
            for u in row["uavs"]
        ]
        targets = [
            TargetSample(
                int(g["id"]), float(g["x"]), float(g["y"]), float(g["radius_m"]), bool(g["active"])
            )
            for g in row.get("targets", ())
        ]
        visits.extend(metrics.update(t, uavs, targets))
        info[s] = metrics.information
        for u in row["uavs"]:
            i = ui[int(u["id"])]
            xy[s, i] = (u["x"], u["y"])
            alive[s, i] = bool(u["alive"])
            tgt[s, i] = -1 if u.get("target") is None else int(u["target"])
            if alive[s, i] and len(zones):
                d = np.hypot(u["x"] - zones[:, 0], u["y"] - zones[:, 1]) - zones[:, 2]
                clear[s] = min(clear[s], float(d.min()))
        for g in targets:
            if g.id in ti:
                txy[s, ti[g.id]] = (g.x_m, g.y_m)
                tact[s, ti[g.id]] = g.active
    hist = SimHistory(
        t_s=ts,
        uav_ids=uav_ids,
        uav_xy=xy,
        uav_alive=alive,
        uav_target=tgt,
        target_ids=target_ids,
        target_xy=txy,
        target_active=tact,
        information=info,
        clearance_m=clear,
        visits=tuple(visits),
        events=tuple(events),
    )
    summary = metrics.summary(scenario.name, str(scenario.planner.get("objective", "")))
    return hist, summary


def draw_figures(
    trace_path: Path,
    scenario: Scenario,
    out_dir: Path,
    events: Sequence[tuple[float, str]] = (),
    summary: dict[str, Any] | None = None,
) -> list[Path]:
    """Write planner.sim.plot's figures for the mission in `trace_path` into `out_dir`."""
    from planner.sim.plot import write_figures

    rows = list(read_trace(trace_path))
    if len(rows) < 2:
        return []
    hist, own = history_from_trace(rows, scenario, events)
    return write_figures(scenario, SimResult(summary=summary or own, history=hist), out_dir)
