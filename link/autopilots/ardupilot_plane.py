"""ArduPlane in GUIDED mode: start-up from any state, course steering, supervision, exit.

Facts taken from ArduPlane's GCS_Mavlink.cpp (`handle_command_int_guided_slew_commands`,
`handle_command_int_do_reposition`) and the MAVLink definitions:

- MAV_CMD_GUIDED_CHANGE_SPEED (43000): param1 = speed type, only AIRSPEED (0)
  is accepted (else DENIED); param2 = m/s; param3 = acceleration, 0 = at once.
- MAV_CMD_GUIDED_CHANGE_ALTITUDE (43001), COMMAND_INT: z = altitude in `frame`
  (0 and -1 are DENIED), param3 = climb rate, 0 = as fast as it can. Measured
  on real ArduPlane: only param3 = 0 makes it climb; a non-zero rate leaves it
  where it is. We always send 0.
- MAV_CMD_GUIDED_CHANGE_HEADING (43002), COMMAND_INT: param1 = 0 course over
  ground, param2 = degrees in [0, 360) (else DENIED), param3 = lateral
  acceleration limit in m/s^2 (ArduPlane floors it at 0.05); we send
  g * tan(max_bank).
- All three answer FAILED outside GUIDED, and their overrides last until the
  next mode change — so after any re-entry into GUIDED they are sent again.
- MAV_CMD_DO_REPOSITION (192), COMMAND_INT: x, y = lat, lon * 1e7, z = altitude;
  param2 bit 0 = switch to GUIDED (we leave it clear, so a yielded vehicle is
  never grabbed back by a stray reposition), param3 > 0 = loiter radius. It
  clears a guided heading.
- ArduPlane ignores the position in SET_POSITION_TARGET_GLOBAL_INT, so it is not used.

Start-up (`start()`), each step recorded in the `StartupReport` transcript:
heartbeat -> message intervals (GLOBAL_POSITION_INT, ATTITUDE, SYS_STATUS,
VFR_HUD, EXTENDED_SYS_STATE) -> with a safety plan: the zones as the fence
(upload, read back, compare, enable) and the GCS failsafe
(`link.autopilots.ardupilot_safety`) -> first position -> if on the ground: TAKEOFF
mode (13), arm, climb to TKOFF_ALT -> GUIDED (15) -> speed (43000) and altitude
(43001) -> wait until both are reached -> optional 90 degree calibration turn
that measures the effective turn radius (`link.turning`).

Waits are bounded on the vehicle clock (so they scale with a simulator's
speedup) with a host-time backstop.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from enum import IntEnum
from typing import Self

import numpy as np

from link.autopilots.ardupilot_safety import ArduPilotSafety
from link.autopilots.base import AutopilotStrategy, StartupReport
from link.codec import dialect
from link.commands import MavCmd
from link.config import OnExit
from link.errors import AutopilotMismatch, CommandUnsupported, LinkError, ParamError, StartupError
from link.mission_protocol import MissionClient
from link.safety import SettingChange, failsafe_rally_point
from link.turning import TrackPoint, turn_radius_from_track
from link.vehicle import VehicleState
from planner.geometry.loiter import LoiterCircle
from planner.units import G_MPS2

log = logging.getLogger(__name__)


class PlaneMode(IntEnum):
    """ArduPlane custom_mode numbers (HEARTBEAT.custom_mode)."""

    MANUAL = 0
    CIRCLE = 1
    STABILIZE = 2
    TRAINING = 3
    ACRO = 4
    FLY_BY_WIRE_A = 5
    FLY_BY_WIRE_B = 6
    CRUISE = 7
    AUTOTUNE = 8
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    AVOID_ADSB = 14
    GUIDED = 15
    INITIALISING = 16


def mode_name(mode: int | None) -> str:
    if mode is None:
        return "?"
    try:
        return PlaneMode(mode).name
    except ValueError:
        return f"MODE{mode}"


_FRAME_GLOBAL = 0
_FRAME_GLOBAL_RELATIVE_ALT = 3
_HEADING_TYPE_COG = 0.0
_SPEED_TYPE_AIRSPEED = 0.0
_LANDED_ON_GROUND = 1
_LANDED_IN_AIR = 2

TELEMETRY_RATES_HZ: dict[int, float] = {
    dialect.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    dialect.MAVLINK_MSG_ID_ATTITUDE: 4.0,
    dialect.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    dialect.MAVLINK_MSG_ID_VFR_HUD: 2.0,
    dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
}
"""Message intervals requested at start-up, Hz on the vehicle clock."""
RALLY_PERIOD_S = 5.0
"""Vehicle seconds between refreshes of the failsafe rally point..."""
RALLY_MIN_HOST_S = 0.5
"""... and at least this many host seconds (at speedup N: N / 2 vehicle seconds)."""
GUIDED_ATTEMPTS = 3
"""Times start-up enters GUIDED when something else takes the vehicle out of it at once."""


class ArduPlaneStrategy(AutopilotStrategy):
    """ArduPlane (and uavplan-mock) in GUIDED mode, steered by course commands."""

    name = "ardupilot-plane"

    heartbeat_wait_s = 30.0
    """Host seconds to wait for the first heartbeat."""
    climb_budget_s = 300.0
    """Vehicle seconds allowed for takeoff and for reaching the commanded altitude."""
    mode_budget_s = 10.0
    """Vehicle seconds for a commanded mode or arming to show in the heartbeat."""
    alt_tolerance_m = 3.0
    """Start-up is done when altitude is this close to altitude_m, metres."""
    speed_tolerance_mps = 1.5
    calibration_turn_deg = 90.0
    calibration_budget_s = 90.0

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._want_guided = False
        self._left_guided = asyncio.Event()
        self.reentries = 0
        """How many times supervision put the vehicle back into GUIDED."""
        self.autopilot_seen: int | None = None
        """HEARTBEAT.autopilot of the vehicle's autopilot, once heard."""
        self.heading_supported = True
        """False once the vehicle answered UNSUPPORTED to 43002 (then DO_REPOSITION)."""
        self.vehicle.add_listener("HEARTBEAT", self._on_heartbeat)
        cmds = self.vehicle.commands
        self.missions = MissionClient(self.vehicle, timeout_s=cmds.timeout_s, retries=cmds.retries)
        """Mission-protocol transfers (the fence) with this vehicle."""
        self._safety: ArduPilotSafety | None = None
        self._flying = asyncio.Event()
        """Set once start() has the vehicle in guided flight; cleared by shutdown()."""

    async def __aenter__(self) -> Self:
        await super().__aenter__()
        self._scope.start(self._rally_loop(), name=f"rally-{self.vehicle.system_id}")
        return self

    async def _rally_loop(self) -> None:
        """Keep the failsafe rally point near the vehicle and clear of every zone."""
        v = self.vehicle
        last: tuple[float, float] | None = None
        while True:
            await self._flying.wait()
            safety, plan = self._safety, self.safety_plan
            # Every RALLY_PERIOD_S of the vehicle's clock, but no more often than
            # RALLY_MIN_HOST_S of host time (a fast simulator would flood the link).
            period_s = max(RALLY_PERIOD_S, RALLY_MIN_HOST_S * v.clock_rate)
            if safety is not None and plan is not None and safety.rally_enabled:
                s = v.state
                drift = (period_s + plan.failsafe.long_timeout_s) * self.config.speed_mps
                point = (
                    failsafe_rally_point(
                        s.x_m,
                        s.y_m,
                        s.course_deg,
                        self.planner_turn_radius_m,
                        np.array(plan.zones_xyr, dtype=np.float64).reshape(-1, 3),
                        drift,
                    )
                    if math.isfinite(s.x_m) and math.isfinite(s.course_deg)
                    else None
                )
                if point is not None and (last is None or math.dist(point, last) > 1.0):
                    try:
                        await safety.set_rally(*v.frame.to_int_e7(*point), self.config.altitude_m)
                        last = point
                    except LinkError as exc:
                        log.warning("vehicle %d: rally point not updated: %s", v.system_id, exc)
            await asyncio.sleep(period_s / max(v.clock_rate, 1e-3))

    @property
    def settings_changes(self) -> tuple[SettingChange, ...]:
        return () if self._safety is None else tuple(self._safety.changes)

    async def restore_settings(self) -> None:
        """Every parameter start-up set gets its previous value back; the fence items stay.

        The circles are left on the autopilot: with FENCE_ENABLE back at its old
        value they do nothing, and the owner can see (or enable) the last mission's
        zones. Never raises LinkError: a parameter that could not be written is logged.
        """
        if self._safety is None or not self._safety.changes:
            return
        failed = await self._safety.restore()
        sid = self.vehicle.system_id
        if failed:
            log.warning("vehicle %d: parameters not restored: %s", sid, ", ".join(failed))
        else:
            log.info("vehicle %d: fence and failsafe parameters restored", sid)

    async def _apply_safety(self) -> None:
        plan = self.safety_plan
        if plan is None or not (plan.fence.enabled or plan.failsafe.enabled):
            return
        if self._safety is None or self._safety.plan != plan:
            previous = [] if self._safety is None else self._safety.changes
            self._safety = ArduPilotSafety(self.vehicle, plan, self.missions)
            self._safety.changes = list(previous)
        await self._safety.apply()
        fs = plan.failsafe
        rate = self.vehicle.clock_rate
        if fs.enabled and rate > 2.0:
            log.warning(
                "vehicle %d runs %.0fx faster than the host: FS_LONG_TIMEOUT %g s is %.2f s of "
                "host time; a GCS stall that long starts the failsafe (the GCS then takes the "
                "vehicle back)",
                self.vehicle.system_id,
                rate,
                fs.long_timeout_s,
                fs.long_timeout_s / rate,
            )
        self._record(
            "safety",
            (
                f"fence {len(plan.circles)} circle(s), action {plan.fence.action}"
                if plan.fence.enabled
                else "fence untouched"
            )
            + "; "
            + (
                f"GCS failsafe {fs.long_action} after {fs.long_timeout_s:g} s"
                if fs.enabled
                else "failsafe untouched"
            ),
        )

    # ---- helpers ------------------------------------------------------------------

    @property
    def lateral_accel_mps2(self) -> float:
        """g * tan(max_bank): the lateral-acceleration limit sent with course commands."""
        return G_MPS2 * math.tan(math.radians(self.config.max_bank_deg))

    def _on_heartbeat(self, msg: object) -> None:
        mode = int(getattr(msg, "custom_mode", -1))
        if (
            getattr(msg, "get_srcComponent", lambda: 1)() == self.vehicle.component_id
            and getattr(msg, "type", None) != dialect.MAV_TYPE_GCS
        ):
            self.autopilot_seen = int(getattr(msg, "autopilot", dialect.MAV_AUTOPILOT_INVALID))
        if (
            self._want_guided
            and getattr(msg, "get_srcComponent", lambda: 1)() == self.vehicle.component_id
            and mode != PlaneMode.GUIDED
        ):
            self._left_guided.set()

    def mode_label(self, mode: int | None) -> str:
        return mode_name(mode)

    async def _set_mode(self, mode: PlaneMode, step: str) -> None:
        try:
            await self.vehicle.commands.set_mode(int(mode))
        except LinkError as exc:
            raise StartupError(self.vehicle.system_id, step, str(exc)) from exc
        await self._wait(step, lambda s: s.mode == mode, self.mode_budget_s)

    async def _apply_guided_targets(self) -> None:
        """Speed and altitude overrides (they last until the next mode change).

        ArduPlane builds without the guided slew commands answer UNSUPPORTED; then
        the plain DO_CHANGE_SPEED (178) / DO_CHANGE_ALTITUDE (186) are used.
        """
        c = self.config
        cmds = self.vehicle.commands
        try:
            await cmds.command_int(
                MavCmd.GUIDED_CHANGE_SPEED, (_SPEED_TYPE_AIRSPEED, c.speed_mps, 0.0, 0.0)
            )
        except CommandUnsupported:
            log.warning("vehicle %d: no 43000; using DO_CHANGE_SPEED", self.vehicle.system_id)
            await cmds.command_long(MavCmd.DO_CHANGE_SPEED, (_SPEED_TYPE_AIRSPEED, c.speed_mps, -1))
        try:
            # param3 = 0: climb at the best rate; a non-zero rate leaves ArduPlane where it is.
            await cmds.command_int(
                MavCmd.GUIDED_CHANGE_ALTITUDE,
                (0.0, 0.0, 0.0, 0.0),
                frame=_FRAME_GLOBAL_RELATIVE_ALT,
                z=c.altitude_m,
            )
        except CommandUnsupported:
            log.warning("vehicle %d: no 43001; using DO_CHANGE_ALTITUDE", self.vehicle.system_id)
            await cmds.command_long(
                MavCmd.DO_CHANGE_ALTITUDE, (c.altitude_m, float(_FRAME_GLOBAL_RELATIVE_ALT))
            )

    def _on_ground(self, s: VehicleState) -> bool:
        if s.landed_state is not None:
            return s.landed_state == _LANDED_ON_GROUND
        return not s.armed and (math.isnan(s.alt_m) or s.alt_m < 5.0)

    @staticmethod
    def _flying_now(s: VehicleState) -> bool:
        """In the air for sure: armed, well above home, and not on the ground by its word."""
        in_air = s.armed and (s.landed_state is None or s.landed_state == _LANDED_IN_AIR)
        return in_air and math.isfinite(s.alt_m) and s.alt_m > 10.0

    # ---- the interface ------------------------------------------------------------

    async def start(self) -> StartupReport:
        v, c = self.vehicle, self.config
        self._t0 = time.monotonic()
        self._steps = []
        try:
            await v.wait_heartbeat(self.heartbeat_wait_s)
        except TimeoutError as exc:
            raise StartupError(v.system_id, "heartbeat", "no heartbeat") from exc
        if self.autopilot_seen == dialect.MAV_AUTOPILOT_PX4:
            raise AutopilotMismatch(v.system_id, "autopilot", self.name, dialect.MAV_AUTOPILOT_PX4)
        self._record("heartbeat")
        for msg_id, hz in TELEMETRY_RATES_HZ.items():
            try:
                await v.commands.set_message_interval(msg_id, hz)
            except LinkError as exc:
                log.warning("vehicle %d: message interval %d: %s", v.system_id, msg_id, exc)
        self._record(
            "intervals", ", ".join(f"{m}@{hz:g}Hz" for m, hz in TELEMETRY_RATES_HZ.items())
        )
        if v.state.armed:
            await self._wait("position", lambda s: s.has_position, 30.0)
        held = self._flying_now(v.state)
        if held:
            # Found flying its own mode (CRUISE, AUTO, RTL...): into a zone-clear guided
            # hold first. The fence and parameters take minutes over a bad link, and
            # meanwhile that mode would fly on, into a zone or away (the fence is not on yet).
            self._record("airborne", f"found in {mode_name(v.state.mode)}")
            self.guided_by_us = True
            await self._set_mode(PlaneMode.GUIDED, "guided-hold")
            await self._hold_clear("hold")
        await self._apply_safety()
        await self._wait("position", lambda s: s.has_position, 30.0)
        self._record("position", f"x={v.state.x_m:.0f} y={v.state.y_m:.0f}")

        if self._on_ground(v.state):
            await self._takeoff()
        elif not held:
            self._record("airborne", f"found in {mode_name(v.state.mode)}")

        for attempt in range(GUIDED_ATTEMPTS):
            self._want_guided = False
            self.guided_by_us = True
            await self._set_mode(PlaneMode.GUIDED, "guided")
            self._record("guided")
            self._want_guided = True
            self._left_guided.clear()
            try:
                await self._apply_guided_targets()
                break
            except LinkError as exc:
                # A failsafe (a GCS stall at a high speedup) can take GUIDED away
                # between the mode change and its targets: enter GUIDED again.
                if v.state.mode == PlaneMode.GUIDED or attempt + 1 == GUIDED_ATTEMPTS:
                    raise StartupError(v.system_id, "guided-targets", str(exc)) from exc
                log.warning(
                    "vehicle %d: left GUIDED for %s during start-up; entering it again",
                    v.system_id,
                    mode_name(v.state.mode),
                )
        self._record("targets-sent", f"speed {c.speed_mps:g} m/s, alt {c.altitude_m:g} m")
        await self._wait(
            "settle",
            lambda s: (
                abs(s.alt_m - c.altitude_m) <= self.alt_tolerance_m
                and abs(self._speed(s) - c.speed_mps) <= self.speed_tolerance_mps
            ),
            self.climb_budget_s,
        )
        self._record("at-speed-altitude")
        self._flying.set()
        if c.calibrate_turn:
            await self._calibrate()
        return StartupReport(
            system_id=v.system_id,
            steps=tuple(self._steps),
            turn=self.measured_turn,
            planner_turn_radius_m=self.planner_turn_radius_m,
            ideal_turn_radius_m=c.ideal_turn_radius_m(),
        )

    @staticmethod
    def _speed(s: VehicleState) -> float:
        return s.groundspeed_mps if math.isnan(s.airspeed_mps) else s.airspeed_mps

    async def _takeoff(self) -> None:
        v = self.vehicle
        self._record("on-ground")
        await self._set_mode(PlaneMode.TAKEOFF, "takeoff-mode")
        self._record("takeoff-mode")
        try:
            await v.commands.arm()
        except LinkError as exc:
            raise StartupError(v.system_id, "arm", str(exc)) from exc
        await self._wait("arm", lambda s: s.armed, self.mode_budget_s)
        self._record("armed")
        try:
            takeoff_alt = await v.commands.param_read("TKOFF_ALT")
        except ParamError as exc:
            log.warning("vehicle %d: %s; climbing to 90%% of altitude_m", v.system_id, exc)
            takeoff_alt = self.config.altitude_m
        goal = 0.9 * min(takeoff_alt, self.config.altitude_m)
        await self._wait("takeoff-climb", lambda s: s.alt_m >= goal, self.climb_budget_s)
        self._record("takeoff-climb", f"TKOFF_ALT {takeoff_alt:g} m")

    async def _calibrate(self) -> None:
        """Fly a 90 degree turn (right, or left where only that keeps clear of the zones)
        and measure its effective radius from telemetry."""
        v = self.vehicle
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

    async def command_course(self, course_deg: float) -> None:
        course = course_deg % 360.0
        if course >= 360.0:
            course = 0.0
        if not self.heading_supported:
            await self.command_point(*self._project(course))
            return
        try:
            await self.vehicle.commands.command_int(
                MavCmd.GUIDED_CHANGE_HEADING,
                (_HEADING_TYPE_COG, course, self.lateral_accel_mps2, 0.0),
                frame=_FRAME_GLOBAL,
            )
        except CommandUnsupported:
            # An autopilot without 43002: fall back to look-ahead points for good.
            self.heading_supported = False
            log.warning(
                "vehicle %d: MAV_CMD_GUIDED_CHANGE_HEADING unsupported; steering with "
                "DO_REPOSITION look-ahead points from now on",
                self.vehicle.system_id,
            )
            await self.command_point(*self._project(course))

    async def command_point(self, x_m: float, y_m: float) -> None:
        lat_e7, lon_e7 = self.vehicle.frame.to_int_e7(x_m, y_m)
        await self.vehicle.commands.command_int(
            MavCmd.DO_REPOSITION,
            (-1.0, 0.0, 0.0, 0.0),
            frame=_FRAME_GLOBAL_RELATIVE_ALT,
            x=lat_e7,
            y=lon_e7,
            z=self.config.altitude_m,
        )

    async def supervise(self) -> None:
        v = self.vehicle
        while True:
            await self._left_guided.wait()
            self._left_guided.clear()
            mode = v.state.mode
            if not self._want_guided or mode == PlaneMode.GUIDED:
                continue  # not ours to hold, or already back (a stale notification)
            if self.config.yield_on_mode_change:
                self._want_guided = False
                self.in_control = False
                log.warning(
                    "vehicle %d left GUIDED for %s: yielding control (yield_on_mode_change)",
                    v.system_id,
                    mode_name(mode),
                )
                continue
            log.warning(
                "vehicle %d left GUIDED for %s: re-entering GUIDED", v.system_id, mode_name(mode)
            )
            try:
                await v.commands.set_mode(int(PlaneMode.GUIDED))
                await v.wait_until(lambda s: s.mode == PlaneMode.GUIDED, 10.0)
                await self._apply_guided_targets()
                if self.last_guidance is not None:
                    await self.guide(self.last_guidance)
                self.reentries += 1
                log.info("vehicle %d back in GUIDED (re-entry %d)", v.system_id, self.reentries)
            except (LinkError, TimeoutError) as exc:
                log.warning(
                    "vehicle %d: re-entering GUIDED failed: %s; will retry", v.system_id, exc
                )
                await asyncio.sleep(1.0)
                if v.state.mode != PlaneMode.GUIDED:
                    self._left_guided.set()

    async def shutdown(self, loiter: LoiterCircle | None = None) -> None:
        self._want_guided = False
        self._flying.clear()
        mode = PlaneMode.RTL if self.config.on_exit is OnExit.RTL else PlaneMode.LOITER
        if not self.in_control:
            log.info(
                "vehicle %d: not in our control; leaving it in %s",
                self.vehicle.system_id,
                mode_name(self.vehicle.state.mode),
            )
            return
        if mode == PlaneMode.LOITER and loiter is not None:
            # LOITER mode would circle the point where it is entered, which can overlap a
            # zone; a guided DO_REPOSITION holds the circle we chose (param3 radius,
            # param4 != 0 counter-clockwise, as ArduPlane reads them).
            try:
                await self._reposition_loiter(loiter)
            except LinkError as exc:
                log.warning(
                    "vehicle %d: zone-clear loiter refused (%s); falling back to LOITER",
                    self.vehicle.system_id,
                    exc,
                )
            else:
                log.warning(
                    "vehicle %d: mission over, loitering r=%.0f m %s around (%.0f, %.0f) in "
                    "GUIDED: LOITER mode here would come too close to a forbidden zone",
                    self.vehicle.system_id,
                    loiter.radius_m,
                    "CCW" if loiter.ccw else "CW",
                    loiter.x_m,
                    loiter.y_m,
                )
                return
        await self.vehicle.commands.set_mode(int(mode))
        log.info("vehicle %d: mission over, %s", self.vehicle.system_id, mode.name)

    async def _reposition_loiter(self, loiter: LoiterCircle) -> None:
        if self.vehicle.state.mode != PlaneMode.GUIDED:
            await self.vehicle.commands.set_mode(int(PlaneMode.GUIDED))
        lat_e7, lon_e7 = self.vehicle.frame.to_int_e7(loiter.x_m, loiter.y_m)
        await self.vehicle.commands.command_int(
            MavCmd.DO_REPOSITION,
            (-1.0, 0.0, loiter.radius_m, 1.0 if loiter.ccw else 0.0),
            frame=_FRAME_GLOBAL_RELATIVE_ALT,
            x=lat_e7,
            y=lon_e7,
            z=self.config.altitude_m,
        )
