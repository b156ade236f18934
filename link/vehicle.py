"""One vehicle as the ground station sees it: state from telemetry, liveness, a command sender.

`Vehicle` is fed every frame its `MavConnection` routes to its system id
(`handle_message`) and keeps:

- `state` — a frozen `VehicleState` snapshot: local position (metres, via
  `link.geo`), altitude above home, course and ground speed, airspeed, bank,
  flight mode (the autopilot's custom_mode), armed, landed state, and the
  vehicle's own clock `time_boot_ms`;
- liveness — HEARTBEAT tracking with `lost` / `rejoined` events (below);
- `commands` — a `link.commands.CommandSender` for COMMAND_LONG/INT, params
  and message intervals.

Dispatch is a dict from message type to handler (STYLE item 10): known but
irrelevant types are ignored silently, an unknown type is logged once, and a
handler that raises is contained to that message.

Time and liveness
-----------------
The mission clock is the vehicles' own clock (DESIGN §2), and a simulator may
run it N times faster than the wall. A silent vehicle's clock cannot be read,
so "silent for heartbeat_timeout_s" is judged on the *host monotonic clock
scaled by the vehicle's clock rate*: every message carrying `time_boot_ms`
updates a rate estimate (vehicle seconds per host second, measured over >= 1 s
of host time and smoothed), and

    silence_s = (host_now - host_time_of_last_heartbeat) * clock_rate

is compared with `heartbeat_timeout_s`. For a real aircraft the rate is 1.0;
for `uavplan-mock --speedup 10` it is ~10, so a 3 s timeout is 0.3 s of wall
time. Until a rate is measured it is 1.0 (conservative: slower to declare a
loss, never faster). `vehicle_time_s()` extrapolates the vehicle clock the same
way, and events are stamped with it. `check_liveness()` is called by
`link.hub.LinkHub`'s watchdog; it is a pure function of the clock passed in, so
tests drive it with a fake clock.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from link.codec import dialect
from link.commands import CommandSender
from link.geo import GeoFrame

log = logging.getLogger(__name__)

Clock = Callable[[], float]
Listener = Callable[[Any], None]
POSITIONS_KEPT = 4096
"""Position reports a Vehicle keeps for `take_positions` (800 s of vehicle time at 5 Hz)."""


class EventKind(StrEnum):
    """What happened to a vehicle."""

    FIRST_HEARTBEAT = "first_heartbeat"
    LOST = "lost"
    REJOINED = "rejoined"
    MODE_CHANGED = "mode_changed"


@dataclass(frozen=True)
class VehicleEvent:
    """A liveness or mode event, as delivered on `LinkHub.events`."""

    system_id: int
    kind: EventKind
    vehicle_time_s: float
    """The vehicle's clock (extrapolated when it is silent), seconds since its boot."""
    host_time_s: float
    """Host monotonic clock, seconds."""
    silence_s: float = 0.0
    """For LOST/REJOINED: vehicle-clock seconds since the previous heartbeat."""
    mode: int | None = None
    """For MODE_CHANGED: the new custom_mode."""
    previous_mode: int | None = None


@dataclass(frozen=True)
class VehicleState:
    """What telemetry says about one vehicle (NaN / None where not yet known)."""

    system_id: int
    x_m: float = math.nan
    """East of the mission origin, metres."""
    y_m: float = math.nan
    """North of the mission origin, metres."""
    alt_m: float = math.nan
    """Altitude above home (GLOBAL_POSITION_INT.relative_alt), metres."""
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    course_deg: float = math.nan
    """Course over ground, compass degrees [0, 360) (from velocity; heading when slow)."""
    groundspeed_mps: float = math.nan
    airspeed_mps: float = math.nan
    bank_deg: float = math.nan
    """Roll angle, degrees, positive = right wing down."""
    mode: int | None = None
    """The autopilot's custom_mode from HEARTBEAT (ArduPlane mode number)."""
    armed: bool = False
    landed_state: int | None = None
    """MAV_LANDED_STATE from EXTENDED_SYS_STATE, if the vehicle sends it."""
    time_boot_ms: int | None = None
    """The vehicle's clock at its latest timestamped message, ms."""
    position_host_time_s: float = math.nan
    """Host monotonic time the latest position arrived."""
    heartbeats: int = 0
    alive: bool = False

    @property
    def has_position(self) -> bool:
        return not math.isnan(self.x_m)


