"""What the autopilot is told so that it keeps the zones and the GCS in mind on its own.

`SafetyPlan` is the autopilot-agnostic request: the forbidden zones as fence
circles (WGS84, the mission protocol's degrees * 1e7) and the fleet file's
`fence:` and `failsafe:` sections for one vehicle. A strategy turns it into
its autopilot's parameters and items (`link.autopilots.ardupilot_safety` for
ArduPilot) and reports every parameter it changed as a `SettingChange`, the
previous value included, which the service writes into the mission record.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from link.config import FailsafeConfig, FenceConfig, Fleet, VehicleConfig
from link.geo import GeoFrame
from planner.world import ForbiddenZone


@dataclass(frozen=True)
class FenceCircle:
    """One exclusion circle of the autopilot's fence."""

    zone_id: int
    """The scenario's forbidden-zone id."""
    lat_e7: int
    """Centre latitude, degrees * 1e7."""
    lon_e7: int
    """Centre longitude, degrees * 1e7."""
    radius_m: float
    """The zone's radius plus `fence.margin_m`, metres."""


@dataclass(frozen=True)
class SafetyPlan:
    """The fence and failsafe one vehicle should be given at start-up."""

    fence: FenceConfig
    failsafe: FailsafeConfig
    circles: tuple[FenceCircle, ...]
    """The zones as exclusion circles, in the scenario's order."""
    gcs_system_id: int
    """The GCS's MAVLink system id, whose heartbeats the autopilot watches."""
    previous: tuple[tuple[str, float], ...] = ()
    """Owner's values recorded by an earlier GCS of this mission (name, value): a resumed
    GCS reads its predecessor's settings back, and must restore these instead."""

    @classmethod
    def for_vehicle(
        cls,
        fleet: Fleet,
        vehicle: VehicleConfig,
        zones: Iterable[ForbiddenZone],
        frame: GeoFrame,
        previous: Iterable[tuple[str, float]] = (),
    ) -> SafetyPlan:
        """The plan for `vehicle`: its (or the fleet's) sections and the mission's zones."""
        fence = fleet.fence_for(vehicle)
        circles = []
        for z in zones:
            lat_e7, lon_e7 = frame.to_int_e7(z.x_m, z.y_m)
            circles.append(FenceCircle(z.id, lat_e7, lon_e7, z.radius_m + fence.margin_m))
        return cls(
            fence,
            fleet.failsafe_for(vehicle),
            tuple(circles),
            fleet.gcs.system_id,
            tuple((str(n), float(v)) for n, v in previous),
        )


@dataclass(frozen=True)
class SettingChange:
    """One autopilot parameter the GCS set: what it was, and what it is now."""

    name: str
    """The parameter's name as the autopilot knows it (e.g. `MAV_GCS_SYSID`)."""
    previous: float
    """Its value before the GCS touched it (what `restore_settings` writes back)."""
    value: float
    """The value the GCS set."""
