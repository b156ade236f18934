"""The offline closed loop behind `uavplan-sim` (DESIGN §2, §5).

scenario -> World -> every planning period (and at once on an event)
`Planner.step` -> per-UAV decisions -> guidance course commands at every
physics step -> `kinematics` -> moving targets (`motion`) -> `metrics`.

Events that trigger an immediate replan: a target pops up (`appears_s`), a UAV
is lost (`lose_uav`), a visit begins (a UAV enters a target's disk). The
regular planning grid (multiples of `step_s`) is kept whatever the events.

The loop has no random element: a run is a pure function of the scenario, the
planner configuration and the vehicle model (`seed` is recorded for callers
that add noise; the planning times in the summary are the only wall-clock
measurements). Physics runs at `physics_dt_s` <= 0.1 s, a divisor of `step_s`.

With a non-ideal vehicle model the planner is told the radius that model
really turns at (`effective_turn_radius_m`, Vehicle.turn_radius_m), as the GCS
does for real ArduPlane: planning an ArduPlane-like vehicle with the ideal
R_min = V^2 / (g tan(max_bank)) makes it fall outside its planned arcs, and the
closed-loop property test found it entering zones that way.
"""

from __future__ import annotations

import importlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from planner.kinematics import Batch, VehicleModel, make_model
from planner.scenario import Scenario
from planner.sim.metrics import MissionMetrics, Visit
from planner.sim.motion import advance_targets
from planner.units import G_MPS2, min_turn_radius_m, theta_to_compass_deg, wrap_pi
from planner.world import Target, Vehicle, World

F64 = NDArray[np.float64]
MAX_PHYSICS_DT_S = 0.1


class DecisionLike(Protocol):
    """What the loop reads from a planner decision (planner.planner.Decision)."""

    @property
    def vehicle_id(self) -> int: ...
    @property
    def target_id(self) -> int | None: ...
    @property
    def path(self) -> Any: ...
    @property
    def course_rad(self) -> float: ...


class PlanLike(Protocol):
    @property
    def decisions(self) -> Sequence[DecisionLike]: ...


class PlannerLike(Protocol):
    def step(self, world: World) -> PlanLike: ...


Follower = Callable[[Any, float, float, float, float, float], tuple[float, float]]
"""(path, x, y, theta, speed, progress_m) -> (course_rad, progress_m)."""


@dataclass(frozen=True)
class SimHistory:
    """Every physics step of a run, for figures and tests (index 0 is t = 0)."""

    t_s: F64
    """(T,) sample times."""
    uav_ids: tuple[int, ...]
    uav_xy: F64
    """(T, N, 2) UAV positions, metres."""
    uav_alive: NDArray[np.bool_]
    """(T, N)."""
    uav_target: NDArray[np.int64]
    """(T, N) assigned target id, -1 for none."""
    target_ids: tuple[int, ...]
    target_xy: F64
    """(T, K, 2) target centres."""
    target_active: NDArray[np.bool_]
    information: F64
    """(T,) total instantaneous information (eq 7)."""
    clearance_m: F64
    """(T,) smallest zone clearance over alive UAVs (inf without zones)."""
    visits: tuple[Visit, ...]
    events: tuple[tuple[float, str], ...]
    """(t_s, description) of pop-ups and losses."""


@dataclass(frozen=True)
class SimResult:
    summary: dict[str, Any]
    history: SimHistory


def _default_planner(config: Any) -> PlannerLike:
    # Imported by name at call time: the planner is heavy and tests inject their own.
    planner_mod = importlib.import_module("planner.planner")
    return planner_mod.Planner(config)


def _default_follower(model: VehicleModel, dt_s: float) -> Follower:
    """planner.guidance.course_command with the lookahead that matches the vehicle model."""
    from planner.guidance import course_command, recommended_lookahead_s

    lookahead_s = recommended_lookahead_s(model, dt_s)  # type: ignore[arg-type]

    def follow(
        path: Any, x: float, y: float, theta: float, speed: float, progress: float
    ) -> tuple[float, float]:
        course, prog = course_command(path, x, y, theta, speed, lookahead_s, progress)
        return float(course), float(prog)

    return follow


