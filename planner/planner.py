"""The online planner (paper, Figure 4 and the appendix algorithm): one `Planner.step` per period.

Each step, for the alive vehicles and active targets of a `World`:

1. world: infer visits from positions (a vehicle inside a target's disk is
   visiting it), vehicle losses and pop-ups (reported in `PlanResult.events`);
2. etas: exit headings (planner.exits) and ETA_ij = safe path length / V
   (planner.avoid, detours included; inf = no safe path);
3. reward: eq 8 / gain + eq 14 + eq 15 (planner.reward), rule-3 locks;
4. assign: rectangular assignment (planner.assign);
5. rules: rule 2 (longer horizon), rule 3 (ping-pong), backup rounds for
   N > K, rules 1 and 4 (holds, only where `rules.hold_is_safe`);
6. headings: a `Decision` per vehicle with its safe path.

Safety: a Decision's path always comes from planner.avoid (clear of the
zones); a vehicle with no safe path to any target loiters on a safe circle
(`avoid.safe_loiter`), else keeps its previous safe path, else escapes; a
hold is a bare course only where the straight run and a turning circle at its
end are clear. A new path is also checked with `min_clearance_m` before it is
emitted.

The planner is stateful across calls (assignments, visits, rule memory) but
deterministic; timings use the injected clock (STYLE 5).

Defaults, measured (benchmarks/results_table.py, ideal vehicle, full scenario
durations, mean_information): objective 'rate' 1.688 / 2.512 / 3.833 / 4.204
/ 3.931 on scenarios 1 / 2 / 3 / 4 / 5-tau100, against 'greedy' 1.688 / 1.804
/ 3.833 / 4.280 / 4.102, 'gain' 1.399 / 1.599 / 2.270 / 3.843 / 3.261 and
'paper' (eq 8 as printed) 1.487 / 2.158 / 0.585 / 3.702 / 2.729; over all 11
scenario files 'rate' averages 3.280. 'gain' is the one that reproduces the
paper's rotations (scenario 1: one UAV serves {1, 2}, the other {3, 4}).
With 'rate' and the revisit penalty off, rules 1 and 4 cost information in
closed loop (scenario 3, 1500 s: 4.10 without holds, 3.79 with; ArduPlane-like
model 4.31 vs 3.77): a 300 m target is wider than two R_min, so a vehicle can
circle through it without help, and a held straight run-out only lengthens the
loop. They stay on by default because they are the paper's (and keep
vehicles leaving and re-entering targets); switch them off per scenario with
`planner: {rule1: false, rule4: false}`.
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from planner import rules as R
from planner.assign import assign, assign_rounds
from planner.errors import PlannerError
from planner.exits import distance_order, exit_headings
from planner.reward import (
    OBJECTIVES,
    eta_max_s,
    greedy_choice,
    greedy_scores,
    reward_matrix,
)
from planner.units import min_turn_radius_m
from planner.world import Region, World

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

STAGES = ("world", "etas", "reward", "assign", "rules", "headings", "total")
REVISIT_MODES = ("auto", "always", "off")


# --- configuration -------------------------------------------------------------------


@dataclass(frozen=True)
class PlannerConfig:
    """Planner settings; scenario files override them with `planner:` (from_overrides)."""

    objective: str = "rate"
    """Reward: 'paper' (eq 8 as printed), 'gain' (information added on arrival), 'rate'
    (information added per second of flight) or 'greedy' (uncoordinated baseline).
    Default 'rate': the highest mean information over the paper's scenarios (module doc)."""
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
    """Extra clearance passed to planner.avoid (None = its default, the R_min inflation)."""
    rules: R.RuleSet = field(default_factory=R.RuleSet)
    """Rules 1-4 switches and parameters."""

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise PlannerError(
                f"planner objective {self.objective!r}: use one of {', '.join(OBJECTIVES)}"
            )
        for name in ("switch_penalty", "eta_floor_s"):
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
    """A planner.avoid.SafePath to follow (clear of the zones), or None: hold course_rad."""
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


# --- the geometry the planner needs from planner.avoid / planner.guidance ---------------


