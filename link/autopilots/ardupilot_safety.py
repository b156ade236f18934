"""ArduPilot's side of a `SafetyPlan`: the fence upload and the GCS failsafe parameters.

Facts from ArduPilot's source (ArduPlane/events.cpp, ArduPlane/system.cpp,
ArduPlane/fence.cpp, libraries/AC_Fence) and measured on ArduPlane 4.7 SITL:

- Fence items travel by the mission protocol with MAV_MISSION_TYPE_FENCE; an
  exclusion circle is MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION (5004), param1 = radius
  in metres, x, y = centre latitude, longitude * 1e7. FENCE_TYPE bit 2 (value 4,
  "polygon") covers the inclusion/exclusion polygons and circles; bit 1 would add
  a circle of FENCE_RADIUS around home, which a mission region leaves at once.
- The fence reacts after the fact: a breach is seen inside a circle, then
  FENCE_ACTION runs (see `link.config.FenceAction`).
- `Plane::check_long_failsafe`: with FS_GCS_ENABL = 1 and the GCS heard at least
  once, more than FS_LONG_TIMEOUT seconds since the last HEARTBEAT from system
  MAV_GCS_SYSID start `failsafe_long_on_event` (from GUIDED: RTL when
  FS_LONG_ACTN = 1; 0 continues in GUIDED). The short failsafe is RC-only.
- ArduPilot 4.7 renamed SYSID_MYGCS to MAV_GCS_SYSID (and SYSID_THISMAV to
  MAV_SYSID); an autopilot that does not know a name does not answer its read.

- RTL flies straight to the nearest rally point (within RALLY_LIMIT_KM; home
  too when RALLY_INCL_HOME = 1) and loiters there; rally points travel by the
  mission protocol with MAV_MISSION_TYPE_RALLY, MAV_CMD_NAV_RALLY_POINT (5100).
  With RTL as the long action and zones to keep, the strategy keeps one rally
  point, refreshed as the vehicle flies (`link.safety.failsafe_rally_point`),
  so that a failsafe RTL goes to a zone-clear loiter nearby instead of straight
  home across whatever lies between. The owner's rally points are read first
  and uploaded again by `restore()`.

`ArduPilotSafety.apply()` reads every parameter before it sets it, keeping the
previous values as `changes`; `restore()` writes them back in reverse order
(failsafe off before its actions change, fence off before its type changes).
"""

from __future__ import annotations

import logging
import math

from link.config import (
    FENCE_ACTION_VALUES,
    LONG_ACTION_VALUES,
    SHORT_ACTION_VALUES,
    LongAction,
)
from link.errors import LinkError, MissionMismatch, ParamError, StartupError
from link.mission_protocol import MissionClient, MissionItem, MissionType
from link.safety import FenceCircle, SafetyPlan, SettingChange
from link.vehicle import Vehicle, VehicleState

log = logging.getLogger(__name__)

FENCE_WAIT_S = 120.0
"""Host seconds a start-up waits for the aircraft to leave a zone before the fence goes on."""

MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
MAV_CMD_NAV_RALLY_POINT = 5100
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
FENCE_TYPE_POLYGON = 4
"""FENCE_TYPE bit for polygon fences, which include the exclusion circles."""
FS_GCS_HEARTBEAT = 1
"""FS_GCS_ENABL: failsafe on GCS heartbeat loss."""
GCS_SYSID_NAMES = ("MAV_GCS_SYSID", "SYSID_MYGCS")
"""The primary-GCS id parameter: ArduPilot 4.7+ first, then the older name."""
RADIUS_TOLERANCE_M = 0.5
"""A read-back circle may differ from the sent one by this much (float32, older integer storage)."""
LATLON_TOLERANCE_E7 = 1
"""... and by this many 1e-7 degrees in its centre (about 1 cm)."""
PROBE_RETRIES = 1
"""Resends of a read of a name the autopilot may not know, before trying the next name."""


def fence_items(circles: tuple[FenceCircle, ...]) -> list[MissionItem]:
    """The mission items of `circles`, in order."""
    return [
        MissionItem(
            MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            MAV_FRAME_GLOBAL,
            param1=c.radius_m,
            x=c.lat_e7,
            y=c.lon_e7,
        )
        for c in circles
    ]


