"""MAVLink handlers and telemetry streams of one mock vehicle.

`VehicleLink` is the vehicle's MAVLink personality: it receives decoded
messages from any of its channels (the TCP port, the optional UDP output),
answers them with ArduPlane's semantics, and streams telemetry at per-message
intervals in simulated time. Transport is elsewhere (`server.py`); a
`Channel` is just "an encoder plus the sinks that receive its bytes", so one
packed message serves every client of a port.

The receive path survives anything (STYLE 10): handlers are dispatched
through a dict, irrelevant message types are ignored, unknown ones are
counted and logged once, and a handler's exception is contained to its
message.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.geometry.geodesy import LocalFrame
from sitl_mock.enums import (
    REPOSITION_FLAG_CHANGE_MODE,
    DataStream,
    HeadingType,
    MavCmd,
    MavFrame,
    MavResult,
    MissionResult,
    MissionType,
    ModeFlag,
    PlaneMode,
    SpeedType,
)
from sitl_mock.failsafe import Safety
from sitl_mock.faults import FaultPlan
from sitl_mock.fence import FenceStore
from sitl_mock.params import ParamTable
from sitl_mock.telemetry import BUILDERS, DEFAULT_INTERVALS_S, STREAM_GROUPS, GeoState
from sitl_mock.vehicle import MockVehicle

log = logging.getLogger("sitl_mock")

SIGNING_EPOCH_UNIX_S = 1420070400
"""MAVLink 2 signing timestamps count 10 us units from 2015-01-01 00:00:00 UTC."""

IGNORED_TYPES = frozenset(
    {
        "SYSTEM_TIME",
        "RADIO_STATUS",
        "RC_CHANNELS_OVERRIDE",
        "MANUAL_CONTROL",
        "MISSION_ACK",
        "PARAM_VALUE",
        "COMMAND_ACK",
        "SETUP_SIGNING",
        "STATUSTEXT",
        "PING",
        "SET_POSITION_TARGET_GLOBAL_INT",
        "SET_POSITION_TARGET_LOCAL_NED",
    }
)
"""Types a GCS sends that ArduPlane (or the mock) has no answer for."""


def signing_timestamp_now() -> int:
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


class Sink(Protocol):
    """Where a channel's packed bytes go (a TCP client, a UDP peer)."""

    def send_bytes(self, data: bytes) -> None:
        """Queue one packed MAVLink frame."""

    def flush(self) -> None:
        """Hand everything queued to the transport (one write per tick, not per frame)."""


class Channel:
    """One MAVLink output channel of a vehicle: its own sequence numbers and signing state."""

    def __init__(self, sysid: int, link_id: int, signing_key: bytes | None) -> None:
        self.encoder = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
        if signing_key is not None:
            self.encoder.signing.secret_key = signing_key
            self.encoder.signing.sign_outgoing = True
            self.encoder.signing.link_id = link_id
            self.encoder.signing.timestamp = signing_timestamp_now()
        self.sinks: list[Sink] = []
        self.sent = 0

    def send(self, msg: mav.MAVLink_message) -> None:
        if not self.sinks:
            return
        data = msg.pack(self.encoder)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        self.sent += 1
        for sink in self.sinks:
            sink.send_bytes(data)

    def flush(self) -> None:
        for sink in self.sinks:
            sink.flush()


def make_parser(sysid: int, signing_key: bytes | None) -> mav.MAVLink:
    """A fresh receive parser for one peer: robust, and rejecting unsigned frames if signed."""
    parser = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
    parser.robust_parsing = True
    if signing_key is not None:
        parser.signing.secret_key = signing_key
        parser.signing.timestamp = signing_timestamp_now()
        # As ArduPilot: with signing on, only RADIO_STATUS may arrive unsigned.
        parser.signing.allow_unsigned_callback = lambda _mav, msg_id: (
            msg_id == mav.MAVLINK_MSG_ID_RADIO_STATUS
        )
    return parser


Handler = Callable[[Any, Channel], None]


