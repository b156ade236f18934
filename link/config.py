"""fleet.yaml -> validated pydantic models (DESIGN §6).

```yaml
mission: scenarios/scenario-1.yaml   # relative to this file, or absolute
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}   # optional; overrides the scenario's
gcs: {system_id: 255, heartbeat_timeout_s: 3.0, signing_key_hex: null}
vehicles:
  - {id: 1, connection: "tcp:127.0.0.1:5760", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 150}
```

Extensions (all optional, defaults shown in the models): per-vehicle
`system_id` (defaults to `id`), `signing_key_hex`, `guidance`
(`heading` = MAV_CMD_GUIDED_CHANGE_HEADING, `reposition` = DO_REPOSITION to a
look-ahead point, `offboard` = streamed position setpoints, px4-plane only; the default
is `heading` on ArduPlane and `offboard` on PX4), `lookahead_s`, `on_exit` (`loiter` | `rtl`),
`yield_on_mode_change`, `turn_radius_m`, `effective_bank_deg`,
`calibrate_turn`, `parameters` (set at start-up); gcs `component_id`,
`allow_unsigned`, `command_timeout_s`, `command_retries`; fleet-level `fence:`
and `failsafe:` (what the autopilot is told at start-up so that it knows the
zones and acts when the GCS falls silent; both on by default, see `FenceConfig`
and `FailsafeConfig`), each of which a vehicle may replace with its own
`fence:` / `failsafe:` section.

`load_fleet(path)` raises `ConfigError` (a `LinkError`) whose message is one
line naming the file and the field; `uavplan-gcs` prints it and exits 2.

Turn radius for the planner (`VehicleConfig.planner_turn_radius_m`), in order:
a radius measured by the start-up calibration turn, unless it is below the ideal
radius at `max_bank_deg` (which no vehicle keeping the bank limit flies, so the
measurement is wrong); else `turn_radius_m`; else
the ideal radius at `effective_bank_deg`; else the effective radius of the
ArduPlane-like model at `max_bank_deg` (`link.turning`) — never the ideal
Dubins radius at the bank limit, which real ArduPlane cannot fly.
"""

from __future__ import annotations

import math
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from link.codec import signing_key_from_hex
from link.errors import ConfigError, LinkError
from link.transport import parse_connection
from link.turning import predicted_turn_radius_m
from planner.geometry.geodesy import Origin
from planner.units import min_turn_radius_m

_STRICT = ConfigDict(extra="forbid", frozen=True)


def _check_key(value: str | None) -> str | None:
    if value is None:
        return None
    try:
        signing_key_from_hex(value)
    except LinkError as exc:
        raise ValueError(str(exc)) from exc
    return value.strip().lower()


class GuidanceMode(StrEnum):
    """How course commands reach the autopilot."""

    HEADING = "heading"
    """MAV_CMD_GUIDED_CHANGE_HEADING (43002) with the bank-derived lateral-acceleration limit."""
    REPOSITION = "reposition"
    """MAV_CMD_DO_REPOSITION (192) to a look-ahead point on the planned path."""
    OFFBOARD = "offboard"
    """px4-plane only: SET_POSITION_TARGET_GLOBAL_INT setpoints (the look-ahead point)
    streamed at OFFBOARD_HZ of the vehicle's clock, in PX4's OFFBOARD mode."""


DEFAULT_GUIDANCE: dict[str, GuidanceMode] = {
    "ardupilot-plane": GuidanceMode.HEADING,
    "px4-plane": GuidanceMode.OFFBOARD,
}
"""`guidance` when a vehicle entry gives none, per autopilot (docs/px4.md: on PX4 SITL
OFFBOARD setpoints track a Dubins path to 3.4 m (p95) where DO_REPOSITION points stray 59 m)."""
DEFAULT_LOOKAHEAD_S: dict[GuidanceMode, float] = {
    GuidanceMode.HEADING: 8.0,
    GuidanceMode.REPOSITION: 8.0,
    GuidanceMode.OFFBOARD: 3.0,
}
"""`lookahead_s` when a vehicle entry gives none, per guidance (OFFBOARD: measured best of
3, 5 and 8 s on PX4 SITL, docs/px4.md)."""


class OnExit(StrEnum):
    """What a vehicle is told to do when the mission ends."""

    LOITER = "loiter"
    RTL = "rtl"


