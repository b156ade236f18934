"""PX4 fixed-wing in OFFBOARD or Hold: start-up from the ground, look-ahead steering, exit.

Facts measured on the PX4 SITL binary (PX4_SITL, SIH fixed-wing, see docs/px4.md)
and read in PX4's source (src/modules/navigator/navigator_main.cpp,
src/modules/commander, src/modules/mavlink):

- HEARTBEAT.autopilot is 12 (MAV_AUTOPILOT_PX4); custom_mode packs the main mode
  in bits 16-23 and the sub mode in bits 24-31 (`px4_mode`). DO_SET_MODE (176)
  takes param1 = 1 (custom), param2 = main, param3 = sub.
- PX4 has no handler for MAV_CMD_GUIDED_CHANGE_HEADING (43002 answers UNSUPPORTED):
  courses are flown as MAV_CMD_DO_REPOSITION points. DO_REPOSITION must be
  COMMAND_INT in MAV_FRAME_GLOBAL_INT with the altitude AMSL; the navigator takes
  it only while armed and either in Hold or with param2 bit 0 (switch to Hold).
  The aircraft flies straight to the point and circles it at NAV_LOITER_RAD; a
  point inside the geofence is dropped. So a course becomes a point
  `course_point_m` ahead (well beyond the loiter radius, re-sent as the planner
  steers), moved nearer if it would fall inside a zone.
- OFFBOARD (main mode 6, `guidance: offboard`, the default): SET_POSITION_TARGET_GLOBAL_INT
  with only the position bits used (type_mask 0b110111111000), MAV_FRAME_GLOBAL_INT, the
  altitude AMSL, streamed at OFFBOARD_HZ of the vehicle's clock (PX4 wants more than 2 Hz
  and refuses the mode switch without a recent setpoint). The aircraft flies toward the
  latest setpoint; the strategy keeps it `lookahead_s` ahead on the planned path, which
  on SITL tracks the path to 3 m (p95; DO_REPOSITION points: 59 m, docs/px4.md). With no
  setpoint for COM_OF_LOSS_T (1 host second in SITL, rcS scales it by the speed factor)
  PX4 takes COM_OBL_RC_ACT, which the failsafe sets to Hold: it circles where it is.
- MAV_CMD_DO_ORBIT (34) in fixed-wing: param1 = radius (negative counter-clockwise),
  x, y, z = centre and altitude AMSL: the zone-clear exit circle.
- Right after boot TECS starts its altitude reference at 0 m AMSL and Hold sinks
  to the ground; the work-around tested on the binary is MANUAL for about 2 s of
  the vehicle's clock after "Ready for takeoff", then MAV_CMD_NAV_TAKEOFF (all NaN)
  and arm. Take-off climbs to MIS_TAKEOFF_ALT and ends in Hold.
- INT32 parameters travel bytewise (`link.autopilots.px4_safety.Px4Params`).

Start-up (`start()`), each step in the `StartupReport` transcript: heartbeat (its
autopilot must be PX4, else `AutopilotMismatch`) -> message intervals -> the fleet
file's `parameters` -> fence and data-link-loss failsafe (`px4_safety`) -> position
-> on the ground: ready, MANUAL 2 s, NAV_TAKEOFF, arm, climb to Hold -> Hold at
`altitude_m` and `speed_mps` (DO_CHANGE_SPEED, DO_REPOSITION) -> the calibration
turn that measures the effective radius (`link.turning`) -> with `guidance: offboard`,
setpoints streamed for OFFBOARD_LEAD_S, then OFFBOARD.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from functools import partial
from typing import Any

from link.autopilots.base import AutopilotStrategy, StartupReport
from link.autopilots.px4_safety import Px4Params, Px4Safety
from link.codec import dialect
from link.commands import MavCmd
from link.config import GuidanceMode, OnExit
from link.errors import AutopilotMismatch, LinkError, ParamError, StartupError
from link.mission_protocol import MissionClient
from link.safety import SettingChange
from link.turning import TrackPoint, turn_radius_from_track
from link.vehicle import VehicleState
from planner.geometry.loiter import LoiterCircle

log = logging.getLogger(__name__)


def px4_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of PX4 main mode `main`, sub mode `sub`."""
    return (main << 16) | (sub << 24)


