"""link.web.live: the GCS's period views into dashboard frames (a real Vehicle fed MAVLink)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from link.gcs_mission import VehicleSample
from link.geo import GeoFrame
from link.missionlog import MissionLog
from link.observer import PeriodView
from link.vehicle import Vehicle
from link.web.live import LiveFeed
from link.web.model import DashboardModel, Layout
from planner.scenario import load_scenario
from planner.world import Target

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = load_scenario(ROOT / "configs" / "scenarios" / "scenario-2.yaml")


def frames(*msgs: Any) -> list[Any]:
    """Messages as a vehicle (system 1, component 1) sends them, parsed back."""
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    dec = mav.MAVLink(None)
    out = []
    for m in msgs:
        out += dec.parse_buffer(m.pack(enc)) or []
    return out


class _Link:
    """The connection seam: a Vehicle only attaches itself here (nothing is sent)."""

    def attach(self, system_id: int, sink: Any) -> None:
        self.sink = sink


class _Line:
    length_m = 500.0

    def pose_at(self, s: Any) -> tuple[Any, Any, Any]:
        return [float(v) for v in s], [0.0 for _ in s], [0.0 for _ in s]


class _Decision:
    target_id = 3
    mode = "target"
    path = _Line()


def test_a_period_becomes_a_frame_and_refusals_reach_the_event_log(tmp_path: Path) -> None:
    assert SCENARIO.origin is not None
    v = Vehicle(1, _Link(), GeoFrame(SCENARIO.origin))
    for m in frames(mav.MAVLink_heartbeat_message(1, 3, 129, 15, 4, 3)):
        v.handle_message(m)
    rec = MissionLog.open(tmp_path, name="scenario-2", scenario_path="s", fleet_path="f")
    model = DashboardModel(Layout.from_scenario(SCENARIO))
    notified = []
    feed = LiveFeed(model, lambda: notified.append(1))
    targets = [Target(3, 3000.0, 2000.0, 300.0)]

    def period(t: float, alive: bool = True) -> None:
        s = VehicleSample(1, 1000.0 + t, 2000.0, math.pi / 2, 25.0, t, alive=alive)
        feed.period(PeriodView(t, {1: s}, {1: (_Decision(), 100.0)}, {1: v}, targets, rec))

    rec.add_event(0.0, "start", detail="{}")
    period(0.0)
    st = model.full()["state"]
    vid, x, y, hdg, spd, _alt, mode, plan, link, target, eta, _lost = st["vehicles"][0]
    assert (vid, x, y, hdg, spd) == (1, 1000, 2000, 0, 25.0)
    assert (mode, plan, link, target) == ("GUIDED", "target", "ok", 3)
    assert eta == round((500.0 - 100.0) / 25.0)
    assert model.full()["paths"]["1"][:2] == [100, 0]  # the rest of the path, from progress
    for m in frames(mav.MAVLink_command_ack_message(43002, 2)):  # DENIED
        v.handle_message(m)
    for m in frames(mav.MAVLink_command_ack_message(43002, 0)):  # ACCEPTED: not an event
        v.handle_message(m)
    period(1.0)
    period(5.0, alive=False)
    events = [(e[2], e[3], e[5]) for e in model.full()["events"]]
    assert events == [
        ("start", None, "{}"),
        ("refused", 1, "command 43002 refused: DENIED"),
        ("lost", 1, "heartbeat silence"),
    ]
    assert model.link_state(1, 5.0) == "lost" and len(notified) == 3
    rec.close()
