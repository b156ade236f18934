"""What the autopilot is told so that it keeps the zones and the GCS in mind on its own.

`SafetyPlan` is the autopilot-agnostic request: the forbidden zones as fence
circles (WGS84, the mission protocol's degrees * 1e7) and the fleet file's
`fence:` and `failsafe:` sections for one vehicle. A strategy turns it into
its autopilot's parameters and items (`link.autopilots.ardupilot_safety` for
ArduPilot) and reports every parameter it changed as a `SettingChange`, the
previous value included, which the service writes into the mission record.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from link.config import FailsafeConfig, FenceConfig, Fleet, VehicleConfig
from link.geo import GeoFrame
from planner.geometry.loiter import exit_loiter_circle, loiter_mode_is_clear
from planner.units import compass_deg_to_theta
from planner.world import ForbiddenZone

RALLY_MARGIN_FRACTION = 0.3
"""The failsafe rally point keeps this fraction of the turn radius from every zone."""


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
    zones_xyr: tuple[tuple[float, float, float], ...] = ()
    """The true zones (x_m, y_m, radius_m) in the mission frame, for the rally point."""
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
            tuple((z.x_m, z.y_m, z.radius_m) for z in zones),
            tuple((str(n), float(v)) for n, v in previous),
        )


def segment_clearance_m(
    x0_m: float, y0_m: float, x1_m: float, y1_m: float, zones_xyr: np.ndarray
) -> float:
    """Smallest (distance to a zone's centre - its radius) along the segment; inf: no zones."""
    if not zones_xyr.shape[0]:
        return math.inf
    dx, dy = x1_m - x0_m, y1_m - y0_m
    length2 = dx * dx + dy * dy
    cx, cy, r = zones_xyr[:, 0], zones_xyr[:, 1], zones_xyr[:, 2]
    t = np.clip(((cx - x0_m) * dx + (cy - y0_m) * dy) / max(length2, 1e-9), 0.0, 1.0)
    d = np.hypot(x0_m + t * dx - cx, y0_m + t * dy - cy) - r
    return float(d.min())


def failsafe_rally_point(
    x_m: float,
    y_m: float,
    course_deg: float,
    r_turn_m: float,
    zones_xyr: np.ndarray,
    drift_m: float,
) -> tuple[float, float] | None:
    """Where an RTL started now should go so that it neither flies away nor crosses a zone.

    ArduPlane's RTL flies straight to the nearest rally point and loiters there.
    Far from the zones that is the vehicle's own position: turning back to it and
    loitering stays within 2 r_turn of it (`loiter_mode_is_clear`), and within
    2 r_turn + `drift_m` when the RTL starts `drift_m` further on (the point is
    refreshed now and then, and the failsafe waits FS_LONG_TIMEOUT). Near a zone it
    is the centre of the zone-clear loiter circle tangent to the path
    (`planner.geometry.loiter.exit_loiter_circle`). None when neither is clear, or the
    straight line to the centre comes closer than the margin to a zone.
    """
    margin = RALLY_MARGIN_FRACTION * r_turn_m
    if loiter_mode_is_clear(x_m, y_m, r_turn_m, zones_xyr, margin + drift_m):
        return x_m, y_m
    pose = (x_m, y_m, float(compass_deg_to_theta(course_deg)))
    circle = exit_loiter_circle(pose, r_turn_m, zones_xyr, margin_m=margin)
    if circle is None:
        return None
    if segment_clearance_m(x_m, y_m, circle.x_m, circle.y_m, zones_xyr) < margin:
        return None
    return circle.x_m, circle.y_m


HOLD_TURN_STEPS_DEG = (0.0, 20.0, -20.0, 40.0, -40.0, 60.0, -60.0, 90.0, -90.0)
"""Bearings tried for a way out, relative to straight away from the nearest zone."""
HOLD_REACH_FACTORS = (1.0, 1.5, 2.0)
"""How far past the zone's edge the way-out point may go, in (2 r_turn + margin)."""


def hold_point(
    x_m: float, y_m: float, course_deg: float, r_turn_m: float, zones_xyr: np.ndarray
) -> tuple[float, float] | None:
    """Where a vehicle the GCS takes over here should circle until it is given a path.

    Outside the zones: `failsafe_rally_point` with no drift (its own position far from
    them, else the centre of the zone-clear loiter circle tangent to its path). A
    vehicle found inside a zone (flying its own mode there before the GCS took it), or
    one with no clear circle, gets the nearest way out instead: a point on the ray from
    the nearest zone's centre through the vehicle, 2 r_turn + margin past that zone's
    edge, where loitering is clear of every zone and the straight line there crosses no
    other zone. The ray is turned by up to 90 degrees either way, and the point moved
    further out, until one is clear. None when nothing is.

    Hand-written: a geometric rule of this project's, not a solved problem a library has.
    """
    zones = np.asarray(zones_xyr, dtype=np.float64).reshape(-1, 3)
    if not zones.shape[0]:
        return x_m, y_m
    point = failsafe_rally_point(x_m, y_m, course_deg, r_turn_m, zones, 0.0)
    if point is not None:
        return point
    margin = RALLY_MARGIN_FRACTION * r_turn_m
    gap = np.hypot(zones[:, 0] - x_m, zones[:, 1] - y_m) - zones[:, 2]
    j = int(np.argmin(gap))
    zx, zy, zr = zones[j]
    if math.hypot(x_m - zx, y_m - zy) > 1e-6:
        away = math.atan2(y_m - zy, x_m - zx)
    else:  # at the very centre: straight on
        away = float(compass_deg_to_theta(course_deg)) if math.isfinite(course_deg) else 0.0
    others = np.delete(zones, j, axis=0)
    for factor in HOLD_REACH_FACTORS:
        for turn in HOLD_TURN_STEPS_DEG:
            b = away + math.radians(turn)
            # along b from the vehicle to past zone j's edge, then the loiter reach
            dx, dy = x_m - zx, y_m - zy
            along = dx * math.cos(b) + dy * math.sin(b)
            exit_s = -along + math.sqrt(max(zr * zr - (dx * dx + dy * dy) + along * along, 0.0))
            reach = max(exit_s, 0.0) + factor * (2.0 * r_turn_m + margin) + 1.0
            px, py = x_m + reach * math.cos(b), y_m + reach * math.sin(b)
            if not loiter_mode_is_clear(px, py, r_turn_m, zones, margin):
                continue
            if segment_clearance_m(x_m, y_m, px, py, others) <= 0.0:
                continue
            return float(px), float(py)
    return None


@dataclass(frozen=True)
class SettingChange:
    """One autopilot parameter the GCS set: what it was, and what it is now."""

    name: str
    """The parameter's name as the autopilot knows it (e.g. `MAV_GCS_SYSID`)."""
    previous: float
    """Its value before the GCS touched it (what `restore_settings` writes back)."""
    value: float
    """The value the GCS set."""
