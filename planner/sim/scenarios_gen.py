"""Seeded generator of scenario files (DESIGN §4) and their feasibility check.

A mission is a pure function of (family, seed): the numpy Generator is seeded
from both, so the same pair gives the same file, byte for byte, on every run
(for one numpy version: numpy keeps its PCG64 streams stable). Families:

- ``surveillance``: 2-8 UAVs, 4-20 targets, 0-8 zones, mixed tau and info;
- ``dynamic``: as surveillance with fewer zones, plus moving targets, pop-ups
  and 0-2 UAV losses;
- ``cluttered``: 8-16 zones in overlapping clusters, most targets placed just
  outside a zone.

Feasible means, with the planner's own geometry (planner.geometry.avoid):

- every UAV starts inside the region and outside every zone with room to turn:
  one of its two turning circles keeps the planner's margin (its turn radius)
  from every zone (`safe_loiter` finds a circle with no lead-in);
- every target centre is outside the zones, and at every heading the goal pose
  at its centre has a left or right turning circle clear of every zone (the
  planner's loiter invariant: it never rejects a target for want of a circle).

The turn radius checked is the largest any vehicle model flies (the ideal
R_min and the ArduPlane-like model's measured radius), so a file stays feasible
for ``--vehicle-model arduplane`` too. An entity that cannot be placed is
redrawn; a mission that fails `MAX_MISSION_TRIES` times raises GenerationError
saying what did not fit.
"""

from __future__ import annotations

import functools
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import PlannerError
from planner.geometry.avoid import _loiter_rows, safe_loiter
from planner.scenario import Scenario, parse_scenario
from planner.units import compass_deg_to_theta
from planner.world import Vehicle

FAMILIES: tuple[str, ...] = ("surveillance", "dynamic", "cluttered")
GENERATOR_VERSION = 1
"""Bumped whenever a family's draws change (written into every file's header)."""
DEFAULT_DURATION_S = 1800.0
MAX_MISSION_TRIES = 20
MAX_PLACEMENT_TRIES = 400
CHECK_HEADINGS = 24
"""Goal headings tried at each target centre (every 15 deg)."""
SPEEDS_MPS = (20.0, 22.0, 25.0)
BANKS_DEG = (30.0, 35.0)
REGION_W_M, REGION_H_M = 10000.0, 8000.0


class GenerationError(PlannerError):
    """No feasible mission was found for a family and seed; says what did not fit."""


class _Retry(Exception):
    """One draw did not fit; the mission is drawn again."""


@dataclass(frozen=True)
class Infeasible:
    """One feasibility problem: the entry (``targets[2] (id 3)``) and why."""

    entry: str
    reason: str


@functools.lru_cache(maxsize=64)
def turn_radius_m(speed_mps: float, max_bank_deg: float) -> float:
    """The largest radius any vehicle model turns at with this speed and bank limit, metres.

    Cached: a pure function of its two numbers, and a simulated turn to compute.
    """
    from planner.sim.simulator import effective_turn_radius_m

    v = Vehicle(
        id=1, x_m=0.0, y_m=0.0, theta_rad=0.0, speed_mps=speed_mps, max_bank_deg=max_bank_deg
    )
    return max(v.r_min_m, effective_turn_radius_m("arduplane", v))


def _zone_array(scenario: Scenario) -> np.ndarray:
    return np.array([[z.x_m, z.y_m, z.radius_m] for z in scenario.forbidden], dtype=np.float64)


def _uav_problem(x: float, y: float, heading_deg: float, r: float, zones: np.ndarray) -> str:
    if zones.shape[0] == 0:
        return ""
    grown = zones.copy()
    grown[:, 2] += r
    theta = float(compass_deg_to_theta(heading_deg))
    path = safe_loiter((x, y, theta), r, grown)
    if path is None or len(path.pieces) != 1:
        return f"no turning circle of radius {r:.0f} m keeps {r:.0f} m from the zones at its start"
    return ""


def _target_problem(x: float, y: float, r: float, zones: np.ndarray) -> str:
    if zones.shape[0] == 0:
        return ""
    gap = np.hypot(zones[:, 0] - x, zones[:, 1] - y) - zones[:, 2]
    if gap.min() <= 0.0:
        return "centre inside a forbidden zone"
    if gap.min() > 2.0 * r:
        return ""  # every circle through the centre is clear
    # The planner's own acceptance test of a goal pose (planner.geometry.avoid's loiter invariant),
    # at every checked heading at once.
    theta = 2.0 * np.pi * np.arange(CHECK_HEADINGS) / CHECK_HEADINGS
    ok = _loiter_rows(
        np.array([[x]]), np.array([[y]]), theta[:, None], np.full((CHECK_HEADINGS, 1), r), zones
    )[:, 0]
    if not ok.all():
        deg = (90.0 - math.degrees(float(theta[np.argmin(ok)]))) % 360.0
        return f"no loiter circle of radius {r:.0f} m clear of the zones at heading {deg:.0f}"
    return ""