class PathOracle(Protocol):
    """The safe-path services of planner.avoid the planner needs (a seam for tests)."""

    def lengths(self, starts: F64, r_min: F64, goals_xy: F64, goal_th: F64, zones: F64) -> F64: ...
    def path(
        self,
        start: tuple[float, float, float],
        r_min: float,
        goal_xy: tuple[float, float],
        goal_th: float,
        zones: F64,
    ) -> Any: ...
    def loiter(self, pose: tuple[float, float, float], r_min: float, zones: F64) -> Any: ...


class AvoidOracle:
    """PathOracle backed by planner.avoid, with one cached AvoidanceMap per zone layout."""

    def __init__(self, margin_m: float | None = None) -> None:
        self._avoid = importlib.import_module("planner.avoid")
        self._margin = margin_m
        self._map_key: bytes | None = None
        self._map: Any = None

    def _zones(self, zones: F64) -> Any:
        key = np.ascontiguousarray(zones, dtype=np.float64).tobytes()
        if key != self._map_key:
            self._map = self._avoid.AvoidanceMap(zones)
            self._map_key = key
        return self._map

    def lengths(self, starts: F64, r_min: F64, goals_xy: F64, goal_th: F64, zones: F64) -> F64:
        margin = None if self._margin is None else np.full(r_min.shape, self._margin)
        out = self._avoid.safe_path_lengths(
            starts, r_min, goals_xy, goal_th, self._zones(zones), margin_m=margin
        )
        return np.asarray(out, dtype=np.float64)

    def path(
        self,
        start: tuple[float, float, float],
        r_min: float,
        goal_xy: tuple[float, float],
        goal_th: float,
        zones: F64,
    ) -> Any:
        return self._avoid.safe_path(
            start, r_min, goal_xy, goal_th, self._zones(zones), margin_m=self._margin
        )

    def loiter(self, pose: tuple[float, float, float], r_min: float, zones: F64) -> Any:
        return self._avoid.safe_loiter(pose, r_min, self._zones(zones))


@dataclass(frozen=True)
class _Track:
    """A path issued to a vehicle, sampled once so later checks are O(1) scalar maths."""

    path: Any
    t_s: float
    """When it was issued (the vehicle was at its start)."""
    step_m: float
    xs: list[float]
    ys: list[float]
    ths: list[float]

    @staticmethod
    def of(path: Any, t_s: float, speed_mps: float) -> _Track:
        step = max(0.5 * speed_mps, 1.0)
        x, y, th = path.sample(step)
        return _Track(path, t_s, step, np.asarray(x).tolist(), np.asarray(y).tolist(),
                      np.asarray(th).tolist())  # fmt: skip

    def index(self, s_m: float) -> int:
        return min(max(round(s_m / self.step_m), 0), len(self.xs) - 1)

    def expected_s(self, t_s: float, speed_mps: float) -> float:
        return speed_mps * (t_s - self.t_s)

    def remaining(self, t_s: float, speed_mps: float) -> bool:
        return self.expected_s(t_s, speed_mps) < float(self.path.length_m)

    def on_track(self, t_s: float, x: float, y: float, speed_mps: float, tol_m: float) -> bool:
        """Still where the path expects the vehicle now (within tol_m), and not at its end."""
        s = self.expected_s(t_s, speed_mps)
        if s >= float(self.path.length_m):
            return False
        i = self.index(s)
        return math.hypot(self.xs[i] - x, self.ys[i] - y) <= tol_m

    def course(self, t_s: float, speed_mps: float, lookahead_s: float = 2.0) -> float:
        """The path's heading lookahead_s of flight ahead of where the vehicle should be.

        Informational: a follower steers along `path` with planner.guidance.
        """
        return self.ths[self.index(self.expected_s(t_s, speed_mps) + speed_mps * lookahead_s)]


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


@dataclass(frozen=True)
class _Snapshot:
    """The arrays of one step (alive vehicles x active targets)."""

    vid: I64
    x: F64
    y: F64
    th: F64
    v: F64
    rmin: F64
    tid: I64
    txy: F64
    trad: F64
    info: F64
    tau: F64
    t_last: F64
    appears: F64
    tvx: F64
    tvy: F64
    zones: F64


