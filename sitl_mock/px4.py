"""The PX4 personality of a mock fixed-wing vehicle (`uavplan-mock --autopilot px4`).

`Px4Link` speaks to a GCS the way PX4's fixed-wing SITL does, over the same
`MockVehicle` state machine and kinematics as the ArduPlane personality: a PX4
flight mode is mapped onto the mock's internal ArduPlane-like mode (`_enter`),
and PX4's parameters are mirrored onto the ArduPlane-named table the vehicle
reads (`_MIRROR`). Nothing here touches the flight dynamics.

Semantics, from PX4's source (Commander, navigator, mavlink receiver, the
failsafe framework) and what real PX4 SITL answered here:

- HEARTBEAT: autopilot 12 (MAV_AUTOPILOT_PX4), type FIXED_WING; custom_mode
  holds the main mode in bits 16-23 and the sub mode in bits 24-31 (PX4's
  `px4_custom_mode` union); base_mode has CUSTOM_MODE_ENABLED, SAFETY_ARMED
  when armed, MANUAL_INPUT(+STABILIZE) in the manual modes and
  AUTO | GUIDED | STABILIZE in the auto modes and OFFBOARD (the HEARTBEAT
  stream's `get_mavlink_navigation_mode`). system_status CRITICAL while a
  failsafe is active.
- Modes (DO_SET_MODE 176 with p1 CUSTOM_MODE_ENABLED, p2 main, p3 sub; the
  SET_MODE message is turned into that command and ACKed as 176): MANUAL (1),
  ALTCTL (2), POSCTL (3), ACRO (5) and STABILIZED (7) need manual control,
  which the mock never has: accepted only while disarmed or on the ground.
  AUTO_TAKEOFF (4/2), AUTO_LOITER "Hold" (4/3), AUTO_RTL (4/5) and OFFBOARD
  (6) are flown. Anything else (AUTO_MISSION without a mission, AUTO_LAND,
  unknown numbers) is TEMPORARILY_REJECTED (1), as Commander answers a mode
  it cannot enter.
- NAV_TAKEOFF (22): AUTO_TAKEOFF; param7 is the altitude AMSL (NaN:
  MIS_TAKEOFF_ALT above home). Armed on the ground in AUTO_TAKEOFF, the
  vehicle rolls, climbs and, once at the altitude, switches itself to Hold.
  "Ready for takeoff!" is announced (STATUSTEXT) `READY_S` after boot.
- MAV_CMD_GUIDED_CHANGE_SPEED / ALTITUDE / HEADING (43000-43002):
  UNSUPPORTED (3); PX4 has no handler for them.
- DO_REPOSITION (192): Commander answers UNSUPPORTED unless param2 is exactly
  the CHANGE_MODE flag (1), else switches to Hold. As COMMAND_INT only
  MAV_FRAME_GLOBAL_INT (altitude AMSL) is taken; another frame gets
  UNSUPPORTED_MAV_FRAME (9) (measured: frame 0 -> 9). As COMMAND_LONG
  param5/6/7 are lat/lon/AMSL (PX4's receiver passes them through). The
  navigator takes the point only while armed: disarmed, the ACK is still 0
  and the vehicle just enters Hold. Armed, it flies to the point and loiters
  there at param3 if positive, else NAV_LOITER_RAD.
- OFFBOARD: each SET_POSITION_TARGET_GLOBAL_INT with the position bits of
  type_mask clear (frames GLOBAL(_INT) AMSL, RELATIVE_ALT(_INT) and
  TERRAIN_ALT(_INT) above home on the mock's flat ground) is a setpoint and
  refreshes the offboard signal. The switch to OFFBOARD is TEMPORARILY_REJECTED
  unless a setpoint came within COM_OF_LOSS_T. In OFFBOARD the vehicle flies
  straight at the latest setpoint, course toward it at every physics step (a
  setpoint kept a few seconds ahead on a path, inside NAV_LOITER_RAD, is followed:
  measured on SITL, scripts/px4_tracking.py), and loiters there at NAV_LOITER_RAD
  once within NAV_ACC_RAD of it (a setpoint that stopped moving). When no setpoint
  arrives for COM_OF_LOSS_T (vehicle clock) the failsafe takes COM_OBL_RC_ACT:
  0-2 (Position, Altitude, Stabilized) need manual control, so the failsafe
  framework's fallback chain ends in Hold; 3 RTL; 5 Hold; 7 disarm. Land (4)
  and Terminate (6) are not modelled: Hold.
- Data-link loss: a HEARTBEAT of type GCS (6) from anyone stamps "GCS seen";
  armed and flying, once seen and then silent for COM_DL_LOSS_T seconds, the
  action is NAV_DLL_ACT: 0 none, 1 Hold, 2 RTL, 6 disarm (3 Land and 5
  Terminate: Hold). It triggers once per loss; "Data link regained" clears
  it, the mode stays.
- Geofence: the fence list goes through the mission protocol
  (MAV_MISSION_TYPE_FENCE, `FenceStore`); being inside an exclusion circle
  while armed and flying is a breach, acted on once when it starts with
  GF_ACTION: 0 none, 1 warning, 2 Hold, 3 RTL (4 Terminate and 5 Land: Hold).
- Parameters: PX4 names, INT32 or REAL32, sent in index order by name. An
  INT32's PARAM_VALUE.param_value carries the integer's four bytes (PX4's
  bytewise encoding, capability PARAM_ENCODE_BYTEWISE), and PARAM_SET's four
  bytes are taken in the parameter's own type, whatever param_type says.
- The mission list (type 0) is empty and uploads are refused (out of scope).

Not modelled: DO_CHANGE_SPEED, DO_CHANGE_ALTITUDE, missions and landing; they
get UNSUPPORTED (3). COM_DL_LOSS_T and COM_OF_LOSS_T are vehicle seconds;
COM_OF_LOSS_T starts at 1 s x the speed-up, as PX4's SITL start script sets it,
COM_DL_LOSS_T at PX4's 10 s (a GCS's failsafe sets it).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.geometry.geodesy import LocalFrame
from planner.units import G_MPS2
from sitl_mock.enums import (
    REPOSITION_FLAG_CHANGE_MODE,
    Capability,
    MavAutopilot,
    MavCmd,
    MavFrame,
    MavResult,
    MavState,
    MavType,
    MissionResult,
    ModeFlag,
    ParamType,
    PlaneMode,
)
from sitl_mock.faults import FaultPlan
from sitl_mock.params import ParamDef, ParamTable
from sitl_mock.protocol import Channel, VehicleLink
from sitl_mock.telemetry import BUILDERS, CAPABILITIES, GeoState
from sitl_mock.vehicle import MockVehicle

READY_S = 2.0
"""Vehicle seconds after boot at which "Ready for takeoff!" is announced."""
GCS_PORT = 14550
"""Where PX4 SITL's GCS link sends until a peer talks to it."""
BASE_PORT = 18570
"""UDP port of instance 0's GCS link (instance i: BASE_PORT + i)."""
API_LOCAL_OFFSET = 40
"""The onboard/API link of instance i listens on API_PORT + 40 + i and sends to API_PORT + i."""
API_PORT = 14540
FLIGHT_SW_VERSION = (1 << 24) | (17 << 16)
"""A PX4 v1.17 development build (FIRMWARE_VERSION_TYPE_DEV = 0)."""
PX4_CAPABILITIES = (
    (CAPABILITIES & ~Capability.PARAM_FLOAT)
    | Capability.PARAM_ENCODE_BYTEWISE
    | Capability.MISSION_INT
    | Capability.COMMAND_INT
)
_INT32_UNSET = 0x7FFFFFFF
"""INT32_MAX: "not given" for COMMAND_INT x/y (MAVLink convention)."""
_POSITION_IGNORE_BITS = 0b111
"""type_mask bits that mark x/y/z (lat/lon/alt) as ignored."""
_MAV_TYPE_GCS = 6