MANUAL = px4_mode(1)
HOLD = px4_mode(4, 3)
"""AUTO_LOITER: the mode uavplan steers in."""
TAKEOFF = px4_mode(4, 2)
RTL = px4_mode(4, 5)
OFFBOARD = px4_mode(6)
MODE_NAMES = {
    MANUAL: "MANUAL",
    px4_mode(2): "ALTCTL",
    px4_mode(3): "POSCTL",
    px4_mode(4, 1): "READY",
    TAKEOFF: "TAKEOFF",
    HOLD: "HOLD",
    px4_mode(4, 4): "MISSION",
    RTL: "RTL",
    px4_mode(4, 6): "LAND",
    px4_mode(5): "ACRO",
    OFFBOARD: "OFFBOARD",
    px4_mode(7): "STAB",
}


def _in_mode(mode: int, s: VehicleState) -> bool:
    return s.mode == mode


def mode_name(mode: int | None) -> str:
    if mode is None:
        return "?"
    return MODE_NAMES.get(mode, f"PX4:{(mode >> 16) & 0xFF}/{(mode >> 24) & 0xFF}")


MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_ORBIT = 34
_FRAME_GLOBAL_INT = 5
_POSITION_ONLY = 0b110111111000
"""SET_POSITION_TARGET type_mask: the position is used; velocity, acceleration, yaw are not."""
_LANDED_ON_GROUND = 1
TELEMETRY_RATES_HZ: dict[int, float] = {
    dialect.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    dialect.MAVLINK_MSG_ID_ATTITUDE: 4.0,
    dialect.MAVLINK_MSG_ID_VFR_HUD: 2.0,
    dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
}
"""Message intervals requested at start-up, Hz on the vehicle clock."""
QUIET_STREAMS = (
    dialect.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    dialect.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    dialect.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    dialect.MAVLINK_MSG_ID_RC_CHANNELS,
    dialect.MAVLINK_MSG_ID_OPTICAL_FLOW_RAD,
    dialect.MAVLINK_MSG_ID_ALTITUDE,
    dialect.MAVLINK_MSG_ID_DISTANCE_SENSOR,
    dialect.MAVLINK_MSG_ID_OPEN_DRONE_ID_LOCATION,
    dialect.MAVLINK_MSG_ID_OPEN_DRONE_ID_SYSTEM,
    dialect.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
)
"""Streams PX4's GCS link sends that uavplan does not read: turned off at start-up (the
SITL start-up script sends several at 50 Hz, thousands of frames a second at a speed-up)."""