class FenceAction(StrEnum):
    """What ArduPlane does when it finds itself inside a fence (FENCE_ACTION).

    ArduPlane's fence is a reaction, not an avoidance: `Plane::fence_check` sees a
    breach only once the aircraft is inside an exclusion circle, and then acts.
    No action steers around a zone: `rtl` and `guided` fly straight toward home
    (or the fence return point) from where the breach happened.
    """

    REPORT = "report"
    """FENCE_ACTION 0: record and announce the breach, change nothing."""
    RTL = "rtl"
    """FENCE_ACTION 1: switch to RTL (home or the nearest rally point)."""
    GUIDED = "guided"
    """FENCE_ACTION 6: switch to GUIDED toward the fence return point (home without one)."""


FENCE_ACTION_VALUES: dict[FenceAction, int] = {
    FenceAction.REPORT: 0,
    FenceAction.RTL: 1,
    FenceAction.GUIDED: 6,
}
"""FENCE_ACTION parameter values (AC_Fence's AC_FENCE_ACTION_*)."""


class ShortAction(StrEnum):
    """FS_SHORT_ACTN: ArduPlane's short failsafe, which only RC loss starts.

    `Plane::check_short_failsafe` runs the short failsafe on `failsafe.rc_failsafe`
    alone; a silent GCS goes straight to the long failsafe (FS_LONG_TIMEOUT).
    """

    BEST_GUESS = "best-guess"
    """0: CIRCLE, or no change when already in AUTO, GUIDED or LOITER."""
    CIRCLE = "circle"
    """1: CIRCLE whatever the mode."""
    GLIDE = "glide"
    """2: glide (FBWA at zero throttle)."""
    DISABLED = "disabled"
    """3: no short failsafe."""
    FBWB = "fbwb"
    """4: FBWB (wings level, altitude held)."""


SHORT_ACTION_VALUES: dict[ShortAction, int] = {
    ShortAction.BEST_GUESS: 0,
    ShortAction.CIRCLE: 1,
    ShortAction.GLIDE: 2,
    ShortAction.DISABLED: 3,
    ShortAction.FBWB: 4,
}


class LongAction(StrEnum):
    """FS_LONG_ACTN: what ArduPlane does after FS_LONG_TIMEOUT without the GCS (or RC).

    From GUIDED (`Plane::failsafe_long_on_event`), value 0 "continue" keeps the
    guided course: the fly-away this section exists to prevent, so it is refused.
    """

    RTL = "rtl"
    """1: RTL: climb to RTL_ALTITUDE, fly straight home (or to the nearest rally point), loiter."""
    GLIDE = "glide"
    """2: glide to the ground where it is."""
    PARACHUTE = "parachute"
    """3: release the parachute (needs one configured)."""
    AUTO = "auto"
    """4: fly the uploaded AUTO mission (uavplan uploads none)."""
    AUTOLAND = "autoland"
    """5: AUTOLAND where the firmware has it, else RTL."""


LONG_ACTION_VALUES: dict[LongAction, int] = {
    LongAction.RTL: 1,
    LongAction.GLIDE: 2,
    LongAction.PARACHUTE: 3,
    LongAction.AUTO: 4,
    LongAction.AUTOLAND: 5,
}


class FenceConfig(BaseModel):
    """`fence:` — the forbidden zones uploaded to the autopilot as exclusion circles.

    At start-up the strategy uploads one MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION per
    scenario zone through the mission protocol (MAV_MISSION_TYPE_FENCE), reads the
    fence back and compares it with what it sent (a mismatch fails start-up), then
    sets FENCE_TYPE = 4 (polygon fences, which hold the exclusion circles; the
    home-centred circle and altitude fences stay off), FENCE_ACTION and FENCE_ENABLE = 1.
    At a clean end the parameters get their previous values back; the circles
    stay on the autopilot, inert unless its owner enables the fence.
    """

    model_config = _STRICT
    enabled: bool = True
    """Upload the zones and enable the fence (false: leave the autopilot's fence alone)."""
    action: FenceAction = FenceAction.RTL
    """FENCE_ACTION at a breach (see `FenceAction`)."""
    margin_m: float = Field(default=0.0, ge=0)
    """Added to every zone's radius in the uploaded circle, metres (0: the fence is the zones)."""


