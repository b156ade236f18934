"""The live GCS as a dashboard source: `PeriodView`s in, `Frame`s into the model.

`LiveFeed` is the GCS's observer (`link.observer.MissionObserver`): every planning
period it turns the service's view into a `link.web.model.Frame` (cheap: the
planned path is kept as the planner's object and sampled only when the page is
sent it) and folds it into the model. Command refusals are seen by listening to
the vehicles' COMMAND_ACKs (a result other than ACCEPTED or IN_PROGRESS); the
mission record's other events (start, resume, error, stop) come from the record.
It never sends anything to a vehicle.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
from collections.abc import AsyncIterator, Callable
from typing import Any, TextIO

from link.autopilots.ardupilot_plane import mode_name
from link.commands import MavResult
from link.config import Fleet
from link.observer import PeriodView
from link.web.model import (
    FOUND_EVENTS,
    DashboardModel,
    EventView,
    Frame,
    Layout,
    TargetView,
    VehicleView,
)
from link.web.options import serving
from planner.scenario import Scenario

log = logging.getLogger(__name__)

_OK_RESULTS = (int(MavResult.ACCEPTED), int(MavResult.IN_PROGRESS))


class LiveFeed:
    """Folds the GCS's periods into a `DashboardModel`; `notify` is called after each."""

    def __init__(self, model: DashboardModel, notify: Callable[[], None] = lambda: None) -> None:
        self.model = model
        self._notify = notify
        self._events_seen = 0
        self._listening: set[int] = set()
        self._pending: list[EventView] = []
        self._t_s = 0.0
        self._failed = False

    def _listen(self, view: PeriodView) -> None:
        for vid, v in view.vehicles.items():
            if vid in self._listening:
                continue
            self._listening.add(vid)
            v.add_listener("COMMAND_ACK", functools.partial(self._on_ack, vid))

    def _on_ack(self, vid: int, msg: Any) -> None:
        result = int(getattr(msg, "result", 0))
        if result in _OK_RESULTS:
            return
        try:
            name = MavResult(result).name
        except ValueError:
            name = str(result)
        detail = f"command {int(getattr(msg, 'command', 0))} refused: {name}"
        self._pending.append(EventView(self._t_s, "refused", vid, None, detail))

    def period(self, view: PeriodView) -> None:
        """Fold one period into the model; a failure here never reaches the mission."""
        try:
            self._period(view)
        except Exception:
            if not self._failed:
                log.exception("dashboard: a period could not be shown")
            self._failed = True

    def _period(self, view: PeriodView) -> None:
        self._t_s = view.t_s
        self._listen(view)
        events = self._pending
        self._pending = []
        recorded = view.record.events()
        for e in recorded[self._events_seen :]:
            if e.kind not in FOUND_EVENTS:
                events.append(EventView(e.t_s, e.kind, e.vehicle_id, e.target_id, e.detail))
        self._events_seen = len(recorded)
        vehicles = []
        for vid, s in view.samples.items():
            decision, progress = view.decisions.get(vid, (None, 0.0))
            link = view.vehicles.get(vid)
            st = link.state if link is not None else None
            path = getattr(decision, "path", None)
            target = getattr(decision, "target_id", None)
            eta = None
            if path is not None and s.speed_mps > 1.0:
                eta = max(0.0, float(path.length_m) - progress) / s.speed_mps
            vehicles.append(
                VehicleView(
                    id=vid,
                    x_m=s.x_m,
                    y_m=s.y_m,
                    heading_deg=(90.0 - math.degrees(s.course_rad)) % 360.0,
                    speed_mps=s.speed_mps,
                    alt_m=st.alt_m if st is not None else math.nan,
                    mode=mode_name(st.mode) if st is not None and st.mode is not None else "",
                    plan=str(getattr(decision, "mode", "")) if s.alive else "",
                    alive=s.alive,
                    target_id=target if s.alive else None,
                    eta_s=eta if s.alive else None,
                    path=path if s.alive else None,
                    progress_m=progress,
                )
            )
        t = view.t_s
        targets = [
            TargetView(g.id, g.x_m, g.y_m, g.active(t), g.last_visit_s) for g in view.targets
        ]
        self.model.apply(Frame(t, vehicles, targets, events))
        self._notify()


@contextlib.asynccontextmanager
async def live_dashboard(
    bind: tuple[str, int], fleet: Fleet, scenario: Scenario, token: str | None, out: TextIO | None
) -> AsyncIterator[LiveFeed]:
    """The dashboard server for one GCS mission; yields the observer to hand the service."""
    layout = Layout.from_scenario(
        scenario, heartbeat_timeout_s=fleet.gcs.heartbeat_timeout_s, source="live"
    )
    model = DashboardModel(layout)
    async with serving(bind, out, "uavplan-gcs", model=model, token=token) as server:
        yield LiveFeed(model, server.notify)
