"""A recorded mission as dashboard frames, and a player with play/pause, speed and seek.

Two sources:

- a GCS log directory (or its `mission.sqlite`, docs/missionlog.md): the vehicles'
  recorded states (`vehicle_states`, one row per vehicle per planning period),
  the planner's decision modes (`decisions`) and the events; the targets move as
  the mission's scenario says (`planner.sim.motion`, as the GCS moved them);
- a DESIGN §5 trace (`uavplan-sim --trace`, `uavplan-mock --trace`): its rows,
  with the targets from the rows (or from the scenario when a row has none).

A target's last visit is recomputed from the positions by DESIGN §3's rule
(visited while an alive UAV is inside its disk), the same in both. Planned paths
are not recorded, so a replay draws only the line to each vehicle's target.
"""

from __future__ import annotations

import asyncio
import bisect
import json
import math
import sqlite3
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from link.missionlog import DB_NAME
from link.web.model import (
    FOUND_EVENTS,
    DashboardModel,
    EventView,
    Frame,
    Layout,
    TargetSpec,
    TargetView,
    VehicleView,
)
from link.web.server import WebError
from planner.scenario import Scenario, load_scenario
from planner.sim.motion import advance_targets
from planner.world import Region, Target

TICK_S = 0.1
"""Host seconds between two steps of the player."""


class ReplayError(WebError):
    """A record or trace that cannot be replayed (names the file and what is wrong)."""


@dataclass(frozen=True)
class Recording:
    """A whole mission as frames in time order."""

    layout: Layout
    frames: tuple[Frame, ...]

    @property
    def t0(self) -> float:
        return self.frames[0].t_s

    @property
    def t1(self) -> float:
        return self.frames[-1].t_s


def load(
    source: Path, scenario_path: Path | None = None, mission_id: int | None = None
) -> Recording:
    """A log directory, a mission.sqlite or a trace (.jsonl) as a Recording."""
    if source.is_dir():
        db = source / DB_NAME
        if not db.exists():
            raise ReplayError(f"{source}: no {DB_NAME} here (want a uavplan-gcs --log-dir)")
        return load_record(db, scenario_path, mission_id)
    if not source.exists():
        raise ReplayError(f"{source}: no such file or directory")
    if source.name.endswith(".sqlite"):
        return load_record(source, scenario_path, mission_id)
    return load_trace(source, scenario_path)


def _scenario(path: Path, near: Path, what: str) -> Scenario:
    for p in (path, near / path) if not path.is_absolute() else (path,):
        if p.exists():
            return load_scenario(p)
    raise ReplayError(f"{what}: its scenario {path} is not found; give --scenario SCENARIO.yaml")


def _inside(
    targets: Sequence[Target], uavs: Iterable[tuple[float, float, bool]], t: float
) -> set[int]:
    hit = set()
    pts = [(x, y) for x, y, alive in uavs if alive]
    for g in targets:
        if g.active(t) and any(math.hypot(x - g.x_m, y - g.y_m) <= g.radius_m for x, y in pts):
            hit.add(g.id)
    return hit


def _frames(
    rows: Iterable[tuple[float, list[VehicleView], list[Target] | None]],
    scenario_targets: tuple[Target, ...],
    region: Region,
    events: Sequence[EventView],
) -> tuple[Frame, ...]:
    """Frames from (t, vehicles, targets-or-None) rows: targets moved and visits found."""
    moving = scenario_targets
    last: dict[int, float] = {}
    t_prev: float | None = None
    ev_times = [e.t_s for e in events]
    ev_i = 0
    out: list[Frame] = []
    for t, vehicles, row_targets in rows:
        if row_targets is None:
            if t_prev is not None:
                moving = advance_targets(moving, region, t - t_prev, t_s=t_prev)
            targets: Sequence[Target] = moving
        else:
            targets = row_targets
        t_prev = t
        for tid in _inside(targets, ((v.x_m, v.y_m, v.alive) for v in vehicles), t):
            last[tid] = t
        ev_j = bisect.bisect_right(ev_times, t + 1e-9)
        out.append(
            Frame(
                t,
                vehicles,
                [TargetView(g.id, g.x_m, g.y_m, g.active(t), last.get(g.id)) for g in targets],
                tuple(events[ev_i:ev_j]),
            )
        )
        ev_i = ev_j
    return tuple(out)