class FailsafeConfig(BaseModel):
    """`failsafe:` — ArduPlane's GCS failsafe, so that a silent GCS is never a fly-away.

    Sets MAV_GCS_SYSID (SYSID_MYGCS before ArduPilot 4.7) to `gcs.system_id`,
    FS_SHORT_ACTN, FS_SHORT_TIMEOUT, FS_LONG_ACTN, FS_LONG_TIMEOUT, then
    FS_GCS_ENABL = 1 (heartbeat). Once the autopilot has heard the GCS, heartbeat
    silence for `long_timeout_s` (vehicle clock) starts `long_action`: from
    GUIDED, RTL by default. There is no CIRCLE before it: ArduPlane's short
    failsafe belongs to RC loss only (`short_action` is what a real aircraft does
    when its RC link drops). RTL flies straight home and knows nothing of the
    exclusion circles: an aircraft whose line home crosses a zone enters it,
    breaches the fence and carries on home (see docs/safety.md).
    At a clean end every parameter gets its previous value back, so an aircraft
    left loitering is not sent home five seconds after the GCS exits.
    """

    model_config = _STRICT
    enabled: bool = True
    """Set the GCS failsafe (false: leave the autopilot's failsafe parameters alone)."""
    short_action: ShortAction = ShortAction.CIRCLE
    """FS_SHORT_ACTN (RC loss only)."""
    short_timeout_s: float = Field(default=1.5, gt=0, le=100)
    """FS_SHORT_TIMEOUT, seconds of RC loss before the short action."""
    long_action: LongAction = LongAction.RTL
    """FS_LONG_ACTN after `long_timeout_s` of GCS silence."""
    long_timeout_s: float = Field(default=5.0, ge=1, le=300)
    """FS_LONG_TIMEOUT, vehicle-clock seconds of GCS heartbeat silence before the long action."""
    px4_hold: bool = True
    """px4-plane only: NAV_DLL_ACT = Hold (circle where the link was lost) instead of the
    PX4 twin of `long_action`; COM_DL_LOSS_T is `long_timeout_s` rounded (see docs/px4.md)."""

    @field_validator("long_action", mode="before")
    @classmethod
    def _no_continue(cls, value: object) -> object:
        if value == "continue":
            raise ValueError(
                "continue keeps a GUIDED aircraft on its last course when the GCS falls "
                "silent (a fly-away); use rtl, or set failsafe.enabled: false"
            )
        return value


class OriginModel(BaseModel):
    """Geodetic origin of the mission's local frame."""

    model_config = _STRICT
    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=180)
    alt_m: float = 0.0

    def to_origin(self) -> Origin:
        return Origin(self.lat_deg, self.lon_deg, self.alt_m)


class GcsConfig(BaseModel):
    """The ground station's own MAVLink identity and link-wide settings."""

    model_config = _STRICT
    system_id: int = Field(default=255, ge=1, le=255)
    """Our MAVLink system id."""
    component_id: int = Field(default=190, ge=1, le=255)
    """Our MAVLink component id (190 = MAV_COMP_ID_MISSIONPLANNER)."""
    heartbeat_timeout_s: float = Field(default=3.0, gt=0)
    """Vehicle-clock seconds of heartbeat silence after which a vehicle is lost."""
    signing_key_hex: str | None = None
    """Default MAVLink 2 signing key (64 hex digits) for every vehicle; null = unsigned."""
    allow_unsigned: bool = False
    """With a key: still accept unsigned incoming frames."""
    command_timeout_s: float = Field(default=1.0, gt=0)
    """Host seconds to wait for a COMMAND_ACK before resending."""
    command_retries: int = Field(default=5, ge=0, le=50)
    """Resends after the first send (bounded, so a command can never wait forever)."""

    @field_validator("signing_key_hex")
    @classmethod
    def _key_is_hex(cls, value: str | None) -> str | None:
        return _check_key(value)


