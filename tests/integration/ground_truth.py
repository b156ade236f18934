"""Judging a flown mission: ground truth through planner.sim.metrics, and the GCS's record.

Shared by the mock missions (test_gcs_missions.py, truth = the mock's --trace) and
the real-SITL missions (test_sitl_arduplane.py, truth = each instance's SERIAL1,
merged onto the mission clock by `arduplane_sitl.merge_truth`).
"""

from __future__ import annotations

import math
import sqlite3
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import yaml

from link.missionlog import read_events, read_missions
from planner.scenario import Scenario
from planner.sim.metrics import MissionMetrics, TargetSample, UavSample, Visit, read_trace
from planner.sim.motion import advance_targets


class Flown(Protocol):
    """A flown mission: its scenario, its truth trace and the GCS's mission record."""

    @property
    def scenario(self) -> Scenario: ...
    @property
    def truth(self) -> Path: ...
    @property
    def db(self) -> Path: ...


@dataclass
class Truth:
    summary: dict[str, Any]
    visits: list[Visit]
    t_end_s: float
    rows: list[dict[str, Any]]


def judge(scenario: Scenario, rows: Iterable[Mapping[str, Any]]) -> Truth:
    """DESIGN §5 truth rows replayed through planner.sim.metrics, targets moved per the mission."""
    metrics = MissionMetrics.for_scenario(scenario)
    targets = scenario.initial_world().targets
    visits: list[Visit] = []
    kept = []
    t_prev = 0.0
    for row in rows:
        kept.append(dict(row))
        t = float(row["t"])
        targets = advance_targets(targets, scenario.region, t - t_prev, t_s=t_prev)
        t_prev = t
        uavs = [UavSample(int(u["id"]), u["x"], u["y"], bool(u["alive"])) for u in row["uavs"]]
        tgts = [TargetSample(g.id, g.x_m, g.y_m, g.radius_m, g.active(t)) for g in targets]
        visits.extend(metrics.update(t, uavs, tgts))
    return Truth(metrics.summary(scenario.name, "paper"), visits, t_prev, kept)


def zone_entries(scenario: Scenario, rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """Each stretch a vehicle spent inside a zone: who, which zone, when, in which modes.

    The message of a failed zone check (a CI run keeps no files to look at afterwards).
    """
    open_: dict[tuple[int, int], list[Any]] = {}
    out: list[str] = []

    def close(key: tuple[int, int], span: list[Any]) -> None:
        modes = ",".join(str(m) for m in dict.fromkeys(span[2]))
        out.append(
            f"UAV {key[0]} in zone {key[1]} t={span[0]:.1f}-{span[1]:.1f} s "
            f"(modes {modes}; entered at ({span[3]:.0f}, {span[4]:.0f}))"
        )

    for row in rows:
        t = float(row["t"])
        for u in row["uavs"]:
            for z in scenario.forbidden:
                key = (int(u["id"]), z.id)
                if math.hypot(u["x"] - z.x_m, u["y"] - z.y_m) < z.radius_m:
                    span = open_.setdefault(key, [t, t, [], u["x"], u["y"]])
                    span[1] = t
                    span[2].append(u.get("mode"))
                elif key in open_:
                    close(key, open_.pop(key))
    for key, span in open_.items():
        close(key, span)
    return out


def ground_truth(mission: Flown) -> Truth:
    """The mission's truth trace file, judged (`judge`)."""
    return judge(mission.scenario, read_trace(mission.truth))


def lost_events(mission: Flown) -> list[tuple[str, int, float]]:
    """(kind, vehicle id, mission t) of every 'lost' / 'rejoined' event of the last mission."""
    mid = read_missions(mission.db)[-1].id
    return [
        (e.kind, int(e.vehicle_id), e.t_s)
        for e in read_events(mission.db, mid)
        if e.kind in ("lost", "rejoined") and e.vehicle_id is not None
    ]


def assigned_targets(db: Path, vehicle_id: int, t_from: float, t_to: float) -> set[int]:
    """Targets the planner gave `vehicle_id` between mission times t_from and t_to."""
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        rows = conn.execute(
            "SELECT DISTINCT target_id FROM decisions WHERE vehicle_id = ? AND t_s >= ?"
            " AND t_s <= ? AND target_id IS NOT NULL",
            (vehicle_id, t_from, t_to),
        )
        return {int(r[0]) for r in rows}


def derived_scenario(src: Path, dst: Path, **changes: Any) -> Path:
    """A copy of a paper scenario with top-level keys replaced / targets edited."""
    raw = yaml.safe_load(src.read_text(encoding="utf-8"))
    popup_at = changes.pop("popup_at", None)
    if popup_at is not None:
        for t in raw["targets"]:
            if t.get("appears_s", 0) > 0:
                t["appears_s"] = popup_at
    raw.update(changes)
    dst.write_text(yaml.safe_dump(raw), encoding="utf-8")
    return dst


def gcs_sends(tlog: Path, gcs_system_id: int = 255) -> list[Any]:
    """Every message the GCS sent to the vehicle, in order, from a GCS .tlog."""
    from pymavlink import mavutil

    out = []
    conn = mavutil.mavlink_connection(str(tlog))
    try:
        while (msg := conn.recv_match()) is not None:
            if msg.get_srcSystem() == gcs_system_id and msg.get_type() != "HEARTBEAT":
                out.append(msg)
    finally:
        conn.close()
    return out


def first_index(msgs: list[Any], kind: str, **fields: Any) -> int:
    """Index of the first message of type `kind` whose fields equal `fields` (or -1)."""
    for i, m in enumerate(msgs):
        if m.get_type() == kind and all(getattr(m, k) == v for k, v in fields.items()):
            return i
    return -1


def hold_sent_before_slow_steps(tlog: Path) -> int:
    """Index of the GCS's first DO_REPOSITION (the start-up hold) in `tlog`, asserting it
    precedes the first PARAM_SET and the first MISSION_COUNT (the fence upload)."""
    sent = gcs_sends(tlog)
    hold = first_index(sent, "COMMAND_INT", command=192)  # DO_REPOSITION
    assert hold >= 0, tlog
    for kind in ("PARAM_SET", "MISSION_COUNT"):
        later = first_index(sent, kind)
        assert later >= 0 and hold < later, (tlog.name, kind, hold, later)
    return hold