def feasibility_problems(scenario: Scenario) -> list[Infeasible]:
    """Every UAV start and target that breaks the feasibility rules (module doc)."""
    zones = _zone_array(scenario).reshape(-1, 3)
    r = max(turn_radius_m(u.speed_mps, u.max_bank_deg) for u in scenario.uavs)
    out = []
    for i, u in enumerate(scenario.uavs):
        why = _uav_problem(u.x_m, u.y_m, u.heading_deg, r, zones)
        if why:
            out.append(Infeasible(f"uavs[{i}] (id {u.id})", why))
    for i, t in enumerate(scenario.targets):
        why = _target_problem(t.x_m, t.y_m, r, zones)
        if why:
            out.append(Infeasible(f"targets[{i}] (id {t.id})", why))
    return out


def _rng(family: str, seed: int) -> np.random.Generator:
    # crc32 of the name, not its index: adding a family never changes another's draws.
    return np.random.default_rng([seed, zlib.crc32(family.encode()), GENERATOR_VERSION])


def _r1(v: float) -> float:
    return round(float(v), 1)


class _Draw:
    """The state of one mission draw: the generator and what is placed so far."""

    def __init__(self, rng: np.random.Generator, family: str) -> None:
        self.rng = rng
        self.family = family
        self.zones: list[tuple[float, float, float]] = []
        self.targets: list[dict[str, float]] = []
        self.uavs: list[dict[str, float]] = []

    def za(self) -> np.ndarray:
        return np.array(self.zones, dtype=np.float64).reshape(-1, 3)

    def uniform_xy(self, pad_m: float) -> tuple[float, float]:
        x = self.rng.uniform(pad_m, REGION_W_M - pad_m)
        y = self.rng.uniform(pad_m, REGION_H_M - pad_m)
        return _r1(x), _r1(y)

    def add_zones(self, count: int, clustered: bool) -> None:
        for _ in range(count):
            radius = _r1(self.rng.uniform(300.0, 900.0))
            if clustered and self.zones and self.rng.random() < 0.6:
                # Overlap a zone already placed: centre within its radius plus this one's.
                cx, cy, cr = self.zones[int(self.rng.integers(len(self.zones)))]
                ang = self.rng.uniform(0.0, 2.0 * math.pi)
                dist = self.rng.uniform(0.5, 1.0) * (cr + radius)
                x = _r1(min(max(cx + dist * math.cos(ang), 0.0), REGION_W_M))
                y = _r1(min(max(cy + dist * math.sin(ang), 0.0), REGION_H_M))
            else:
                x, y = self.uniform_xy(radius)
            self.zones.append((x, y, radius))

    def place_target(self, tid: int, r_turn: float, near_zone: bool) -> dict[str, float]:
        radius = _r1(self.rng.uniform(200.0, 400.0))
        za = self.za()
        for _ in range(MAX_PLACEMENT_TRIES):
            if near_zone and self.zones:
                cx, cy, cr = self.zones[int(self.rng.integers(len(self.zones)))]
                ang = self.rng.uniform(0.0, 2.0 * math.pi)
                dist = cr + self.rng.uniform(0.5, 3.0) * r_turn
                x, y = _r1(cx + dist * math.cos(ang)), _r1(cy + dist * math.sin(ang))
                if not (radius <= x <= REGION_W_M - radius and radius <= y <= REGION_H_M - radius):
                    continue
            else:
                x, y = self.uniform_xy(radius)
            if any(
                math.hypot(x - t["x"], y - t["y"]) < t["radius_m"] + radius for t in self.targets
            ):
                continue
            if _target_problem(x, y, r_turn, za):
                continue
            tau = float(self.rng.choice([60.0, 100.0, 150.0, 200.0, 300.0]))
            info = _r1(self.rng.uniform(0.5, 2.0))
            return {"id": tid, "x": x, "y": y, "radius_m": radius, "info": info, "tau_s": tau}
        raise _Retry(f"target {tid}: no place clear of the zones")

    def place_uav(self, uid: int, speed: float, bank: float, r_turn: float) -> dict[str, float]:
        za = self.za()
        for _ in range(MAX_PLACEMENT_TRIES):
            x, y = self.uniform_xy(4.0 * r_turn)
            heading = _r1(self.rng.uniform(0.0, 360.0)) % 360.0
            if za.shape[0] and (np.hypot(za[:, 0] - x, za[:, 1] - y) - za[:, 2]).min() <= 0.0:
                continue
            if _uav_problem(x, y, heading, r_turn, za):
                continue
            return {
                "id": uid,
                "x": x,
                "y": y,
                "heading_deg": heading,
                "speed_mps": speed,
                "max_bank_deg": bank,
            }
        raise _Retry(f"UAV {uid}: no start with room to turn clear of the zones")


