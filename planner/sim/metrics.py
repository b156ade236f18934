"""Mission accounting: information (eq 7), visits, forbidden-zone violations (DESIGN §3, §5).

`MissionMetrics` is an incremental accumulator fed with samples (time, UAV
positions, target disks). The offline simulator feeds it every physics step;
the GCS feeds it from telemetry; `summary_from_trace` feeds it from a DESIGN §5
trace, so the summary of a run can always be recomputed from its trace.

Conventions:
- A target is visited while an alive UAV is inside its disk (distance <= radius);
  while visited its last-visit time is the sample time, so CI_j = I_j.
  Before its first visit CI_j = 0; an inactive (not yet popped-up) target adds 0.
- Between two samples t0 < t1 the information of each target decays from its
  state at t0: the integral of I exp(-(t - t_last)/tau) over [t0, t1] is exact.
  A visit that starts inside the interval counts from t1.
- `visits` counts entries per target id (a UAV crossing into the disk);
  `visit_sequence` lists, per UAV id, the targets it entered in order.
- `fr_violation_s` is UAV-seconds inside any zone: each alive UAV found inside a
  zone at a sample is charged the interval that ends there.
- `min_fr_clearance_m` is min over samples and alive UAVs of (distance to a
  zone centre - its radius); None when the mission has no zones.

Fairness (DESIGN §5 "Fairness keys"), on the same samples and conventions:
- Target j appears at its `appears_s` from the registry (clamped to [first sample,
  first sample where it is active]), else at the first sample where it is active.
- Idle time is t minus the later of the appearance and the last visit, 0 while
  visited. A visit that starts inside an interval counts from its end (as for the
  information), so a gap closed by a visit at t1 is t1 - (last visit or appearance);
  a target still unvisited at the last sample counts its open gap up to then.
- share_j integrates CI_j / I_j = exp(-(t - t_last)/tau_j) from the appearance to
  the last sample, per stretch between visit samples in closed form (the same
  integral as the information's interval by interval), divided by that span.
- With no target ever active the fairness values are None (like the clearance
  without zones). `jain` is 0 when no target was ever visited (k = 0 of K).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from planner.sim.motion import advance_targets
from planner.world import ForbiddenZone

if TYPE_CHECKING:
    from planner.scenario import Scenario

F64 = NDArray[np.float64]
DEFAULT_INFO = 1.0
DEFAULT_TAU_S = 100.0


@dataclass(frozen=True)
class UavSample:
    """One UAV at one sample time."""

    id: int
    x_m: float
    y_m: float
    alive: bool = True


@dataclass(frozen=True)
class TargetSample:
    """One target disk at one sample time; info/tau None = take them from the registry."""

    id: int
    x_m: float
    y_m: float
    radius_m: float
    active: bool = True
    info: float | None = None
    tau_s: float | None = None


@dataclass(frozen=True)
class TargetFairness:
    """One target's share of attention over the mission (DESIGN §5 `per_target`)."""

    visits: int
    """Entries into its disk."""
    share: float
    """Time average of CI_j / I_j from its appearance to the end, in [0, 1]."""
    worst_idle_s: float
    """Its largest idle time, seconds."""
    tau_s: float
    """Its information time constant, seconds."""


@dataclass(frozen=True)
class Fairness:
    """The DESIGN §5 fairness keys over the targets that appeared (values None: none did)."""

    per_target: Mapping[int, TargetFairness]
    coverage: float | None
    """Targets visited at least once / targets that appeared."""
    worst_idle_s: float | None
    """Largest idle time of any target at any time, seconds."""
    worst_idle_tau: float | None
    """The worst target's worst idle time / its tau (of ties, the largest ratio)."""
    jain: float | None
    """Jain's index of the shares: (sum s)^2 / (K sum s^2); 0 when every share is 0."""
    min_share: float | None


def fairness_of(per_target: Mapping[int, TargetFairness], visited: Iterable[int]) -> Fairness:
    """Aggregate per-target figures into the summary's fairness keys."""
    if not per_target:
        return Fairness({}, None, None, None, None, None)
    seen = set(visited)
    shares = [f.share for f in per_target.values()]
    worst = max(f.worst_idle_s for f in per_target.values())
    worst_tau = max(
        f.worst_idle_s / f.tau_s for f in per_target.values() if f.worst_idle_s == worst
    )
    squares = sum(v * v for v in shares)
    k = len(per_target)
    return Fairness(
        per_target=per_target,
        coverage=sum(1 for tid in per_target if tid in seen) / k,
        worst_idle_s=worst,
        worst_idle_tau=worst_tau,
        jain=sum(shares) ** 2 / (k * squares) if squares > 0.0 else 0.0,
        min_share=min(shares),
    )