def load_record(db: Path, scenario_path: Path | None, mission_id: int | None) -> Recording:
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            missions = conn.execute(
                "SELECT id, name, scenario_path FROM missions ORDER BY id"
            ).fetchall()
            if not missions:
                raise ReplayError(f"{db}: the record holds no mission")
            pick = (
                missions[-1]
                if mission_id is None
                else next((m for m in missions if m[0] == mission_id), None)
            )
            if pick is None:
                ids = ", ".join(str(m[0]) for m in missions)
                raise ReplayError(f"{db}: --mission {mission_id}: the record has missions {ids}")
            mid = int(pick[0])
            states = conn.execute(
                "SELECT t_s, vehicle_id, x_m, y_m, heading_deg, speed_mps, alive, target_id"
                " FROM vehicle_states WHERE mission_id = ? ORDER BY t_s, vehicle_id",
                (mid,),
            ).fetchall()
            modes = {
                (t, v): m
                for t, v, m in conn.execute(
                    "SELECT t_s, vehicle_id, mode FROM decisions WHERE mission_id = ?", (mid,)
                )
            }
            events = [
                EventView(float(t), k, v, g, d or "")
                for t, k, v, g, d in conn.execute(
                    "SELECT t_s, kind, vehicle_id, target_id, detail FROM events"
                    " WHERE mission_id = ? ORDER BY t_s, rowid",
                    (mid,),
                )
                if k not in FOUND_EVENTS
            ]
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise ReplayError(f"{db}: not a readable mission record: {exc}") from None
    if not states:
        raise ReplayError(f"{db}: mission {mid} has no recorded vehicle states yet")
    scenario = (
        load_scenario(scenario_path)
        if scenario_path is not None
        else _scenario(Path(pick[2]), db.parent, str(db))
    )
    layout = Layout.from_scenario(scenario, source="replay")

    def rows() -> Iterator[tuple[float, list[VehicleView], None]]:
        cur: float | None = None
        vs: list[VehicleView] = []
        for t, vid, x, y, hdg, spd, alive, tgt in states:
            if cur is not None and t != cur:
                yield cur, vs, None
                vs = []
            cur = float(t)
            vs.append(
                VehicleView(
                    int(vid),
                    x,
                    y,
                    hdg,
                    spd,
                    plan=modes.get((t, vid), "") if alive else "",
                    alive=bool(alive),
                    target_id=tgt if alive else None,
                )
            )
        assert cur is not None
        yield cur, vs, None

    base = tuple(t.to_target() for t in scenario.targets)
    return Recording(layout, _frames(rows(), base, scenario.region, events))


def load_trace(path: Path, scenario_path: Path | None) -> Recording:
    try:
        raw = [
            json.loads(line)
            for line in path.read_text(encoding="utf-8").splitlines()
            if line.strip()
        ]
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ReplayError(f"{path}: not a JSON Lines trace: {exc}") from None
    if not raw:
        raise ReplayError(f"{path}: the trace is empty")
    scenario = load_scenario(scenario_path) if scenario_path is not None else None
    try:
        if scenario is not None:
            layout = Layout.from_scenario(scenario, source="replay")
            base = tuple(t.to_target() for t in scenario.targets)
            region = scenario.region
        else:
            layout, base, region = _layout_from_rows(path, raw)
        spec = {t.id: t for t in base}

        def rows() -> Iterator[tuple[float, list[VehicleView], list[Target] | None]]:
            for r in raw:
                vs = [
                    VehicleView(
                        int(u["id"]),
                        float(u["x"]),
                        float(u["y"]),
                        float(u.get("heading_deg", 0.0)),
                        alive=bool(u.get("alive", True)),
                        target_id=u.get("target"),
                    )
                    for u in r["uavs"]
                ]
                tg = None
                if r.get("targets"):
                    tg = [
                        replace(
                            spec.get(int(g["id"]))
                            or Target(int(g["id"]), 0.0, 0.0, float(g["radius_m"])),
                            x_m=float(g["x"]),
                            y_m=float(g["y"]),
                            appears_s=-math.inf if g.get("active", True) else math.inf,
                        )
                        for g in r["targets"]
                    ]
                yield float(r["t"]), vs, tg

        return Recording(layout, _frames(rows(), base, region, ()))
    except (KeyError, TypeError, ValueError) as exc:
        raise ReplayError(f"{path}: not a DESIGN §5 trace row: {exc!r}") from None


