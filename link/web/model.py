"""What the dashboard shows, as plain data: frames in, JSON-ready messages out.

Free of asyncio, sockets and MAVLink, so the live GCS (`link.web.live`) and the
replay of a record or trace (`link.web.replay`) feed the same model, and a test
can drive it with three numbers.

A `Frame` is the mission at one mission time: every vehicle and target plus the
events since the previous frame. `DashboardModel.apply` folds frames into what
the page needs beyond the latest frame: a 120 s trail per vehicle, the total
information's history (the sparkline), coverage and worst idle time so far, the
link state (ok / lost / rejoined) and the event log. It hands out two kinds of
message:

- `full()`: everything, for a client that (re)connects or after a replay seek;
- `delta()`: what changed since the previous `delta()` (the latest state plus
  the new trail points, new paths, new events, new sparkline points).

Both stay well under 64 KB with 100 vehicles: coordinates are whole metres,
trails are kept at `TRAIL_STEP_S` spacing and sent decimated in `full()`, and a
planned path is sampled to at most `PATH_POINTS` points and sent only when it
changes. A client merges messages idempotently (trail points and events carry
their time / sequence number), so a delta that repeats part of a full message is
harmless.

The "so far" figures follow DESIGN §5's fairness conventions: a target appears
at `appears_s`; its idle time is t minus the later of its appearance and its last
visit; coverage is targets visited at least once over targets appeared.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

TRAIL_S = 120.0
"""Length of the trail drawn behind each vehicle, mission seconds."""
TRAIL_STEP_S = 2.0
"""Spacing of trail points, mission seconds."""
FULL_TRAIL_EVERY = 6
"""A full message sends every n-th trail point (deltas send each new one)."""
PATH_POINTS = 12
"""Most points of a planned path sent to the page."""
PATH_REFRESH_S = 2.0
"""A changed planned path for the same target is resampled at most this often, mission s."""
SPARK_POINTS = 300
"""Most points of the total-information history."""
EVENT_LOG = 100
"""Events kept for a (re)connecting client."""
REJOINED_SHOWN_S = 60.0
FOUND_EVENTS = frozenset({"lost", "rejoined", "popup", "visit"})
"""Event kinds the model derives from the frames themselves (so a trace has them too)."""
"""Mission seconds a rejoined vehicle is shown as 'rejoined' before 'ok'."""


class PathLike(Protocol):
    """What the model needs of a planned path (planner.geometry.avoid.SafePath)."""

    @property
    def length_m(self) -> float: ...

    def pose_at(self, s_m: Any) -> tuple[Any, Any, Any]: ...


@dataclass(frozen=True, slots=True)
class VehicleView:
    """One vehicle in one frame."""

    id: int
    x_m: float
    """East, metres."""
    y_m: float
    """North, metres."""
    heading_deg: float
    """Compass course over ground."""
    speed_mps: float = 0.0
    alt_m: float = math.nan
    """Above home, metres (NaN when unknown, e.g. in a trace)."""
    mode: str = ""
    """Autopilot mode name (GUIDED, LOITER...), '' when unknown."""
    plan: str = ""
    """The planner's decision mode (target, hold, loiter, escape...)."""
    alive: bool = True
    target_id: int | None = None
    eta_s: float | None = None
    """Seconds to the assigned target along the planned path (None = unknown)."""
    path: PathLike | None = None
    """The planned path (None = none, or not recorded); sampled for display when it changes."""
    progress_m: float = 0.0
    """Arc length of `path` already flown."""


@dataclass(frozen=True, slots=True)
class TargetView:
    """One target in one frame."""

    id: int
    x_m: float
    y_m: float
    active: bool
    last_visit_s: float | None
    """Mission time of the last visit; None = never visited."""


@dataclass(frozen=True, slots=True)
class EventView:
    """Something an operator wants in the log (loss, rejoin, pop-up, visit, refusal...)."""

    t_s: float
    kind: str
    vehicle_id: int | None = None
    target_id: int | None = None
    detail: str = ""