class _ClockEstimate:
    """Vehicle-clock rate from (host time, time_boot_ms) samples over a sliding window.

    rate = (newest tb - oldest tb) / (newest host - oldest host) over the last
    `window_s` host seconds (at least `min_span_s`): a receive delay moves only
    the window's ends, so a 0.2 s hiccup costs a few percent, not a spike.
    """

    def __init__(self, window_s: float = 5.0, min_span_s: float = 1.0) -> None:
        self.rate = 1.0
        self.measured = False
        self.window_s = window_s
        self.min_span_s = min_span_s
        self.last_host_s = math.nan
        self.last_tb_ms: int | None = None
        self._samples: deque[tuple[float, int]] = deque()

    def update(self, host_s: float, tb_ms: int) -> None:
        if self.last_tb_ms is not None and tb_ms + 5000 < self.last_tb_ms:
            self._samples.clear()  # the vehicle rebooted: its clock restarted
        elif self.last_tb_ms is not None and tb_ms < self.last_tb_ms:
            return  # reordered sample (UDP): keep the newest
        self.last_host_s, self.last_tb_ms = host_s, tb_ms
        if self._samples and host_s - self._samples[-1][0] < 0.05:
            return  # enough samples; keep the window short
        self._samples.append((host_s, tb_ms))
        while len(self._samples) > 2 and host_s - self._samples[1][0] >= self.window_s:
            self._samples.popleft()
        h0, t0 = self._samples[0]
        span = host_s - h0
        if span >= self.min_span_s:
            self.rate = min(max((tb_ms - t0) / 1000.0 / span, 0.01), 1000.0)
            self.measured = True

    def vehicle_time_s(self, host_s: float) -> float:
        if self.last_tb_ms is None:
            return math.nan
        return self.last_tb_ms / 1000.0 + (host_s - self.last_host_s) * self.rate


_IGNORED = frozenset(
    {
        "GPS_RAW_INT",
        "SYS_STATUS",
        "SYSTEM_TIME",
        "AUTOPILOT_VERSION",
        "TIMESYNC",
        "PARAM_VALUE",
        "COMMAND_ACK",
        "MISSION_ACK",
        "MISSION_CURRENT",
        "MISSION_COUNT",
        "MISSION_REQUEST",
        "MISSION_REQUEST_INT",
        "MISSION_ITEM_REACHED",
        "NAV_CONTROLLER_OUTPUT",
        "RAW_IMU",
        "SCALED_IMU",
        "SCALED_IMU2",
        "SCALED_PRESSURE",
        "SERVO_OUTPUT_RAW",
        "RC_CHANNELS",
        "POWER_STATUS",
        "MEMINFO",
        "BATTERY_STATUS",
        "EKF_STATUS_REPORT",
        "AHRS",
        "AHRS2",
        "HWSTATUS",
        "WIND",
        "TERRAIN_REPORT",
        "VIBRATION",
        "POSITION_TARGET_GLOBAL_INT",
        "LOCAL_POSITION_NED",
        "ESTIMATOR_STATUS",
        "GPS_GLOBAL_ORIGIN",
        "BAD_DATA",
    }
)
"""Messages a vehicle sends that carry nothing this layer uses (listeners may still see them)."""


