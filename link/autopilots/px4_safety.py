"""PX4's side of a `SafetyPlan`: the geofence upload and the data-link-loss failsafe.

Facts from PX4's source (src/modules/navigator/geofence.cpp and
geofence_params.c, src/modules/commander/commander_params.c and failsafe/,
src/modules/mavlink/mavlink_parameters.cpp, mavlink_mission.cpp) and the
ROMFS of the PX4 SITL binary:

- The geofence travels by the mission protocol with MAV_MISSION_TYPE_FENCE; an
  exclusion circle is MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION (5004), param1 = radius,
  as for ArduPilot (the items are `link.autopilots.ardupilot_safety.fence_items`).
- GF_ACTION is what a breach does: 0 none, 1 warning, 2 Hold, 3 Return,
  4 Terminate, 5 Land. A DO_REPOSITION whose point lies inside a fence is
  refused by the navigator ("Reposition is outside geofence", no NACK).
- NAV_DLL_ACT is the data-link-loss action: 0 disabled, 1 Hold, 2 Return,
  3 Land, 5 Terminate, 6 Disarm; COM_DL_LOSS_T (integer seconds of the vehicle's
  clock) of silence from every GCS starts it, once a GCS has been heard. The
  SITL start-up script (rcS) sets COM_DL_LOSS_T to 10 x PX4_SIM_SPEED_FACTOR.
- COM_OBL_RC_ACT is the offboard-loss action (COM_OBL_HOLD), taken COM_OF_LOSS_T after
  the last setpoint; rcS sets COM_OF_LOSS_T to 1 x PX4_SIM_SPEED_FACTOR.
- PX4 sends and takes INT32 parameters "bytewise": PARAM_VALUE.param_value
  carries the integer's four bytes, not its value as a float. `Px4Params` reads
  the type from PARAM_VALUE and converts both ways.

`Px4Safety.apply()` reads every parameter before it sets it, keeping the
previous values as `changes`; `restore()` writes them back in reverse order.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable
from typing import Any

from link.autopilots.ardupilot_safety import fence_difference, fence_items
from link.codec import dialect
from link.config import FenceAction, LongAction
from link.errors import LinkError, MissionMismatch, ParamError, StartupError
from link.mission_protocol import MissionClient, MissionType
from link.safety import SafetyPlan, SettingChange
from link.vehicle import Vehicle

log = logging.getLogger(__name__)

GF_ACTION_VALUES: dict[FenceAction, int] = {
    FenceAction.REPORT: 1,  # warning
    FenceAction.RTL: 3,  # Return mode
    FenceAction.GUIDED: 2,  # Hold mode (PX4 has no guided return point)
}
"""`fence.action` -> GF_ACTION."""
NAV_DLL_ACT_VALUES: dict[LongAction, int] = {
    LongAction.RTL: 2,  # Return
    LongAction.GLIDE: 3,  # Land (PX4 has no glide)
    LongAction.AUTOLAND: 3,  # Land
    LongAction.AUTO: 1,  # no uploaded mission: Hold
    LongAction.PARACHUTE: 5,  # Terminate (the parachute, where one is configured)
}
"""`failsafe.long_action` -> NAV_DLL_ACT (see `link.config.FailsafeConfig.px4_hold`)."""
NAV_DLL_HOLD = 1
COM_OBL_HOLD = 5
"""COM_OBL_RC_ACT (offboard-loss action): 0 Position, 1 Altitude, 2 Manual, 3 Return,
4 Land, 5 Hold, 6 Terminate, 7 Disarm; the first three need a pilot's sticks."""


def _int_to_raw(value: int) -> float:
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def _raw_to_int(raw: float) -> int:
    return int(struct.unpack("<i", struct.pack("<f", raw))[0])


