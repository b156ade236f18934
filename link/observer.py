"""The read-only view of a running mission that the GCS hands its observers every period.

`GcsService` calls `MissionObserver.period(view)` once per planning period (and at
once after an event), from its own loop. The view holds references to the
service's live objects, not copies, so handing it over costs nothing; an observer
reads what it needs before returning and never changes or sends anything (the
web dashboard, `link.web.live.LiveFeed`, is one).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from link.gcs_mission import VehicleSample
    from link.missionlog import MissionLog
    from link.vehicle import Vehicle
    from planner.world import Target


@dataclass(frozen=True, slots=True)
class PeriodView:
    """The mission as the GCS sees it at mission time `t_s`."""

    t_s: float
    samples: Mapping[int, VehicleSample]
    """Vehicle id -> its telemetry dead-reckoned to t_s (a lost vehicle: its last sample)."""
    decisions: Mapping[int, tuple[Any, float]]
    """Vehicle id -> (the planner's Decision or None, arc length of its path flown, m)."""
    vehicles: Mapping[int, Vehicle]
    """Vehicle id -> its link-layer state (mode, altitude, listeners for received frames)."""
    targets: Sequence[Target]
    record: MissionLog
    """The mission record (its events so far)."""


class MissionObserver(Protocol):
    def period(self, view: PeriodView) -> None: ...