def effective_turn_radius_m(
    vehicle_model: str, vehicle: Vehicle, turn_deg: float = 90.0, dt_s: float = 0.02
) -> float:
    """The radius `vehicle_model` really turns at: a `turn_deg` course change from level flight.

    The larger of the advance (distance along the old course) and the transfer
    (along the new one) until the course is within 5 deg of the new one, never
    less than the ideal R_min (for which both equal R_min). Same definition as
    `link.turning`, which the GCS uses for real vehicles.
    """
    model = make_model(vehicle_model, math.radians(vehicle.max_bank_deg))
    v = vehicle.speed_mps
    batch = Batch(np.zeros(1), np.zeros(1), np.array([math.pi / 2]), np.array([v]), np.zeros(1))
    goal = math.pi / 2 - math.radians(turn_deg)
    cmd, spd = np.array([goal]), np.array([v])
    for _ in range(int(600.0 / dt_s)):
        batch = model.step_arrays(batch, cmd, spd, dt_s)
        if abs(float(wrap_pi(batch.theta_rad[0] - goal))) <= math.radians(5.0):
            break
    # Heading north, turning right by turn_deg: advance along y, transfer along x.
    advance, transfer = float(batch.y_m[0]), float(batch.x_m[0])
    return max(advance, transfer, float(min_turn_radius_m(v, vehicle.max_bank_deg)))


def physics_step_s(step_s: float, requested_s: float) -> float:
    """The largest dt <= requested (and <= 0.1 s) that divides the planning period."""
    dt = min(requested_s, MAX_PHYSICS_DT_S)
    n = max(1, math.ceil(step_s / dt - 1e-9))
    return step_s / n


class _Fleet:
    """The UAVs' air states, grouped by bank limit so each group shares one model."""

    def __init__(self, scenario: Scenario, vehicle_model: str) -> None:
        world = scenario.initial_world()
        self.vehicles = list(world.vehicles)
        self.ids = tuple(v.id for v in self.vehicles)
        n = len(self.vehicles)
        self.x = np.array([v.x_m for v in self.vehicles])
        self.y = np.array([v.y_m for v in self.vehicles])
        self.theta = np.array([v.theta_rad for v in self.vehicles])
        self.speed = np.array([v.speed_mps for v in self.vehicles])
        self.cruise = self.speed.copy()
        self.bank = np.zeros(n)
        self.alive = np.ones(n, dtype=bool)
        self.everyone = True
        """All alive (kept by `kill`)."""
        self.groups: list[tuple[VehicleModel, NDArray[np.int64]]] = []
        banks = np.array([v.max_bank_deg for v in self.vehicles])
        for b in sorted(set(banks.tolist())):
            idx = np.flatnonzero(banks == b)
            self.groups.append((make_model(vehicle_model, math.radians(b)), idx))
        if vehicle_model != "ideal":
            # Plan with the radius the model really turns at, as the GCS does for real
            # ArduPlane (link.turning): the ideal R_min is a turn it cannot fly.
            self.vehicles = [
                replace(v, turn_radius_m=effective_turn_radius_m(vehicle_model, v))
                for v in self.vehicles
            ]

    def kill(self, i: int) -> None:
        self.alive[i] = False
        self.everyone = False

    def step(self, course_cmd: F64, dt_s: float) -> None:
        for model, idx in self.groups:
            if self.everyone and idx.size == self.x.size:
                # The whole fleet flies one model: no gathering and scattering.
                out = model.step_arrays(
                    Batch(self.x, self.y, self.theta, self.speed, self.bank),
                    course_cmd,
                    self.cruise,
                    dt_s,
                )
                self.x, self.y, self.theta = out.x_m, out.y_m, out.theta_rad
                self.speed, self.bank = out.speed_mps, out.bank_rad
                continue
            live = idx[self.alive[idx]]
            if live.size == 0:
                continue
            out = model.step_arrays(
                Batch(
                    self.x[live], self.y[live], self.theta[live], self.speed[live], self.bank[live]
                ),
                course_cmd[live],
                self.cruise[live],
                dt_s,
            )
            self.x[live], self.y[live], self.theta[live] = out.x_m, out.y_m, out.theta_rad
            self.speed[live], self.bank[live] = out.speed_mps, out.bank_rad

    def world_vehicles(self) -> tuple[Vehicle, ...]:
        return tuple(
            replace(
                v,
                x_m=float(self.x[i]),
                y_m=float(self.y[i]),
                theta_rad=float(self.theta[i]),
                speed_mps=float(self.speed[i]),
                alive=bool(self.alive[i]),
                # the models' bank is positive to the left: omega = g tan(bank) / V
                turn_rate_rps=float(G_MPS2 * np.tan(self.bank[i]) / max(self.speed[i], 1.0)),
            )
            for i, v in enumerate(self.vehicles)
        )