class Vehicle:
    """The GCS-side model of one vehicle behind a `MavConnection`."""

    def __init__(
        self,
        system_id: int,
        conn: Any,
        frame: GeoFrame,
        *,
        component_id: int = 1,
        heartbeat_timeout_s: float = 3.0,
        command_timeout_s: float = 1.0,
        command_retries: int = 5,
        on_event: Callable[[VehicleEvent], None] | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.frame = frame
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self._conn = conn
        self._clock = clock
        self._on_event = on_event
        self._listeners: dict[str, list[Listener]] = {}
        self._taps: list[Callable[[bool, Any], None]] = []
        self._waiters: list[
            tuple[Callable[[VehicleState], bool], asyncio.Future[VehicleState]]
        ] = []
        self._warned: set[str] = set()
        self._time = _ClockEstimate()
        self._last_hb_host_s = math.nan
        self._alive = False
        self._ever = False
        self._s: dict[str, Any] = {"system_id": system_id}
        self._dirty = False
        self._state = VehicleState(system_id)
        self.home_alt_amsl_m: float | None = None
        self._positions: deque[tuple[float, float, float]] = deque(maxlen=POSITIONS_KEPT)
        self.events: list[VehicleEvent] = []
        """Every event this vehicle produced, in order (also sent to `on_event`)."""
        self.handler_errors = 0
        self.commands = CommandSender(
            self, timeout_s=command_timeout_s, retries=command_retries, clock=clock
        )
        self._handlers: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "GLOBAL_POSITION_INT": self._on_global_position,
            "VFR_HUD": self._on_vfr_hud,
            "ATTITUDE": self._on_attitude,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "HOME_POSITION": self._on_home,
            "STATUSTEXT": self._on_statustext,
        }
        conn.attach(system_id, self.handle_message)

    # ---- what other parts use ------------------------------------------------

    @property
    def mav(self) -> Any:
        """Message builders (`mav.command_long_encode(...)` etc.)."""
        return self._conn.mav

    @property
    def gcs_system_id(self) -> int:
        return int(self._conn.system_id)

    @property
    def state(self) -> VehicleState:
        """The latest telemetry snapshot."""
        return self._state

    def take_positions(self) -> list[tuple[float, float, float]]:
        """(boot_s, x_m, y_m) of every position report since the last call, oldest first.

        `state` holds only the latest report; a consumer that wakes up late (a loaded
        host, a long planning cycle) still sees every position the vehicle reported,
        each with the vehicle's own time (GLOBAL_POSITION_INT.time_boot_ms). At most
        POSITIONS_KEPT are kept between calls (the oldest go first).
        """
        out = list(self._positions)
        self._positions.clear()
        return out

    @property
    def alive(self) -> bool:
        """Heard a heartbeat within heartbeat_timeout_s (vehicle clock)."""
        return self._alive

    @property
    def clock_rate(self) -> float:
        """Vehicle-clock seconds per host second (1.0 until measured)."""
        return self._time.rate

    def vehicle_time_s(self) -> float:
        """The vehicle's clock now, extrapolated from its last timestamp; NaN before any."""
        return self._time.vehicle_time_s(self._clock())

    @property
    def connection(self) -> Any:
        """The `MavConnection` this vehicle is reached through."""
        return self._conn

    def send(self, msg: Any) -> None:
        """Send a message toward this vehicle (never blocks)."""
        self._conn.send(msg, self.system_id)
        for tap in tuple(self._taps):
            self._call_tap(tap, True, msg)

    def add_tap(self, tap: Callable[[bool, Any], None]) -> Callable[[], None]:
        """Call `tap(outgoing, msg)` for every frame to (True) or from (False) this vehicle.

        `msg.get_msgbuf()` is the frame's wire bytes (signature included), which is
        what a .tlog records. Returns a remover.
        """
        self._taps.append(tap)

        def remove() -> None:
            if tap in self._taps:
                self._taps.remove(tap)

        return remove

    def _call_tap(self, tap: Callable[[bool, Any], None], outgoing: bool, msg: Any) -> None:
        try:
            tap(outgoing, msg)
        except Exception:
            self.handler_errors += 1
            log.exception("vehicle %d: tap failed", self.system_id)

    def add_listener(self, msg_type: str, listener: Listener) -> Callable[[], None]:
        """Call `listener(msg)` for every `msg_type` frame from this vehicle; returns a remover."""
        lst = self._listeners.setdefault(msg_type, [])
        lst.append(listener)

        def remove() -> None:
            if listener in lst:
                lst.remove(listener)

        return remove

    async def wait_until(
        self, predicate: Callable[[VehicleState], bool], timeout_s: float
    ) -> VehicleState:
        """The first state (now or after a future message) for which `predicate` holds.

        `timeout_s` is host seconds; raises `TimeoutError` when it expires.
        """
        if predicate(self._state):
            return self._state
        fut: asyncio.Future[VehicleState] = asyncio.get_running_loop().create_future()
        entry = (predicate, fut)
        self._waiters.append(entry)
        try:
            async with asyncio.timeout(timeout_s):
                return await fut
        finally:
            if entry in self._waiters:
                self._waiters.remove(entry)

    async def wait_heartbeat(self, timeout_s: float) -> VehicleState:
        """Wait until this vehicle's autopilot has sent a heartbeat and is alive."""
        return await self.wait_until(lambda s: s.alive and s.mode is not None, timeout_s)

    def check_liveness(self) -> VehicleEvent | None:
        """Declare the vehicle lost if its heartbeat is overdue; returns the event if so."""
        if not self._alive:
            return None
        now = self._clock()
        silence = (now - self._last_hb_host_s) * self._time.rate
        if silence < self.heartbeat_timeout_s:
            return None
        self._alive = False
        self._set(alive=False)
        self._publish()
        ev = self._event(EventKind.LOST, now, silence_s=silence)
        log.warning(
            "vehicle %d lost: no heartbeat for %.1f s (vehicle clock)", self.system_id, silence
        )
        return ev

    def silence_s(self) -> float:
        """Vehicle-clock seconds since the last heartbeat (inf before the first)."""
        if math.isnan(self._last_hb_host_s):
            return math.inf
        return (self._clock() - self._last_hb_host_s) * self._time.rate

    # ---- receive path -----------------------------------------------------------

    def handle_message(self, msg: Any) -> None:
        """Entry point for every frame from this system id (called by the connection)."""
        for tap in tuple(self._taps):
            self._call_tap(tap, False, msg)
        mtype = msg.get_type()
        handler = self._handlers.get(mtype)
        try:
            if handler is not None:
                handler(msg)
            elif (
                mtype not in _IGNORED and mtype not in self._listeners and mtype not in self._warned
            ):
                self._warned.add(mtype)
                log.warning(
                    "vehicle %d: ignoring message type %s (said once)", self.system_id, mtype
                )
            tb = getattr(msg, "time_boot_ms", None)
            if isinstance(tb, int) and msg.get_srcComponent() == self.component_id:
                self._time.update(self._clock(), tb)
                if self._s.get("time_boot_ms") is None or tb >= self._s["time_boot_ms"]:
                    self._set(time_boot_ms=tb)
        except Exception:
            self.handler_errors += 1
            log.exception("vehicle %d: handler for %s failed", self.system_id, mtype)
        for listener in tuple(self._listeners.get(mtype, ())):
            try:
                listener(msg)
            except Exception:
                self.handler_errors += 1
                log.exception("vehicle %d: listener for %s failed", self.system_id, mtype)
        self._publish()

    def _set(self, **values: Any) -> None:
        self._s.update(values)
        self._dirty = True

    def _publish(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        self._state = VehicleState(**self._s)
        if self._waiters:
            for pred, fut in tuple(self._waiters):
                if not fut.done():
                    try:
                        if pred(self._state):
                            fut.set_result(self._state)
                    except Exception as exc:
                        fut.set_exception(exc)

    def _event(self, kind: EventKind, host_s: float, **extra: Any) -> VehicleEvent:
        ev = VehicleEvent(self.system_id, kind, self._time.vehicle_time_s(host_s), host_s, **extra)
        self.events.append(ev)
        if self._on_event is not None:
            self._on_event(ev)
        return ev

    def _on_heartbeat(self, msg: Any) -> None:
        if (
            msg.get_srcComponent() != self.component_id
            or msg.autopilot == dialect.MAV_AUTOPILOT_INVALID
        ):
            return  # a GCS, camera or companion computer on the same system id
        now = self._clock()
        silence = (
            math.inf
            if math.isnan(self._last_hb_host_s)
            else (now - self._last_hb_host_s) * self._time.rate
        )
        self._last_hb_host_s = now
        mode = int(msg.custom_mode)
        previous = self._s.get("mode")
        armed = bool(msg.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED)
        self._set(mode=mode, armed=armed, heartbeats=self._s.get("heartbeats", 0) + 1, alive=True)
        if not self._ever:
            self._ever = self._alive = True
            self._publish()
            self._event(EventKind.FIRST_HEARTBEAT, now)
        elif not self._alive:
            self._alive = True
            self._publish()
            log.warning("vehicle %d rejoined after %.1f s of silence", self.system_id, silence)
            self._event(EventKind.REJOINED, now, silence_s=silence)
        if previous is not None and previous != mode:
            self._publish()
            self._event(EventKind.MODE_CHANGED, now, mode=mode, previous_mode=previous)

    def _on_global_position(self, msg: Any) -> None:
        lat, lon = msg.lat / 1e7, msg.lon / 1e7
        x, y = self.frame.to_local(lat, lon)
        self._positions.append((msg.time_boot_ms / 1000.0, x, y))
        vn, ve = msg.vx / 100.0, msg.vy / 100.0
        speed = math.hypot(vn, ve)
        if speed > 0.5:
            course = math.degrees(math.atan2(ve, vn)) % 360.0
        elif msg.hdg != 65535:
            course = msg.hdg / 100.0
        else:
            course = math.nan
        self._set(
            x_m=x,
            y_m=y,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=msg.relative_alt / 1000.0,
            course_deg=course,
            groundspeed_mps=speed,
            position_host_time_s=self._clock(),
        )

    def _on_vfr_hud(self, msg: Any) -> None:
        self._set(airspeed_mps=float(msg.airspeed))

    def _on_attitude(self, msg: Any) -> None:
        self._set(bank_deg=math.degrees(msg.roll))

    def _on_extended_sys_state(self, msg: Any) -> None:
        self._set(landed_state=int(msg.landed_state))

    def _on_home(self, msg: Any) -> None:
        self.home_alt_amsl_m = msg.altitude / 1000.0

    def _on_statustext(self, msg: Any) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        log.info("vehicle %d says: %s", self.system_id, text.rstrip("\x00"))