@dataclass(frozen=True)
class Px4Mode:
    """A PX4 flight mode: main mode and (for AUTO) sub mode."""

    main: int
    sub: int = 0

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode: main mode in bits 16-23, sub mode in bits 24-31."""
        return (self.main << 16) | (self.sub << 24)

    @classmethod
    def from_custom(cls, custom_mode: int) -> Px4Mode:
        return cls((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


MANUAL = Px4Mode(1)
ALTCTL = Px4Mode(2)
POSCTL = Px4Mode(3)
TAKEOFF = Px4Mode(4, 2)
HOLD = Px4Mode(4, 3)
MISSION = Px4Mode(4, 4)
RTL = Px4Mode(4, 5)
LAND = Px4Mode(4, 6)
ACRO = Px4Mode(5)
OFFBOARD = Px4Mode(6)
STABILIZED = Px4Mode(7)
MANUAL_CONTROL_MODES = frozenset({MANUAL, ALTCTL, POSCTL, ACRO, STABILIZED})
"""Modes that need a pilot's sticks (the mock has none)."""
MODE_NAMES = {
    MANUAL: "MANUAL",
    ALTCTL: "ALTCTL",
    POSCTL: "POSCTL",
    TAKEOFF: "AUTO_TAKEOFF",
    HOLD: "AUTO_LOITER",
    MISSION: "AUTO_MISSION",
    RTL: "AUTO_RTL",
    LAND: "AUTO_LAND",
    ACRO: "ACRO",
    OFFBOARD: "OFFBOARD",
    STABILIZED: "STABILIZED",
}