class VehicleConfig(BaseModel):
    """One aircraft: how to reach it and how it should fly."""

    model_config = _STRICT
    id: int = Field(ge=1)
    """The planner's UAV id (matches the scenario's `uavs[].id`)."""
    connection: str
    """pymavlink-style connection string: tcp:H:P, udpin:H:P, udpout:H:P or DEVICE,BAUD."""
    system_id: int | None = Field(default=None, ge=1, le=255)
    """The vehicle's MAVLink system id; defaults to `id`."""
    autopilot: str = "ardupilot-plane"
    """Autopilot strategy name (see `link.autopilots`)."""
    speed_mps: float = Field(gt=0)
    """Commanded airspeed, m/s."""
    max_bank_deg: float = Field(gt=0, lt=90)
    """Bank limit given to the autopilot (lateral-acceleration limit g tan(bank))."""
    altitude_m: float = Field(gt=0)
    """Commanded altitude above home, metres."""
    signing_key_hex: str | None = None
    """This vehicle's signing key; overrides gcs.signing_key_hex."""
    guidance: GuidanceMode = GuidanceMode.HEADING
    """Course commands (heading), look-ahead points (reposition) or streamed setpoints
    (offboard, px4-plane); when not given, the autopilot's DEFAULT_GUIDANCE."""
    lookahead_s: float = Field(default=8.0, gt=0)
    """The look-ahead point (reposition, offboard) or the course's feed-forward (heading)
    is this many seconds ahead on the path; when not given, DEFAULT_LOOKAHEAD_S."""
    on_exit: OnExit = OnExit.LOITER
    """Mode at the end of the mission."""
    yield_on_mode_change: bool = False
    """If the vehicle leaves GUIDED (pilot, failsafe), leave it alone instead of re-entering."""
    turn_radius_m: float | None = Field(default=None, gt=0)
    """Effective turn radius the planner should use, metres (overrides the model's)."""
    effective_bank_deg: float | None = Field(default=None, gt=0, lt=90)
    """Plan as if the vehicle turned ideally at this bank; alternative to `turn_radius_m`."""
    calibrate_turn: bool = True
    """Fly a 90 degree calibration turn at start-up and plan with the measured radius."""
    fence: FenceConfig | None = None
    """This vehicle's `fence:` section; replaces the fleet's whole when set."""
    failsafe: FailsafeConfig | None = None
    """This vehicle's `failsafe:` section; replaces the fleet's whole when set."""
    parameters: dict[str, float] = Field(default_factory=dict)
    """Autopilot parameters set at start-up, before take-off (px4-plane: e.g. the
    airspeeds of docs/px4.md); left as set at the end (they are the airframe's tuning)."""

    @model_validator(mode="before")
    @classmethod
    def _defaults_by_autopilot(cls, data: Any) -> Any:
        """`guidance` and `lookahead_s` not given: the autopilot's and the guidance's own."""
        if not isinstance(data, dict):
            return data
        out = dict(data)
        autopilot = out.get("autopilot", "ardupilot-plane")
        if "guidance" not in out and autopilot in DEFAULT_GUIDANCE:
            out["guidance"] = DEFAULT_GUIDANCE[autopilot].value
        guidance = out.get("guidance")
        if "lookahead_s" not in out and guidance in set(GuidanceMode):
            out["lookahead_s"] = DEFAULT_LOOKAHEAD_S[GuidanceMode(guidance)]
        return out

    @field_validator("guidance")
    @classmethod
    def _offboard_is_px4(cls, value: GuidanceMode, info: ValidationInfo) -> GuidanceMode:
        autopilot = info.data.get("autopilot")
        if value is GuidanceMode.OFFBOARD and autopilot not in (None, "px4-plane"):
            raise ValueError(
                f"offboard is px4-plane only (autopilot is {autopilot!r}; "
                "ArduPlane ignores SET_POSITION_TARGET_GLOBAL_INT's position)"
            )
        return value

    @field_validator("parameters")
    @classmethod
    def _param_names(cls, value: dict[str, float]) -> dict[str, float]:
        for name in value:
            if not 0 < len(name) <= 16 or not name.isascii():
                raise ValueError(f"parameter name {name!r}: 1 to 16 ASCII characters")
        return value

    @field_validator("signing_key_hex")
    @classmethod
    def _key_is_hex(cls, value: str | None) -> str | None:
        return _check_key(value)

    @field_validator("connection")
    @classmethod
    def _connection_parses(cls, value: str) -> str:
        try:
            parse_connection(value)
        except LinkError as exc:
            raise ValueError(str(exc)) from exc
        return value

    @field_validator("autopilot")
    @classmethod
    def _known_autopilot(cls, value: str) -> str:
        if value not in KNOWN_AUTOPILOTS:
            raise ValueError(f"unknown autopilot {value!r}; known: {', '.join(KNOWN_AUTOPILOTS)}")
        return value

    @property
    def mav_system_id(self) -> int:
        """The MAVLink system id this vehicle speaks with."""
        return self.id if self.system_id is None else self.system_id

    def planner_turn_radius_m(self, measured_m: float | None = None) -> float:
        """R_min to plan with, metres (see the module docstring for the order)."""
        # Below the ideal radius at the bank limit a measurement cannot be true (a loaded
        # host's telemetry gaps gave 55 m on PX4 SITL where it flies 150 m): planning
        # tighter turns than the vehicle flies is what takes it into a zone.
        if (
            measured_m is not None
            and math.isfinite(measured_m)
            and measured_m >= self.ideal_turn_radius_m()
        ):
            return measured_m
        if self.turn_radius_m is not None:
            return self.turn_radius_m
        if self.effective_bank_deg is not None:
            return float(min_turn_radius_m(self.speed_mps, self.effective_bank_deg))
        return predicted_turn_radius_m(self.speed_mps, self.max_bank_deg)

    def ideal_turn_radius_m(self) -> float:
        """V^2 / (g tan(max_bank)): the paper's R_min, which real ArduPlane does not fly."""
        return float(min_turn_radius_m(self.speed_mps, self.max_bank_deg))