@dataclass(frozen=True, slots=True)
class Frame:
    """The mission at one mission time."""

    t_s: float
    vehicles: Sequence[VehicleView]
    targets: Sequence[TargetView]
    events: Sequence[EventView] = ()
    """Events since the previous frame other than those the model finds itself from the
    frames (`FOUND_EVENTS`: losses, rejoins, pop-ups, visits)."""


@dataclass(frozen=True)
class TargetSpec:
    id: int
    radius_m: float
    info: float
    tau_s: float
    appears_s: float


@dataclass(frozen=True)
class Layout:
    """What does not change during a mission: the map and the targets' constants."""

    name: str
    region: tuple[float, float, float, float]
    """x_min, y_min, x_max, y_max, metres."""
    zones: tuple[tuple[int, float, float, float], ...]
    """(id, x_m, y_m, radius_m) of each forbidden zone."""
    targets: tuple[TargetSpec, ...]
    duration_s: float
    heartbeat_timeout_s: float | None = None
    source: str = "live"
    """'live' or 'replay'."""

    @classmethod
    def from_scenario(cls, scenario: Any, **kw: Any) -> Layout:
        """From a planner.scenario.Scenario."""
        r = scenario.region
        return cls(
            name=scenario.name,
            region=(r.x_min_m, r.y_min_m, r.x_max_m, r.y_max_m),
            zones=tuple((z.id, z.x_m, z.y_m, z.radius_m) for z in scenario.forbidden),
            targets=tuple(
                TargetSpec(t.id, t.radius_m, t.info, t.tau_s, t.appears_s) for t in scenario.targets
            ),
            duration_s=float(scenario.duration_s),
            **kw,
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "region": [round(v, 1) for v in self.region],
            "zones": [[i, round(x), round(y), round(r)] for i, x, y, r in self.zones],
            "targets": [
                [t.id, round(t.radius_m), t.info, t.tau_s, t.appears_s] for t in self.targets
            ],
            "duration_s": self.duration_s,
            "heartbeat_timeout_s": self.heartbeat_timeout_s,
            "source": self.source,
        }


@dataclass
class _VehicleTrack:
    trail: deque[tuple[int, int, int]] = field(default_factory=deque)
    new_trail: list[tuple[int, int, int]] = field(default_factory=list)
    path_obj: PathLike | None = None
    path_version: int = 0
    """Counts changes of the planned path object."""
    path_target: int | None = None
    path_pts: list[int] = field(default_factory=list)
    pts_version: int = -1
    """path_version when path_pts was sampled."""
    pts_t_s: float = -math.inf
    pts_target: int | None = None
    pts_serial: int = 0
    """Counts samplings; a delta sends path_pts when this moved on since the last one."""
    sent_serial: int = 0
    path_progress_m: float = 0.0
    lost_since_s: float | None = None
    rejoined_s: float | None = None


def _sample_path(path: PathLike, progress_m: float) -> list[int]:
    """The rest of a planned path as flat [x, y, x, y, ...] whole metres."""
    length = float(path.length_m)
    s = np.linspace(min(max(progress_m, 0.0), length), length, PATH_POINTS)
    xs, ys, _ = path.pose_at(s)
    pts: list[int] = np.rint(np.column_stack((xs, ys))).astype(np.int64).ravel().tolist()
    return pts


def _num(v: float | None, nd: int = 1) -> float | None:
    if v is None or not math.isfinite(v):
        return None
    return round(v, nd)