@dataclass(frozen=True)
class Visit:
    """UAV `uav_id` entered target `target_id` at `t_s`."""

    t_s: float
    uav_id: int
    target_id: int


class MissionMetrics:
    """Accumulates eq 7 information, visits and zone clearance over a mission."""

    def __init__(
        self,
        zones: Sequence[ForbiddenZone],
        target_params: Mapping[int, tuple[float, float]] | None = None,
        appears_s: Mapping[int, float] | None = None,
    ) -> None:
        """`target_params` maps target id -> (I_j, tau_j s); unknown ids use the samples' own.

        `appears_s` maps target id -> its appearance time (the scenario's `appears_s`);
        targets without one appear at the first sample that has them active.
        """
        self._zones = np.array([(z.x_m, z.y_m, z.radius_m) for z in zones], dtype=np.float64)
        self._zones = self._zones.reshape(-1, 3)
        self._params = dict(target_params or {})
        self._t_first: float | None = None
        self._t_last: float | None = None
        self._integral = 0.0
        self._last_info = 0.0
        self._last_visit: dict[int, float] = {}
        self._active: dict[int, bool] = {}
        self._inside: set[tuple[int, int]] = set()
        self._visits: dict[int, int] = {}
        self._sequence: dict[int, list[int]] = {}
        self._violation_s = 0.0
        self._min_clearance = math.inf
        self.last_clearance_m = math.inf
        """Smallest zone clearance over alive UAVs at the latest sample (inf: no zones/UAVs)."""
        # Exponentials of eq 7 at the latest sample (`_information_at`) and at the one being
        # integrated to (`_integrate`), so each target costs one math.exp per sample.
        self._terms: list[tuple[int, float, float, float, float]] = []
        """(target id, last visit, I_j, tau_j, exp(-(t - last visit) / tau_j)) of the active
        visited targets at the latest sample t, in the order eq 7 sums them."""
        self._exp_memo_t: float | None = None
        self._exp_fresh: dict[int, float] = {}
        self._known_ids: Sequence[int] | None = None
        self._active_ids: Sequence[int] | None = None
        self._active_flags: list[bool] | None = None
        self._uav_ids: Sequence[int] | None = None
        self._alive_flags: list[bool] | None = None
        self._slack_m = -math.inf
        """How far every UAV-target distance is from its disk's edge at the last exact test,
        less the motion bounds given since (`update_arrays(max_move_m=...)`)."""
        self._appears_s = dict(appears_s or {})
        self._appeared: dict[int, float] = {}
        """Target id -> its appearance time, for the targets active at some sample."""
        self._worst_gap: dict[int, float] = {}
        """Target id -> its largest idle time closed by a visit so far."""
        self._share_s: dict[int, float] = {}
        """Target id -> integral of CI_j / I_j up to its last visit, seconds."""

    @classmethod
    def for_scenario(cls, scenario: Scenario) -> MissionMetrics:
        return cls(
            scenario.forbidden,
            {t.id: (t.info, t.tau_s) for t in scenario.targets},
            {t.id: t.appears_s for t in scenario.targets},
        )

    def _param(self, t: TargetSample) -> tuple[float, float]:
        info, tau = self._params.get(t.id, (DEFAULT_INFO, DEFAULT_TAU_S))
        return (info if t.info is None else t.info, tau if t.tau_s is None else t.tau_s)

    def _information_at(self, t_s: float) -> float:
        """Eq 7 at `t_s`, reusing the exponentials `_integrate` just computed at `t_s`.

        Same terms, same order and same `math.exp` arguments as the plain sum, so the
        result is bit-for-bit the same; each target costs one exponential per sample.
        """
        total = 0.0
        fresh = self._exp_fresh
        terms: list[tuple[int, float, float, float, float]] = []
        for tid, t_visit in self._last_visit.items():
            if self._active.get(tid, False):
                info, tau = self._params.get(tid, (DEFAULT_INFO, DEFAULT_TAU_S))
                got = 1.0 if t_visit == t_s else fresh.get(tid)  # exp(-0 / tau) = 1
                e = math.exp(-(t_s - t_visit) / tau) if got is None else got
                terms.append((tid, t_visit, info, tau, e))
                total += info * e
        self._terms, self._exp_memo_t = terms, t_s
        return total

    def _integrate(self, t0: float, t1: float) -> float:
        """Exact integral of eq 7 over [t0, t1] from the state at t0 (the previous sample)."""
        total = 0.0
        fresh: dict[int, float] = {}
        if self._exp_memo_t == t0:
            # The terms of eq 7 at t0, as `_information_at` left them: the same targets,
            # order, visit times and parameters (nothing changes between the two calls).
            for tid, t_visit, info, tau, e0 in self._terms:
                e1 = math.exp(-(t1 - t_visit) / tau)
                fresh[tid] = e1
                total += info * tau * (e0 - e1)
        else:
            for tid, t_visit in self._last_visit.items():
                if self._active.get(tid, False):
                    info, tau = self._params.get(tid, (DEFAULT_INFO, DEFAULT_TAU_S))
                    e0 = math.exp(-(t0 - t_visit) / tau)
                    e1 = math.exp(-(t1 - t_visit) / tau)
                    fresh[tid] = e1
                    total += info * tau * (e0 - e1)
        self._exp_fresh = fresh
        return total

    def _advance(self, t_s: float) -> float:
        """Integrate up to `t_s`; the interval length (0 at the first sample)."""
        if self._t_last is not None and t_s < self._t_last:
            raise ValueError(f"samples must be in time order: {t_s} after {self._t_last}")
        dt = 0.0 if self._t_last is None else t_s - self._t_last
        self._exp_fresh = {}
        if self._t_last is not None:
            self._integral += self._integrate(self._t_last, t_s)
        else:
            self._t_first = t_s
        self._t_last = t_s
        return dt

    def update(
        self, t_s: float, uavs: Sequence[UavSample], targets: Sequence[TargetSample]
    ) -> list[Visit]:
        """Account the interval since the previous sample; return the visits that began now."""
        dt = self._advance(t_s)
        for t in targets:
            self._params.setdefault(t.id, self._param(t))
            if t.info is not None or t.tau_s is not None:
                self._params[t.id] = self._param(t)
                self._exp_fresh.pop(t.id, None)  # computed with the old (I_j, tau_j)
        f64 = np.float64
        return self._sample(
            t_s,
            dt,
            [u.id for u in uavs],
            np.array([u.x_m for u in uavs], dtype=f64),
            np.array([u.y_m for u in uavs], dtype=f64),
            np.array([u.alive for u in uavs], dtype=bool),
            [t.id for t in targets],
            np.array([t.x_m for t in targets], dtype=f64),
            np.array([t.y_m for t in targets], dtype=f64),
            np.array([t.radius_m for t in targets], dtype=f64),
            np.array([t.active for t in targets], dtype=bool),
        )

    def update_arrays(
        self,
        t_s: float,
        uav_ids: Sequence[int],
        x_m: F64,
        y_m: F64,
        alive: NDArray[np.bool_],
        target_ids: Sequence[int],
        target_x_m: F64,
        target_y_m: F64,
        target_radius_m: F64,
        target_active: NDArray[np.bool_],
        max_move_m: float | None = None,
        account_zones: bool = True,
    ) -> list[Visit]:
        """`update` for callers that hold the samples as arrays (the simulator, every step).

        (N,) UAV ids, positions and alive flags; (K,) target ids, centres, radii and
        active flags; each target's (I_j, tau_j) from the registry. Same result as
        `update` with the equivalent samples, without building them.

        `max_move_m`, an upper bound of how much any UAV-target distance can have
        changed since the previous sample, lets the disk test be skipped while no
        pair is that close to a disk's edge (who is inside is then unchanged; the
        test is exact whenever it runs). With `account_zones` False the zone
        clearance is left to one `add_zone_samples` call over all the samples.
        """
        dt = self._advance(t_s)
        if target_ids is not self._known_ids:
            for tid in target_ids:
                self._params.setdefault(tid, (DEFAULT_INFO, DEFAULT_TAU_S))
            self._known_ids = target_ids
        return self._sample(
            t_s, dt, uav_ids, x_m, y_m, alive,
            target_ids, target_x_m, target_y_m, target_radius_m, target_active,
            max_move_m, account_zones,
        )  # fmt: skip

    def add_zone_samples(
        self, t_s: Sequence[float], x_m: F64, y_m: F64, alive: NDArray[np.bool_]
    ) -> F64:
        """Account the zones for samples given to `update_arrays(account_zones=False)`.

        `t_s` (T,) are those samples' times in order, the first being this
        accumulator's first sample; `x_m`, `y_m`, `alive` are (T, N). Returns the
        (T,) smallest clearance over alive UAVs per sample (inf without zones or
        alive UAVs). Same violation seconds and minimum clearance as per-sample
        accounting: the same distances, and the same additions in the same order
        (samples without a violation add 0).
        """
        times = list(t_s)
        out = np.full(len(times), math.inf)
        zones = self._zones
        if not len(zones) or not times:
            return out
        chunk = 4096
        for lo in range(0, len(times), chunk):
            hi = min(lo + chunk, len(times))
            d = np.hypot(
                x_m[lo:hi, :, None] - zones[None, None, :, 0],
                y_m[lo:hi, :, None] - zones[None, None, :, 1],
            )
            clearance = d - zones[None, None, :, 2]
            clearance[~alive[lo:hi]] = math.inf
            out[lo:hi] = clearance.min(axis=(1, 2))
            inside = np.count_nonzero((clearance < 0.0).any(axis=2), axis=1)
            for i in np.flatnonzero(inside).tolist():
                s = lo + i
                dt = 0.0 if s == 0 else times[s] - times[s - 1]
                self._violation_s += dt * int(inside[i])
        some = out[np.isfinite(out)]
        if some.size:
            self._min_clearance = min(self._min_clearance, float(some.min()))
        return out

    def _sample(
        self,
        t_s: float,
        dt: float,
        uav_ids: Sequence[int],
        x: F64,
        y: F64,
        alive: NDArray[np.bool_],
        target_ids: Sequence[int],
        tx: F64,
        ty: F64,
        tr: F64,
        active: NDArray[np.bool_],
        max_move_m: float | None = None,
        account_zones: bool = True,
    ) -> list[Visit]:
        flags = active.tolist()
        alive_flags = alive.tolist()
        same = (
            flags == self._active_flags
            and target_ids is self._active_ids
            and alive_flags == self._alive_flags
            and uav_ids is self._uav_ids
        )
        if not same:
            appeared = self._appeared
            for tid, a in zip(target_ids, flags, strict=True):
                self._active[tid] = a
                if a and tid not in appeared:
                    t_first = t_s if self._t_first is None else self._t_first
                    appeared[tid] = max(t_first, min(self._appears_s.get(tid, t_s), t_s))
            self._active_flags, self._active_ids = flags, target_ids
            self._alive_flags, self._uav_ids = alive_flags, uav_ids
        all_alive = all(alive_flags)
        if not all_alive:
            x, y = x[alive], y[alive]
        self.last_clearance_m = math.inf
        zones = self._zones
        if account_zones and len(zones) and x.size:
            d = np.hypot(x[:, None] - zones[None, :, 0], y[:, None] - zones[None, :, 1])
            clearance = d - zones[None, :, 2]
            lowest = float(clearance.min())
            self.last_clearance_m = lowest
            self._min_clearance = min(self._min_clearance, lowest)
            if lowest < 0.0:
                self._violation_s += dt * int(np.count_nonzero((clearance < 0.0).any(axis=1)))

        visits: list[Visit] = []
        if same and max_move_m is not None and self._slack_m - max_move_m > 0.0:
            # No UAV-target distance can have crossed a disk's edge: same pairs inside.
            self._slack_m -= max_move_m
            inside_now = self._inside
        else:
            inside_now = set()
            self._slack_m = -math.inf
            if x.size and flags:
                d = np.hypot(x[:, None] - tx[None, :], y[:, None] - ty[None, :])
                gap = np.abs(d - tr[None, :])
                # Margin for the rounding of hypot and of the positions themselves.
                self._slack_m = float(gap.min()) - 1e-6 - 1e-12 * float(d.max())
                if any(flags):
                    hit = d <= tr[None, :]
                    hit &= active[None, :]
                    if hit.any():
                        ids = list(uav_ids)
                        if not all_alive:
                            ids = [u for u, a in zip(uav_ids, alive_flags, strict=True) if a]
                        for i, j in zip(*np.nonzero(hit), strict=True):
                            inside_now.add((ids[int(i)], target_ids[int(j)]))
            if inside_now != self._inside:
                for uav_id, target_id in sorted(inside_now - self._inside):
                    visits.append(Visit(t_s, uav_id, target_id))
                    self._visits[target_id] = self._visits.get(target_id, 0) + 1
                    self._sequence.setdefault(uav_id, []).append(target_id)
        if inside_now:
            self._mark_visited(t_s, inside_now, bool(visits))
        self._inside = inside_now
        self._last_info = self._information_at(t_s)
        return visits

    def _mark_visited(self, t_s: float, inside_now: set[tuple[int, int]], entered: bool) -> None:
        """Last-visit times of the targets visited at `t_s`; close their idle and share stretches.

        `entered`: some pair entered a disk at `t_s` (else every target visited now was
        visited at the previous sample too, and no idle gap ends). Targets are taken in
        the order of `inside_now`, so `_last_visit` gains new ids in the same order as
        ever (eq 7 sums in that order). The share adds the integral of exp(-(t - lv)/tau)
        over [lv, t_s], tau (1 - e1), with e1 the exponential `_integrate` left for t_s.
        """
        last, fresh, share, params = self._last_visit, self._exp_fresh, self._share_s, self._params
        if not entered:
            # Every sample while UAVs stay inside: keep this loop lean (the simulator's hot path).
            for _uav_id, tid in inside_now:
                lv = last[tid]
                if lv != t_s:  # else a second UAV in the same disk
                    tau = params[tid][1]
                    e1 = fresh.get(tid)
                    if e1 is None:
                        e1 = math.exp(-(t_s - lv) / tau)
                    share[tid] += tau * (1.0 - e1)
                    last[tid] = t_s
            return
        before = {j for _, j in self._inside}
        for _uav_id, tid in inside_now:
            prev = last.get(tid)
            if prev == t_s:
                continue
            if tid not in before:
                start = self._appeared.get(tid, t_s)
                gap = t_s - (start if prev is None or prev < start else prev)
                if gap > self._worst_gap.get(tid, 0.0):
                    self._worst_gap[tid] = gap
            if prev is None:
                share[tid] = 0.0
            else:
                tau = params[tid][1]
                e1 = fresh.get(tid)
                if e1 is None:
                    e1 = math.exp(-(t_s - prev) / tau)
                share[tid] += tau * (1.0 - e1)
            last[tid] = t_s

    def fairness(self) -> Fairness:
        """DESIGN §5 fairness keys over the samples so far (the latest sample is the end)."""
        t_end = self._t_last
        if t_end is None:
            return fairness_of({}, ())
        now = {j for _, j in self._inside}
        per: dict[int, TargetFairness] = {}
        for tid in sorted(self._appeared):
            start = self._appeared[tid]
            tau = self._params.get(tid, (DEFAULT_INFO, DEFAULT_TAU_S))[1]
            lv = self._last_visit.get(tid)
            worst = self._worst_gap.get(tid, 0.0)
            integral = self._share_s.get(tid, 0.0)
            if lv is not None:
                integral += tau * -math.expm1(-(t_end - lv) / tau)
            if tid not in now:
                worst = max(worst, t_end - (start if lv is None or lv < start else lv))
            span = t_end - start
            # appeared at the last sample: its instantaneous CI_j / I_j
            instant = 1.0 if tid in now else 0.0
            share = min(1.0, integral / span) if span > 0.0 else instant
            per[tid] = TargetFairness(self._visits.get(tid, 0), share, worst, tau)
        return fairness_of(per, self._last_visit)

    @property
    def last_visit_s(self) -> Mapping[int, float]:
        """Target id -> time it was last visited (absent = never)."""
        return dict(self._last_visit)

    @property
    def information(self) -> float:
        """Total instantaneous information at the latest sample (eq 7)."""
        return self._last_info

    @property
    def duration_s(self) -> float:
        if self._t_first is None or self._t_last is None:
            return 0.0
        return self._t_last - self._t_first

    @property
    def mean_information(self) -> float:
        """Time average of the total information over the samples' span."""
        return self._integral / self.duration_s if self.duration_s > 0 else self._last_info

    @property
    def fr_violation_s(self) -> float:
        return self._violation_s

    @property
    def min_fr_clearance_m(self) -> float | None:
        return None if math.isinf(self._min_clearance) else self._min_clearance

    def summary(
        self,
        scenario: str,
        objective: str,
        plan_times_ms: Sequence[float] = (),
        replans: int = 0,
    ) -> dict[str, Any]:
        """The DESIGN §5 summary JSON object (plan_time_ms values None without timings)."""
        times = np.asarray(plan_times_ms, dtype=np.float64)
        plan: dict[str, float | None]
        if times.size:
            plan = {
                "median": round(float(np.median(times)), 4),
                "p95": round(float(np.percentile(times, 95)), 4),
                "max": round(float(times.max()), 4),
            }
        else:
            plan = {"median": None, "p95": None, "max": None}
        clearance = self.min_fr_clearance_m
        return {
            "scenario": scenario,
            "duration_s": round(self.duration_s, 6),
            "objective": objective,
            "mean_information": round(self.mean_information, 6),
            "final_information": round(self._last_info, 6),
            "fr_violation_s": round(self._violation_s, 6),
            "min_fr_clearance_m": None if clearance is None else round(clearance, 3),
            "visits": {str(k): v for k, v in sorted(self._visits.items())},
            "visit_sequence": {str(k): list(v) for k, v in sorted(self._sequence.items())},
            "plan_time_ms": plan,
            "replans": int(replans),
            **fairness_keys(self.fairness()),
        }


