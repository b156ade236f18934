"""The paper's rules 1-4 ("Path planner"), each a small pure function, switched by RuleSet.

- Rule 1, hold after a visit: if the vehicle's assigned target is the one it
  is visiting or has just left, keep the heading for
  `hold_turn_radii * R_min / V` seconds after leaving it (a duration that grows
  with speed, since R_min / V = V / (g tan(bank))). It crosses the target
  straight and turns back on a loop wide enough to pass through it again,
  instead of circling inside or clipping the edge (scenario 3).
- Rule 2, longer horizon: when the assignment would move a vehicle away from
  its current target, re-solve the assignment with the rewards evaluated at
  t + `horizon_s`; the change is made only if the longer horizon also moves the
  vehicle away. Otherwise the vehicle keeps its target, unless keeping it would
  give one target to two vehicles.
- Rule 3, ping-pong: when two vehicles swap the same two targets
  `pingpong_swaps` times running, each is locked to one of them (the pairing
  with the larger reward) until it reaches it or `pingpong_lock_s` passes.
- Rule 4, no re-entry: for `reentry_s` after leaving a target, a vehicle
  assigned to that same target goes on with the same heading rather than
  turning straight back into it.

Holding a heading is a bare course, so it is only allowed when it is safe:
`hold_is_safe` checks the straight run for the rest of the hold against the
zones inflated by R_min and asks that one of the two turning circles at its end
be clear, so the vehicle can always loiter afterwards. Otherwise the planner
does not hold.

Vehicle and target ids are plain ints; -1 means "none".
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import PlannerError

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
B = NDArray[np.bool_]


@dataclass(frozen=True)
class RuleSet:
    """Which of rules 1-4 are on, and their parameters."""

    rule1: bool = True
    """Rule 1: hold the heading after visiting the assigned target."""
    rule2: bool = True
    """Rule 2: confirm an assignment change over a longer horizon."""
    rule3: bool = True
    """Rule 3: break a two-vehicle ping-pong."""
    rule4: bool = True
    """Rule 4: no re-entry into the same target within reentry_s."""
    hold_turn_radii: float = 2.0
    """Rule 1 hold after leaving the target, in turn radii flown: seconds = this * R_min / V."""
    horizon_s: float = 30.0
    """Rule 2 look-ahead added to t when re-evaluating the rewards, seconds."""
    pingpong_swaps: int = 3
    """Rule 3: consecutive swaps of the same two targets that count as a ping-pong."""
    pingpong_lock_s: float = 120.0
    """Rule 3: longest time a ping-pong lock is kept, seconds."""
    reentry_s: float = 15.0
    """Rule 4: no re-entry into the same target for this long after leaving it, seconds."""

    def __post_init__(self) -> None:
        for name in ("hold_turn_radii", "horizon_s", "pingpong_lock_s", "reentry_s"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not np.isfinite(v) or v < 0:
                raise PlannerError(f"planner rule parameter {name}: must be a number >= 0")
        for name in ("rule1", "rule2", "rule3", "rule4"):
            if not isinstance(getattr(self, name), bool):
                raise PlannerError(f"planner rule switch {name}: must be true or false")
        if (
            not isinstance(self.pingpong_swaps, int)
            or isinstance(self.pingpong_swaps, bool)
            or self.pingpong_swaps < 1
        ):
            raise PlannerError("planner rule parameter pingpong_swaps: must be an integer >= 1")


# --- rules 1 and 4: holds -----------------------------------------------------------


def rule1_hold_s(
    assigned: I64,
    recent: I64,
    inside_recent: B,
    since_exit_s: F64,
    speed_mps: F64,
    r_min_m: F64,
    hold_turn_radii: float,
) -> F64:
    """(N,) seconds of heading hold still due under rule 1 (0 = no hold).

    `recent` is the target each vehicle is in or last left (-1 none),
    `inside_recent` whether it is still inside it, `since_exit_s` the time since
    it left (ignored while inside). Holds only when assigned == recent.
    """
    dur = hold_turn_radii * r_min_m / np.maximum(speed_mps, 1e-9)
    same = (assigned >= 0) & (assigned == recent)
    # fmax: a NaN since_exit_s (never left) leaves no hold.
    left = np.where(inside_recent, dur, np.fmax(dur - since_exit_s, 0.0))
    return np.asarray(np.where(same, np.maximum(left, 0.0), 0.0), dtype=np.float64)


def rule4_hold_s(
    assigned: I64, recent: I64, inside_recent: B, since_exit_s: F64, reentry_s: float
) -> F64:
    """(N,) seconds of heading hold still due under rule 4 (0 = no hold).

    A vehicle assigned to the target it left less than `reentry_s` ago may not
    turn back into it yet: it proceeds on its heading for the rest of that time.
    """
    same = (assigned >= 0) & (assigned == recent) & ~inside_recent
    left = np.fmax(reentry_s - np.asarray(since_exit_s, dtype=np.float64), 0.0)
    return np.asarray(np.where(same, left, 0.0), dtype=np.float64)


def hold_due_s(
    inside_recent: bool, since_exit_s: float, speed_mps: float, r_min_m: float, rules: RuleSet
) -> float:
    """Seconds of heading hold due under rules 1 and 4 for ONE vehicle whose assigned
    target is the one it is in or last left (0 = none): the scalar twin of
    max(0, rule1_hold_s, rule4_hold_s), same arithmetic, for the planner's few
    such vehicles a period. `since_exit_s` is NaN while it never left.
    """
    hold = 0.0
    left_ok = not math.isnan(since_exit_s)
    if rules.rule1:
        dur = rules.hold_turn_radii * r_min_m / max(speed_mps, 1e-9)
        if inside_recent:
            hold = max(hold, dur)
        elif left_ok:
            hold = max(hold, dur - since_exit_s)
    if rules.rule4 and not inside_recent and left_ok:
        hold = max(hold, rules.reentry_s - since_exit_s)
    return hold


def hold_is_safe(
    x_m: F64,
    y_m: F64,
    course_rad: F64,
    speed_mps: F64,
    hold_s: F64,
    r_min_m: F64,
    zones: F64,
) -> B:
    """(N,) True where flying straight on `course_rad` for `hold_s` is safe.

    Safe = the straight run keeps at least R_min from every zone (the paper's
    R_i + R_min safety circle) and one of the two turning circles at its end
    does not touch any zone, so the vehicle can loiter there afterwards.

    Every point of the run and of both circles lies within |L| + |R_min| of the
    start (L = V hold), so a zone whose centre is farther from the start than
    that plus its radius plus R_min (and a 1 m margin for rounding) cannot be
    touched: such vehicles are accepted at once, the others get the exact test.
    """
    z = np.asarray(zones, dtype=np.float64).reshape(-1, 3)
    x, y = np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64)
    n = x.shape[0]
    if z.shape[0] == 0:
        return np.ones(n, dtype=bool)
    r = np.asarray(r_min_m, dtype=np.float64)
    length = speed_mps * hold_s
    d_start = np.hypot(x[:, None] - z[None, :, 0], y[:, None] - z[None, :, 1])
    reach = (np.abs(length) + np.abs(r) + r + 1.0)[:, None] + z[None, :, 2]
    far = (d_start - reach > 1e-9 * d_start).all(axis=1)
    out = np.ones(n, dtype=bool)
    rest = np.flatnonzero(~far)
    if rest.size:
        th = np.asarray(course_rad, dtype=np.float64)
        out[rest] = _hold_is_safe_exact(
            x[rest], y[rest], th[rest], np.asarray(length, dtype=np.float64)[rest], r[rest], z
        )
    return out


def hold_is_far(
    x_m: float, y_m: float, length_m: float, r_min_m: float, zones: Sequence[Sequence[float]]
) -> bool:
    """`hold_is_safe`'s quick accept for one hold, in Python floats (a few holds a period).

    True when every zone is too far from the start (x, y) for a run of `length_m`
    and its end circles to touch it, so `hold_is_safe` is True; False means only
    "run the full test". `zones` is a sequence of (x_m, y_m, radius_m).
    """
    reach = abs(length_m) + abs(r_min_m) + r_min_m + 1.0
    for zx, zy, zr in zones:
        d = math.hypot(x_m - zx, y_m - zy)
        if not d - (reach + zr) > 1e-9 * d:
            return False
    return True


def _hold_is_safe_exact(
    x_m: F64, y_m: F64, course_rad: F64, length: F64, r_min_m: F64, z: F64
) -> B:
    """`hold_is_safe` for a run of `length` metres against (M >= 1, 3) zones `z`."""
    zx, zy, zr = z[None, :, 0], z[None, :, 1], z[None, :, 2]
    cos, sin = np.cos(course_rad), np.sin(course_rad)
    bx, by = x_m + length * cos, y_m + length * sin
    ux, uy = (bx - x_m)[:, None], (by - y_m)[:, None]
    # Distance from each zone centre to the straight run A -> B
    # (planner.geometry.primitives.segment_point_distance, inlined: this runs every period).
    wx, wy = zx - x_m[:, None], zy - y_m[:, None]
    den = ux * ux + uy * uy
    u = np.minimum(np.maximum((wx * ux + wy * uy) / np.where(den > 0.0, den, 1.0), 0.0), 1.0)
    keep = zr + r_min_m[:, None]
    straight_ok = (np.hypot(wx - u * ux, wy - u * uy) - keep >= 0.0).all(axis=1)
    # The two turning circles at B (planner.geometry.primitives.turning_centres, side +1 then -1).
    rs, rc = (r_min_m * sin)[:, None], (r_min_m * cos)[:, None]
    bx, by = bx[:, None], by[:, None]
    left_ok = (np.hypot(bx - rs - zx, by + rc - zy) >= keep).all(axis=1)
    right_ok = (np.hypot(bx + rs - zx, by - rc - zy) >= keep).all(axis=1)
    return np.asarray(straight_ok & (left_ok | right_ok))


# --- rule 2: longer horizon ---------------------------------------------------------


def rule2_confirm(prev: I64, short: I64, long: I64) -> I64:
    """(N,) assignment after rule 2.

    A vehicle whose short-horizon assignment moves it away from its current
    target `prev` (>= 0) keeps `prev` unless the long-horizon assignment also
    moves it away. A keep that would give a target to two vehicles is dropped
    (the short-horizon choice stands), so the result is still a matching.
    """
    prev_l, short_l, long_l = (np.asarray(a).tolist() for a in (prev, short, long))
    out = list(short_l)
    used = Counter(out)  # how many rows hold each column now
    for i, (p, s, lg) in enumerate(zip(prev_l, short_l, long_l, strict=True)):
        if p >= 0 and s != p and lg == p and not used[p]:
            used[out[i]] -= 1
            used[p] += 1
            out[i] = p
    return np.array(out, dtype=np.int64)


# --- rule 3: ping-pong --------------------------------------------------------------

PairKey = tuple[int, int]
"""Two vehicle ids, smaller first."""


@dataclass(frozen=True)
class PingPong:
    """Rule 3 memory: consecutive same-target swaps per vehicle pair."""

    counts: Mapping[PairKey, tuple[frozenset[int], int]]
    """(a, b) -> (the two target ids swapped, how many times running)."""


EMPTY_PINGPONG = PingPong(counts={})


def detect_swaps(prev: Mapping[int, int], new: Mapping[int, int]) -> list[tuple[PairKey, int, int]]:
    """Pairs of vehicles that exchanged their targets between two assignments.

    Returns ((a, b), x, y) with a < b, a moving x -> y and b moving y -> x.
    Maps are vehicle id -> target id (-1 none).
    """
    owner = {t: v for v, t in prev.items() if t >= 0}
    out: list[tuple[PairKey, int, int]] = []
    for a, x in prev.items():
        y = new.get(a, -1)
        if x < 0 or y < 0 or x == y:
            continue
        b = owner.get(y)
        if b is None or b <= a:
            continue
        if new.get(b, -1) == x:
            out.append(((a, b), x, y))
    return out


def rule3_update(
    state: PingPong, prev: Mapping[int, int], new: Mapping[int, int], swaps_needed: int
) -> tuple[PingPong, list[tuple[PairKey, frozenset[int]]]]:
    """Count same-target swaps; report pairs that reached `swaps_needed` (and reset them).

    A pair's count survives while neither vehicle changes its target in any
    other way; any other change by either vehicle clears it.
    """
    swaps = detect_swaps(prev, new)
    changed = {v for v, t in new.items() if prev.get(v, -1) != t} | (set(prev) - set(new))
    swapped = {pair for (pair, _, _) in swaps}
    counts: dict[PairKey, tuple[frozenset[int], int]] = {
        pair: val
        for pair, val in state.counts.items()
        if pair in swapped or not (pair[0] in changed or pair[1] in changed)
    }
    hits: list[tuple[PairKey, frozenset[int]]] = []
    for pair, x, y in swaps:
        tg = frozenset((x, y))
        old = counts.get(pair)
        n = old[1] + 1 if old is not None and old[0] == tg else 1
        if n >= swaps_needed:
            hits.append((pair, tg))
            counts.pop(pair, None)
        else:
            counts[pair] = (tg, n)
    return PingPong(counts=counts), hits


def pingpong_pairing(r2: F64) -> bool:
    """Rule 3's pairing for vehicles (a, b) and targets (x, y) given their 2x2 rewards.

    True = a -> x, b -> y; False = a -> y, b -> x (the larger total; ties keep True).
    """
    straight = r2[0, 0] + r2[1, 1]
    crossed = r2[0, 1] + r2[1, 0]
    if not np.isfinite(crossed):
        return True
    if not np.isfinite(straight):
        return False
    return bool(straight >= crossed)


@dataclass(frozen=True)
class Lock:
    """Rule 3: a vehicle held to one target until it visits it or the lock expires."""

    vehicle_id: int
    target_id: int
    until_s: float


def apply_locks(r: F64, rows: Mapping[int, int], cols: Mapping[int, int], locks: list[Lock]) -> F64:
    """Reward matrix with each locked vehicle's row restricted to its locked column.

    `rows`/`cols` map vehicle/target ids to matrix indices. A lock whose target
    is infeasible (NEVER) for its vehicle, or absent, is ignored.
    """
    out = r.copy()
    for lk in locks:
        i = rows.get(lk.vehicle_id)
        j = cols.get(lk.target_id)
        if i is None or j is None or not np.isfinite(r[i, j]):
            continue
        keep = out[i, j]
        out[i, :] = -np.inf
        out[i, j] = keep
    return out
