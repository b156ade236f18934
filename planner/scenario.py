"""Scenario YAML (DESIGN §4) -> a frozen `Scenario` and its initial `World`.

Pydantic validates the file at the boundary; every problem becomes one
`ScenarioError` naming the file, the entry (``uavs[1] (id 2)``) and the field
(``x``), e.g. ``configs/x.yaml: uavs[1] (id 2), x: starts inside forbidden zone 3``.
Beyond the field-level checks the loader enforces the cross-entry rules:
unique ids per kind, UAVs and targets inside the region, and neither starting
inside a forbidden zone, lost UAVs that exist, a known `planner.objective`.

Headings are compass degrees in the file and become radians (CCW from east)
only in `initial_world`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from planner.errors import ScenarioError
from planner.geometry.geodesy import Origin
from planner.reward import OBJECTIVES
from planner.units import compass_deg_to_theta
from planner.world import ForbiddenZone, Region, Target, Vehicle, World

PosInt = Annotated[int, Field(gt=0, strict=True)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _RegionModel(_Model):
    x_min: Finite
    y_min: Finite
    x_max: Finite
    y_max: Finite

    @model_validator(mode="after")
    def _ordered(self) -> _RegionModel:
        if self.x_max <= self.x_min:
            raise ValueError("x_max must be greater than x_min")
        if self.y_max <= self.y_min:
            raise ValueError("y_max must be greater than y_min")
        return self


class _OriginModel(_Model):
    lat_deg: Annotated[float, Field(ge=-90, le=90, allow_inf_nan=False)]
    lon_deg: Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False)]
    alt_m: Finite = 0.0


class _UavModel(_Model):
    id: PosInt
    x: Finite
    y: Finite
    heading_deg: Finite = 0.0
    speed_mps: Positive
    max_bank_deg: Annotated[float, Field(gt=0, lt=90, allow_inf_nan=False)]


class _TargetModel(_Model):
    id: PosInt
    x: Finite
    y: Finite
    radius_m: Positive
    info: Positive = 1.0
    tau_s: Positive = 100.0
    speed_mps: NonNeg = 0.0
    heading_deg: Finite = 0.0
    appears_s: NonNeg = 0.0


class _ZoneModel(_Model):
    id: PosInt
    x: Finite
    y: Finite
    radius_m: Positive


class _EventModel(_Model):
    t_s: NonNeg
    lose_uav: PosInt | None = None

    @model_validator(mode="after")
    def _has_action(self) -> _EventModel:
        if self.lose_uav is None:
            raise ValueError("an event needs an action (lose_uav)")
        return self


class _ScenarioModel(_Model):
    name: Annotated[str, Field(min_length=1)]
    duration_s: Positive
    step_s: Positive = 1.0
    region: _RegionModel
    origin: _OriginModel | None = None
    uavs: Annotated[list[_UavModel], Field(min_length=1)]
    targets: list[_TargetModel] = Field(default_factory=list)
    forbidden: list[_ZoneModel] = Field(default_factory=list)
    events: list[_EventModel] = Field(default_factory=list)
    planner: dict[str, Any] = Field(default_factory=dict)


@dataclass(frozen=True)
class UavSpec:
    """A UAV's initial state as written in the file."""

    id: int
    x_m: float
    y_m: float
    heading_deg: float
    """Compass heading, degrees (0 = north, clockwise)."""
    speed_mps: float
    max_bank_deg: float


@dataclass(frozen=True)
class TargetSpec:
    """A target region as written in the file (DESIGN §4 fields)."""

    id: int
    x_m: float
    y_m: float
    radius_m: float
    info: float = 1.0
    tau_s: float = 100.0
    speed_mps: float = 0.0
    heading_deg: float = 0.0
    """Compass direction of motion, degrees."""
    appears_s: float = 0.0

    def to_target(self) -> Target:
        return Target(
            id=self.id,
            x_m=self.x_m,
            y_m=self.y_m,
            radius_m=self.radius_m,
            info=self.info,
            tau_s=self.tau_s,
            speed_mps=self.speed_mps,
            theta_rad=float(compass_deg_to_theta(self.heading_deg)),
            appears_s=self.appears_s,
        )


@dataclass(frozen=True)
class Event:
    """A timed mission event. Exactly one action field is set."""

    t_s: float
    lose_uav: int | None = None
    """Id of the UAV lost at t_s."""


@dataclass(frozen=True)
class Scenario:
    """A validated mission description (DESIGN §4)."""

    name: str
    duration_s: float
    step_s: float
    """Planning period, seconds."""
    region: Region
    origin: Origin | None
    uavs: tuple[UavSpec, ...]
    targets: tuple[TargetSpec, ...]
    forbidden: tuple[ForbiddenZone, ...]
    events: tuple[Event, ...]
    """Sorted by time (stable)."""
    planner: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    """Overrides of planner settings (PlannerConfig.from_overrides validates them)."""
    path: str = ""
    """The file it was loaded from."""

    def initial_world(self) -> World:
        """The world at t = 0; targets that pop up later are present but inactive."""
        vehicles = tuple(
            Vehicle(
                id=u.id,
                x_m=u.x_m,
                y_m=u.y_m,
                theta_rad=float(compass_deg_to_theta(u.heading_deg)),
                speed_mps=u.speed_mps,
                max_bank_deg=u.max_bank_deg,
            )
            for u in self.uavs
        )
        return World(
            t_s=0.0,
            region=self.region,
            vehicles=vehicles,
            targets=tuple(t.to_target() for t in self.targets),
            zones=self.forbidden,
        )