def _r6(v: float | None) -> float | None:
    return None if v is None else round(v, 6)


def fairness_keys(f: Fairness) -> dict[str, Any]:
    """The summary JSON's fairness keys (DESIGN §5), rounded like the other figures."""
    return {
        "coverage": _r6(f.coverage),
        "worst_idle_s": _r6(f.worst_idle_s),
        "worst_idle_tau": _r6(f.worst_idle_tau),
        "jain": _r6(f.jain),
        "min_share": _r6(f.min_share),
        "per_target": {
            str(tid): {
                "visits": t.visits,
                "share": round(t.share, 6),
                "worst_idle_s": round(t.worst_idle_s, 6),
            }
            for tid, t in sorted(f.per_target.items())
        },
    }


def samples_from_row(row: Mapping[str, Any]) -> tuple[float, list[UavSample], list[TargetSample]]:
    """Decode one DESIGN §5 trace row."""
    uavs = [
        UavSample(int(u["id"]), float(u["x"]), float(u["y"]), bool(u.get("alive", True)))
        for u in row.get("uavs", ())
    ]
    targets = [
        TargetSample(
            int(t["id"]),
            float(t["x"]),
            float(t["y"]),
            float(t["radius_m"]),
            bool(t.get("active", True)),
        )
        for t in row.get("targets", ())
    ]
    return float(row["t"]), uavs, targets