def _draw(family: str, seed: int, rng: np.random.Generator, duration_s: float) -> str:
    d = _Draw(rng, family)
    ints = rng.integers
    if family == "surveillance":
        n_uav, n_tgt, n_zone = int(ints(2, 9)), int(ints(4, 21)), int(ints(0, 9))
    elif family == "dynamic":
        n_uav, n_tgt, n_zone = int(ints(2, 9)), int(ints(4, 17)), int(ints(0, 6))
    else:  # cluttered
        n_uav, n_tgt, n_zone = int(ints(2, 7)), int(ints(4, 13)), int(ints(8, 17))
    speed = float(rng.choice(SPEEDS_MPS))
    bank = float(rng.choice(BANKS_DEG))
    r_turn = turn_radius_m(speed, bank)
    d.add_zones(n_zone, clustered=family == "cluttered")
    for tid in range(1, n_tgt + 1):
        near = family == "cluttered" and rng.random() < 0.75
        d.targets.append(d.place_target(tid, r_turn, near))
    for uid in range(1, n_uav + 1):
        d.uavs.append(d.place_uav(uid, speed, bank, r_turn))
    events: list[dict[str, float]] = []
    if family == "dynamic":
        movers = rng.choice(n_tgt, size=int(ints(1, min(4, n_tgt) + 1)), replace=False)
        for j in sorted(movers.tolist()):
            d.targets[j]["speed_mps"] = _r1(rng.uniform(2.0, 6.0))
            d.targets[j]["heading_deg"] = _r1(rng.uniform(0.0, 360.0)) % 360.0
        popups = rng.choice(n_tgt, size=int(ints(1, min(4, n_tgt - 1) + 1)), replace=False)
        for j in sorted(popups.tolist()):
            d.targets[j]["appears_s"] = _r1(rng.uniform(0.1, 0.7) * duration_s)
        losses = int(ints(0, min(2, n_uav - 1) + 1))
        for uid in sorted(rng.choice(np.arange(1, n_uav + 1), size=losses, replace=False).tolist()):
            events.append({"t_s": _r1(rng.uniform(0.2, 0.8) * duration_s), "lose_uav": uid})
    return _render(family, seed, duration_s, d, events)


def _flow(entry: dict[str, float]) -> str:
    parts = []
    for key, value in entry.items():
        text = str(int(value)) if key in ("id", "lose_uav") else repr(float(value))
        parts.append(f"{key}: {text}")
    return "{" + ", ".join(parts) + "}"


def _block(key: str, items: Sequence[dict[str, float]]) -> list[str]:
    if not items:
        return [f"{key}: []"]
    return [f"{key}:"] + [f"  - {_flow(it)}" for it in items]


def _render(
    family: str, seed: int, duration_s: float, d: _Draw, events: list[dict[str, float]]
) -> str:
    zones = [{"id": i + 1, "x": x, "y": y, "radius_m": r} for i, (x, y, r) in enumerate(d.zones)]
    lines = [
        f"# Generated by uavplan-scenarios (generator {GENERATOR_VERSION}): "
        f"family {family}, seed {seed}.",
        f"name: {family}-{seed}",
        f"duration_s: {float(duration_s)!r}",
        "step_s: 1.0",
        f"region: {{x_min: 0.0, y_min: 0.0, x_max: {REGION_W_M!r}, y_max: {REGION_H_M!r}}}",
        *_block("uavs", d.uavs),
        *_block("targets", d.targets),
        *_block("forbidden", zones),
        *_block("events", events),
    ]
    return "\n".join(lines) + "\n"


def generate_mission(family: str, seed: int, duration_s: float = DEFAULT_DURATION_S) -> str:
    """The scenario YAML text of mission `seed` of `family`; raises GenerationError."""
    if family not in FAMILIES:
        raise GenerationError(f"unknown family {family!r}: use one of {', '.join(FAMILIES)}")
    if not duration_s > 0:
        raise GenerationError(f"duration must be > 0 (got {duration_s})")
    rng = _rng(family, seed)
    why = ""
    for _ in range(MAX_MISSION_TRIES):
        try:
            text = _draw(family, seed, rng, duration_s)
        except _Retry as exc:
            why = str(exc)
            continue
        scenario = parse_scenario(text, f"{family}-{seed}")
        problems = feasibility_problems(scenario)
        if not problems:
            return text
        why = f"{problems[0].entry}: {problems[0].reason}"
    raise GenerationError(
        f"family {family}, seed {seed}: no feasible mission in {MAX_MISSION_TRIES} draws ({why})"
    )


def mission_file_name(family: str, seed: int) -> str:
    return f"{family}-{seed:06d}.yaml"