def _entry_name(raw: Any, loc: Sequence[int | str]) -> tuple[str, list[str]]:
    """Turn a pydantic error location into ('uavs[1] (id 2)', remaining field parts)."""
    if not loc:
        return "", []
    head = str(loc[0])
    if (
        len(loc) >= 2
        and isinstance(loc[1], int)
        and head in ("uavs", "targets", "forbidden", "events")
    ):
        index = loc[1]
        entry = f"{head}[{index}]"
        items = raw.get(head) if isinstance(raw, dict) else None
        if isinstance(items, list) and 0 <= index < len(items):
            item = items[index]
            if isinstance(item, dict) and "id" in item:
                entry += f" (id {item['id']})"
        return entry, [str(p) for p in loc[2:]]
    return head, [str(p) for p in loc[1:]]


def _from_validation_error(path: str, raw: Any, exc: ValidationError) -> ScenarioError:
    err = exc.errors()[0]
    loc = tuple(err["loc"])
    entry, rest = _entry_name(raw, loc)
    kind = err["type"]
    if kind == "extra_forbidden":
        return ScenarioError(
            path, entry if rest else "", rest[-1] if rest else entry, "unknown key"
        )
    if kind == "missing":
        return ScenarioError(
            path, entry if rest else "", rest[-1] if rest else entry, "required key missing"
        )
    reason = str(err["msg"]).removeprefix("Value error, ")
    if "input" in err and kind != "model_type" and not isinstance(err["input"], dict):
        reason += f" (got {err['input']!r})"
    return ScenarioError(path, entry, ".".join(rest), reason)


def _check_unique(path: str, kind: str, ids: Sequence[int]) -> None:
    seen: dict[int, int] = {}
    for index, ident in enumerate(ids):
        if ident in seen:
            raise ScenarioError(
                path,
                f"{kind}[{index}] (id {ident})",
                "id",
                f"duplicate id (also {kind}[{seen[ident]}])",
            )
        seen[ident] = index


def _inside_zone(x: float, y: float, zones: Sequence[_ZoneModel]) -> _ZoneModel | None:
    for z in zones:
        if math.hypot(x - z.x, y - z.y) < z.radius_m:
            return z
    return None


def _cross_checks(path: str, m: _ScenarioModel) -> None:
    _check_unique(path, "uavs", [u.id for u in m.uavs])
    _check_unique(path, "targets", [t.id for t in m.targets])
    _check_unique(path, "forbidden", [z.id for z in m.forbidden])
    r = m.region
    placed: list[tuple[str, Sequence[_UavModel | _TargetModel]]] = [
        ("uavs", m.uavs),
        ("targets", m.targets),
    ]
    for kind, items in placed:
        for index, item in enumerate(items):
            entry = f"{kind}[{index}] (id {item.id})"
            for axis, value, lo, hi in (
                ("x", item.x, r.x_min, r.x_max),
                ("y", item.y, r.y_min, r.y_max),
            ):
                if not lo <= value <= hi:
                    raise ScenarioError(
                        path, entry, axis, f"{value} is outside the region [{lo}, {hi}]"
                    )
            zone = _inside_zone(item.x, item.y, m.forbidden)
            if zone is not None:
                raise ScenarioError(path, entry, "x", f"starts inside forbidden zone {zone.id}")
    uav_ids = {u.id for u in m.uavs}
    for index, ev in enumerate(m.events):
        if ev.lose_uav is not None and ev.lose_uav not in uav_ids:
            raise ScenarioError(
                path, f"events[{index}]", "lose_uav", f"no UAV with id {ev.lose_uav}"
            )
    objective = m.planner.get("objective")
    if objective is not None and objective not in OBJECTIVES:
        # Checked here too (PlannerConfig checks it again) so that every program reading the
        # file, uavplan-gcs before it connects to any vehicle, rejects it at once.
        raise ScenarioError(
            path,
            "planner",
            "objective",
            f"unknown {objective!r}: use one of {', '.join(OBJECTIVES)}",
        )


def parse_scenario(text: str, path: str = "<string>") -> Scenario:
    """Parse and validate scenario YAML text; `path` names it in errors."""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(path, where, "", f"YAML syntax error: {problem}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(path, "", "", "the file must be a YAML mapping of scenario keys")
    try:
        m = _ScenarioModel.model_validate(raw)
    except ValidationError as exc:
        raise _from_validation_error(path, raw, exc) from None
    _cross_checks(path, m)
    return Scenario(
        name=m.name,
        duration_s=m.duration_s,
        step_s=m.step_s,
        region=Region(m.region.x_min, m.region.y_min, m.region.x_max, m.region.y_max),
        origin=(
            None if m.origin is None else Origin(m.origin.lat_deg, m.origin.lon_deg, m.origin.alt_m)
        ),
        uavs=tuple(
            UavSpec(u.id, u.x, u.y, u.heading_deg % 360.0, u.speed_mps, u.max_bank_deg)
            for u in m.uavs
        ),
        targets=tuple(
            TargetSpec(
                t.id,
                t.x,
                t.y,
                t.radius_m,
                t.info,
                t.tau_s,
                t.speed_mps,
                t.heading_deg % 360.0,
                t.appears_s,
            )
            for t in m.targets
        ),
        forbidden=tuple(ForbiddenZone(z.id, z.x, z.y, z.radius_m) for z in m.forbidden),
        events=tuple(sorted((Event(e.t_s, e.lose_uav) for e in m.events), key=lambda e: e.t_s)),
        planner=MappingProxyType(dict(m.planner)),
        path=path,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (DESIGN §4). Raises ScenarioError."""
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ScenarioError(name, "", "", f"cannot read: {reason}") from None
    return parse_scenario(text, name)