class Px4PlaneStrategy(AutopilotStrategy):
    """PX4 fixed-wing (SIH SITL or a real airframe) in OFFBOARD (streamed setpoints) or in
    Hold (DO_REPOSITION points)."""

    name = "px4-plane"

    heartbeat_wait_s = 30.0
    ready_wait_s = 40.0
    """Until this vehicle time after boot, wait for "Ready for takeoff" (later it was said)."""
    manual_s = 2.0
    """Vehicle seconds in MANUAL before take-off (the TECS work-around)."""
    arm_budget_s = 60.0
    climb_budget_s = 180.0
    mode_budget_s = 10.0
    alt_tolerance_m = 8.0
    """Hold keeps altitude within a few metres (103.5-111.4 m measured at 110 m)."""
    course_point_m = 500.0
    """How far ahead a course becomes a point (the binary's loiter radius is 100 m)."""
    min_point_m = 250.0
    """A point nearer than this is pushed out along its bearing: PX4 starts circling a
    point it comes within about 2 NAV_LOITER_RAD of, and guidance is re-sent well before."""
    calibration_turn_deg = 90.0
    calibration_budget_s = 90.0
    hold_slack_m = 30.0
    """Clearance a reposition point's Hold circle keeps from every zone, metres."""
    offboard_hz = 20.0
    """OFFBOARD setpoints per second of the vehicle's clock (PX4: at least 10 for a smooth
    track, more than 2 to stay in the mode)."""
    offboard_lead_s = 1.0
    """Vehicle seconds of setpoints before the switch to OFFBOARD."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._want_hold = False
        """Keep the vehicle in `_guided_mode` (re-enter it when it leaves)."""
        self._left_hold = asyncio.Event()
        self.offboard = self.config.guidance is GuidanceMode.OFFBOARD
        self._guided_mode = HOLD
        """Hold while starting (take-off, calibration); OFFBOARD after, with offboard."""
        self._setpoint: tuple[float, float] | None = None
        """The streamed OFFBOARD setpoint (local x, y), None: no stream."""
        self.setpoints_sent = 0
        self._ready_text = asyncio.Event()
        self.reentries = 0
        self.autopilot_seen: int | None = None
        self.home_amsl_m = math.nan
        """Home altitude AMSL (GLOBAL_POSITION_INT.alt - relative_alt), metres."""
        self.params = Px4Params(self.vehicle)
        cmds = self.vehicle.commands
        self.missions = MissionClient(self.vehicle, timeout_s=cmds.timeout_s, retries=cmds.retries)
        self._safety: Px4Safety | None = None
        self.vehicle.add_listener("HEARTBEAT", self._on_heartbeat)
        self.vehicle.add_listener("GLOBAL_POSITION_INT", self._on_position)
        self.vehicle.add_listener("STATUSTEXT", self._on_text)

    # ---- listeners ------------------------------------------------------------------

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.get_srcComponent() != self.vehicle.component_id:
            return
        if msg.autopilot in (dialect.MAV_AUTOPILOT_INVALID,) or msg.type == dialect.MAV_TYPE_GCS:
            return
        self.autopilot_seen = int(msg.autopilot)
        if self._want_hold and int(msg.custom_mode) != self._guided_mode:
            self._left_hold.set()

    def _on_position(self, msg: Any) -> None:
        self.home_amsl_m = (msg.alt - msg.relative_alt) / 1000.0

    def _on_text(self, msg: Any) -> None:
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
        if "ready for takeoff" in text.lower():
            self._ready_text.set()

    # ---- settings -------------------------------------------------------------------

    @property
    def settings_changes(self) -> tuple[SettingChange, ...]:
        return () if self._safety is None else tuple(self._safety.changes)

    async def restore_settings(self) -> None:
        """The fence and failsafe parameters get their previous values; never raises."""
        if self._safety is None or not self._safety.changes:
            return
        failed = await self._safety.restore()
        sid = self.vehicle.system_id
        if failed:
            log.warning("vehicle %d: parameters not restored: %s", sid, ", ".join(failed))
        else:
            log.info("vehicle %d: geofence and failsafe parameters restored", sid)

    async def _apply_parameters(self) -> None:
        for name, value in self.config.parameters.items():
            try:
                stored = await self.params.write(name, value)
            except ParamError as exc:
                raise StartupError(self.vehicle.system_id, "parameters", str(exc)) from exc
            log.info("vehicle %d: %s = %g", self.vehicle.system_id, name, stored)
        if self.config.parameters:
            self._record(
                "parameters", ", ".join(f"{k}={v:g}" for k, v in self.config.parameters.items())
            )

    async def _apply_safety(self) -> None:
        plan = self.safety_plan
        if plan is None or not (plan.fence.enabled or plan.failsafe.enabled):
            return
        if self._safety is None or self._safety.plan != plan:
            previous = [] if self._safety is None else self._safety.changes
            self._safety = Px4Safety(
                self.vehicle, plan, self.missions, self.params, self.hold_radius_m,
                offboard=self.offboard,
            )  # fmt: skip
            self._safety.changes = list(previous)
        await self._safety.apply()
        fs = plan.failsafe
        self._record(
            "safety",
            (f"geofence {len(plan.circles)} circle(s)" if plan.fence.enabled else "fence untouched")
            + "; "
            + (
                f"data-link loss after {max(1, round(fs.long_timeout_s))} s: "
                + ("Hold" if fs.px4_hold else fs.long_action.value)
                + ("; setpoints lost: Hold" if self.offboard else "")
                if fs.enabled
                else "failsafe untouched"
            ),
        )

    # ---- helpers --------------------------------------------------------------------

    def mode_label(self, mode: int | None) -> str:
        return mode_name(mode)

    async def _sleep_vehicle(self, seconds: float) -> None:
        v = self.vehicle
        end = v.vehicle_time_s() + seconds
        await self._wait("wait", lambda _s: v.vehicle_time_s() >= end, seconds + 5.0)

    async def set_mode(self, mode: int) -> None:
        """DO_SET_MODE with PX4's main and sub mode."""
        await self.vehicle.commands.command_long(
            MavCmd.DO_SET_MODE,
            (
                float(dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                float((mode >> 16) & 0xFF),
                float((mode >> 24) & 0xFF),
            ),
        )

    async def _enter(self, mode: int, step: str) -> None:
        try:
            await self.set_mode(mode)
        except LinkError as exc:
            raise StartupError(self.vehicle.system_id, step, str(exc)) from exc
        await self._wait(step, lambda s: s.mode == mode, self.mode_budget_s)

    def _check_autopilot(self) -> None:
        seen = self.autopilot_seen
        if seen is not None and seen != dialect.MAV_AUTOPILOT_PX4:
            raise AutopilotMismatch(self.vehicle.system_id, "autopilot", self.name, seen)

    def _amsl(self) -> float:
        return self.home_amsl_m + self.config.altitude_m

    @staticmethod
    def _speed(s: VehicleState) -> float:
        return s.groundspeed_mps if math.isnan(s.airspeed_mps) else s.airspeed_mps

    def _on_ground(self, s: VehicleState) -> bool:
        # Disarmed is on the ground for a fixed-wing (a start-up retried after a failed step
        # finds it still disarmed, whatever EXTENDED_SYS_STATE said or did not say yet).
        return not s.armed or s.landed_state == _LANDED_ON_GROUND

    # ---- the interface ----------------------------------------------------------------

    async def start(self) -> StartupReport:
        v, c = self.vehicle, self.config
        self._t0 = time.monotonic()
        self._steps = []
        try:
            await v.wait_heartbeat(self.heartbeat_wait_s)
        except TimeoutError as exc:
            raise StartupError(v.system_id, "heartbeat", "no heartbeat") from exc
        self._check_autopilot()
        self._record("heartbeat", "autopilot PX4")
        for msg_id in QUIET_STREAMS:
            try:
                await v.commands.set_message_interval(msg_id, 0.0, retries=1)
            except LinkError as exc:
                log.info("vehicle %d: stream %d not turned off: %s", v.system_id, msg_id, exc)
        for msg_id, hz in TELEMETRY_RATES_HZ.items():
            try:
                await v.commands.set_message_interval(msg_id, hz)
            except LinkError as exc:
                log.warning("vehicle %d: message interval %d: %s", v.system_id, msg_id, exc)
        self._record("intervals")
        await self._wait("position", lambda s: s.has_position, 60.0)
        self._record("position", f"x={v.state.x_m:.0f} y={v.state.y_m:.0f}")
        held = not self._on_ground(v.state) and v.state.alt_m > 10.0
        if held:
            # Found flying its own mode: into a zone-clear Hold before the parameters and
            # the fence, which take long over a bad link (as for ArduPlane).
            self._record("airborne", f"found in {mode_name(v.state.mode)}")
            self.guided_by_us = True
            if v.state.mode != HOLD:
                await self._enter(HOLD, "hold")
            await self._hold_clear("hold-point")
        await self._apply_parameters()
        await self._apply_safety()
        if self._on_ground(v.state):
            await self._takeoff()
        elif not held:
            self._record("airborne", f"found in {mode_name(v.state.mode)}")
        self.guided_by_us = True
        if v.state.mode != HOLD:
            await self._enter(HOLD, "hold")
        self._want_hold = True
        self._left_hold.clear()
        await self._apply_targets()
        self._record("targets-sent", f"speed {c.speed_mps:g} m/s, alt {c.altitude_m:g} m")
        await self._wait(
            "settle",
            lambda s: abs(s.alt_m - c.altitude_m) <= self.alt_tolerance_m,
            self.climb_budget_s,
        )
        self._record("at-altitude")
        if c.calibrate_turn:
            await self._calibrate()
        if self.offboard:
            await self._enter_offboard()
        return StartupReport(
            system_id=v.system_id,
            steps=tuple(self._steps),
            turn=self.measured_turn,
            planner_turn_radius_m=self.planner_turn_radius_m,
            ideal_turn_radius_m=c.ideal_turn_radius_m(),
        )

    async def _takeoff(self) -> None:
        v = self.vehicle
        self._record("on-ground")
        # PX4 says it once, some 10 s after boot: a GCS that came later has missed it.
        left_s = self.ready_wait_s - v.vehicle_time_s()
        try:
            async with asyncio.timeout(max(left_s, 0.0) / max(v.clock_rate, 1e-3) + 0.1):
                await self._ready_text.wait()
            self._record("ready")
        except TimeoutError:
            self._record("ready", "no 'Ready for takeoff' heard; arming until accepted")
        # The work-around for the sinking Hold after boot (docs/px4.md): MANUAL first.
        await self._enter(MANUAL, "manual")
        await self._sleep_vehicle(self.manual_s)
        self._record("manual", f"{self.manual_s:g} s")
        nan = math.nan
        try:
            await v.commands.command_long(MAV_CMD_NAV_TAKEOFF, (nan,) * 7)
        except LinkError as exc:
            raise StartupError(v.system_id, "takeoff", str(exc)) from exc
        self.guided_by_us = True
        deadline = v.vehicle_time_s() + self.arm_budget_s
        while True:  # arming is refused until the pre-flight checks pass
            try:
                await v.commands.arm()
                break
            except LinkError as exc:
                if v.vehicle_time_s() > deadline:
                    raise StartupError(v.system_id, "arm", str(exc)) from exc
                await self._sleep_vehicle(1.0)
        await self._wait("arm", lambda s: s.armed, self.mode_budget_s)
        self._record("armed")
        try:
            takeoff_alt = await self.params.read("MIS_TAKEOFF_ALT")
        except ParamError:
            takeoff_alt = self.config.altitude_m
        goal = 0.8 * min(takeoff_alt, self.config.altitude_m)
        await self._wait(
            "takeoff-climb", lambda s: s.alt_m >= goal and s.mode == HOLD, self.climb_budget_s
        )
        self._record("takeoff-climb", f"MIS_TAKEOFF_ALT {takeoff_alt:g} m")

    async def _apply_targets(self) -> None:
        """Airspeed (DO_CHANGE_SPEED) and the altitude (a reposition where it is)."""
        v, c = self.vehicle, self.config
        try:
            await v.commands.command_long(MavCmd.DO_CHANGE_SPEED, (0.0, c.speed_mps, -1.0))
        except LinkError as exc:
            log.warning("vehicle %d: DO_CHANGE_SPEED: %s", v.system_id, exc)
        s = v.state
        if math.isfinite(s.course_deg):
            await self.command_course(s.course_deg)
        else:
            await self._reposition(s.x_m, s.y_m)

    async def _calibrate(self) -> None:
        """Fly a 90 degree turn (right, or left where only that keeps clear of the zones)
        and measure its effective radius from telemetry."""
        v = self.vehicle
        # Straighten out first: Hold circles, and the turn must start from a steady course.
        await self.command_course(v.state.course_deg)
        await self._sleep_vehicle(8.0)
        s0 = v.state
        start_course = s0.course_deg
        target = self._calibration_course(s0, self.calibration_turn_deg)
        if target is None:
            return
        track = [TrackPoint(v.vehicle_time_s(), s0.x_m, s0.y_m, start_course)]
        try:
            await self.command_course(target)
        except LinkError as exc:
            log.warning("vehicle %d: calibration turn not started: %s", v.system_id, exc)
            return
        last_tb = s0.time_boot_ms

        def sample(s: VehicleState) -> bool:
            nonlocal last_tb
            if s.time_boot_ms is not None and s.time_boot_ms != last_tb:
                last_tb = s.time_boot_ms
                track.append(TrackPoint(s.time_boot_ms / 1000.0, s.x_m, s.y_m, s.course_deg))
            return turn_radius_from_track(track, start_course, target) is not None

        try:
            await self._wait("calibration-turn", sample, self.calibration_budget_s)
        except StartupError as exc:
            log.warning("vehicle %d: calibration turn incomplete: %s", v.system_id, exc)
            return
        self.measured_turn = turn_radius_from_track(track, start_course, target)
        m = self.measured_turn
        assert m is not None
        self._record(
            "calibration-turn",
            f"90 deg in {m.duration_s:.1f} s, advance {m.advance_m:.0f} m, "
            f"transfer {m.transfer_m:.0f} m -> R_eff {m.effective_radius_m:.0f} m",
        )

    @property
    def hold_radius_m(self) -> float:
        """NAV_LOITER_RAD with a Hold failsafe: a quarter wider than the ideal turn at the
        bank limit (a circle the airframe flies), at least PX4's 25 m."""
        return max(25.0, round(1.25 * self.config.ideal_turn_radius_m()))

    def _clear_point(
        self, x0: float, y0: float, bearing_rad: float, dist: float
    ) -> tuple[float, float]:
        """A point about `dist` along `bearing` from (x0, y0) that is safe to fly to and hold.

        PX4 flies straight to the point and refuses one inside its geofence (it then keeps
        the previous point): the line must miss every zone. If the GCS falls silent,
        the data-link-loss Hold circles the last point at NAV_LOITER_RAD: the point
        keeps `hold_radius_m` + `hold_slack_m` from every zone (a Hold circle that crossed
        a zone tripped the geofence on SITL, whose Return then flew home across zones).
        Nearer (down to `min_point_m`) first, then turned away by 10 degree steps up to 90.
        """
        zones = () if self.safety_plan is None else self.safety_plan.zones_xyr
        if not zones:
            return x0 + dist * math.sin(bearing_rad), y0 + dist * math.cos(bearing_rad)
        keep = self.hold_radius_m + self.hold_slack_m

        def clear(x: float, y: float) -> bool:
            if any(math.hypot(x - zx, y - zy) <= zr + keep for zx, zy, zr in zones):
                return False
            for k in range(1, 11):
                px, py = x0 + (x - x0) * k / 10.0, y0 + (y - y0) * k / 10.0
                if any(math.hypot(px - zx, py - zy) <= zr for zx, zy, zr in zones):
                    return False
            return True

        dists = [dist]
        while dists[-1] * 0.7 >= self.min_point_m:
            dists.append(dists[-1] * 0.7)
        for turn in (0, 10, -10, 20, -20, 30, -30, 45, -45, 60, -60, 90, -90):
            b = bearing_rad + math.radians(turn)
            for d in dists:
                x, y = x0 + d * math.sin(b), y0 + d * math.cos(b)
                if clear(x, y):
                    return x, y
        return x0 + dist * math.sin(bearing_rad), y0 + dist * math.cos(bearing_rad)

    async def _enter_offboard(self) -> None:
        """Stream a setpoint ahead on the current course, then switch to OFFBOARD."""
        s = self.vehicle.state
        c = math.radians(s.course_deg)
        ahead = self.config.speed_mps * max(self.config.lookahead_s, 10.0)
        self._setpoint = (s.x_m + ahead * math.sin(c), s.y_m + ahead * math.cos(c))
        await self._sleep_vehicle(self.offboard_lead_s)
        self._guided_mode = OFFBOARD
        self._left_hold.clear()
        await self._enter(OFFBOARD, "offboard")
        self._record("offboard", f"setpoints at {self.offboard_hz:g} Hz of the vehicle's clock")

    async def _stream(self) -> None:
        """Send the OFFBOARD setpoint at offboard_hz of the vehicle's clock while there is one."""
        v = self.vehicle
        while True:
            point = self._setpoint
            if point is not None and v.state.has_position:
                lat_e7, lon_e7 = v.frame.to_int_e7(*point)
                boot_ms = 0 if v.state.time_boot_ms is None else v.state.time_boot_ms
                v.send(
                    v.mav.set_position_target_global_int_encode(
                        boot_ms & 0xFFFFFFFF, v.system_id, v.component_id, _FRAME_GLOBAL_INT,
                        _POSITION_ONLY, lat_e7, lon_e7, self._amsl(),
                        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    )
                )  # fmt: skip
                self.setpoints_sent += 1
            # A period of the vehicle's clock (clock_rate: vehicle s per host s).
            await asyncio.sleep(1.0 / (self.offboard_hz * max(v.clock_rate, 1e-3)))

    async def command_course(self, course_deg: float) -> None:
        s = self.vehicle.state
        if self.offboard and self._setpoint is not None:
            d = self.config.speed_mps * self.config.lookahead_s
            c = math.radians(course_deg)
            self._setpoint = (s.x_m + d * math.sin(c), s.y_m + d * math.cos(c))
            return
        x, y = self._clear_point(s.x_m, s.y_m, math.radians(course_deg), self.course_point_m)
        await self._reposition(x, y)

    async def command_point(self, x_m: float, y_m: float) -> None:
        if self.offboard and self._setpoint is not None:
            self._setpoint = (x_m, y_m)  # the look-ahead point on the zone-clear path
            return
        s = self.vehicle.state
        dx, dy = x_m - s.x_m, y_m - s.y_m
        d = math.hypot(dx, dy)
        if math.isfinite(d) and d >= 1.0:  # (under 1 m: circle the point)
            x_m, y_m = self._clear_point(s.x_m, s.y_m, math.atan2(dx, dy), max(d, self.min_point_m))
        await self._reposition(x_m, y_m)

    async def _reposition(self, x_m: float, y_m: float) -> None:
        lat_e7, lon_e7 = self.vehicle.frame.to_int_e7(x_m, y_m)
        # param2 bit 0: switch to Hold. Always set: without it this PX4 version answers
        # UNSUPPORTED even in Hold (measured on the SITL binary).
        await self.vehicle.commands.command_int(
            MavCmd.DO_REPOSITION,
            (-1.0, 1.0, 0.0, math.nan),
            frame=_FRAME_GLOBAL_INT,
            x=lat_e7,
            y=lon_e7,
            z=self._amsl(),
        )

    async def supervise(self) -> None:
        if not self.offboard:
            await self._keep_mode()
            return
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._stream(), name=f"offboard-{self.vehicle.system_id}")
            await self._keep_mode()

    async def _keep_mode(self) -> None:
        """Put the vehicle back in its guided mode (Hold or OFFBOARD) when it leaves it."""
        v = self.vehicle
        while True:
            await self._left_hold.wait()
            self._left_hold.clear()
            mode, want = v.state.mode, self._guided_mode
            if not self._want_hold or mode == want:
                continue
            if self.config.yield_on_mode_change:
                self._want_hold = False
                self.in_control = False
                self._setpoint = None
                log.warning(
                    "vehicle %d left %s for %s: yielding control (yield_on_mode_change)",
                    v.system_id,
                    mode_name(want),
                    mode_name(mode),
                )
                continue
            log.warning(
                "vehicle %d left %s for %s: re-entering %s",
                v.system_id, mode_name(want), mode_name(mode), mode_name(want),
            )  # fmt: skip
            try:
                await self.set_mode(want)
                await v.wait_until(partial(_in_mode, want), 10.0)
                if self.last_guidance is not None:
                    await self.guide(self.last_guidance)
                self.reentries += 1
            except (LinkError, TimeoutError) as exc:
                log.warning(
                    "vehicle %d: re-entering %s failed: %s; will retry",
                    v.system_id, mode_name(want), exc,
                )  # fmt: skip
                await asyncio.sleep(1.0)
                if v.state.mode != self._guided_mode:
                    self._left_hold.set()

    async def shutdown(self, loiter: LoiterCircle | None = None) -> None:
        self._want_hold = False
        # The stream stops only once the exit command is in (RTL, an orbit, a Hold point):
        # without setpoints PX4 would leave OFFBOARD for its own failsafe Hold meanwhile.
        try:
            await self._exit(loiter)
        finally:
            self._setpoint = None

    async def _exit(self, loiter: LoiterCircle | None) -> None:
        v = self.vehicle
        if not self.in_control:
            log.info(
                "vehicle %d: not in our control; leaving it in %s",
                v.system_id,
                mode_name(v.state.mode),
            )
            return
        if self.config.on_exit is OnExit.RTL:
            await self.set_mode(RTL)
            log.info("vehicle %d: mission over, RTL", v.system_id)
            return
        if loiter is not None and v.state.mode == OFFBOARD:
            # PX4 takes DO_ORBIT in Hold: Hold first (it circles here until the orbit is in).
            try:
                await self.set_mode(HOLD)
                await v.wait_until(partial(_in_mode, HOLD), self.mode_budget_s)
            except (LinkError, TimeoutError) as exc:
                log.warning("vehicle %d: Hold before the exit orbit: %s", v.system_id, exc)
        if loiter is not None:
            lat_e7, lon_e7 = v.frame.to_int_e7(loiter.x_m, loiter.y_m)
            radius = -loiter.radius_m if loiter.ccw else loiter.radius_m
            try:
                await v.commands.command_int(
                    MAV_CMD_DO_ORBIT,
                    (radius, math.nan, math.nan, math.nan),
                    frame=_FRAME_GLOBAL_INT,
                    x=lat_e7,
                    y=lon_e7,
                    z=self._amsl(),
                )
            except LinkError as exc:
                log.warning(
                    "vehicle %d: zone-clear orbit refused (%s); Hold here", v.system_id, exc
                )
            else:
                log.warning(
                    "vehicle %d: mission over, orbiting r=%.0f m %s around (%.0f, %.0f): a Hold "
                    "here would come too close to a forbidden zone",
                    v.system_id,
                    loiter.radius_m,
                    "CCW" if loiter.ccw else "CW",
                    loiter.x_m,
                    loiter.y_m,
                )
                return
        # Hold where it is: a reposition with no position circles the current point.
        s = v.state
        await self._reposition(s.x_m, s.y_m)
        log.info("vehicle %d: mission over, Hold", v.system_id)