def run(
    scenario: Scenario,
    planner_config: Any = None,
    vehicle_model: str = "ideal",
    physics_dt_s: float = MAX_PHYSICS_DT_S,
    duration_s: float | None = None,
    seed: int = 0,
    progress: Callable[[float, float], None] | None = None,
    trace: Callable[[dict[str, Any]], None] | None = None,
    planner: PlannerLike | None = None,
    follower: Follower | None = None,
    objective: str | None = None,
    clock: Callable[[], float] = time.perf_counter,
    trace_json: Callable[[str], None] | None = None,
) -> SimResult:
    """Fly `scenario` in closed loop and account the mission.

    `planner_config` is a planner.planner.PlannerConfig (ignored when a ready
    `planner` is given); `trace` receives one DESIGN §5 row per physics step;
    `progress(t_s, duration_s)` is called once per simulated second. `seed` is
    recorded only (the loop is deterministic). `trace_json` receives the same rows
    already serialised, each exactly `json.dumps(row, separators=(",", ":"))`
    (built without the dicts; what `uavplan-sim --trace` writes).
    """
    del seed
    duration = scenario.duration_s if duration_s is None else float(duration_s)
    dt = physics_step_s(scenario.step_s, physics_dt_s)
    per_plan = round(scenario.step_s / dt)
    n_steps = round(duration / dt)
    the_planner = planner if planner is not None else _default_planner(planner_config)
    follow = follower
    if objective is None:
        objective = str(getattr(planner_config, "objective", scenario.planner.get("objective", "")))

    fleet = _Fleet(scenario, vehicle_model)
    world0 = scenario.initial_world()
    targets: tuple[Target, ...] = world0.targets
    lose_at: dict[int, float] = {
        e.lose_uav: e.t_s for e in scenario.events if e.lose_uav is not None
    }
    metrics = MissionMetrics.for_scenario(scenario)
    n, k = len(fleet.ids), len(targets)
    hist_x = np.empty((n_steps + 1, n))
    hist_y = np.empty((n_steps + 1, n))
    hist_alive = np.empty((n_steps + 1, n), dtype=bool)
    hist_tgt = np.empty((n_steps + 1, n), dtype=np.int64)
    hist_txy = np.empty((n_steps + 1, k, 2))
    hist_tact = np.empty((n_steps + 1, k), dtype=bool)
    hist_info = np.empty(n_steps + 1)
    visits: list[Visit] = []
    events: list[tuple[float, str]] = []
    plan_ms: list[float] = []
    decisions: dict[int, DecisionLike] = {}
    prog = [0.0] * n
    paths: list[Any] = [None] * n
    index = {vid: i for i, vid in enumerate(fleet.ids)}
    # Per-step work is kept to arrays and plain lists: the target table as arrays (rebuilt
    # only when a target moves), the assigned target ids as an array and the guidance
    # work as a list, both rebuilt only when the decisions change.
    moving = any(tg.speed_mps != 0.0 for tg in targets)
    popups = [(tg.appears_s, tg.id) for tg in targets if tg.appears_s > 0.0]
    target_ids = tuple(tg.id for tg in targets)
    appears = np.array([tg.appears_s for tg in targets], dtype=np.float64)
    tx = np.array([tg.x_m for tg in targets], dtype=np.float64)
    ty = np.array([tg.y_m for tg in targets], dtype=np.float64)
    tr = np.array([tg.radius_m for tg in targets], dtype=np.float64)
    assigned = np.full(n, -1, dtype=np.int64)
    steer: list[tuple[int, Any, float]] = []
    """(fleet index, path or None, course rad) of each alive UAV with a decision."""
    planned: dict[int, tuple[Target, float | None, Target]] = {}
    """Target id -> (its state, its last visit, the planner's copy) of the last World."""

    def on_decisions() -> None:
        steer.clear()
        for i, vid in enumerate(fleet.ids):
            d = decisions.get(vid)
            assigned[i] = -1 if d is None or d.target_id is None else d.target_id
            if d is not None and fleet.alive[i]:
                steer.append((i, d.path, d.course_rad))

    def planner_targets(last: Mapping[int, float]) -> tuple[Target, ...]:
        out = []
        for tg in targets:
            lv = last.get(tg.id)
            got = planned.get(tg.id)
            if got is None or got[0] is not tg or got[1] != lv:
                got = (tg, lv, replace(tg, last_visit_s=lv))
                planned[tg.id] = got
            out.append(got[2])
        return tuple(out)

    # How far any UAV-target distance can change in one physics step: a vehicle flies at
    # most max(initial, cruise) speed (the models only approach the commanded speed) and
    # an arc's chord is no longer than the arc; targets move in straight lines (folded).
    # Padded far beyond float rounding. It lets the metrics skip the disk test far from
    # the disks' edges (the test itself stays exact).
    vmax = max(float(fleet.speed.max(initial=0.0)), float(fleet.cruise.max(initial=0.0)))
    tmax = max((abs(tg.speed_mps) for tg in targets), default=0.0)
    max_move = (vmax + tmax) * dt * (1.0 + 1e-6) + 1e-6
    times: list[float] = []

    thresholds = sorted(set(appears.tolist()))
    active = appears <= -math.inf

    def record(step: int, t_s: float) -> list[Visit]:
        nonlocal active
        if thresholds and t_s >= thresholds[0]:
            # `t >= appears_s` only changes when t passes an appearance time.
            active = t_s >= appears
            while thresholds and t_s >= thresholds[0]:
                thresholds.pop(0)
        got = metrics.update_arrays(
            t_s, fleet.ids, fleet.x, fleet.y, fleet.alive, target_ids, tx, ty, tr, active,
            max_move_m=max_move, account_zones=False,
        )  # fmt: skip
        times.append(t_s)
        hist_x[step], hist_y[step] = fleet.x, fleet.y
        hist_alive[step] = fleet.alive
        hist_tgt[step] = assigned
        if moving:
            hist_txy[step, :, 0], hist_txy[step, :, 1] = tx, ty
        hist_tact[step] = active
        hist_info[step] = metrics.information
        if trace is not None:
            trace(_trace_row(t_s, fleet, decisions, targets))
        if trace_json is not None:
            trace_json(row_text(t_s))
        return got

    targets_text: list[Any] = [None, None, ""]
    """(targets tuple, active flags, its JSON) of the last trace row."""

    def row_text(t_s: float) -> str:
        flags = [tg.active(t_s) for tg in targets]
        if targets_text[0] is not targets or targets_text[1] != flags:
            body = ",".join(
                f'{{"id":{_js(tg.id)},"x":{_js(tg.x_m)},"y":{_js(tg.y_m)},'
                f'"radius_m":{_js(tg.radius_m)},"active":{_js(a)}}}'
                for tg, a in zip(targets, flags, strict=True)
            )
            targets_text[:] = [targets, flags, body]
        headings = theta_to_compass_deg(fleet.theta).tolist()
        xs, ys, alive = fleet.x.tolist(), fleet.y.tolist(), fleet.alive.tolist()
        uavs = []
        for i, vid in enumerate(fleet.ids):
            d = decisions.get(vid)
            uavs.append(
                f'{{"id":{_js(vid)},"x":{_js(xs[i])},"y":{_js(ys[i])},'
                f'"heading_deg":{_js(round(headings[i], 2))},"alive":{_js(alive[i])},'
                f'"target":{_js(None if d is None else d.target_id)}}}'
            )
        return f'{{"t":{_js(t_s)},"uavs":[{",".join(uavs)}],"targets":[{targets_text[2]}]}}'

    def apply_losses(t_s: float) -> bool:
        lost = False
        for vid, t_lose in lose_at.items():
            i = index[vid]
            if fleet.alive[i] and t_s >= t_lose:
                fleet.kill(i)
                decisions.pop(vid, None)
                events.append((t_s, f"lost UAV {vid}"))
                lost = True
        if lost:
            on_decisions()
        return lost

    pending_event = apply_losses(0.0)
    visits.extend(record(0, 0.0))
    pending_event = pending_event or bool(visits)
    per_second = max(1, round(1.0 / dt))
    next_loss = min(lose_at.values(), default=math.inf)
    t_next = round(0 * dt, 9)
    for step in range(n_steps):
        t = t_next
        for appears_s, tid in popups:
            if t - dt < appears_s <= t:
                events.append((t, f"pop-up target {tid}"))
                pending_event = True
        if step % per_plan == 0 or pending_event:
            world = World(
                t_s=t,
                region=scenario.region,
                vehicles=fleet.world_vehicles(),
                targets=planner_targets(metrics.last_visit_s),
                zones=scenario.forbidden,
            )
            t0 = clock()
            result = the_planner.step(world)
            plan_ms.append((clock() - t0) * 1000.0)
            pending_event = False
            for new in result.decisions:
                i = index[new.vehicle_id]
                if new.path is not paths[i]:
                    prog[i] = 0.0
                    paths[i] = new.path
                decisions[new.vehicle_id] = new
            on_decisions()
        course = fleet.theta.copy()
        if steer:
            xs, ys = fleet.x.tolist(), fleet.y.tolist()
            ths, vs = fleet.theta.tolist(), fleet.speed.tolist()
            for i, path, course_rad in steer:
                if path is None:
                    course[i] = course_rad
                    continue
                if follow is None:
                    follow = _default_follower(fleet.groups[0][0], dt)
                course[i], prog[i] = follow(path, xs[i], ys[i], ths[i], vs[i], prog[i])
        fleet.step(course, dt)
        if moving:
            targets = advance_targets(targets, scenario.region, dt, t_s=t, zones=scenario.forbidden)
            tx = np.array([tg.x_m for tg in targets], dtype=np.float64)
            ty = np.array([tg.y_m for tg in targets], dtype=np.float64)
        t_next = round((step + 1) * dt, 9)
        if t_next >= next_loss:
            if apply_losses(t_next):
                pending_event = True
            due = [t_l for vid, t_l in lose_at.items() if fleet.alive[index[vid]]]
            next_loss = min(due, default=math.inf)
        got = record(step + 1, t_next)
        if got:
            visits.extend(got)
            pending_event = True
        if progress is not None and (step + 1) % per_second == 0:
            progress(t_next, duration)
    if not moving:
        hist_txy[:, :, 0], hist_txy[:, :, 1] = tx, ty
    hist_clear = metrics.add_zone_samples(times, hist_x, hist_y, hist_alive)

    summary = metrics.summary(scenario.name, objective, plan_ms, len(plan_ms))
    history = SimHistory(
        t_s=np.round(np.arange(n_steps + 1) * dt, 9),
        uav_ids=fleet.ids,
        uav_xy=np.stack([hist_x, hist_y], axis=-1),
        uav_alive=hist_alive,
        uav_target=hist_tgt,
        target_ids=tuple(t.id for t in targets),
        target_xy=hist_txy,
        target_active=hist_tact,
        information=hist_info,
        clearance_m=hist_clear,
        visits=tuple(visits),
        events=tuple(events),
    )
    return SimResult(summary=summary, history=history)