def read_trace(path: str | Path) -> Iterable[dict[str, Any]]:
    """Yield the rows of a JSON Lines trace file."""
    with Path(path).open(encoding="utf-8") as f:
        for line in f:
            if line.strip():
                yield json.loads(line)


def summary_from_trace(
    trace_path: str | Path, scenario: Scenario, objective: str = ""
) -> dict[str, Any]:
    """Recompute the summary JSON from a DESIGN §5 trace (plan timings are not in a trace).

    Rows whose `targets` list is empty (the mock's ground truth) take the
    scenario's targets, active from their appearance time and moved between rows
    by the scenario's motion model (`planner.sim.motion`, as the GCS moves them).
    """
    metrics = MissionMetrics.for_scenario(scenario)
    fallback = scenario.initial_world().targets
    t_moved = 0.0
    objective = objective or str(scenario.planner.get("objective", ""))
    for row in read_trace(trace_path):
        t_s, uavs, targets = samples_from_row(row)
        if not row.get("targets"):
            if t_s > t_moved:
                fallback = advance_targets(fallback, scenario.region, t_s - t_moved, t_s=t_moved)
                t_moved = t_s
            targets = [
                TargetSample(t.id, t.x_m, t.y_m, t.radius_m, t.active(t_s)) for t in fallback
            ]
        metrics.update(t_s, uavs, targets)
    return metrics.summary(scenario.name, objective)