def _layout_from_rows(
    path: Path, raw: list[dict[str, Any]]
) -> tuple[Layout, tuple[Target, ...], Region]:
    """Without a scenario: the region spanned by the trace, targets from its rows, no zones."""
    xs, ys = [], []
    targets: dict[int, Target] = {}
    for r in raw:
        for u in r["uavs"]:
            xs.append(float(u["x"]))
            ys.append(float(u["y"]))
        for g in r.get("targets") or ():
            targets.setdefault(
                int(g["id"]),
                Target(int(g["id"]), float(g["x"]), float(g["y"]), float(g["radius_m"])),
            )
            xs.append(float(g["x"]))
            ys.append(float(g["y"]))
    pad = 200.0
    region = Region(min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad)
    layout = Layout(
        name=path.stem,
        region=(region.x_min_m, region.y_min_m, region.x_max_m, region.y_max_m),
        zones=(),
        targets=tuple(TargetSpec(t.id, t.radius_m, t.info, t.tau_s, 0.0) for t in targets.values()),
        duration_s=float(raw[-1]["t"]),
        source="replay",
    )
    return layout, tuple(targets.values()), region


class Player:
    """Plays a Recording into a DashboardModel in host time x speed (an async context manager)."""

    def __init__(
        self, rec: Recording, model: DashboardModel, speed: float = 10.0, playing: bool = True
    ) -> None:
        self.rec = rec
        self.model = model
        self.speed = speed
        self.playing = playing
        self.t_s = rec.t0
        self._next = 0
        self._times = [f.t_s for f in rec.frames]
        self._task: asyncio.Task[None] | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._advance_to(rec.t0)

    async def __aenter__(self) -> Self:
        self._tg = asyncio.TaskGroup()
        await self._tg.__aenter__()
        self._task = self._tg.create_task(self._run(), name="replay-player")
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._task is not None:
            self._task.cancel()
        if self._tg is not None:
            await self._tg.__aexit__(None, None, None)

    def status(self) -> dict[str, Any]:
        return {
            "replay": {
                "t0": self.rec.t0,
                "t1": self.rec.t1,
                "t": round(self.t_s, 2),
                "playing": self.playing,
                "speed": self.speed,
            }
        }

    def _advance_to(self, t_s: float) -> None:
        t_s = min(max(t_s, self.rec.t0), self.rec.t1)
        if t_s < self.t_s or self._next == 0:
            self.model.reset()
            self._next = 0
        end = bisect.bisect_right(self._times, t_s + 1e-9)
        for f in self.rec.frames[self._next : end]:
            self.model.apply(f)
        self._next = max(self._next, end)
        self.t_s = t_s

    def seek(self, t_s: float) -> None:
        self._advance_to(t_s)

    async def control(self, msg: dict[str, Any]) -> bool:
        """A client's control message (server.Controls): play, pause, speed, seek."""
        kind = msg.get("type")
        if kind == "play":
            if self.t_s >= self.rec.t1:
                self.seek(self.rec.t0)
            self.playing = True
        elif kind == "pause":
            self.playing = False
        elif kind == "speed":
            x = msg.get("x")
            if not isinstance(x, int | float) or not 0 < x <= 1000:
                return False
            self.speed = float(x)
        elif kind == "seek":
            t = msg.get("t")
            if not isinstance(t, int | float) or not math.isfinite(t):
                return False
            self.seek(float(t))
        else:
            return False
        return True

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        last = loop.time()
        while True:
            await asyncio.sleep(TICK_S)
            now = loop.time()
            if self.playing:
                self._advance_to(self.t_s + (now - last) * self.speed)
                if self.t_s >= self.rec.t1:
                    self.playing = False
            last = now