def fence_difference(sent: list[MissionItem], got: list[MissionItem]) -> str | None:
    """Why the read-back fence `got` is not the uploaded `sent` (None when it is)."""
    if len(got) != len(sent):
        return f"vehicle holds {len(got)} fence item(s), {len(sent)} were sent"
    for i, (a, b) in enumerate(zip(sent, got, strict=True)):
        if b.command != a.command:
            return f"item {i}: command {b.command}, sent {a.command}"
        if abs(b.x - a.x) > LATLON_TOLERANCE_E7 or abs(b.y - a.y) > LATLON_TOLERANCE_E7:
            return f"item {i}: centre ({b.x}, {b.y}) e-7 deg, sent ({a.x}, {a.y})"
        if not math.isfinite(b.param1) or abs(b.param1 - a.param1) > RADIUS_TOLERANCE_M:
            return f"item {i}: radius {b.param1:g} m, sent {a.param1:g} m"
    return None


class ArduPilotSafety:
    """Applies one vehicle's `SafetyPlan` to ArduPilot, remembering what it changed."""

    def __init__(self, vehicle: Vehicle, plan: SafetyPlan, missions: MissionClient) -> None:
        self.vehicle = vehicle
        self.plan = plan
        self.missions = missions
        self.changes: list[SettingChange] = []
        """Every parameter set, in order, with its previous value."""
        self.fence_uploaded = False
        self.rally_enabled = (
            plan.failsafe.enabled
            and plan.failsafe.long_action is LongAction.RTL
            and bool(plan.zones_xyr)
        )
        """Keep a failsafe rally point (RTL as the long action, and zones to keep clear of)."""
        self.owner_rally: list[MissionItem] | None = None
        """The rally points the autopilot held before us (None: not read)."""
        self.rally_uploads = 0

    async def apply(self) -> None:
        """Fence first (the zones), then the failsafe; `StartupError` naming what failed."""
        if self.plan.fence.enabled:
            await self._fence()
        if self.rally_enabled:
            await self._rally()
        if self.plan.failsafe.enabled:
            await self._failsafe()

    async def _rally(self) -> None:
        sid = self.vehicle.system_id
        if self.owner_rally is None:
            try:
                self.owner_rally = await self.missions.download(MissionType.RALLY)
            except LinkError as exc:
                raise StartupError(sid, "rally", str(exc)) from exc
        try:
            previous = await self.vehicle.commands.param_read("RALLY_INCL_HOME")
        except ParamError:
            log.info("vehicle %d: no RALLY_INCL_HOME; RTL may prefer home", sid)
            return
        await self._set("rally", "RALLY_INCL_HOME", 0, previous)

    async def set_rally(self, lat_e7: int, lon_e7: int, alt_m: float) -> None:
        """Make (lat, lon) at `alt_m` above home the one rally point (where an RTL goes)."""
        item = MissionItem(
            MAV_CMD_NAV_RALLY_POINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, x=lat_e7, y=lon_e7, z=alt_m
        )
        await self.missions.upload(MissionType.RALLY, [item])
        self.rally_uploads += 1

    async def _fence(self) -> None:
        sid = self.vehicle.system_id
        sent = fence_items(self.plan.circles)
        try:
            await self.missions.upload(MissionType.FENCE, sent)
            got = await self.missions.download(MissionType.FENCE)
        except LinkError as exc:
            raise StartupError(sid, "fence", str(exc)) from exc
        diff = fence_difference(sent, got)
        if diff is not None:
            err = MissionMismatch(sid, MissionType.FENCE, f"read-back differs: {diff}")
            raise StartupError(sid, "fence", str(err)) from err
        self.fence_uploaded = True
        if not sent:
            return  # no zones: stale circles are cleared, nothing to enable
        action = FENCE_ACTION_VALUES[self.plan.fence.action]
        await self._set("fence", "FENCE_TYPE", FENCE_TYPE_POLYGON)
        await self._set("fence", "FENCE_ACTION", action)
        await self._outside_the_fence()
        await self._set("fence", "FENCE_ENABLE", 1)

    async def _outside_the_fence(self) -> None:
        """Wait until the aircraft is outside every circle before the fence goes on.

        Enabled with the aircraft inside a circle, ArduPlane breaches at once and flies
        FENCE_ACTION (RTL: straight toward home or the rally point, across the other
        zones). Seen on the mock: a vehicle that had flown into a zone in its own mode
        before the GCS took it. One that is not out within FENCE_WAIT_S fails this
        start-up attempt (which is retried).
        """
        v = self.vehicle
        circles = [(*v.frame.to_local(c.lat_e7 / 1e7, c.lon_e7 / 1e7), c.radius_m)
                   for c in self.plan.circles]  # fmt: skip

        def outside(s: VehicleState) -> bool:
            return s.has_position and all(
                math.hypot(s.x_m - x, s.y_m - y) > r for x, y, r in circles
            )

        if v.state.has_position and not outside(v.state):
            log.warning("vehicle %d: inside a zone: the fence goes on once it is out", v.system_id)
        try:
            await v.wait_until(outside, FENCE_WAIT_S)
        except TimeoutError as exc:
            raise StartupError(
                v.system_id, "fence", f"still inside a zone after {FENCE_WAIT_S:g} s"
            ) from exc

    async def _failsafe(self) -> None:
        fs = self.plan.failsafe
        await self._set_gcs_sysid(self.plan.gcs_system_id)
        await self._set("failsafe", "FS_SHORT_ACTN", SHORT_ACTION_VALUES[fs.short_action])
        await self._set("failsafe", "FS_SHORT_TIMEOUT", fs.short_timeout_s)
        await self._set("failsafe", "FS_LONG_ACTN", LONG_ACTION_VALUES[fs.long_action])
        await self._set("failsafe", "FS_LONG_TIMEOUT", fs.long_timeout_s)
        await self._set("failsafe", "FS_GCS_ENABL", FS_GCS_HEARTBEAT)

    async def _set_gcs_sysid(self, value: int) -> None:
        cmds = self.vehicle.commands
        for name in GCS_SYSID_NAMES:
            try:
                previous = await cmds.param_read(name, retries=PROBE_RETRIES)
            except ParamError:
                log.info("vehicle %d: no parameter %s", self.vehicle.system_id, name)
                continue
            await self._set("failsafe", name, value, previous)
            return
        raise StartupError(
            self.vehicle.system_id,
            "failsafe",
            f"the autopilot answers neither {' nor '.join(GCS_SYSID_NAMES)} "
            "(the primary GCS's system id)",
        )

    async def _set(self, step: str, name: str, value: float, previous: float | None = None) -> None:
        cmds = self.vehicle.commands
        try:
            if previous is None:
                previous = await cmds.param_read(name)
            previous = dict(self.plan.previous).get(name, previous)
            stored = await cmds.param_set(name, float(value))
        except ParamError as exc:
            raise StartupError(self.vehicle.system_id, step, str(exc)) from exc
        # A start-up run again (a retry) must not take our own value for the owner's.
        earlier = next((c for c in self.changes if c.name == name), None)
        if earlier is not None:
            self.changes.remove(earlier)
            previous = earlier.previous
        self.changes.append(SettingChange(name, previous, stored))
        log.info("vehicle %d: %s = %g (was %g)", self.vehicle.system_id, name, stored, previous)

    async def restore(self) -> list[str]:
        """Write every previous value back, newest change first; the names that failed."""
        failed: list[str] = []
        for change in reversed(self.changes):
            if change.previous == change.value:
                continue
            try:
                await self.vehicle.commands.param_set(change.name, change.previous)
            except LinkError as exc:
                log.warning("vehicle %d: not restored: %s", self.vehicle.system_id, exc)
                failed.append(change.name)
        if self.owner_rally is not None:
            try:
                await self.missions.upload(MissionType.RALLY, self.owner_rally)
                self.owner_rally = None
            except LinkError as exc:
                log.warning(
                    "vehicle %d: rally points not restored: %s", self.vehicle.system_id, exc
                )
                failed.append("rally points")
        self.changes = [c for c in self.changes if c.name in failed]
        return failed
