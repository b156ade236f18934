"""The online planner (paper, Figure 4 and the appendix algorithm): one `Planner.step` per period.

Each step, for the alive vehicles and active targets of a `World`:

1. world: infer visits from positions (a vehicle inside a target's disk is
   visiting it), vehicle losses and pop-ups (reported in `PlanResult.events`);
2. etas: exit headings (planner.exits) and ETA_ij = safe path length / V
   (planner.geometry.avoid, detours included; inf = no safe path);
3. reward: eq 8 / gain + eq 14 + eq 15 (planner.reward), rule-3 locks;
4. assign: rectangular assignment (planner.assign);
5. rules: rule 2 (longer horizon), rule 3 (ping-pong), backup rounds for
   N > K, rules 1 and 4 (holds, only where `rules.hold_is_safe`);
6. headings: a `Decision` per vehicle with its safe path.

Safety: a Decision's path always comes from planner.geometry.avoid (clear of the
zones); a vehicle with no safe path to any target loiters on a safe circle
(`avoid.safe_loiter`), else keeps its previous safe path, else escapes; a
hold is a bare course only where the straight run and a turning circle at its
end are clear. A new path is also checked with `min_clearance_m` before it is
emitted.

The planner is stateful across calls (assignments, visits, rule memory) but
deterministic; timings use the injected clock (STYLE 5).

The default objective is 'fresh' (planner.reward): 'rate''s information per
second of flight plus a staleness bonus that grows without bound with a
target's idle time, so no target is left behind, and, up to 12 targets, the
patrol guard (`PlannerConfig.patrol_guard`): once a target would go unvisited
longer than 0.7 x planner.patrol's tours' idle, the fleet flies those tours
until the fleet or the targets change. 'rate' alone scores the most
information on the paper's scenarios by camping UAVs on the nearest targets
and never visiting others; 'gain' is the one that reproduces the paper's
rotations (scenario 1: one UAV serves {1, 2}, the other {3, 4}). The measured
comparison of every objective (information, coverage, worst idle, Jain, plan
times) is docs/results.md, with the command that produces it. Rules 1 and 4
stay on by default because they are the paper's; switch them off per scenario
with `planner: {rule1: false, rule4: false}` (docs/results.md has what they
cost in closed loop).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner import rules as R
from planner.assign import assign, assign_rounds
from planner.errors import PlannerError
from planner.exits import distance_order, exit_headings, next_headings
from planner.patrol import DP_MAX_TARGETS, PatrolState
from planner.reward import (
    OBJECTIVES,
    RewardModel,
    eta_max_s,
    greedy_choice,
    greedy_scores,
    switch_penalty,
)
from planner.tracks import AvoidOracle, PathOracle, _clear_track, _escape_course, _Track
from planner.world import Region, Snapshot, World, WorldArrays

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

STAGES = ("world", "etas", "reward", "assign", "rules", "headings", "total")
_FEW_HOLD_CHECKS = 40
"""Up to this many hold x zone pairs, the quick hold test runs in Python (else numpy)."""
_SMALL_PAIRS = 2000
"""Up to this many vehicle/target pairs, test every pair for visits (fewer numpy calls)."""
REVISIT_MODES = ("auto", "always", "off")


# --- configuration -------------------------------------------------------------------


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings; scenario files override them with `planner:` (from_overrides)."""

    objective: str = "fresh"
    """Reward: 'paper' (eq 8 as printed), 'gain' (information added on arrival), 'rate'
    (information added per second of flight), 'fresh' ('rate' plus a staleness bonus that
    leaves no target behind, planner.reward, and the patrol guard), 'patrol' (planner.patrol's
    closed tours) or 'greedy' (uncoordinated baseline). Default 'fresh': every target
    visited, worst idle within 1.09 x 'patrol''s on the paper's scenarios (docs/results.md)."""
    switch_penalty: float = 0.1
    """Eq 15 penalty for changing a vehicle's assignment, eq-14 units (range 2)."""
    revisit_penalty: str = "auto"
    """Eq 15: ETA := max ETA for a target the same vehicle visited less than tau_j ago.
    'always', 'off', or 'auto': for 'paper' and 'gain' only while there are fewer vehicles
    than targets (N < K; with N >= K it would push every vehicle off its own target, against
    scenario 3); never for 'rate', whose gain-per-second already values a quick return at
    what it adds (measured: it raises mean information, docstring of planner.planner)."""
    backup_rounds: bool = True
    """N > K: place the extra vehicles in further re-priced rounds (else they loiter)."""
    eta_floor_s: float = 1.0
    """ETA floor when dividing a gain by ETA ('rate', 'greedy'), seconds."""
    intercept: bool = False
    """Moving targets: aim at where each target will be when its nearest vehicle arrives
    (one fixed-point step, straight-line motion folded at the region edges) instead of its
    current position."""
    margin_m: float | None = None
    """Extra clearance passed to planner.geometry.avoid (None = its default: R_min inflation)."""
    min_margin_m: float = 100.0
    """With margin_m None, the least clearance kept however tightly a vehicle turns: the
    R_min inflation is a turn radius, not a tracking-error budget, and a vehicle that
    plans with 54 m (PX4 SITL, steered by DO_REPOSITION points) strays more than that."""
    stale_after_tau: float = 1.5
    """'fresh': a visited target earns its staleness bonus once its idle time exceeds this
    many of its tau (planner.reward.staleness_bonus)."""
    stale_weight: float = 2.0
    """'fresh': the staleness bonus per tau of idle time beyond stale_after_tau, eq-14 units
    (a row spans 2 + switch_penalty, so weight w forces a target within (2.1 / w) tau)."""
    patrol_guard: float = 0.7
    """'fresh', up to planner.patrol.DP_MAX_TARGETS targets: the fleet flies the patrol tours
    (planner.patrol, as 'patrol' does) from the step at which a target, even reached by its
    nearest vehicle at once, would go unvisited longer than this many times the tours'
    steady worst idle, until the next change of the fleet or the targets; 0 = never."""
    rules: R.RuleSet = field(default_factory=R.RuleSet)
    """Rules 1-4 switches and parameters."""

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise PlannerError(
                f"planner objective {self.objective!r}: use one of {', '.join(OBJECTIVES)}"
            )
        for name in ("switch_penalty", "eta_floor_s", "stale_after_tau", "stale_weight",
                     "patrol_guard"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise PlannerError(f"planner {name}: must be a number")
            if v < 0:
                raise PlannerError(f"planner {name}: must be >= 0")
        if self.eta_floor_s <= 0:
            raise PlannerError("planner eta_floor_s: must be > 0")
        if self.revisit_penalty not in REVISIT_MODES:
            raise PlannerError(
                f"planner revisit_penalty {self.revisit_penalty!r}: use one of "
                + ", ".join(REVISIT_MODES)
            )
        for name in ("backup_rounds", "intercept"):
            if not isinstance(getattr(self, name), bool):
                raise PlannerError(f"planner {name}: must be true or false")
        if self.margin_m is not None and (
            isinstance(self.margin_m, bool)
            or not isinstance(self.margin_m, int | float)
            or not math.isfinite(self.margin_m)
            or self.margin_m < 0
        ):
            raise PlannerError("planner margin_m: must be a number >= 0 or null")
        m = self.min_margin_m
        if isinstance(m, bool) or not isinstance(m, int | float) or not 0 <= m < math.inf:
            raise PlannerError("planner min_margin_m: must be a number >= 0")
        if not isinstance(self.rules, R.RuleSet):
            raise PlannerError("planner rules: must be a RuleSet")

    @staticmethod
    def from_overrides(overrides: Mapping[str, Any] | None) -> PlannerConfig:
        """Build from a scenario's `planner:` mapping; raise PlannerError on unknown keys/values.

        Rule settings may be given flat (`rule3: false`, `horizon_s: 60`) or
        nested under `rules:`.
        """
        if overrides is None:
            return PlannerConfig()
        if not isinstance(overrides, Mapping):
            raise PlannerError("planner: overrides must be a mapping")
        top = {f.name for f in fields(PlannerConfig)} - {"rules"}
        rule_keys = {f.name for f in fields(R.RuleSet)}
        kw: dict[str, Any] = {}
        rule_kw: dict[str, Any] = {}
        for key, value in overrides.items():
            if key == "rules":
                if not isinstance(value, Mapping):
                    raise PlannerError("planner rules: must be a mapping")
                for rk, rv in value.items():
                    if rk not in rule_keys:
                        known = ", ".join(sorted(rule_keys))
                        raise PlannerError(f"planner rules: unknown key {rk!r} (known: {known})")
                    rule_kw[rk] = rv
            elif key in rule_keys:
                rule_kw[key] = value
            elif key == "revisit_penalty" and isinstance(value, bool):
                kw[key] = "always" if value else "off"
            elif key in top:
                kw[key] = value
            else:
                known = ", ".join(sorted(top | rule_keys | {"rules"}))
                raise PlannerError(f"planner: unknown key {key!r} (known: {known})")
        return PlannerConfig(rules=R.RuleSet(**rule_kw), **kw)


# --- results ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Decision:
    """What one vehicle should do until the next planning step."""

    vehicle_id: int
    target_id: int | None
    """The target it is assigned to (also while holding a heading), None when loitering."""
    path: Any
    """A planner.geometry.avoid.SafePath to follow (clear of the zones), or None: hold course."""
    course_rad: float
    """Course to fly now, radians CCW from east (the path's, or the held heading)."""
    mode: str
    """'target', 'hold' (rules 1/4), 'loiter', 'previous' (keep the last safe path), 'escape'."""


@dataclass(frozen=True)
class PlanResult:
    """The output of one planning step."""

    t_s: float
    decisions: tuple[Decision, ...]
    timings_ms: dict[str, float]
    """Per stage: world, etas, reward, assign, rules, headings, total (milliseconds)."""
    events: tuple[str, ...]
    """What changed since the last step: 'lost 2', 'popup 7', 'visit 1->3', 'pingpong 1,2'."""


# --- per-vehicle memory ----------------------------------------------------------------


@dataclass
class _Memory:
    target: int = -1
    """Current assignment (target id), -1 none."""
    inside: int = -1
    """Target the vehicle is inside now, -1 none."""
    recent: int = -1
    """Target it is inside or last left, -1 none."""
    exit_s: float = math.nan
    """When it left `recent` (NaN while inside / never)."""
    hold_course: float | None = None
    """Heading being held (rules 1/4), None when not holding."""
    track: _Track | None = None
    """Last safe path issued."""
    path_key: tuple[int, float, float, float] | None = None
    """(target id, goal x, goal y, goal heading) the path was built for."""


class Planner:
    """Stateful online planner; `step(world)` every planning period and on events.

    What does not change between periods is kept, keyed on what it depends on:
    the target columns and R_min (planner.world.WorldArrays), the id -> row and
    column maps, the target distance order and the exit headings (the order
    and which targets are taken), the visit-matrix indices.
    """

    def __init__(
        self,
        config: PlannerConfig | None = None,
        *,
        oracle: PathOracle | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.config = config if config is not None else PlannerConfig()
        self._oracle_given = oracle
        self._oracle: PathOracle | None = oracle
        self._clock = clock
        self._arrays = WorldArrays()
        self._mem: dict[int, _Memory] = {}
        self._fleet_key: tuple[int, ...] | None = None
        self._targets_seen: int | None = None
        self._known_targets: set[int] | None = None
        self._rows_key: tuple[int, ...] | None = None
        self._rows: dict[int, int] = {}
        self._cols_key: tuple[int, ...] | None = None
        self._cols: dict[int, int] = {}
        self._vrow: dict[int, int] = {}
        self._tcol: dict[int, int] = {}
        self._visit_mat = np.full((0, 0), np.nan)
        self._index_key: tuple[tuple[int, ...], tuple[int, ...]] | None = None
        self._index: tuple[I64, I64] = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._index_is_identity = True
        self._order_version: int | None = None
        self._order_key: bytes | None = None
        self._order: I64 = np.zeros((0, 0), dtype=np.int64)
        self._order_gen = 0
        self._inside_vids: set[int] = set()
        """Vehicles inside a target at the last step (a superset: the others are outside)."""
        self._band_version: int | None = None
        self._band: tuple[I64, F64, float] = (np.zeros(0, np.int64), np.zeros(0), 0.0)
        self._emax_key: tuple[Region, bytes] | None = None
        self._emax: F64 = np.zeros(0)
        self._penalty_key: tuple[bytes, int, float] | None = None
        self._penalty: F64 = np.zeros((0, 0))
        self._heading_key: tuple[int, bytes, int] | None = None
        self._heading: F64 = np.zeros((0, 0))
        self._pingpong = R.EMPTY_PINGPONG
        self._locks: list[R.Lock] = []
        self._patrol = PatrolState()
        self._guard: tuple[tuple[int, ...], tuple[int, ...]] | None = None
        """'fresh': the (fleet, targets) for which the patrol guard fired (None: not fired)."""

    @property
    def oracle(self) -> PathOracle:
        if self._oracle is None:
            self._oracle = AvoidOracle(self.config.margin_m, self.config.min_margin_m)
        return self._oracle

    # -- public -------------------------------------------------------------------------

    def step(self, world: World) -> PlanResult:
        clock = self._clock
        marks = [clock()]
        events: list[str] = []
        snap = self._arrays.snapshot(world)
        t = float(world.t_s)
        self._track_fleet(snap, events)
        self._track_visits(snap, t, events)
        if self.config.objective == "patrol":
            return self._patrol_step(snap, world.region, t, events, marks)
        prev_col = self._prev_cols(snap)
        marks.append(clock())

        eta, goal_th, goals = self._etas(snap, world.region, prev_col)
        marks.append(clock())

        n, k = eta.shape
        cfg = self.config
        if cfg.objective == "fresh" and self._guarded(snap, world.region, t, eta, events):
            return self._patrol_step(snap, world.region, t, events, marks[:1])
        if self._locks:
            self._locks = [lk for lk in self._locks if lk.until_s > t]
        greedy = cfg.objective == "greedy"
        model: RewardModel | None = None
        if not (k and n):
            rew = np.zeros((n, k))
        elif greedy:
            rew = greedy_scores(
                eta,
                info=snap.info,
                tau_s=snap.tau,
                t_last_s=snap.t_last,
                t_s=t,
                eta_floor_s=cfg.eta_floor_s,
            )
        else:
            revisit = cfg.revisit_penalty == "always" or (
                cfg.revisit_penalty == "auto" and n < k and cfg.objective in ("paper", "gain")
            )
            model = RewardModel(
                cfg.objective,
                eta,
                info=snap.info,
                tau_s=snap.tau,
                appears_s=snap.appears,
                eta_max=self._eta_max(world.region, snap.v),
                prev_col=prev_col,
                recent=self._recent_matrix(snap, t) if revisit else None,
                switch_weight=cfg.switch_penalty,
                revisit=revisit,
                eta_floor_s=cfg.eta_floor_s,
                penalty=self._switch_penalty(prev_col, k),
                stale_after_tau=cfg.stale_after_tau,
                stale_weight=cfg.stale_weight,
            )
            rew = self._locked(model.matrix(t, snap.t_last), snap)
        marks.append(clock())

        if not (k and n):
            choice = np.full(n, -1, dtype=np.int64)
        elif greedy:
            choice = greedy_choice(rew)
        else:
            choice = assign(rew, validate=False)
        marks.append(clock())

        if model is not None:
            choice = self._rule2(choice, prev_col, rew, model, t, snap)
            choice = self._rule3(choice, prev_col, rew, snap, t, events)
            if cfg.backup_rounds and int(choice.min()) < 0:
                choice = self._backups(choice, eta, snap, t, model)
        hold = self._holds(choice, snap, t)
        marks.append(clock())

        decisions = self._decide(choice, hold, goal_th, goals, snap, t)
        marks.append(clock())

        timings = {name: (marks[i + 1] - marks[i]) * 1000.0 for i, name in enumerate(STAGES[:-1])}
        timings["total"] = (marks[-1] - marks[0]) * 1000.0
        return PlanResult(t_s=t, decisions=decisions, timings_ms=timings, events=tuple(events))

    def _guarded(
        self, snap: Snapshot, region: Region, t: float, eta: F64, events: list[str]
    ) -> bool:
        """'fresh''s patrol guard (`PlannerConfig.patrol_guard`): whether to fly the tours now.

        The tours are kept planned (re-planned on the same events as 'patrol''s) while
        the assignment flies; the guard fires when some target's idle time now plus its
        smallest ETA exceeds `patrol_guard` x the tours' steady worst idle, and holds
        until the fleet or the targets change. Firing re-plans the tours from where the
        vehicles are, with every target's age (the placement serves the stalest first).
        A step handed to the tours reports the ETAs judged here in its 'world' stage.
        """
        cfg = self.config
        n, k = eta.shape
        if not (cfg.patrol_guard > 0.0 and n and k and k <= DP_MAX_TARGETS):
            self._guard = None
            return False
        key = (snap.vids, snap.tids)
        if self._guard is not None:
            if self._guard == key:
                return True
            self._guard = None
            self._patrol.plan = None  # the fleet or the targets changed: fresh again
        state = self._patrol
        moving = (snap.tvx != 0.0) | (snap.tvy != 0.0)
        if state.due(snap.vids, snap.tids, snap.txy, moving, snap.trad,
                     float(np.median(snap.v))):  # fmt: skip
            self._replan_tours(snap, t)
        plan = state.plan
        if plan is None or not math.isfinite(plan.steady_idle_s):
            return False
        idle = t - np.where(np.isnan(snap.t_last), snap.appears, snap.t_last)
        late = idle + eta.min(axis=0) > cfg.patrol_guard * plan.steady_idle_s
        if not late.any():
            return False
        self._guard = key
        state.plan = None  # re-planned from here by _patrol_step
        events.append(f"guard {snap.tids[int(np.argmax(late))]}")
        return True

    def _replan_tours(self, snap: Snapshot, t: float) -> None:
        """planner.patrol's tours for the alive vehicles from where they are, with ages."""
        col = self._col_map(snap)
        recent = np.array([col.get(self._mem[v].recent, -1) for v in snap.vids])
        age = t - np.where(np.isnan(snap.t_last), snap.appears, snap.t_last)
        self._patrol.replan(self.oracle, snap.vids, snap.tids, snap.starts, snap.rmin,
                            snap.v, snap.txy, snap.zones, recent,
                            np.maximum(age, 0.0))  # fmt: skip

    def _patrol_step(
        self, snap: Snapshot, region: Region, t: float, events: list[str], marks: list[float]
    ) -> PlanResult:
        """`objective: patrol`: fly planner.patrol's tours (its module doc); the decisions,
        paths and their safety checks are the same `_decide` as every objective's.

        Stages: 'etas' is the re-plan (legs, joins, tours), 'assign' the tour progress.
        """
        clock = self._clock
        marks.append(clock())
        n, k = len(snap.vids), len(snap.tids)
        state = self._patrol
        moving = (snap.tvx != 0.0) | (snap.tvy != 0.0)
        if n and k and state.due(snap.vids, snap.tids, snap.txy, moving, snap.trad,
                                 float(np.median(snap.v))):  # fmt: skip
            col = self._col_map(snap)
            recent = np.array([col.get(self._mem[v].recent, -1) for v in snap.vids])
            age = t - np.where(np.isnan(snap.t_last), snap.appears, snap.t_last)
            plan = state.replan(self.oracle, snap.vids, snap.tids, snap.starts, snap.rmin,
                                snap.v, snap.txy, snap.zones, recent,
                                np.maximum(age, 0.0))  # fmt: skip
            events.append(f"patrol {plan.shape} {len(plan.tours)} {plan.worst_idle_s:.1f}")
        marks.append(clock())
        marks.append(clock())
        choice = np.full(n, -1, dtype=np.int64)
        goal_th = np.zeros((n, k))
        goals = snap.txy
        if n and k:
            choice, heading = state.advance(snap.vids, snap.x, snap.y, snap.txy, snap.trad)
            got = np.flatnonzero(choice >= 0)
            goal_th[got, choice[got]] = heading[got]
            aim = got[moving[choice[got]]]
            if aim.size:
                # Legs to a moving target aim where it will be when its nearest vehicle
                # gets there (the same one-step prediction as `intercept`).
                cols = np.unique(choice[aim])
                eta = self.oracle.lengths(
                    snap.starts[aim], snap.rmin[aim], snap.txy[cols], goal_th[np.ix_(aim, cols)],
                    snap.zones,
                ) / np.maximum(snap.v[aim], 1e-9)[:, None]  # fmt: skip
                mine = choice[aim][:, None] == cols[None, :]
                lead = np.zeros(k)
                best = np.where(mine & np.isfinite(eta), eta, np.inf).min(axis=0)
                lead[cols] = np.where(np.isfinite(best), best, 0.0)
                goals = predict_positions(snap.txy, snap.tvx, snap.tvy, lead, region)
        marks.append(clock())
        marks.append(clock())
        decisions = self._decide(choice, np.zeros(n), goal_th, goals, snap, t)
        marks.append(clock())
        timings = {name: (marks[i + 1] - marks[i]) * 1000.0 for i, name in enumerate(STAGES[:-1])}
        timings["total"] = (marks[-1] - marks[0]) * 1000.0
        return PlanResult(t_s=t, decisions=decisions, timings_ms=timings, events=tuple(events))

    # -- world ---------------------------------------------------------------------------

    def _track_fleet(self, snap: Snapshot, events: list[str]) -> None:
        if snap.vids != self._fleet_key:
            alive = set(snap.vids)
            for vid in sorted(set(self._mem) - alive):
                events.append(f"lost {vid}")
                del self._mem[vid]
                self._locks = [lk for lk in self._locks if lk.vehicle_id != vid]
            for vid in alive:
                self._mem.setdefault(vid, _Memory())
            self._fleet_key = snap.vids
        if snap.targets_version != self._targets_seen:
            active = set(snap.tids)
            if self._known_targets is not None:
                events.extend(f"popup {j}" for j in sorted(active - self._known_targets))
            self._known_targets = (
                active if self._known_targets is None else self._known_targets | active
            )
            self._targets_seen = snap.targets_version

    def _track_visits(self, snap: Snapshot, t: float, events: list[str]) -> None:
        """Who is inside which target now; updates exits, per-vehicle visit times, t_last."""
        n, k = len(snap.vids), len(snap.tids)
        if n == 0 or k == 0:
            for vid in snap.vids:
                m = self._mem[vid]
                if m.inside >= 0:
                    m.inside, m.exit_s = -1, t
            return
        ii, jj = self._inside_pairs(snap)
        first: dict[int, int] = {}
        pairs: set[tuple[int, int]] = set()
        if ii.size:
            # A visit refreshes the target now (the world's last_visit_s may lag a step).
            snap.t_last[jj] = t
            if self._uses_revisit():  # the per-vehicle visit times feed only that term
                rows, cols = self._indices(snap)
                if self._index_is_identity:
                    self._visit_mat[ii, jj] = t
                else:
                    self._visit_mat[rows[ii], cols[jj]] = t
            pairs = set(zip(ii.tolist(), jj.tolist(), strict=True))
            for i, j in sorted(pairs):
                first.setdefault(i, j)  # the lowest column a vehicle is inside
        tcol = self._col_map(snap)
        # Only a vehicle inside a target now, or inside one at the last step, can change.
        row = self._row_map(snap)
        was = (row[v] for v in self._inside_vids if v in row)
        inside_now: set[int] = set()
        for i in sorted(first.keys() | set(was)):
            vid = snap.vids[i]
            m = self._mem[vid]
            now = -1
            if i in first:
                c = tcol.get(m.target) if m.target >= 0 else None
                now = m.target if c is not None and (i, c) in pairs else snap.tids[first[i]]
            if now != m.inside:
                if m.inside >= 0:
                    m.recent, m.exit_s = m.inside, t
                if now >= 0:
                    m.recent, m.exit_s = now, math.nan
                    events.append(f"visit {vid}->{now}")
                    self._locks = [
                        lk
                        for lk in self._locks
                        if not (lk.vehicle_id == vid and lk.target_id == now)
                    ]
                m.inside = now
            if now >= 0:
                inside_now.add(vid)
        self._inside_vids = inside_now

    def _inside_pairs(self, snap: Snapshot) -> tuple[I64, I64]:
        """(rows, cols) of the vehicles inside a target's disk: hypot(dx, dy) <= radius.

        Small fleets test every pair. Larger ones test only the targets whose x lies
        within the largest radius (+1 m) of the vehicle's, found by binary search in
        the targets sorted by x (cached): hypot(dx, dy) >= |dx|, so no pair inside is
        missed, and the pairs tested get the very same hypot.
        """
        x, y, txy, trad = snap.x, snap.y, snap.txy, snap.trad
        if x.size * trad.size <= _SMALL_PAIRS:
            d = np.hypot(x[:, None] - txy[None, :, 0], y[:, None] - txy[None, :, 1])
            ii, jj = np.nonzero(d <= trad[None, :])
            return ii, jj
        if self._band_version != snap.targets_version:
            order = np.argsort(txy[:, 0], kind="stable")
            self._band = (order, txy[order, 0].copy(), float(trad.max()) + 1.0)
            self._band_version = snap.targets_version
        order, sx, reach = self._band
        lo = np.searchsorted(sx, x - reach, side="left")
        counts = np.searchsorted(sx, x + reach, side="right") - lo
        total = int(counts.sum())
        if total == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        ii = np.repeat(np.arange(x.size), counts)
        start = np.repeat(lo - (np.cumsum(counts) - counts), counts)
        jj = order[start + np.arange(total)]
        hit = np.hypot(x[ii] - txy[jj, 0], y[ii] - txy[jj, 1]) <= trad[jj]
        return ii[hit], jj[hit]

    def _uses_revisit(self) -> bool:
        """Whether eq 15's revisit term can apply at all (in some step, for some N, K)."""
        cfg = self.config
        return cfg.revisit_penalty == "always" or (
            cfg.revisit_penalty == "auto" and cfg.objective in ("paper", "gain")
        )

    def _row_map(self, snap: Snapshot) -> dict[int, int]:
        """Vehicle id -> row (cached while the fleet is the same)."""
        if snap.vids != self._rows_key:
            self._rows = {v: i for i, v in enumerate(snap.vids)}
            self._rows_key = snap.vids
        return self._rows

    def _col_map(self, snap: Snapshot) -> dict[int, int]:
        """Target id -> column (cached while the active targets are the same)."""
        if snap.tids != self._cols_key:
            self._cols = {j: c for c, j in enumerate(snap.tids)}
            self._cols_key = snap.tids
        return self._cols

    def _indices(self, snap: Snapshot) -> tuple[I64, I64]:
        """Rows/cols of the persistent per-vehicle visit matrix for this snapshot (cached)."""
        key = (snap.vids, snap.tids)
        if key == self._index_key:
            return self._index
        for vid in snap.vids:
            self._vrow.setdefault(vid, len(self._vrow))
        for tid in snap.tids:
            self._tcol.setdefault(tid, len(self._tcol))
        r, c = len(self._vrow), len(self._tcol)
        if self._visit_mat.shape != (r, c):
            grown = np.full((r, c), np.nan)
            a, b = self._visit_mat.shape
            grown[:a, :b] = self._visit_mat
            self._visit_mat = grown
        rows = np.array([self._vrow[v] for v in snap.vids], dtype=np.int64)
        cols = np.array([self._tcol[j] for j in snap.tids], dtype=np.int64)
        self._index_key, self._index = key, (rows, cols)
        self._index_is_identity = bool(
            (r, c) == (rows.size, cols.size)
            and (rows == np.arange(r)).all()
            and (cols == np.arange(c)).all()
        )
        return rows, cols

    def _recent_matrix(self, snap: Snapshot, t: float) -> NDArray[np.bool_]:
        """(N, K) True where the same vehicle visited the target less than tau_j ago."""
        rows, cols = self._indices(snap)
        vt = self._visit_mat if self._index_is_identity else self._visit_mat[np.ix_(rows, cols)]
        with np.errstate(invalid="ignore"):
            return np.asarray((t - vt) < snap.tau[None, :])

    def _prev_cols(self, snap: Snapshot) -> I64:
        """(N,) column of each vehicle's current assignment, -1 none."""
        col = self._col_map(snap)
        mem = self._mem
        return np.array([col.get(mem[v].target, -1) for v in snap.vids], dtype=np.int64)

    def _eta_max(self, region: Region, speed_mps: F64) -> F64:
        """reward.eta_max_s per vehicle, kept while the region and the speeds are the same."""
        key = (region, speed_mps.tobytes())
        if key != self._emax_key:
            self._emax = eta_max_s(region.width_m, region.height_m, speed_mps)
            self._emax_key = key
        return self._emax

    def _switch_penalty(self, prev_col: I64, k: int) -> F64:
        """Eq 15's switch penalty matrix, kept while the assignments are the same."""
        key = (prev_col.tobytes(), k, self.config.switch_penalty)
        if key != self._penalty_key:
            self._penalty = switch_penalty(prev_col, k, self.config.switch_penalty)
            self._penalty_key = key
        return self._penalty

    def _locked(self, r: F64, snap: Snapshot) -> F64:
        """Rule 3's locks applied to a reward matrix (the matrix itself when there are none)."""
        if not self._locks:
            return r
        return R.apply_locks(r, self._row_map(snap), self._col_map(snap), self._locks)

    # -- ETAs ----------------------------------------------------------------------------

    def _etas(self, snap: Snapshot, region: Region, prev: I64) -> tuple[F64, F64, F64]:
        """(ETA (N, K) s, goal headings (N, K), goals (K, 2)): where each target is aimed at."""
        n, k = len(snap.vids), len(snap.tids)
        if n == 0 or k == 0:
            return np.zeros((n, k)), np.zeros((n, k)), snap.txy
        if snap.targets_version != self._order_version:
            key = snap.txy.tobytes()
            if key != self._order_key:
                self._order = distance_order(snap.txy)
                self._order_key = key
                self._order_gen += 1
            self._order_version = snap.targets_version
        taken = np.zeros(k, dtype=bool)
        taken[prev[prev >= 0]] = True
        vxy = snap.starts[:, :2]
        speed = np.maximum(snap.v, 1e-9)[:, None]
        goal_th = self._exit_headings(snap, taken)
        eta = self.oracle.lengths(snap.starts, snap.rmin, snap.txy, goal_th, snap.zones) / speed
        goals = snap.txy
        moving = ((snap.tvx != 0.0) | (snap.tvy != 0.0)) if self.config.intercept else None
        if moving is not None and moving.any():
            first = np.where(np.isfinite(eta), eta, np.inf).min(axis=0)
            lead = np.where(moving & np.isfinite(first), first, 0.0)
            pred = predict_positions(snap.txy, snap.tvx, snap.tvy, lead, region)
            th2 = exit_headings(pred, self._order, taken, vxy)
            eta2 = self.oracle.lengths(snap.starts, snap.rmin, pred, th2, snap.zones) / speed
            # Keep the current position where the predicted point cannot be reached at all.
            use = (lead > 0.0) & np.isfinite(eta2).any(axis=0)
            eta = np.where(use[None, :], eta2, eta)
            goal_th = np.where(use[None, :], th2, goal_th)
            goals = np.where(use[:, None], pred, snap.txy)
        return np.asarray(eta, dtype=np.float64), goal_th, goals

    def _exit_headings(self, snap: Snapshot, taken: NDArray[np.bool_]) -> F64:
        """`exit_headings` for the current targets, kept while the order and `taken` hold.

        With two targets or more the heading at a target does not depend on the vehicle.
        """
        n = len(snap.vids)
        if len(snap.tids) < 2:
            return exit_headings(snap.txy, self._order, taken, snap.starts[:, :2])
        key = (self._order_gen, taken.tobytes(), n)
        if key != self._heading_key:
            th = next_headings(snap.txy, self._order, taken)
            self._heading = np.repeat(th[None, :], n, axis=0)
            self._heading_key = key
        return self._heading

    # -- rules -----------------------------------------------------------------------------

    def _rule2(
        self, choice: I64, prev_col: I64, rew: F64, model: RewardModel, t: float, snap: Snapshot
    ) -> I64:
        rs = self.config.rules
        if not rs.rule2:
            return choice
        # A vehicle can keep its current target only where that pair is still feasible.
        prev = [
            p if p >= 0 and math.isfinite(rew.item(i, p)) else -1
            for i, p in enumerate(prev_col.tolist())
        ]
        if all(p < 0 or c == p for p, c in zip(prev, choice.tolist(), strict=True)):
            return choice
        long = assign(
            self._locked(model.matrix(t + rs.horizon_s, snap.t_last), snap), validate=False
        )
        return R.rule2_confirm(np.array(prev, dtype=np.int64), choice, long)

    def _rule3(
        self,
        choice: I64,
        prev_col: I64,
        rew: F64,
        snap: Snapshot,
        t: float,
        events: list[str],
    ) -> I64:
        rs = self.config.rules
        if not rs.rule3:
            return choice
        prev_l, new_l = prev_col.tolist(), choice.tolist()
        if prev_l == new_l:
            return choice  # nothing changed: no swap, every count survives
        ids, tids = snap.vids, snap.tids
        prev_map = {v: (tids[c] if c >= 0 else -1) for v, c in zip(ids, prev_l, strict=True)}
        new_map = {v: (tids[c] if c >= 0 else -1) for v, c in zip(ids, new_l, strict=True)}
        self._pingpong, hits = R.rule3_update(self._pingpong, prev_map, new_map, rs.pingpong_swaps)
        out = choice.copy()
        for (a, b), tg in hits:
            x, y = sorted(tg)
            ia, ib = ids.index(a), ids.index(b)
            cx, cy = tids.index(x), tids.index(y)
            straight = R.pingpong_pairing(rew[np.ix_([ia, ib], [cx, cy])])
            ta_, tb_ = (x, y) if straight else (y, x)
            out[ia], out[ib] = tids.index(ta_), tids.index(tb_)
            until = t + rs.pingpong_lock_s
            self._locks = [lk for lk in self._locks if lk.vehicle_id not in (a, b)]
            self._locks += [R.Lock(a, ta_, until), R.Lock(b, tb_, until)]
            events.append(f"pingpong {a},{b}")
        return out

    def _backups(self, choice: I64, eta: F64, snap: Snapshot, t: float, model: RewardModel) -> I64:
        """N > K: further rounds for unassigned vehicles, targets re-priced after their cover."""

        def backup(free: I64, current: I64) -> F64:
            k = len(snap.tids)
            cover = np.full(k, np.inf)
            got = np.flatnonzero(current >= 0)
            np.minimum.at(cover, current[got], eta[got, current[got]])
            t_last = np.where(np.isfinite(cover), t + cover, snap.t_last)
            return model.select(free).matrix(t, t_last)

        return assign_rounds(_fixed(choice, len(snap.tids)), backup)

    def _holds(self, choice: I64, snap: Snapshot, t: float) -> F64:
        """(N,) seconds of heading hold due under rules 1 and 4 (0 = none)."""
        rs = self.config.rules
        n = choice.size
        hold = np.zeros(n)
        if n == 0 or not (rs.rule1 or rs.rule4):
            return hold
        # Both rules hold only a vehicle assigned to the target it is in or last left:
        # a few a period, priced one by one.
        tids, mem = snap.tids, self._mem
        for i, (vid, c) in enumerate(zip(snap.vids, choice.tolist(), strict=True)):
            if c < 0 or tids[c] < 0 or mem[vid].recent != tids[c]:
                continue
            m = mem[vid]
            inside = m.inside >= 0 and m.inside == m.recent
            hold[i] = R.hold_due_s(inside, t - m.exit_s, snap.v.item(i), snap.rmin.item(i), rs)
        return hold

    # -- decisions --------------------------------------------------------------------------

    def _decide(
        self, choice: I64, hold: F64, goal_th: F64, goals: F64, snap: Snapshot, t: float
    ) -> tuple[Decision, ...]:
        n = choice.size
        mems = [self._mem[v] for v in snap.vids]
        cl, hl = choice.tolist(), hold.tolist()
        xs, ys, ths = snap.x.tolist(), snap.y.tolist(), snap.th.tolist()
        vs, rs, ws = snap.v.tolist(), snap.rmin.tolist(), snap.w.tolist()
        course_hold = [
            ths[i] if m.hold_course is None else float(m.hold_course) for i, m in enumerate(mems)
        ]
        safe = [False] * n
        h = [i for i in range(n) if hl[i] > 0.0 and cl[i] >= 0]
        if h and len(h) * snap.zones.shape[0] <= _FEW_HOLD_CHECKS:
            # A few holds: clear the far ones in Python; the full test for the rest.
            zl = snap.zones.tolist()
            near = []
            for i in h:
                if R.hold_is_far(xs[i], ys[i], vs[i] * hl[i], rs[i], zl):
                    safe[i] = True
                else:
                    near.append(i)
            h = near
        if h:
            hi = np.array(h, dtype=np.int64)
            ok = R.hold_is_safe(
                snap.x[hi],
                snap.y[hi],
                np.array([course_hold[i] for i in h], dtype=np.float64),
                snap.v[hi],
                hold[hi],
                snap.rmin[hi],
                snap.zones,
            )
            for i, s in zip(h, ok.tolist(), strict=True):
                safe[i] = s
        out: list[Decision] = []
        for i, vid in enumerate(snap.vids):
            m = mems[i]
            c = cl[i]
            tid = snap.tids[c] if c >= 0 else -1
            if c >= 0 and hl[i] > 0.0 and safe[i]:
                m.hold_course = course_hold[i]
                m.target = tid
                out.append(Decision(vid, tid, None, course_hold[i], "hold"))
                continue
            m.hold_course = None
            pose = (xs[i], ys[i], ths[i])
            if c >= 0:
                goal = (goals.item(c, 0), goals.item(c, 1), goal_th.item(i, c))
                got = self._target_path(m, pose, vs[i], rs[i], tid, goal, snap, c, t)
                if got is not None:
                    m.target = tid
                    out.append(Decision(vid, tid, got[0], got[1], "target"))
                    continue
            m.target = -1
            out.append(self._fallback(m, vid, pose, vs[i], rs[i], snap.zones, t, ws[i]))
        return tuple(out)

    def _target_path(
        self,
        m: _Memory,
        pose: tuple[float, float, float],
        v: float,
        r: float,
        tid: int,
        goal: tuple[float, float, float],
        snap: Snapshot,
        c: int,
        t: float,
    ) -> tuple[Any, float] | None:
        """(safe path, course now) to target `tid` (column c): the previous path if still
        right, else a new one; None when there is no safe path."""
        gx, gy, gth = goal
        if m.track is not None and m.path_key is not None and m.path_key[0] == tid:
            _, kx, ky, kth = m.path_key
            # The old path still serves while its end is well inside the target's disk (a
            # moving target drifts a few metres per period) and the exit heading is within
            # ~3 degrees; otherwise every moving target would cost a new path each period.
            same_goal = (
                math.hypot(kx - gx, ky - gy) <= max(0.05 * r, 0.25 * snap.trad.item(c))
                and abs(math.remainder(kth - gth, 2 * math.pi)) < 0.05
            )
            # Reuse only while the vehicle is within R_min / 4 of where the path expects it.
            if same_goal:
                course = m.track.follow(t, pose[0], pose[1], v, 0.25 * r)
                if course is not None:
                    return m.track.path, course
        path = self.oracle.path(pose, r, (gx, gy), gth, snap.zones)
        track = None if path is None else _clear_track(path, snap.zones, t, v)
        if track is None:
            return None
        m.track, m.path_key = track, (tid, gx, gy, gth)
        return path, track.course(t, v)

    def _fallback(
        self,
        m: _Memory,
        vid: int,
        pose: tuple[float, float, float],
        v: float,
        r_min: float,
        zones: F64,
        t: float,
        turning: float = 0.0,
    ) -> Decision:
        """No target path: safe loiter, else the previous safe path, else escape.

        A loiter once issued is kept while the vehicle is within R_min of its circle,
        not only while it keeps the circle's schedule: one that lags (a slow course
        loop, a late link) is still on its way there, and a new circle each period,
        now on one side and now on the other, is what flies it straight on.
        """
        tol = 0.25 * r_min
        tr = m.track
        if tr is not None and m.path_key is None:
            course = tr.follow(t, pose[0], pose[1], v, tol)
            if course is None and tr.remaining(t, v):
                course = tr.course_near(pose[0], pose[1], v, r_min)
            if course is not None:
                return Decision(vid, None, tr.path, course, "loiter")  # keep circling
        loiter = self.oracle.loiter(pose, r_min, zones, turning)
        if loiter is not None:
            m.track, m.path_key = _Track.of(loiter, t, v), None
            return Decision(vid, None, loiter, m.track.course(t, v), "loiter")
        if tr is not None and tr.remaining(t, v):
            return Decision(vid, None, tr.path, tr.course(t, v), "previous")
        return Decision(vid, None, None, _escape_course(pose, zones), "escape")


def predict_positions(xy: F64, vx: F64, vy: F64, lead_s: F64, region: Region) -> F64:
    """(K, 2) target centres lead_s seconds ahead: straight lines folded at the region edges.

    Same motion model as planner.sim.motion (without its optional zone bounces).
    """

    def fold(p: F64, lo: float, hi: float) -> F64:
        span = hi - lo
        if span <= 0.0:
            return np.full_like(p, lo)
        u = np.mod(p - lo, 2.0 * span)
        return np.asarray(lo + np.where(u > span, 2.0 * span - u, u), dtype=np.float64)

    x = fold(xy[:, 0] + vx * lead_s, region.x_min_m, region.x_max_m)
    y = fold(xy[:, 1] + vy * lead_s, region.y_min_m, region.y_max_m)
    return np.stack([x, y], axis=1)


def _fixed(choice: I64, k: int) -> F64:
    """A reward matrix whose assignment is exactly `choice` (the rules' round-1 result)."""
    r = np.full((choice.size, k), -np.inf)
    got = np.flatnonzero(choice >= 0)
    r[got, choice[got]] = 0.0
    return r


__all__ = ["STAGES", "Decision", "PathOracle", "PlanResult", "Planner", "PlannerConfig"]