KNOWN_AUTOPILOTS = ("ardupilot-plane", "px4-plane")
"""Strategy names accepted in `vehicles[].autopilot`."""


class Fleet(BaseModel):
    """A whole fleet.yaml, with paths resolved against the file's directory."""

    model_config = _STRICT
    mission: Path
    """Scenario file (absolute after loading)."""
    origin: OriginModel | None = None
    """Overrides the scenario's origin when set."""
    gcs: GcsConfig = GcsConfig()
    fence: FenceConfig = FenceConfig()
    """Zones uploaded as the autopilot's fence (per vehicle: `vehicles[].fence`)."""
    failsafe: FailsafeConfig = FailsafeConfig()
    """The autopilot's GCS failsafe (per vehicle: `vehicles[].failsafe`)."""
    vehicles: Annotated[list[VehicleConfig], Field(min_length=1)]

    @model_validator(mode="after")
    def _consistent(self) -> Fleet:
        seen_ids: set[int] = set()
        by_link: dict[str, dict[int, int]] = {}
        keys: dict[str, str | None] = {}
        for i, v in enumerate(self.vehicles):
            if v.id in seen_ids:
                raise ValueError(f"vehicles[{i}].id: duplicate vehicle id {v.id}")
            seen_ids.add(v.id)
            sysids = by_link.setdefault(v.connection, {})
            if v.mav_system_id in sysids:
                raise ValueError(
                    f"vehicles[{i}].system_id: system id {v.mav_system_id} already used on "
                    f"{v.connection} by vehicle {sysids[v.mav_system_id]}"
                )
            if v.mav_system_id == self.gcs.system_id:
                raise ValueError(f"vehicles[{i}].system_id: equals gcs.system_id")
            sysids[v.mav_system_id] = v.id
            key = self.signing_key_for(v)
            if v.connection in keys and keys[v.connection] != key:
                raise ValueError(
                    f"vehicles[{i}].signing_key_hex: vehicles sharing {v.connection} "
                    "must share one signing key"
                )
            keys[v.connection] = key
        return self

    def fence_for(self, vehicle: VehicleConfig) -> FenceConfig:
        """The `fence:` section that applies to `vehicle`."""
        return vehicle.fence or self.fence

    def failsafe_for(self, vehicle: VehicleConfig) -> FailsafeConfig:
        """The `failsafe:` section that applies to `vehicle`."""
        return vehicle.failsafe or self.failsafe

    def signing_key_for(self, vehicle: VehicleConfig) -> str | None:
        """The signing key (hex) that applies to `vehicle`, or None for unsigned."""
        return vehicle.signing_key_hex or self.gcs.signing_key_hex


def _loc_to_field(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def load_fleet(path: str | Path) -> Fleet:
    """Read and validate a fleet file; `ConfigError` (one line, naming the field) if bad."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(p, "", f"cannot read fleet file: {exc.strerror or exc}") from exc
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(p, "", f"not valid YAML{where}") from exc
    if not isinstance(raw, dict):
        raise ConfigError(p, "", "expected a mapping with mission, gcs and vehicles")
    try:
        fleet = Fleet.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = _loc_to_field(tuple(err["loc"]))
        msg = str(err["msg"]).removeprefix("Value error, ")
        if not field and ":" in msg and msg.split(":", 1)[0].startswith("vehicles["):
            field, msg = (s.strip() for s in msg.split(":", 1))
        raise ConfigError(p, field, msg) from None
    mission = fleet.mission if fleet.mission.is_absolute() else (p.parent / fleet.mission)
    mission = mission.resolve()
    if not mission.is_file():
        raise ConfigError(p, "mission", f"scenario file not found: {mission}")
    return fleet.model_copy(update={"mission": mission})