class DashboardModel:
    """Frames folded into the dashboard's state (see the module docstring)."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self._spec = {t.id: t for t in layout.targets}
        self.reset()

    def reset(self) -> None:
        """Forget every frame (a replay seek starts again from the beginning)."""
        self.frame: Frame | None = None
        self.epoch = getattr(self, "epoch", 0) + 1
        """Changes on reset: a client must then take a full message."""
        self._tracks: dict[int, _VehicleTrack] = {}
        self._last_visit: dict[int, float | None] = {}
        self._visited: set[int] = set()
        self._appeared: set[int] = set()
        self.worst_idle_s = 0.0
        self.worst_idle_target: int | None = None
        self.visits = 0
        self._events: deque[list[Any]] = deque(maxlen=EVENT_LOG)
        self._new_events: list[list[Any]] = []
        self._event_seq = 0
        self._spark: list[tuple[float, float]] = []
        self._new_spark: list[tuple[float, float]] = []
        self._spark_step_s = max(1.0, self.layout.duration_s / SPARK_POINTS)
        self.changed = False
        """True when a frame came in since the last delta()."""
        self.urgent = False
        """True when the frames since the last delta() hold a loss or rejoin."""

    # -- folding frames ----------------------------------------------------------------

    def apply(self, frame: Frame) -> None:
        prev_t = self.frame.t_s if self.frame is not None else -math.inf
        t = frame.t_s
        self.frame = frame
        self.changed = True
        for ev in frame.events:
            self._log(ev)
        alive_pos = []
        for v in frame.vehicles:
            tr = self._tracks.get(v.id)
            if tr is None:
                tr = self._tracks[v.id] = _VehicleTrack()
            if v.alive:
                alive_pos.append((v.id, v.x_m, v.y_m))
                if tr.lost_since_s is not None:
                    tr.lost_since_s = None
                    tr.rejoined_s = t
                    self.urgent = True
                    self._log(EventView(t, "rejoined", v.id, None, "link back"))
            elif tr.lost_since_s is None:
                tr.lost_since_s = t
                self.urgent = True
                self._log(EventView(t, "lost", v.id, None, "heartbeat silence"))
            if (not tr.trail or t - tr.trail[-1][0] >= TRAIL_STEP_S) and math.isfinite(v.x_m):
                pt = (round(t), round(v.x_m), round(v.y_m))
                tr.trail.append(pt)
                tr.new_trail.append(pt)
            while tr.trail and tr.trail[0][0] < t - TRAIL_S:
                tr.trail.popleft()
            if v.path is not tr.path_obj or (not v.alive and tr.path_obj is not None):
                tr.path_obj = v.path if v.alive else None
                tr.path_progress_m = v.progress_m
                tr.path_target = v.target_id if v.alive else None
                tr.path_version += 1
        worst, worst_id, total = self.worst_idle_s, self.worst_idle_target, 0.0
        for tg in frame.targets:
            spec = self._spec.get(tg.id)
            if spec is None or not tg.active:
                continue
            if tg.id not in self._appeared:
                self._appeared.add(tg.id)
                if spec.appears_s > 0.0:
                    self._log(EventView(t, "popup", None, tg.id, "appeared"))
            lv = tg.last_visit_s
            before = self._last_visit.get(tg.id)
            if lv is not None and (before is None or before < prev_t - 1e-9) and lv > prev_t:
                self._visit_started(t, tg, alive_pos)
            self._last_visit[tg.id] = lv
            since = max(spec.appears_s, before if before is not None else -math.inf)
            if lv is not None:
                self._visited.add(tg.id)
                total += spec.info * math.exp(-(t - lv) / spec.tau_s)
                if lv != before and lv - since > worst:
                    # the idle time this visit ended (the wait up to it, not seen as 'now')
                    worst, worst_id = lv - since, tg.id
            idle = t - max(spec.appears_s, lv if lv is not None else -math.inf)
            if idle > worst:
                worst, worst_id = idle, tg.id
        self.worst_idle_s, self.worst_idle_target = worst, worst_id
        self.total_information = total
        if not self._spark or t - self._spark[-1][0] >= self._spark_step_s:
            sp = (round(t, 1), round(total, 4))
            self._spark.append(sp)
            self._new_spark.append(sp)
            if len(self._spark) > 2 * SPARK_POINTS:
                self._spark = self._spark[::2]

    def _visit_started(
        self, t: float, tg: TargetView, alive: list[tuple[int, float, float]]
    ) -> None:
        self.visits += 1
        near = min(alive, key=lambda p: math.hypot(p[1] - tg.x_m, p[2] - tg.y_m), default=None)
        self._log(EventView(t, "visit", near[0] if near else None, tg.id, ""))

    def _log(self, ev: EventView) -> None:
        self._event_seq += 1
        row = [self._event_seq, round(ev.t_s, 1), ev.kind, ev.vehicle_id, ev.target_id, ev.detail]
        self._events.append(row)
        self._new_events.append(row)

    # -- what the page gets ------------------------------------------------------------

    def coverage(self) -> float | None:
        return len(self._visited) / len(self._appeared) if self._appeared else None

    def link_state(self, vid: int, t: float) -> str:
        tr = self._tracks.get(vid)
        if tr is None:
            return "ok"
        if tr.lost_since_s is not None:
            return "lost"
        if tr.rejoined_s is not None and t - tr.rejoined_s < REJOINED_SHOWN_S:
            return "rejoined"
        return "ok"

    def _state(self) -> dict[str, Any]:
        f = self.frame
        if f is None:
            return {"t": None, "vehicles": [], "targets": [], "kpi": {}}
        t = f.t_s
        vehicles = [
            [
                v.id,
                round(v.x_m),
                round(v.y_m),
                round(v.heading_deg),
                _num(v.speed_mps),
                _num(v.alt_m, 0),
                v.mode,
                v.plan,
                self.link_state(v.id, t),
                v.target_id,
                _num(v.eta_s, 0),
                _num(self._tracks[v.id].lost_since_s),
            ]
            for v in f.vehicles
        ]
        targets = [
            [g.id, round(g.x_m), round(g.y_m), int(g.active), _num(g.last_visit_s)]
            for g in f.targets
        ]
        kpi = {
            "information": round(self.total_information, 3),
            "coverage": _num(self.coverage(), 3),
            "worst_idle_s": round(self.worst_idle_s, 1),
            "worst_idle_target": self.worst_idle_target,
            "visits": self.visits,
            "alive": sum(1 for v in f.vehicles if v.alive),
        }
        return {"t": round(t, 2), "vehicles": vehicles, "targets": targets, "kpi": kpi}

    def _paths(self, only_new: bool) -> dict[str, list[int]]:
        """Sampled planned paths: all of them, or those changed since the last delta()."""
        out: dict[str, list[int]] = {}
        t = self.frame.t_s if self.frame is not None else 0.0
        for vid, tr in self._tracks.items():
            # The planner issues a new path object at nearly every step; one for the same
            # target is drawn anew at most every PATH_REFRESH_S (sampling is the cost here).
            if tr.pts_version != tr.path_version and (
                tr.path_obj is None
                or tr.path_target != tr.pts_target
                or t - tr.pts_t_s >= PATH_REFRESH_S
            ):
                path = tr.path_obj
                tr.path_pts = [] if path is None else _sample_path(path, tr.path_progress_m)
                tr.pts_version, tr.pts_t_s, tr.pts_target = tr.path_version, t, tr.path_target
                tr.pts_serial += 1
            if only_new and tr.sent_serial == tr.pts_serial:
                continue
            out[str(vid)] = tr.path_pts
        return out

    def full(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """Everything a client needs to draw the page from nothing."""
        trails = {}
        for vid, tr in self._tracks.items():
            pts = list(tr.trail)
            keep = pts[-1::-FULL_TRAIL_EVERY][::-1]
            trails[str(vid)] = [c for p in keep for c in p]
        return {
            "type": "full",
            "epoch": self.epoch,
            "layout": self.layout.to_json(),
            "state": self._state(),
            "trails": trails,
            "paths": self._paths(only_new=False),
            "events": list(self._events),
            "spark": [c for p in self._spark for c in p],
            **(extra or {}),
        }

    def delta(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """What changed since the previous delta(); resets the change marks."""
        trails = {
            str(vid): [c for p in tr.new_trail for c in p]
            for vid, tr in self._tracks.items()
            if tr.new_trail
        }
        msg = {
            "type": "delta",
            "epoch": self.epoch,
            "state": self._state(),
            "trails": trails,
            "paths": self._paths(only_new=True),
            "events": self._new_events,
            "spark": [c for p in self._new_spark for c in p],
            **(extra or {}),
        }
        self.mark_sent()
        return msg

    def mark_sent(self) -> None:
        """Forget the change marks (what the next delta() would have sent)."""
        for tr in self._tracks.values():
            tr.new_trail = []
            tr.sent_serial = tr.pts_serial
        self._new_events = []
        self._new_spark = []
        self.changed = False
        self.urgent = False