def _js(v: Any) -> str:
    """json.dumps of one scalar, as the json module writes it (floats by repr, NaN, Infinity)."""
    if v is None:
        return "null"
    if v is True:
        return "true"
    if v is False:
        return "false"
    if type(v) is int:
        return int.__repr__(v)
    if type(v) is float:
        if v != v:
            return "NaN"
        if v in (math.inf, -math.inf):
            return "Infinity" if v > 0 else "-Infinity"
        return float.__repr__(v)
    return json.dumps(v)


def _trace_row(
    t_s: float, fleet: _Fleet, decisions: Mapping[int, DecisionLike], targets: Sequence[Target]
) -> dict[str, Any]:
    headings = theta_to_compass_deg(fleet.theta)
    uavs = []
    for i, vid in enumerate(fleet.ids):
        d = decisions.get(vid)
        uavs.append(
            {
                "id": vid,
                "x": float(fleet.x[i]),
                "y": float(fleet.y[i]),
                "heading_deg": round(float(headings[i]), 2),
                "alive": bool(fleet.alive[i]),
                "target": None if d is None else d.target_id,
            }
        )
    return {
        "t": t_s,
        "uavs": uavs,
        "targets": [
            {
                "id": t.id,
                "x": t.x_m,
                "y": t.y_m,
                "radius_m": t.radius_m,
                "active": t.active(t_s),
            }
            for t in targets
        ],
    }