_I, _F = ParamType.INT32, ParamType.REAL32
PX4_PARAMS: tuple[ParamDef, ...] = tuple(
    sorted(
        (
            ParamDef("COM_DL_LOSS_T", _I, 10),
            ParamDef("COM_OBL_RC_ACT", _I, 0),
            ParamDef("COM_OF_LOSS_T", _F, 1.0),
            ParamDef("FW_AIRSPD_MAX", _F, 20.0),
            ParamDef("FW_AIRSPD_MIN", _F, 10.0),
            ParamDef("FW_AIRSPD_TRIM", _F, 15.0),
            ParamDef("FW_R_LIM", _F, 50.0),
            ParamDef("FW_THR_TRIM", _F, 0.6),
            ParamDef("FW_T_CLMB_MAX", _F, 5.0),
            ParamDef("FW_T_SINK_MAX", _F, 5.0),
            ParamDef("GF_ACTION", _I, 2),
            ParamDef("MAV_SYS_ID", _I, 1),
            ParamDef("MIS_TAKEOFF_ALT", _F, 25.0),
            ParamDef("NAV_ACC_RAD", _F, 10.0),
            ParamDef("NAV_DLL_ACT", _I, 0),
            ParamDef("NAV_LOITER_RAD", _F, 80.0),
            ParamDef("RTL_LOITER_RAD", _F, 80.0),
            ParamDef("RTL_RETURN_ALT", _F, 60.0),
            ParamDef("SIH_T_MAX", _F, 6.0),
            ParamDef("SYS_AUTOSTART", _I, 10041),
        ),
        key=lambda d: d.name,
    )
)
"""PX4's names, types and defaults (airframe 10041, SIH plane) for the parameters the mock knows."""

_MIRROR: dict[str, str] = {
    "FW_AIRSPD_MIN": "AIRSPEED_MIN",
    "FW_AIRSPD_TRIM": "AIRSPEED_CRUISE",
    "FW_AIRSPD_MAX": "AIRSPEED_MAX",
    "FW_R_LIM": "ROLL_LIMIT_DEG",
    "FW_T_CLMB_MAX": "TECS_CLMB_MAX",
    "FW_T_SINK_MAX": "TECS_SINK_MAX",
    "MIS_TAKEOFF_ALT": "TKOFF_ALT",
    "NAV_LOITER_RAD": "WP_LOITER_RAD",
    "RTL_RETURN_ALT": "RTL_ALTITUDE",
    "RTL_LOITER_RAD": "RTL_RADIUS",
    "MAV_SYS_ID": "MAV_SYSID",
}
"""PX4 parameter -> the mock vehicle's parameter with the same meaning."""