class Px4Params:
    """Parameter read and write with PX4's bytewise INT32 encoding (listener-fed types)."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.types: dict[str, int] = {}
        """Parameter name -> MAV_PARAM_TYPE, as PARAM_VALUE last said."""
        self._remove: Callable[[], None] = vehicle.add_listener("PARAM_VALUE", self._on_value)

    def _on_value(self, msg: Any) -> None:
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        self.types[pid.rstrip("\x00")] = int(msg.param_type)

    def is_int(self, name: str) -> bool:
        return self.types.get(name, dialect.MAV_PARAM_TYPE_REAL32) != dialect.MAV_PARAM_TYPE_REAL32

    async def read(self, name: str, *, retries: int | None = None) -> float:
        raw = await self.vehicle.commands.param_read(name, retries=retries)
        return float(_raw_to_int(raw)) if self.is_int(name) else raw

    async def write(self, name: str, value: float) -> float:
        """Set `name` (its type read first if unknown) and read it back; the stored value."""
        if name not in self.types:
            await self.read(name)
        cmds = self.vehicle.commands
        if self.is_int(name):
            await cmds.param_set(
                name, _int_to_raw(round(value)), param_type=dialect.MAV_PARAM_TYPE_INT32
            )
        else:
            await cmds.param_set(name, float(value))
        # The echo of an INT32 compares as a denormal float: read it back to be sure.
        stored = await self.read(name)
        if abs(stored - value) > (0.5 if self.is_int(name) else 1e-4 * max(1.0, abs(value))):
            raise ParamError(self.vehicle.system_id, name, f"kept {stored:g} instead of {value:g}")
        return stored


class Px4Safety:
    """Applies one vehicle's `SafetyPlan` to PX4, remembering what it changed."""

    def __init__(
        self,
        vehicle: Vehicle,
        plan: SafetyPlan,
        missions: MissionClient,
        params: Px4Params,
        hold_radius_m: float | None = None,
        offboard: bool = False,
    ) -> None:
        """`hold_radius_m`: NAV_LOITER_RAD to set with a Hold failsafe and zones to keep
        (None: left as it is). `offboard`: the vehicle is flown in OFFBOARD, so the
        failsafe also sets what a stopped setpoint stream does (COM_OBL_RC_ACT)."""
        self.vehicle = vehicle
        self.plan = plan
        self.missions = missions
        self.params = params
        self.hold_radius_m = hold_radius_m
        self.offboard = offboard
        self.changes: list[SettingChange] = []
        self.fence_uploaded = False

    async def apply(self) -> None:
        if self.plan.fence.enabled:
            await self._fence()
        if self.plan.failsafe.enabled:
            fs = self.plan.failsafe
            action = NAV_DLL_HOLD if fs.px4_hold else NAV_DLL_ACT_VALUES[fs.long_action]
            await self._set("failsafe", "COM_DL_LOSS_T", max(1, round(fs.long_timeout_s)))
            await self._set("failsafe", "NAV_DLL_ACT", action)
            if action == NAV_DLL_HOLD and self.plan.zones_xyr and self.hold_radius_m:
                # Hold circles the last reposition point at NAV_LOITER_RAD: the strategy
                # sends only points that circle, at this radius, clear of every zone.
                await self._set("failsafe", "NAV_LOITER_RAD", self.hold_radius_m)
            if self.offboard:
                # A GCS that stops streaming is the first thing PX4 sees of a dead GCS,
                # COM_OF_LOSS_T before the data link is declared lost: Hold there too.
                await self._set("failsafe", "COM_OBL_RC_ACT", COM_OBL_HOLD)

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
        if sent:
            await self._set("fence", "GF_ACTION", GF_ACTION_VALUES[self.plan.fence.action])

    async def _set(self, step: str, name: str, value: float) -> None:
        try:
            previous = await self.params.read(name)
            previous = dict(self.plan.previous).get(name, previous)
            stored = await self.params.write(name, value)
        except ParamError as exc:
            raise StartupError(self.vehicle.system_id, step, str(exc)) from exc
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
                await self.params.write(change.name, change.previous)
            except LinkError as exc:
                log.warning("vehicle %d: not restored: %s", self.vehicle.system_id, exc)
                failed.append(change.name)
        self.changes = [c for c in self.changes if c.name in failed]
        return failed