class Planner:
    """Stateful online planner; `step(world)` every planning period and on events."""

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
        self._mem: dict[int, _Memory] = {}
        self._known_targets: set[int] | None = None
        self._vrow: dict[int, int] = {}
        self._tcol: dict[int, int] = {}
        self._visit_mat = np.full((0, 0), np.nan)
        self._index_key: tuple[bytes, bytes] | None = None
        self._index: tuple[I64, I64] = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._order_key: bytes | None = None
        self._order: I64 = np.zeros((0, 0), dtype=np.int64)
        self._pingpong = R.EMPTY_PINGPONG
        self._locks: list[R.Lock] = []

    @property
    def oracle(self) -> PathOracle:
        if self._oracle is None:
            self._oracle = AvoidOracle(self.config.margin_m)
        return self._oracle

    # -- public -------------------------------------------------------------------------

    def step(self, world: World) -> PlanResult:
        clock = self._clock
        marks = [clock()]
        events: list[str] = []
        snap = self._snapshot(world)
        t = float(world.t_s)
        self._track_fleet(snap, events)
        inside = self._track_visits(snap, t, events)
        marks.append(clock())

        eta, goal_th, goals = self._etas(snap, world.region)
        marks.append(clock())

        n, k = eta.shape
        cfg = self.config
        prev_col = self._prev_cols(snap)
        recent = self._recent_matrix(snap, t)
        emax = eta_max_s(world.region.width_m, world.region.height_m, snap.v)
        rows = {int(v): i for i, v in enumerate(snap.vid)}
        cols = {int(j): c for c, j in enumerate(snap.tid)}
        self._locks = [lk for lk in self._locks if lk.until_s > t]

        revisit = cfg.revisit_penalty == "always" or (
            cfg.revisit_penalty == "auto" and n < k and cfg.objective in ("paper", "gain")
        )

        def rmat(t_eval: float, t_last: F64, sel: I64 | None = None) -> F64:
            e = eta if sel is None else eta[sel]
            return reward_matrix(
                cfg.objective,
                e,
                info=snap.info,
                tau_s=snap.tau,
                t_last_s=t_last,
                appears_s=snap.appears,
                t_s=t_eval,
                eta_max=emax if sel is None else emax[sel],
                prev_col=prev_col if sel is None else prev_col[sel],
                recent=recent if sel is None else recent[sel],
                switch_weight=cfg.switch_penalty,
                revisit=revisit,
                eta_floor_s=cfg.eta_floor_s,
            )

        greedy = cfg.objective == "greedy"
        rew = np.zeros((n, k))
        if k and n:
            if greedy:
                rew = greedy_scores(
                    eta,
                    info=snap.info,
                    tau_s=snap.tau,
                    t_last_s=snap.t_last,
                    t_s=t,
                    eta_floor_s=cfg.eta_floor_s,
                )
            else:
                rew = R.apply_locks(rmat(t, snap.t_last), rows, cols, self._locks)
        marks.append(clock())

        if not (k and n):
            choice = np.full(n, -1, dtype=np.int64)
        elif greedy:
            choice = greedy_choice(rew)
        else:
            choice = assign(rew)
        marks.append(clock())

        if k and n and not greedy:
            choice = self._rule2(choice, prev_col, rew, rmat, t, rows, cols, snap.t_last)
            choice = self._rule3(choice, prev_col, rew, snap, t, events)
            if cfg.backup_rounds and (choice < 0).any():
                choice = self._backups(choice, eta, snap, t, rmat)
        hold = self._holds(choice, snap, t, inside)
        marks.append(clock())

        decisions = self._decide(choice, hold, goal_th, goals, snap, t)
        marks.append(clock())

        timings = {name: (marks[i + 1] - marks[i]) * 1000.0 for i, name in enumerate(STAGES[:-1])}
        timings["total"] = (marks[-1] - marks[0]) * 1000.0
        return PlanResult(t_s=t, decisions=decisions, timings_ms=timings, events=tuple(events))

    # -- world ---------------------------------------------------------------------------

    @staticmethod
    def _snapshot(world: World) -> _Snapshot:
        vs = world.alive_vehicles()
        ts = world.active_targets()
        nan = math.nan
        # One pass per kind; R_min is computed in one vectorised call, not per vehicle.
        va = np.array(
            [(v.id, v.x_m, v.y_m, v.theta_rad, v.speed_mps, v.max_bank_deg) for v in vs],
            dtype=np.float64,
        ).reshape(-1, 6)
        tr = [v.turn_radius_m for v in vs]
        rmin = min_turn_radius_m(va[:, 4], va[:, 5]) if vs else np.zeros(0)
        if any(r is not None for r in tr):
            rmin = np.array([rm if r is None else r for r, rm in zip(tr, rmin, strict=True)])
        ta = np.array(
            [
                (
                    x.id, x.x_m, x.y_m, x.radius_m, x.info, x.tau_s,
                    nan if x.last_visit_s is None else x.last_visit_s,
                    x.appears_s, x.speed_mps, x.theta_rad,
                )
                for x in ts
            ],
            dtype=np.float64,
        ).reshape(-1, 10)  # fmt: skip
        return _Snapshot(
            vid=va[:, 0].astype(np.int64),
            x=va[:, 1].copy(),
            y=va[:, 2].copy(),
            th=va[:, 3].copy(),
            v=va[:, 4].copy(),
            rmin=np.asarray(rmin, dtype=np.float64),
            tid=ta[:, 0].astype(np.int64),
            txy=ta[:, 1:3].copy(),
            trad=ta[:, 3].copy(),
            info=ta[:, 4].copy(),
            tau=ta[:, 5].copy(),
            t_last=ta[:, 6].copy(),
            appears=ta[:, 7].copy(),
            tvx=ta[:, 8] * np.cos(ta[:, 9]),
            tvy=ta[:, 8] * np.sin(ta[:, 9]),
            zones=world.zone_array,
        )

    def _track_fleet(self, snap: _Snapshot, events: list[str]) -> None:
        alive = {int(v) for v in snap.vid}
        for vid in sorted(set(self._mem) - alive):
            events.append(f"lost {vid}")
            del self._mem[vid]
            self._locks = [lk for lk in self._locks if lk.vehicle_id != vid]
        for vid in alive:
            self._mem.setdefault(vid, _Memory())
        active = {int(j) for j in snap.tid}
        if self._known_targets is not None:
            events.extend(f"popup {j}" for j in sorted(active - self._known_targets))
        self._known_targets = (
            active if self._known_targets is None else self._known_targets | active
        )

    def _track_visits(self, snap: _Snapshot, t: float, events: list[str]) -> NDArray[np.bool_]:
        """Who is inside which target now; updates exits, per-vehicle visit times, t_last."""
        n, k = snap.vid.size, snap.tid.size
        if n == 0 or k == 0:
            for vid in snap.vid:
                m = self._mem[int(vid)]
                if m.inside >= 0:
                    m.inside, m.exit_s = -1, t
            return np.zeros((n, k), dtype=bool)
        d = np.hypot(snap.x[:, None] - snap.txy[None, :, 0], snap.y[:, None] - snap.txy[None, :, 1])
        inside = d <= snap.trad[None, :]
        # A visit refreshes the target now (the world's last_visit_s may lag a step).
        seen = inside.any(axis=0)
        snap.t_last[seen] = t
        self._store_visits(snap, inside, t)
        any_in = np.asarray(inside.any(axis=1), dtype=bool)
        first = np.argmax(inside, axis=1)
        for i, vid in enumerate(snap.vid.tolist()):
            m = self._mem[vid]
            now = -1
            if any_in[i]:
                col_assigned = self._tcol_of(snap, m.target)
                now = (
                    m.target
                    if col_assigned is not None and inside[i, col_assigned]
                    else int(snap.tid[first[i]])
                )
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
        return inside

    @staticmethod
    def _tcol_of(snap: _Snapshot, target_id: int) -> int | None:
        if target_id < 0:
            return None
        hit = np.flatnonzero(snap.tid == target_id)
        return int(hit[0]) if hit.size else None

    def _indices(self, snap: _Snapshot) -> tuple[I64, I64]:
        """Rows/cols of the persistent per-vehicle visit matrix for this snapshot (cached)."""
        key = (snap.vid.tobytes(), snap.tid.tobytes())
        if key == self._index_key:
            return self._index
        for vid in snap.vid.tolist():
            self._vrow.setdefault(vid, len(self._vrow))
        for tid in snap.tid.tolist():
            self._tcol.setdefault(tid, len(self._tcol))
        r, c = len(self._vrow), len(self._tcol)
        if self._visit_mat.shape != (r, c):
            grown = np.full((r, c), np.nan)
            a, b = self._visit_mat.shape
            grown[:a, :b] = self._visit_mat
            self._visit_mat = grown
        rows = np.fromiter((self._vrow[v] for v in snap.vid.tolist()), np.int64, snap.vid.size)
        cols = np.fromiter((self._tcol[j] for j in snap.tid.tolist()), np.int64, snap.tid.size)
        self._index_key, self._index = key, (rows, cols)
        return rows, cols

    def _store_visits(self, snap: _Snapshot, inside: NDArray[np.bool_], t: float) -> None:
        rows, cols = self._indices(snap)
        ii, jj = np.nonzero(inside)
        self._visit_mat[rows[ii], cols[jj]] = t

    def _recent_matrix(self, snap: _Snapshot, t: float) -> NDArray[np.bool_]:
        """(N, K) True where the same vehicle visited the target less than tau_j ago."""
        rows, cols = self._indices(snap)
        vt = self._visit_mat[np.ix_(rows, cols)]
        with np.errstate(invalid="ignore"):
            return np.asarray((t - vt) < snap.tau[None, :])

    def _prev_cols(self, snap: _Snapshot) -> I64:
        col = {int(j): c for c, j in enumerate(snap.tid)}
        return np.fromiter(
            (col.get(self._mem[v].target, -1) for v in snap.vid.tolist()), np.int64, snap.vid.size
        )

    # -- ETAs ----------------------------------------------------------------------------

    def _etas(self, snap: _Snapshot, region: Region) -> tuple[F64, F64, F64]:
        """(ETA (N, K) s, goal headings (N, K), goals (K, 2)): where each target is aimed at."""
        n, k = snap.vid.size, snap.tid.size
        if n == 0 or k == 0:
            return np.zeros((n, k)), np.zeros((n, k)), snap.txy
        key = snap.txy.tobytes()
        if key != self._order_key:
            self._order = distance_order(snap.txy)
            self._order_key = key
        taken = np.zeros(k, dtype=bool)
        prev = self._prev_cols(snap)
        taken[prev[prev >= 0]] = True
        vxy = np.stack([snap.x, snap.y], axis=1)
        starts = np.stack([snap.x, snap.y, snap.th], axis=1)
        speed = np.maximum(snap.v, 1e-9)[:, None]
        goal_th = exit_headings(snap.txy, self._order, taken, vxy)
        eta = self.oracle.lengths(starts, snap.rmin, snap.txy, goal_th, snap.zones) / speed
        goals = snap.txy
        moving = (snap.tvx != 0.0) | (snap.tvy != 0.0)
        if self.config.intercept and moving.any():
            first = np.where(np.isfinite(eta), eta, np.inf).min(axis=0)
            lead = np.where(moving & np.isfinite(first), first, 0.0)
            pred = predict_positions(snap.txy, snap.tvx, snap.tvy, lead, region)
            th2 = exit_headings(pred, self._order, taken, vxy)
            eta2 = self.oracle.lengths(starts, snap.rmin, pred, th2, snap.zones) / speed
            # Keep the current position where the predicted point cannot be reached at all.
            use = (lead > 0.0) & np.isfinite(eta2).any(axis=0)
            eta = np.where(use[None, :], eta2, eta)
            goal_th = np.where(use[None, :], th2, goal_th)
            goals = np.where(use[:, None], pred, snap.txy)
        return np.asarray(eta, dtype=np.float64), goal_th, goals

    # -- rules -----------------------------------------------------------------------------

    def _rule2(
        self,
        choice: I64,
        prev_col: I64,
        rew: F64,
        rmat: Callable[[float, F64], F64],
        t: float,
        rows: Mapping[int, int],
        cols: Mapping[int, int],
        t_last: F64,
    ) -> I64:
        rs = self.config.rules
        if not rs.rule2:
            return choice
        n = choice.size
        ok_prev = prev_col >= 0
        keepable = np.zeros(n, dtype=bool)
        keepable[ok_prev] = np.isfinite(rew[np.flatnonzero(ok_prev), prev_col[ok_prev]])
        prev = np.where(keepable, prev_col, -1)
        if not ((prev >= 0) & (choice != prev)).any():
            return choice
        long_r = R.apply_locks(rmat(t + rs.horizon_s, t_last), rows, cols, self._locks)
        long = assign(long_r)
        return R.rule2_confirm(prev, choice, long)

    def _rule3(
        self,
        choice: I64,
        prev_col: I64,
        rew: F64,
        snap: _Snapshot,
        t: float,
        events: list[str],
    ) -> I64:
        rs = self.config.rules
        if not rs.rule3:
            return choice
        ids = snap.vid.tolist()
        tids = snap.tid.tolist()
        prev_map = {
            v: (tids[c] if c >= 0 else -1) for v, c in zip(ids, prev_col.tolist(), strict=True)
        }
        new_map = {
            v: (tids[c] if c >= 0 else -1) for v, c in zip(ids, choice.tolist(), strict=True)
        }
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

    def _backups(
        self, choice: I64, eta: F64, snap: _Snapshot, t: float, rmat: Callable[..., F64]
    ) -> I64:
        """N > K: further rounds for unassigned vehicles, targets re-priced after their cover."""

        def backup(free: I64, current: I64) -> F64:
            k = snap.tid.size
            cover = np.full(k, np.inf)
            got = np.flatnonzero(current >= 0)
            np.minimum.at(cover, current[got], eta[got, current[got]])
            t_last = np.where(np.isfinite(cover), t + cover, snap.t_last)
            return rmat(t, t_last, free)

        return assign_rounds(_fixed(choice, snap.tid.size), backup)

    def _holds(self, choice: I64, snap: _Snapshot, t: float, inside: NDArray[np.bool_]) -> F64:
        rs = self.config.rules
        n = choice.size
        hold = np.zeros(n)
        if n == 0 or not (rs.rule1 or rs.rule4):
            return hold
        tids = snap.tid
        assigned = np.where(choice >= 0, tids[np.maximum(choice, 0)] if tids.size else -1, -1)
        mems = [self._mem[v] for v in snap.vid.tolist()]
        recent = np.fromiter((m.recent for m in mems), np.int64, n)
        in_recent = np.fromiter((m.inside >= 0 and m.inside == m.recent for m in mems), bool, n)
        since = np.fromiter((t - m.exit_s for m in mems), np.float64, n)
        if rs.rule1:
            hold = np.maximum(
                hold,
                R.rule1_hold_s(
                    assigned, recent, in_recent, since, snap.v, snap.rmin, rs.hold_turn_radii
                ),
            )
        if rs.rule4:
            hold = np.maximum(
                hold, R.rule4_hold_s(assigned, recent, in_recent, since, rs.reentry_s)
            )
        return hold

    # -- decisions --------------------------------------------------------------------------

    def _decide(
        self, choice: I64, hold: F64, goal_th: F64, goals: F64, snap: _Snapshot, t: float
    ) -> tuple[Decision, ...]:
        n = choice.size
        held = np.array([self._mem[v].hold_course for v in snap.vid.tolist()], dtype=object)
        course_hold = np.fromiter(
            (snap.th[i] if held[i] is None else float(held[i]) for i in range(n)), np.float64, n
        )
        safe = np.zeros(n, dtype=bool)
        h = np.flatnonzero((hold > 0.0) & (choice >= 0))
        if h.size:
            safe[h] = R.hold_is_safe(
                snap.x[h], snap.y[h], course_hold[h], snap.v[h], hold[h], snap.rmin[h], snap.zones
            )
        out: list[Decision] = []
        for i, vid in enumerate(snap.vid.tolist()):
            m = self._mem[vid]
            c = int(choice[i])
            tid = int(snap.tid[c]) if c >= 0 else -1
            if c >= 0 and hold[i] > 0.0 and safe[i]:
                m.hold_course = float(course_hold[i])
                m.target = tid
                out.append(Decision(vid, tid, None, float(course_hold[i]), "hold"))
                continue
            m.hold_course = None
            if c >= 0:
                path = self._target_path(m, i, c, goal_th, goals, snap, t)
                if path is not None and m.track is not None:
                    m.target = tid
                    course = m.track.course(t, float(snap.v[i]))
                    out.append(Decision(vid, tid, path, course, "target"))
                    continue
            m.target = -1
            out.append(self._fallback(m, i, snap, t))
        return tuple(out)

    def _target_path(
        self, m: _Memory, i: int, c: int, goal_th: F64, goals: F64, snap: _Snapshot, t: float
    ) -> Any:
        """The safe path to target column c: the previous one if still right, else a new one."""
        gx, gy = float(goals[c, 0]), float(goals[c, 1])
        gth = float(goal_th[i, c])
        tid = int(snap.tid[c])
        r = float(snap.rmin[i])
        v = float(snap.v[i])
        if m.track is not None and m.path_key is not None and m.path_key[0] == tid:
            _, kx, ky, kth = m.path_key
            # The old path still serves while its end is well inside the target's disk (a
            # moving target drifts a few metres per period) and the exit heading is within
            # ~3 degrees; otherwise every moving target would cost a new path each period.
            same_goal = (
                math.hypot(kx - gx, ky - gy) <= max(0.05 * r, 0.25 * float(snap.trad[c]))
                and abs(math.remainder(kth - gth, 2 * math.pi)) < 0.05
            )
            # Reuse only while the vehicle is within R_min / 4 of where the path expects it.
            if same_goal and m.track.on_track(t, float(snap.x[i]), float(snap.y[i]), v, 0.25 * r):
                return m.track.path
        pose = (float(snap.x[i]), float(snap.y[i]), float(snap.th[i]))
        path = self.oracle.path(pose, r, (gx, gy), gth, snap.zones)
        if path is None or not _clear(path, snap.zones):
            return None
        m.track, m.path_key = _Track.of(path, t, v), (tid, gx, gy, gth)
        return path

    def _fallback(self, m: _Memory, i: int, snap: _Snapshot, t: float) -> Decision:
        """No target path: safe loiter, else the previous safe path, else escape."""
        vid = int(snap.vid[i])
        pose = (float(snap.x[i]), float(snap.y[i]), float(snap.th[i]))
        v = float(snap.v[i])
        tol = 0.25 * float(snap.rmin[i])
        tr = m.track
        if tr is not None and m.path_key is None and tr.on_track(t, pose[0], pose[1], v, tol):
            return Decision(vid, None, tr.path, tr.course(t, v), "loiter")  # keep circling
        loiter = self.oracle.loiter(pose, float(snap.rmin[i]), snap.zones)
        if loiter is not None:
            m.track, m.path_key = _Track.of(loiter, t, v), None
            return Decision(vid, None, loiter, m.track.course(t, v), "loiter")
        if tr is not None and tr.remaining(t, v):
            return Decision(vid, None, tr.path, tr.course(t, v), "previous")
        return Decision(vid, None, None, _escape_course(pose, snap.zones), "escape")


def predict_positions(xy: F64, vx: F64, vy: F64, lead_s: F64, region: Region) -> F64:
    """(K, 2) target centres lead_s seconds ahead: straight lines folded at the region edges.

    Same motion model as planner.motion (without its optional zone bounces).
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


def _clear(path: Any, zones: F64) -> bool:
    """Defence in depth: a new path must not touch any zone."""
    if zones.shape[0] == 0:
        return True
    return bool(float(path.min_clearance_m(zones)) >= 0.0)


def _escape_course(pose: tuple[float, float, float], zones: F64) -> float:
    """Straight away from the nearest zone's centre (or keep the course without zones)."""
    x, y, th = pose
    if zones.shape[0] == 0:
        return th
    d = np.hypot(zones[:, 0] - x, zones[:, 1] - y) - zones[:, 2]
    j = int(np.argmin(d))
    return float(math.atan2(y - zones[j, 1], x - zones[j, 0]))


__all__ = ["STAGES", "Decision", "PathOracle", "PlanResult", "Planner", "PlannerConfig"]