def px4_params(
    sysid: int, speed_mps: float, max_bank_deg: float | None, speedup: float = 1.0
) -> ParamTable:
    """A PX4 parameter table for one vehicle: system id, trim airspeed and roll limit set.

    As PX4's SITL start script (rcS) does, COM_OF_LOSS_T is 1 s x the speed-up: one host
    second of setpoint silence, whatever the speed.
    """
    table = ParamTable(defs=PX4_PARAMS)
    table.set("MAV_SYS_ID", sysid)
    table.set("COM_OF_LOSS_T", 1.0 * max(speedup, 1.0))
    table.set("FW_AIRSPD_TRIM", speed_mps)
    if speed_mps > table["FW_AIRSPD_MAX"]:
        table.set("FW_AIRSPD_MAX", speed_mps + 5.0)
    if speed_mps < table["FW_AIRSPD_MIN"]:
        table.set("FW_AIRSPD_MIN", max(speed_mps - 2.0, 1.0))
    if max_bank_deg is not None:
        table.set("FW_R_LIM", max_bank_deg)
    return table


def _float_bits_of_int(value: int) -> float:
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


class Px4Link(VehicleLink):
    """The MAVLink face of one `MockVehicle` as PX4 fixed-wing (see the module docstring)."""

    def __init__(
        self,
        vehicle: MockVehicle,
        frame: LocalFrame,
        geo: GeoState,
        faults: FaultPlan,
        clock: Any,
        params: ParamTable,
    ) -> None:
        super().__init__(vehicle, frame, geo, faults, clock)
        self.px4_params = params
        for name in _MIRROR:
            self._mirror(name)
        self.vehicle.params.set("TKOFF_DIST", 0.0)  # PX4 loiters over the take-off point
        self.builders = {
            **BUILDERS,
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
        }
        self._handlers["SET_POSITION_TARGET_GLOBAL_INT"] = self._on_position_target
        self.mode = MANUAL if vehicle.on_ground else HOLD
        if not vehicle.on_ground:
            vehicle.set_mode(PlaneMode.LOITER)
        self.setpoint: tuple[float, float, float] | None = None
        """The latest offboard position setpoint (x_m, y_m, alt above home m)."""
        self.setpoint_s: float | None = None
        """Vehicle time of the latest setpoint."""
        self._at_setpoint = False
        """OFFBOARD: came within NAV_ACC_RAD of the setpoint and loiters round it."""
        self.gcs_last_seen_s: float | None = None
        self.link_lost = False
        self.breached = False
        self.failsafe = False
        """A failsafe acted and no mode was chosen since (system_status CRITICAL)."""
        self._ready_sent = False
        self._circles_key: tuple[int, int] = (-1, -1)
        self._circles_m: list[tuple[float, float, float]] = []
        self._takeoff_alt_m: float | None = None
        """NAV_TAKEOFF's altitude above home for the next AUTO_TAKEOFF (None: MIS_TAKEOFF_ALT)."""
        self.events: list[tuple[float, str]] = []
        """(time, text) of every announcement and failsafe."""

    @property
    def params(self) -> ParamTable:
        return self.px4_params

    def _mirror(self, name: str) -> None:
        target = _MIRROR.get(name)
        if target is not None:
            self.vehicle.params.set(target, self.px4_params[name])

    # -- telemetry --------------------------------------------------------------------
    def _heartbeat(self, v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
        flags = ModeFlag.CUSTOM_MODE_ENABLED
        if self.mode in (MANUAL, ACRO):
            flags |= ModeFlag.MANUAL_INPUT_ENABLED
        elif self.mode in (STABILIZED, ALTCTL):
            flags |= ModeFlag.MANUAL_INPUT_ENABLED | ModeFlag.STABILIZE_ENABLED
        elif self.mode == POSCTL:
            flags |= (
                ModeFlag.MANUAL_INPUT_ENABLED | ModeFlag.STABILIZE_ENABLED | ModeFlag.GUIDED_ENABLED
            )
        else:
            flags |= ModeFlag.AUTO_ENABLED | ModeFlag.STABILIZE_ENABLED | ModeFlag.GUIDED_ENABLED
        if v.armed:
            flags |= ModeFlag.SAFETY_ARMED
        if self.failsafe:
            status = MavState.CRITICAL
        elif v.armed:
            status = MavState.ACTIVE
        else:
            status = MavState.STANDBY if t_s >= READY_S else MavState.BOOT
        return mav.MAVLink_heartbeat_message(
            MavType.FIXED_WING, MavAutopilot.PX4, int(flags), self.mode.custom_mode, status, 3
        )

    def _autopilot_version(self, v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
        return mav.MAVLink_autopilot_version_message(
            int(PX4_CAPABILITIES),
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            v.sysid,
            [0] * 18,
        )

    def _say(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        self.events.append((self._now_s(), text))
        self.broadcast(mav.MAVLink_statustext_message(severity, text.encode()[:50]))

    # -- modes ------------------------------------------------------------------------
    def request_mode(self, mode: Px4Mode) -> MavResult:
        """A mode change asked for by a GCS: Commander's answer, and the switch if accepted."""
        v = self.vehicle
        if mode in MANUAL_CONTROL_MODES:
            if v.armed and not v.on_ground:
                return MavResult.TEMPORARILY_REJECTED
        elif mode == OFFBOARD:
            if not self.offboard_signal():
                return MavResult.TEMPORARILY_REJECTED
        elif mode not in (TAKEOFF, HOLD, RTL):
            return MavResult.TEMPORARILY_REJECTED
        self.failsafe = False
        self._enter(mode)
        return MavResult.ACCEPTED

    def _enter(self, mode: Px4Mode) -> None:
        """Switch the PX4 mode and the vehicle's internal mode that flies it."""
        v = self.vehicle
        self.mode = mode
        if mode in MANUAL_CONTROL_MODES:
            v.set_mode(PlaneMode.MANUAL)  # no sticks: wings level, altitude held
        elif mode == TAKEOFF:
            alt = self._takeoff_alt_m
            self._takeoff_alt_m = None
            v.params.set("TKOFF_ALT", self.px4_params["MIS_TAKEOFF_ALT"] if alt is None else alt)
            v.set_mode(PlaneMode.TAKEOFF)
        elif mode == HOLD:
            v.set_mode(PlaneMode.LOITER)
        elif mode == RTL:
            v.set_mode(PlaneMode.RTL)
        elif mode == OFFBOARD:
            v.set_mode(PlaneMode.GUIDED)
            self._at_setpoint = False
            if self.setpoint is not None:
                v.alt_target_rel_m = self.setpoint[2]
            self._pursue()

    def offboard_signal(self) -> bool:
        """True while position setpoints arrive within COM_OF_LOSS_T (vehicle seconds)."""
        if self.setpoint is None or self.setpoint_s is None:
            return False
        return self._now_s() - self.setpoint_s <= float(self.px4_params["COM_OF_LOSS_T"])

    def _pursue(self) -> None:
        """OFFBOARD: course straight at the setpoint; within NAV_ACC_RAD, loiter round it."""
        v = self.vehicle
        if self.setpoint is None or self._at_setpoint or not v.armed:
            return
        x, y, _ = self.setpoint
        if math.hypot(x - v.x_m, y - v.y_m) <= float(self.px4_params["NAV_ACC_RAD"]):
            self._fly_setpoint()
            self._at_setpoint = True
            return
        bank = math.radians(float(self.px4_params["FW_R_LIM"]))
        v.change_heading(
            90.0 - math.degrees(math.atan2(y - v.y_m, x - v.x_m)), G_MPS2 * math.tan(bank)
        )

    def _fly_setpoint(self) -> None:
        if self.setpoint is not None and self.vehicle.armed:
            x, y, alt = self.setpoint
            self.vehicle.guided_point(x, y, alt, None, None)

    # -- per physics step -------------------------------------------------------------
    def check_safety(self) -> None:
        """Fence transfers, the ready message, take-off completion and the failsafes."""
        self.fence.update()
        self.rally.update()
        now = self._now_s()
        if not self._ready_sent and now >= READY_S:
            self._ready_sent = True
            self._say("Ready for takeoff!")
        v = self.vehicle
        if not v.alive:
            return
        if (
            self.mode == TAKEOFF
            and not v.on_ground
            and v.takeoff_start is None
            and v.alt_rel_m >= v.alt_target_rel_m - 2.0
        ):
            self._enter(HOLD)
            v.change_altitude(float(v.params["TKOFF_ALT"]), None)  # Hold at the take-off altitude
            self._say("Takeoff finished, holding")
        flying = v.armed and not v.on_ground
        if self.mode == OFFBOARD and flying:
            self._pursue()
        if self.mode == OFFBOARD and not self.offboard_signal():
            self._failsafe_action(
                _offboard_loss_action(int(self.px4_params["COM_OBL_RC_ACT"])),
                "offboard control lost",
            )
        self._check_link(now, flying)
        self._check_fence(flying)

    def _check_link(self, now: float, flying: bool) -> None:
        if self.gcs_last_seen_s is None:
            return
        silent_s = now - self.gcs_last_seen_s
        timeout_s = float(self.px4_params["COM_DL_LOSS_T"])
        if self.link_lost:
            if silent_s < timeout_s:
                self.link_lost = False
                self._say("Data link regained")
            return
        if silent_s <= timeout_s:
            return
        self.link_lost = True
        self._say("Connection to ground station lost", mav.MAV_SEVERITY_CRITICAL)
        enabled, action = _dll_action(int(self.px4_params["NAV_DLL_ACT"]))
        if flying and enabled:
            self._failsafe_action(action, "no ground station")

    def _check_fence(self, flying: bool) -> None:
        v = self.vehicle
        inside = flying and any(math.hypot(v.x_m - x, v.y_m - y) < r for x, y, r in self._circles())
        if not inside:
            self.breached = False
            return
        if self.breached:
            return
        self.breached = True
        action = int(self.px4_params["GF_ACTION"])
        if action == 0:
            return
        self._say("Geofence violation", mav.MAV_SEVERITY_CRITICAL)
        if action >= 2:
            self._failsafe_action(RTL if action == 3 else HOLD, "geofence")

    def _circles(self) -> list[tuple[float, float, float]]:
        """The fence's exclusion circles in local metres, projected once per upload."""
        key = (self.fence.uploads, len(self.fence.items))
        if key != self._circles_key:
            self._circles_key = key
            self._circles_m = self.fence.exclusion_circles(self._to_local)
        return self._circles_m

    def _failsafe_action(self, action: Px4Mode | None, cause: str) -> None:
        """Act on a failsafe: a mode, or None to disarm."""
        self.failsafe = True
        if action is None:
            self.vehicle.armed = False
            self._say(f"Failsafe: {cause}, disarming", mav.MAV_SEVERITY_CRITICAL)
            return
        self._enter(action)
        self._say(f"Failsafe: {cause}, {MODE_NAMES[action]}", mav.MAV_SEVERITY_CRITICAL)

    # -- commands ---------------------------------------------------------------------
    def _on_command_long(self, msg: Any, channel: Channel) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        cmd = int(msg.command)
        after: list[mav.MAVLink_message] = []
        try:
            if cmd == MavCmd.DO_REPOSITION:
                x = round(p[4] * 1e7) if math.isfinite(p[4]) else _INT32_UNSET
                y = round(p[5] * 1e7) if math.isfinite(p[5]) else _INT32_UNSET
                result = self._reposition_px4(p, MavFrame.GLOBAL_INT, x, y, p[6])
            else:
                result = self._command(cmd, p, MavFrame.GLOBAL, 0, 0, p[6], after)
        except (ValueError, OverflowError):
            result, after = MavResult.DENIED, []
        self._ack(channel, msg, cmd, result)
        for m in after:
            self._reply(channel, m)

    def _on_command_int(self, msg: Any, channel: Channel) -> None:
        cmd = int(msg.command)
        if cmd != MavCmd.DO_REPOSITION:
            super()._on_command_int(msg, channel)
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, 0.0, 0.0, msg.z)
        if int(msg.frame) != MavFrame.GLOBAL_INT:
            result = MavResult.UNSUPPORTED_MAV_FRAME
        else:
            result = self._reposition_px4(p, int(msg.frame), int(msg.x), int(msg.y), msg.z)
        self._ack(channel, msg, cmd, result)

    def _command(
        self,
        cmd: int,
        p: tuple[float, ...],
        frame: int,
        x: int,
        y: int,
        z: float,
        after: list[mav.MAVLink_message],
    ) -> MavResult:
        v = self.vehicle
        if cmd == MavCmd.COMPONENT_ARM_DISARM:
            result = v.arm(p[0] >= 0.5, p[1])
            # Commander answers a refused (dis)arm with TEMPORARILY_REJECTED.
            return MavResult.TEMPORARILY_REJECTED if result != MavResult.ACCEPTED else result
        if cmd == MavCmd.DO_SET_MODE:
            if not int(p[0]) & ModeFlag.CUSTOM_MODE_ENABLED:
                return MavResult.TEMPORARILY_REJECTED
            return self.request_mode(Px4Mode(int(p[1]), int(p[2])))
        if cmd == MavCmd.NAV_TAKEOFF:
            self._takeoff_alt_m = p[6] - self.geo.home_alt_amsl_m if math.isfinite(p[6]) else None
            return self.request_mode(TAKEOFF)
        if cmd == MavCmd.NAV_RETURN_TO_LAUNCH:
            return self.request_mode(RTL)
        if cmd in (
            MavCmd.SET_MESSAGE_INTERVAL,
            MavCmd.GET_MESSAGE_INTERVAL,
            MavCmd.REQUEST_MESSAGE,
            MavCmd.REQUEST_AUTOPILOT_CAPABILITIES,
            MavCmd.GET_HOME_POSITION,
        ):
            return super()._command(cmd, p, frame, x, y, z, after)
        return MavResult.UNSUPPORTED

    def _reposition_px4(
        self, p: tuple[float, ...], frame: int, x: int, y: int, alt_amsl_m: float
    ) -> MavResult:
        """DO_REPOSITION: Commander's flag check and switch to Hold, then the navigator's point."""
        flags = int(p[1]) if math.isfinite(p[1]) else 0
        if flags != REPOSITION_FLAG_CHANGE_MODE:
            return MavResult.UNSUPPORTED
        v = self.vehicle
        result = self.request_mode(HOLD)
        if result != MavResult.ACCEPTED or not v.armed:
            return result
        if x == _INT32_UNSET or y == _INT32_UNSET:
            px, py = v.x_m, v.y_m
        else:
            if not (-900_000_000 <= x <= 900_000_000 and -1_800_000_000 <= y <= 1_800_000_000):
                return MavResult.DENIED
            lx, ly = self.frame.to_local(x / 1e7, y / 1e7)
            px, py = float(lx), float(ly)
        alt = alt_amsl_m - self.geo.home_alt_amsl_m if math.isfinite(alt_amsl_m) else v.alt_rel_m
        radius = float(p[2]) if math.isfinite(p[2]) and p[2] > 0 else None
        v.set_mode(PlaneMode.GUIDED)
        v.guided_point(px, py, alt, radius, None)
        return MavResult.ACCEPTED

    # -- messages ---------------------------------------------------------------------
    def _on_set_mode(self, msg: Any, channel: Channel) -> None:
        if msg.target_system != self.sysid:
            self.counters["other_system"] += 1
            return
        if not int(msg.base_mode) & ModeFlag.CUSTOM_MODE_ENABLED:
            result = MavResult.TEMPORARILY_REJECTED
        else:
            result = self.request_mode(Px4Mode.from_custom(int(msg.custom_mode)))
        # PX4 turns SET_MODE into VEHICLE_CMD_DO_SET_MODE and acknowledges that command.
        self._ack(channel, msg, MavCmd.DO_SET_MODE, result)

    def _on_heartbeat(self, msg: Any, channel: Channel) -> None:
        if int(msg.type) == _MAV_TYPE_GCS:
            self.gcs_last_seen_s = self._now_s()

    def _on_position_target(self, msg: Any, channel: Channel) -> None:
        if int(msg.type_mask) & _POSITION_IGNORE_BITS:
            self.counters["setpoint_not_position"] += 1
            return
        frame = int(msg.coordinate_frame)
        if frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
            alt = float(msg.alt) - self.geo.home_alt_amsl_m
        elif frame in (
            MavFrame.GLOBAL_RELATIVE_ALT,
            MavFrame.GLOBAL_RELATIVE_ALT_INT,
            MavFrame.GLOBAL_TERRAIN_ALT,
            MavFrame.GLOBAL_TERRAIN_ALT_INT,
        ):
            alt = float(msg.alt)
        else:
            self.counters["setpoint_bad_frame"] += 1
            return
        lat, lon = int(msg.lat_int) / 1e7, int(msg.lon_int) / 1e7
        if not (math.isfinite(alt) and -90 <= lat <= 90 and -180 <= lon <= 180):
            self.counters["setpoint_bad_value"] += 1
            return
        lx, ly = self.frame.to_local(lat, lon)
        old = self.setpoint
        if old is None or math.hypot(lx - old[0], ly - old[1]) > 1.0:
            self._at_setpoint = False  # a new point: fly to it
        self.setpoint = (float(lx), float(ly), alt)
        self.setpoint_s = self._now_s()
        if self.mode == OFFBOARD:
            self.vehicle.alt_target_rel_m = alt
            self._pursue()

    # -- parameters -------------------------------------------------------------------
    def _param_value(self, index: int) -> mav.MAVLink_message:
        name, value, ptype = self.px4_params.entry(index)
        wire = _float_bits_of_int(int(value)) if ptype == ParamType.INT32 else value
        return mav.MAVLink_param_value_message(
            name.encode("ascii"), wire, int(ptype), len(self.px4_params), index
        )

    def _on_param_set(self, msg: Any, channel: Channel) -> None:
        params = self.px4_params
        raw = msg.param_id
        name = (raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)).split(
            "\x00", 1
        )[0]
        if name not in params:
            return
        _, _, ptype = params.entry(params.index_of(name))
        bits = struct.pack("<f", float(msg.param_value))
        if ptype == ParamType.INT32:
            value = float(struct.unpack("<i", bits)[0])
        else:
            value = float(struct.unpack("<f", bits)[0])
            if not math.isfinite(value):
                return
        params.set(name, value)
        self._mirror(name)
        self.broadcast(self._param_value(params.index_of(name)))

    # -- mission protocol ---------------------------------------------------------------
    def _on_mission_request_list(self, msg: Any, channel: Channel) -> None:
        if self._store(msg) is not None:
            super()._on_mission_request_list(msg, channel)
            return
        # PX4's mission list holds no home item: it is empty here.
        self._reply(
            channel,
            mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0, 0),
        )

    def _on_mission_item(self, msg: Any, channel: Channel) -> None:
        store = self._store(msg)
        if store is not None:
            store.on_item(msg, self._replier(channel))
            return
        # No guided "current = 2" items on PX4, and mission upload is out of scope.
        self._reply(
            channel,
            mav.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), int(MissionResult.UNSUPPORTED), 0
            ),
        )


def _offboard_loss_action(value: int) -> Px4Mode | None:
    """COM_OBL_RC_ACT -> the mode the failsafe ends in (None: disarm), without manual control."""
    if value == 3:
        return RTL
    if value == 7:
        return None
    return HOLD


def _dll_action(value: int) -> tuple[bool, Px4Mode | None]:
    """NAV_DLL_ACT -> (enabled, the mode to enter or None to disarm)."""
    if value == 0:
        return False, None
    if value == 2:
        return True, RTL
    if value == 6:
        return True, None
    return True, HOLD
