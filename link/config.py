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
look-ahead point), `lookahead_s`, `on_exit` (`loiter` | `rtl`),
`yield_on_mode_change`, `turn_radius_m`, `effective_bank_deg`,
`calibrate_turn`; gcs `component_id`, `allow_unsigned`, `command_timeout_s`,
`command_retries`.

`load_fleet(path)` raises `ConfigError` (a `LinkError`) whose message is one
line naming the file and the field; `uavplan-gcs` prints it and exits 2.

Turn radius for the planner (`VehicleConfig.planner_turn_radius_m`), in order:
a radius measured by the start-up calibration turn; else `turn_radius_m`; else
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
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from link.codec import signing_key_from_hex
from link.errors import ConfigError, LinkError
from link.transport import parse_connection
from link.turning import predicted_turn_radius_m
from planner.geodesy import Origin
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


class OnExit(StrEnum):
    """What a vehicle is told to do when the mission ends."""

    LOITER = "loiter"
    RTL = "rtl"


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
    """Course commands (heading) or look-ahead points (reposition)."""
    lookahead_s: float = Field(default=8.0, gt=0)
    """For `reposition`: the look-ahead point is this many seconds ahead on the path."""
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
        if measured_m is not None and math.isfinite(measured_m) and measured_m > 0:
            return measured_m
        if self.turn_radius_m is not None:
            return self.turn_radius_m
        if self.effective_bank_deg is not None:
            return float(min_turn_radius_m(self.speed_mps, self.effective_bank_deg))
        return predicted_turn_radius_m(self.speed_mps, self.max_bank_deg)

    def ideal_turn_radius_m(self) -> float:
        """V^2 / (g tan(max_bank)): the paper's R_min, which real ArduPlane does not fly."""
        return float(min_turn_radius_m(self.speed_mps, self.max_bank_deg))


KNOWN_AUTOPILOTS = ("ardupilot-plane",)
"""Strategy names accepted in `vehicles[].autopilot`."""


class Fleet(BaseModel):
    """A whole fleet.yaml, with paths resolved against the file's directory."""

    model_config = _STRICT
    mission: Path
    """Scenario file (absolute after loading)."""
    origin: OriginModel | None = None
    """Overrides the scenario's origin when set."""
    gcs: GcsConfig = GcsConfig()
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