class VehicleLink:
    """The MAVLink face of one `MockVehicle`."""

    def __init__(
        self,
        vehicle: MockVehicle,
        frame: LocalFrame,
        geo: GeoState,
        faults: FaultPlan,
        clock: Callable[[], float],
    ) -> None:
        self.vehicle = vehicle
        self.frame = frame
        self.geo = geo
        self.faults = faults
        self._now_s = clock
        self.channels: list[Channel] = []
        self.intervals_s: dict[int, float] = dict(DEFAULT_INTERVALS_S)
        self._next_due_s: dict[int, float] = dict.fromkeys(self.intervals_s, 0.0)
        self._next_any_due_s = 0.0
        self.counters: Counter[str] = Counter()
        self._warned: set[str] = set()
        self.builders = BUILDERS
        """Message builders by id: the autopilot personality's HEARTBEAT and AUTOPILOT_VERSION."""
        self.fence = FenceStore(clock)
        """The fence list (MAV_MISSION_TYPE_FENCE) and its transfers."""
        self.rally = FenceStore(clock, MissionType.RALLY)
        """The rally points (MAV_MISSION_TYPE_RALLY): where RTL goes."""
        vehicle.rally_points = lambda: self.rally.rally_points(self._to_local)
        self.safety = Safety(vehicle, self.fence, self._to_local, clock)
        """GCS failsafe and fence breaches (`check_safety` each physics step)."""
        self._handlers: dict[str, Handler] = {
            "HEARTBEAT": self._on_heartbeat,
            "MISSION_COUNT": self._on_mission_count,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "MISSION_ITEM_INT": self._on_mission_item,
            "MISSION_ITEM": self._on_mission_item,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "MISSION_REQUEST_INT": self._on_mission_request,
            "MISSION_REQUEST": self._on_mission_request,
            "MISSION_CLEAR_ALL": self._on_mission_clear_all,
            "TIMESYNC": self._on_timesync,
        }

    # -- state ------------------------------------------------------------------------
    @property
    def sysid(self) -> int:
        return self.vehicle.sysid

    @property
    def params(self) -> ParamTable:
        """The parameter table the PARAM_* protocol serves (the vehicle's own here)."""
        return self.vehicle.params

    def _to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        x, y = self.frame.to_local(lat_deg, lon_deg)
        return float(x), float(y)

    def check_safety(self) -> None:
        """One physics step of the fence transfer timers, GCS failsafe and breach check."""
        self.fence.update()
        self.rally.update()
        for text in self.safety.check():
            self.broadcast(
                mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING, text.encode()[:50])
            )

    def silent(self) -> bool:
        """True while the vehicle's links are down (killed or in an outage)."""
        return not self.vehicle.alive or self.faults.link_down(self.vehicle.uav_id, self._now_s())

    def broadcast(self, msg: mav.MAVLink_message) -> None:
        if self.silent():
            return
        for ch in self.channels:
            ch.send(msg)

    def flush(self) -> None:
        """Push queued frames of every channel to the transports (after handling input)."""
        for ch in self.channels:
            ch.flush()

    def _reply(self, channel: Channel, msg: mav.MAVLink_message) -> None:
        if not self.silent():
            channel.send(msg)

    def _build(self, msg_id: int) -> mav.MAVLink_message:
        return self.builders[msg_id](self.vehicle, self.geo, self._now_s())

    # -- telemetry --------------------------------------------------------------------
    def due(self, t_s: float) -> bool:
        """True if some stream is due at simulated time t_s (a cheap check before `pump`)."""
        return t_s + 1e-9 >= self._next_any_due_s

    def pump(self, t_s: float) -> None:
        """Send every stream that is due at simulated time t_s."""
        if self.silent() or not any(ch.sinks for ch in self.channels):
            self._advance_schedule(t_s)
            return
        for msg_id, interval in self.intervals_s.items():
            due = self._next_due_s.get(msg_id, 0.0)
            if interval <= 0 or t_s + 1e-9 < due:
                continue
            # Keep the phase unless we fell more than one interval behind.
            nxt = due + interval
            self._next_due_s[msg_id] = nxt if nxt > t_s else t_s + interval
            msg = self._build(msg_id)
            for ch in self.channels:
                ch.send(msg)
        self._update_next_any()

    def _advance_schedule(self, t_s: float) -> None:
        """Nothing is sent (silent, or nobody listening): move every due stream on."""
        for msg_id, interval in self.intervals_s.items():
            if interval > 0 and t_s + 1e-9 >= self._next_due_s.get(msg_id, 0.0):
                self._next_due_s[msg_id] = t_s + interval
        self._update_next_any()

    def _update_next_any(self) -> None:
        dues = [
            self._next_due_s.get(m, 0.0) for m, interval in self.intervals_s.items() if interval > 0
        ]
        self._next_any_due_s = min(dues) if dues else math.inf

    def set_interval(self, msg_id: int, interval_s: float) -> None:
        """interval_s > 0 streams, 0 stops the message."""
        self.intervals_s[msg_id] = interval_s
        self._next_due_s[msg_id] = self._now_s()
        self._update_next_any()

    # -- receive ----------------------------------------------------------------------
    def receive(self, msg: Any, channel: Channel) -> None:
        """Dispatch one decoded message (or MAVLink_bad_data) from `channel`."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counters["bad_data"] += 1
            return
        if self.silent():
            self.counters["rx_while_silent"] += 1
            return
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.sysid):
            self.counters["other_system"] += 1
            return
        comp = getattr(msg, "target_component", None)
        if comp is not None and comp not in (0, 1) and mtype != "SET_MODE":
            self.counters["other_component"] += 1
            return
        handler = self._handlers.get(mtype)
        if handler is None:
            if mtype in IGNORED_TYPES:
                self.counters["ignored"] += 1
            else:
                self.counters["unknown"] += 1
                if mtype not in self._warned:
                    self._warned.add(mtype)
                    log.warning("vehicle %d: ignoring unhandled message type %s", self.sysid, mtype)
            return
        try:
            handler(msg, channel)
            self.counters["handled"] += 1
        except Exception:
            self.counters["handler_errors"] += 1
            log.exception("vehicle %d: handler for %s failed", self.sysid, mtype)

    # -- commands ---------------------------------------------------------------------
    def _ack(self, channel: Channel, msg: Any, command: int, result: MavResult) -> None:
        self._reply(
            channel,
            mav.MAVLink_command_ack_message(
                command, int(result), 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ),
        )

    def _on_command_long(self, msg: Any, channel: Channel) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        cmd = int(msg.command)
        after: list[mav.MAVLink_message] = []
        try:
            if cmd == MavCmd.DO_REPOSITION:
                # ArduPilot converts position-carrying COMMAND_LONGs to COMMAND_INT (deg -> 1e7).
                lat_e7, lon_e7 = round(p[4] * 1e7), round(p[5] * 1e7)
                result = self._command(
                    cmd, p, MavFrame.GLOBAL_RELATIVE_ALT, lat_e7, lon_e7, p[6], after
                )
            else:
                result = self._command(cmd, p, MavFrame.GLOBAL, 0, 0, p[6], after)
        except (ValueError, OverflowError):
            # NaN or infinite parameters where a number is needed: invalid parameters.
            result, after = MavResult.DENIED, []
        self._ack(channel, msg, cmd, result)
        for m in after:
            self._reply(channel, m)

    def _on_command_int(self, msg: Any, channel: Channel) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, 0.0, 0.0, msg.z)
        cmd = int(msg.command)
        after: list[mav.MAVLink_message] = []
        try:
            result = self._command(cmd, p, int(msg.frame), int(msg.x), int(msg.y), msg.z, after)
        except (ValueError, OverflowError):
            result, after = MavResult.DENIED, []
        self._ack(channel, msg, cmd, result)
        for m in after:
            self._reply(channel, m)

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
        """Execute one command; messages to send after the ACK go into `after`."""
        v = self.vehicle
        if cmd == MavCmd.COMPONENT_ARM_DISARM:
            return v.arm(p[0] >= 0.5, p[1])
        if cmd == MavCmd.DO_SET_MODE:
            if not int(p[0]) & ModeFlag.CUSTOM_MODE_ENABLED:
                return MavResult.DENIED
            return self._set_mode(int(p[1]))
        if cmd in (
            MavCmd.GUIDED_CHANGE_SPEED,
            MavCmd.GUIDED_CHANGE_ALTITUDE,
            MavCmd.GUIDED_CHANGE_HEADING,
        ):
            return self._guided_slew(cmd, p, frame, z)
        if cmd == MavCmd.DO_REPOSITION:
            return self._reposition(p, frame, x, y, z)
        if cmd == MavCmd.DO_CHANGE_SPEED:
            if v.mode != PlaneMode.GUIDED:
                return MavResult.FAILED
            lo, hi = v.params["AIRSPEED_MIN"], v.params["AIRSPEED_MAX"]
            if not lo <= p[1] <= hi:
                return MavResult.FAILED
            v.speed_target_mps = float(p[1])
            return MavResult.ACCEPTED
        if cmd == MavCmd.DO_CHANGE_ALTITUDE:
            alt = self._alt_rel(float(p[0]), int(p[1]))
            if alt is None:
                return MavResult.DENIED
            v.change_altitude(alt, None)
            return MavResult.ACCEPTED
        if cmd == MavCmd.NAV_TAKEOFF:
            # A plain (non-quadplane) ArduPlane has no NAV_TAKEOFF command: use TAKEOFF mode.
            return MavResult.FAILED
        if cmd == MavCmd.NAV_LOITER_UNLIM:
            return self._set_mode(PlaneMode.LOITER)
        if cmd == MavCmd.NAV_RETURN_TO_LAUNCH:
            return self._set_mode(PlaneMode.RTL)
        if cmd == MavCmd.MISSION_START:
            if p[0] != 0 or p[1] != 0:
                return MavResult.DENIED
            return self._set_mode(PlaneMode.AUTO)
        if cmd == MavCmd.SET_MESSAGE_INTERVAL:
            return self._set_message_interval(int(p[0]), float(p[1]))
        if cmd == MavCmd.GET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            interval = self.intervals_s.get(msg_id, 0.0)
            us = int(interval * 1e6) if interval > 0 else (-1 if msg_id in BUILDERS else 0)
            after.append(mav.MAVLink_message_interval_message(msg_id, us))
            return MavResult.ACCEPTED
        if cmd == MavCmd.REQUEST_MESSAGE:
            msg_id = int(p[0])
            if msg_id == mav.MAVLINK_MSG_ID_PARAM_VALUE:
                return MavResult.UNSUPPORTED
            if msg_id not in BUILDERS:
                return MavResult.UNSUPPORTED
            after.append(self._build(msg_id))
            return MavResult.ACCEPTED
        if cmd == MavCmd.REQUEST_AUTOPILOT_CAPABILITIES:
            after.append(self._build(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
            return MavResult.ACCEPTED
        if cmd == MavCmd.GET_HOME_POSITION:
            after.append(self._build(mav.MAVLINK_MSG_ID_HOME_POSITION))
            return MavResult.ACCEPTED
        return MavResult.UNSUPPORTED

    def _set_mode(self, number: int) -> MavResult:
        try:
            mode = PlaneMode(number)
        except ValueError:
            return MavResult.FAILED
        if mode != self.vehicle.mode:  # Plane::set_mode: the mode it is in is not re-entered
            self.vehicle.set_mode(mode)
        return MavResult.ACCEPTED

    def _guided_slew(self, cmd: int, p: tuple[float, ...], frame: int, z: float) -> MavResult:
        """MAV_CMD_GUIDED_CHANGE_* with ArduPlane's meanings (handle_command_int_guided_slew)."""
        v = self.vehicle
        if v.mode != PlaneMode.GUIDED:
            return MavResult.FAILED
        if cmd == MavCmd.GUIDED_CHANGE_SPEED:
            if int(p[0]) != SpeedType.AIRSPEED:
                return MavResult.DENIED
            lo, hi = v.params["AIRSPEED_MIN"], v.params["AIRSPEED_MAX"]
            if not lo <= p[1] <= hi:
                return MavResult.FAILED
            v.speed_target_mps = float(p[1])
            return MavResult.ACCEPTED
        if cmd == MavCmd.GUIDED_CHANGE_ALTITUDE:
            if z in (-1.0, 0.0):
                return MavResult.DENIED
            alt = self._alt_rel(float(z), frame)
            if alt is None:
                return MavResult.DENIED
            # param3 is the climb rate; 0 means "as fast as you can".
            v.change_altitude(alt, abs(p[2]) if p[2] != 0 else None)
            return MavResult.ACCEPTED
        # GUIDED_CHANGE_HEADING: param1 heading type, param2 course deg, param3 lateral accel.
        if not 0.0 <= p[1] < 360.0:
            return MavResult.DENIED
        kind = int(p[0])
        if kind == HeadingType.DEFAULT:
            v.clear_heading()
            return MavResult.ACCEPTED
        if kind not in (HeadingType.COURSE_OVER_GROUND, HeadingType.HEADING):
            return MavResult.DENIED
        v.change_heading(float(p[1]), float(p[2]) if math.isfinite(p[2]) else 0.0)
        return MavResult.ACCEPTED

    def _alt_rel(self, alt_m: float, frame: int) -> float | None:
        """An altitude in `frame` -> metres above home (flat terrain), or None if unusable."""
        if not math.isfinite(alt_m):
            return None
        if frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
            return alt_m - self.geo.home_alt_amsl_m
        if frame in (
            MavFrame.GLOBAL_RELATIVE_ALT,
            MavFrame.GLOBAL_RELATIVE_ALT_INT,
            MavFrame.GLOBAL_TERRAIN_ALT,
            MavFrame.GLOBAL_TERRAIN_ALT_INT,
        ):
            return alt_m
        return None

    def _reposition(self, p: tuple[float, ...], frame: int, x: int, y: int, z: float) -> MavResult:
        """DO_REPOSITION (handle_command_int_do_reposition): go to the point, loiter there."""
        v = self.vehicle
        if not (-900_000_000 <= x <= 900_000_000 and -1_800_000_000 <= y <= 1_800_000_000):
            return MavResult.DENIED
        alt = self._alt_rel(float(z), frame)
        if alt is None:
            return MavResult.DENIED
        if not (int(p[1]) & REPOSITION_FLAG_CHANGE_MODE or v.mode == PlaneMode.GUIDED):
            return MavResult.FAILED
        if x == 0 and y == 0:
            px, py = v.x_m, v.y_m
        else:
            lx, ly = self.frame.to_local(x / 1e7, y / 1e7)
            px, py = float(lx), float(ly)
        radius = float(p[2]) if math.isfinite(p[2]) and p[2] > 0 else None
        if not (math.isfinite(px) and math.isfinite(py)):
            return MavResult.DENIED
        ccw = None if math.isnan(p[3]) or p[3] == 0 else True
        if v.mode != PlaneMode.GUIDED:
            v.set_mode(PlaneMode.GUIDED)
        v.guided_point(px, py, alt, radius, ccw)
        return MavResult.ACCEPTED

    def _set_message_interval(self, msg_id: int, interval_us: float) -> MavResult:
        if msg_id not in BUILDERS:
            return MavResult.FAILED
        if interval_us < 0:
            self.set_interval(msg_id, 0.0)
        elif interval_us == 0:
            self.set_interval(msg_id, DEFAULT_INTERVALS_S.get(msg_id, 0.0))
        else:
            self.set_interval(msg_id, interval_us / 1e6)
        return MavResult.ACCEPTED

    # -- messages ---------------------------------------------------------------------
    def _on_set_mode(self, msg: Any, channel: Channel) -> None:
        if msg.target_system != self.sysid:
            self.counters["other_system"] += 1
            return
        if not int(msg.base_mode) & ModeFlag.CUSTOM_MODE_ENABLED:
            result = MavResult.DENIED
        else:
            result = self._set_mode(int(msg.custom_mode))
        # ArduPilot acks the SET_MODE *message* with a COMMAND_ACK whose command is 11.
        self._ack(channel, msg, mav.MAVLINK_MSG_ID_SET_MODE, result)

    def _param_value(self, index: int) -> mav.MAVLink_message:
        name, value, ptype = self.params.entry(index)
        return mav.MAVLink_param_value_message(
            name.encode("ascii"), value, int(ptype), len(self.params), index
        )

    def _on_param_request_list(self, msg: Any, channel: Channel) -> None:
        for i in range(len(self.params)):
            self._reply(channel, self._param_value(i))

    def _on_param_request_read(self, msg: Any, channel: Channel) -> None:
        params = self.params
        if msg.param_index >= 0:
            if msg.param_index < len(params):
                self._reply(channel, self._param_value(int(msg.param_index)))
            return
        name = _param_name(msg.param_id)
        if name in params:
            self._reply(channel, self._param_value(params.index_of(name)))

    def _on_param_set(self, msg: Any, channel: Channel) -> None:
        params = self.params
        name = _param_name(msg.param_id)
        if name not in params or not math.isfinite(msg.param_value):
            return  # ArduPilot ignores unknown names silently
        params.set(name, float(msg.param_value))
        # ArduPilot announces the new value on every channel.
        self.broadcast(self._param_value(params.index_of(name)))

    def _on_request_data_stream(self, msg: Any, channel: Channel) -> None:
        stream = int(msg.req_stream_id)
        rate_hz = int(msg.req_message_rate)
        groups = list(STREAM_GROUPS) if stream == DataStream.ALL else [stream]
        interval = 1.0 / rate_hz if msg.start_stop and rate_hz > 0 else 0.0
        for group in groups:
            for msg_id in STREAM_GROUPS.get(group, ()):
                self.set_interval(msg_id, interval)

    def _on_heartbeat(self, msg: Any, channel: Channel) -> None:
        self.safety.heard(msg.get_srcSystem())

    def _store(self, msg: Any) -> FenceStore | None:
        """The fence or rally list a mission-protocol message is about (None: the mission)."""
        kind = int(getattr(msg, "mission_type", 0))
        if kind == MissionType.FENCE:
            return self.fence
        return self.rally if kind == MissionType.RALLY else None

    def _replier(self, channel: Channel) -> Callable[[Any], None]:
        return lambda m: self._reply(channel, m)

    def _on_mission_count(self, msg: Any, channel: Channel) -> None:
        store = self._store(msg)
        if store is not None:
            store.on_count(msg, self._replier(channel))
            return
        # Mission and rally upload is not supported by the mock: out of scope.
        self._reply(
            channel,
            mav.MAVLink_mission_ack_message(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                int(MissionResult.UNSUPPORTED),
                int(getattr(msg, "mission_type", 0)),
            ),
        )

    def _on_mission_item(self, msg: Any, channel: Channel) -> None:
        v = self.vehicle
        mission_type = int(getattr(msg, "mission_type", 0))
        store = self._store(msg)
        if store is not None:
            store.on_item(msg, self._replier(channel))
            return
        if msg.current not in (2, 3):
            # Mission upload is not supported by the mock: a mission is out of scope.
            result = MissionResult.UNSUPPORTED
        elif msg.current == 2 and v.mode != PlaneMode.GUIDED:
            result = MissionResult.ERROR  # ArduPlane takes guided points only in GUIDED
        else:
            result = self._guided_item(msg)
        self._reply(
            channel,
            mav.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), int(result), mission_type
            ),
        )

    def _guided_item(self, msg: Any) -> MissionResult:
        v = self.vehicle
        if msg.get_type() == "MISSION_ITEM_INT":
            lat, lon = msg.x / 1e7, msg.y / 1e7
        else:
            lat, lon = float(msg.x), float(msg.y)
        alt = self._alt_rel(float(msg.z), int(msg.frame))
        if alt is None or not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return MissionResult.ERROR
        if msg.current == 3:
            v.change_altitude(alt, None)
            return MissionResult.ACCEPTED
        lx, ly = self.frame.to_local(lat, lon)
        v.guided_point(float(lx), float(ly), alt, None, None)
        return MissionResult.ACCEPTED

    def _on_mission_request_list(self, msg: Any, channel: Channel) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        store = self._store(msg)
        if store is not None:
            store.on_request_list(msg, self._replier(channel))
            return
        # ArduPilot's mission always holds home as item 0; the mock's rally list is empty.
        count = 1 if mission_type == 0 else 0
        self._reply(
            channel,
            mav.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), count, mission_type
            ),
        )

    def _on_mission_request(self, msg: Any, channel: Channel) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        store = self._store(msg)
        if store is not None:
            store.on_request(msg, self._replier(channel))
            return
        if msg.seq != 0 or mission_type != 0:
            self._reply(
                channel,
                mav.MAVLink_mission_ack_message(
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                    int(MissionResult.ERROR),
                    mission_type,
                ),
            )
            return
        g = self.geo
        self._reply(
            channel,
            mav.MAVLink_mission_item_int_message(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                0,
                int(MavFrame.GLOBAL),
                int(MavCmd.NAV_WAYPOINT),
                0,
                1,
                0.0,
                0.0,
                0.0,
                0.0,
                round(g.home_lat_deg * 1e7),
                round(g.home_lon_deg * 1e7),
                g.home_alt_amsl_m,
                0,
            ),
        )

    def _on_mission_clear_all(self, msg: Any, channel: Channel) -> None:
        store = self._store(msg)
        if store is not None:
            store.items = []
        self._reply(
            channel,
            mav.MAVLink_mission_ack_message(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                int(MissionResult.ACCEPTED),
                int(getattr(msg, "mission_type", 0)),
            ),
        )

    def _on_timesync(self, msg: Any, channel: Channel) -> None:
        if msg.tc1 == 0:
            now_ns = int(self._now_s() * 1e9)
            self._reply(channel, mav.MAVLink_timesync_message(now_ns, msg.ts1))


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]
