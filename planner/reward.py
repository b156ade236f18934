"""ETA matrix -> reward matrix (paper eqs 8, 14, 15) and the greedy baseline's scores.

Direction: every matrix returned here is to be MAXIMISED (a larger reward is a
better vehicle/target pair). An infeasible pair (no safe path, ETA = inf) gets
`NEVER` (-inf) and must never be assigned.

Shapes: N vehicles (rows), K targets (columns). Times in seconds.

Objectives
----------
- ``paper``: eq 8 exactly as printed,
  RI = max(I_j exp(-(t - t_jlv - ETA_ij) / tau_j) - alpha ETA_ij, 0).
  As printed the exponent grows with ETA and with freshness, so a stale target
  scores *lower* and a far one *higher*; we keep the print and let the
  measurements speak. For a never-visited target t_jlv is the time the target
  became active (`appears_s`, 0 for the initial targets): the reward treats
  the mission start (or the pop-up) as the last capture, the only reading that
  gives eq 8 a finite value without inventing information.
- ``gain``: the information a visit would add on arrival,
  RI = max(I_j (1 - exp(-(t + ETA_ij - t_last_j) / tau_j)) - alpha ETA_ij, 0),
  = I_j - alpha ETA_ij for a never-visited target.
- ``rate``: the information a visit adds per second of flight,
  RI = gain(ETA_ij) / max(ETA_ij, floor), through the same assignment,
  normalisation and penalties (no alpha term: the division already charges
  for distance). Not in the paper: the coordinated version of the greedy
  baseline. ``gain`` grows with ETA faster than alpha ETA does whenever a
  target is fresher than tau_j (d gain / d ETA = I_j/tau_j e^(-age/tau_j) >
  I_j / ETA_max), so under ``gain`` vehicles prefer far targets and rotate;
  a rate does not.
- ``greedy`` (baseline, not an assignment): `greedy_scores`, gain per second
  of ETA, each vehicle on its own.
- ``fresh`` (the default; not in the paper): ``rate``, plus a staleness
  (age-of-information) bonus added to a target's whole column after eq 14
  (`staleness_bonus`). It is 0 while a target's idle time t - t_last_j is
  under `after_tau` tau_j, and grows linearly and without bound beyond
  (`weight` per tau_j). Idle time *now*, not at arrival: every overdue
  target's bonus then grows at the same rate, so the order among them holds
  while a vehicle flies to one (with the arrival time added, the target being
  approached stops ageing and the others overtake it: vehicles turned away
  mid-flight). A column
  constant changes *which targets* the assignment serves, never *which
  vehicle* serves them (that is still the rate's and the switch penalty's
  choice); once the bonus exceeds the span of a row (2 + the switch
  penalty) the target is certain to be assigned, so every target is served
  within a bounded idle time whatever the geometry. A never-visited target
  is overdue from its appearance (threshold 0, idle from `appears_s`):
  coverage first.

Both assignment objectives share alpha = I_j / ETA_max with ETA_max = the time
to fly from one corner of the region to the opposite one along its boundary,
(width + height) / V (paper, after eq 8); the normalisation of eq 14 to
[-1, 1] over the feasible entries; and the penalty terms of eq 15:

- ``switch_penalty`` (default 0.1, in eq-14 units, i.e. 5 % of the [-1, 1]
  range) is subtracted from every target other than the vehicle's current
  assignment. Large enough that two near-equal options do not flip the
  assignment back and forth every period, small enough that a clearly better
  target (a pop-up, a lost partner's target) wins at once.
- Revisit penalty: for a target the same vehicle visited less than tau_j ago,
  ETA_ij is replaced by the matrix's largest finite ETA (paper, "Objective
  function construction", first item). For ``paper`` the substitution is made
  in the whole of eq 8, as printed. For ``gain`` it is made in the alpha ETA
  cost term only (for ``rate``, in the divisor): substituting into the gain
  term would *raise* the reward
  (later arrival = more decayed information = more to gain), the opposite of
  the paper's stated intent that "the reward of visiting the same target is
  decreased".
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from planner.errors import MatrixError

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
B = NDArray[np.bool_]

Objective = Literal["paper", "gain", "rate", "greedy", "patrol", "fresh"]
OBJECTIVES: tuple[str, ...] = ("paper", "gain", "rate", "greedy", "patrol", "fresh")
"""'patrol' (planner.patrol) flies closed tours and prices no reward matrix."""
ASSIGNED_OBJECTIVES: tuple[str, ...] = ("paper", "gain", "rate", "fresh")
"""The objectives with a reward matrix (all but the uncoordinated `greedy` and `patrol`)."""

NEVER = float("-inf")
"""Reward of an infeasible pair: the assignment must never choose it."""

_EXP_CAP = 700.0
"""Largest exponent passed to exp (eq 8 as printed can grow without bound)."""


def validate_matrix(
    name: str,
    m: object,
    shape: tuple[int, int] | None = None,
    *,
    allow_inf: bool = True,
    check_nan: bool = True,
) -> F64:
    """Check a 2-D float matrix at an API entry; raise MatrixError naming what is wrong."""
    if not isinstance(m, np.ndarray):
        raise MatrixError(f"{name}: expected a numpy array, got {type(m).__name__}")
    if m.ndim != 2:
        raise MatrixError(f"{name}: expected a 2-D matrix, got shape {m.shape}")
    if shape is not None and m.shape != shape:
        raise MatrixError(f"{name}: expected shape {shape}, got {m.shape}")
    if m.dtype.kind != "f":
        raise MatrixError(f"{name}: expected a float dtype, got {m.dtype}")
    if check_nan and np.isnan(m).any():
        raise MatrixError(f"{name}: contains NaN")
    if not allow_inf and np.isinf(m).any():
        raise MatrixError(f"{name}: contains inf")
    return np.asarray(m, dtype=np.float64)


def _vector(name: str, v: object, k: int) -> F64:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (k,):
        raise MatrixError(f"{name}: expected shape ({k},), got {a.shape}")
    return a


def validate_eta(eta: object) -> F64:
    """ETA matrix (N, K) seconds: float, no NaN, entries >= 0 or +inf (infeasible)."""
    m = validate_matrix("eta", eta, check_nan=False)
    if m.size and not float(m.min()) >= 0:  # a NaN minimum fails too
        raise MatrixError(
            "eta: contains NaN" if np.isnan(m).any() else "eta: contains negative times"
        )
    return m


def eta_max_s(width_m: float, height_m: float, speed_mps: F64) -> F64:
    """ETA_max per vehicle: corner to opposite corner along the boundary, (w + h) / V."""
    v = np.asarray(speed_mps, dtype=np.float64)
    return np.asarray((width_m + height_m) / np.maximum(v, 1e-9), dtype=np.float64)


def alpha(info: F64, eta_max: F64) -> F64:
    """(N, K) alpha_ij = I_j / ETA_max_i (paper, after eq 8), 1/s."""
    return np.asarray(
        np.asarray(info, dtype=np.float64)[None, :] / np.asarray(eta_max)[:, None],
        dtype=np.float64,
    )


def revisit_eta(eta: F64, recent: B) -> F64:
    """Eq 15's revisit term: ETA_ij := max finite ETA where `recent` (N, K) is True."""
    finite = np.isfinite(eta)
    if not finite.any():
        return eta
    big = float(eta[finite].max())
    return np.asarray(np.where(recent & finite, big, eta), dtype=np.float64)


def paper_ri(eta: F64, info: F64, tau_s: F64, t_lv_s: F64, t_s: float, alpha_: F64) -> F64:
    """Eq 8 exactly as printed; `t_lv_s` (K,) must be finite (see module doc)."""
    finite = np.isfinite(eta)
    e = np.where(finite, eta, 0.0)
    expo = np.minimum(-(t_s - t_lv_s[None, :] - e) / tau_s[None, :], _EXP_CAP)
    ri = np.maximum(info[None, :] * np.exp(expo) - alpha_ * e, 0.0)
    return np.asarray(np.where(finite, ri, NEVER), dtype=np.float64)


def info_gain(eta: F64, info: F64, tau_s: F64, t_last_s: F64, t_s: float) -> F64:
    """I_j (1 - exp(-(t + ETA_ij - t_last_j) / tau_j)); I_j when t_last is NaN (never)."""
    never = np.isnan(t_last_s)
    age = t_s + eta - np.where(never, 0.0, t_last_s)[None, :]
    g = -info[None, :] * np.expm1(-np.maximum(age, 0.0) / tau_s[None, :])
    return np.asarray(np.where(never[None, :], info[None, :], g), dtype=np.float64)


def gain_ri(
    eta: F64, info: F64, tau_s: F64, t_last_s: F64, t_s: float, alpha_: F64, cost_eta: F64
) -> F64:
    """max(gain(ETA) - alpha * cost_eta, 0); `cost_eta` is ETA after the revisit term."""
    finite = np.isfinite(eta)
    e = np.where(finite, eta, 0.0)
    c = np.where(finite, cost_eta, 0.0)
    ri = np.maximum(info_gain(e, info, tau_s, t_last_s, t_s) - alpha_ * c, 0.0)
    return np.asarray(np.where(finite, ri, NEVER), dtype=np.float64)


def rate_ri(
    eta: F64, info: F64, tau_s: F64, t_last_s: F64, t_s: float, cost_eta: F64, floor_s: float
) -> F64:
    """gain(ETA) / max(cost_eta, floor): information added per second of flight."""
    finite = np.isfinite(eta)
    e = np.where(finite, eta, 0.0)
    c = np.maximum(np.where(finite, cost_eta, 0.0), floor_s)
    ri = info_gain(e, info, tau_s, t_last_s, t_s) / c
    return np.asarray(np.where(finite, ri, NEVER), dtype=np.float64)


def staleness_bonus(
    idle_s: F64 | float, tau_s: F64 | float, after_tau: F64 | float, weight: float
) -> F64:
    """``fresh``'s column bonus, eq-14 units: weight * max(idle / tau - after_tau, 0).

    `idle_s` is the target's idle time now (`idle_s`). Unbounded in it, so no
    target can be left out for ever.
    """
    over = np.asarray(idle_s, dtype=np.float64) / np.asarray(tau_s, dtype=np.float64) - after_tau
    return np.asarray(weight * np.maximum(over, 0.0), dtype=np.float64)


def idle_s(t_s: float, t_last_s: F64, appears_s: F64) -> F64:
    """(K,) each target's idle time now, seconds: t - t_last, or t - appears_s if never visited.

    Negative when t_last lies ahead (a backup round's re-priced cover): no bonus then.
    """
    never = np.isnan(t_last_s)
    since = t_s - np.where(never, appears_s, t_last_s)
    return np.asarray(since, dtype=np.float64)


def normalize(ri: F64) -> F64:
    """Eq 14: 2 (RI - min) / (max - min) - 1 over the feasible entries; NEVER stays NEVER.

    When every feasible entry is equal the result is 0 for all of them.
    """
    finite = np.isfinite(ri)
    if not finite.any():
        return ri.copy()
    lo = float(ri[finite].min())
    hi = float(ri[finite].max())
    span = hi - lo
    scale = 2.0 / span if span > 0.0 else 0.0
    out = scale * (np.where(finite, ri, lo) - lo) - (1.0 if span > 0.0 else 0.0)
    return np.asarray(np.where(finite, out, NEVER), dtype=np.float64)


def switch_penalty(prev_col: I64, k: int, weight: float) -> F64:
    """Eq 15's assignment-change term: `weight` on every column but the current one.

    `prev_col` (N,) holds each vehicle's current target column, -1 for none
    (no penalty for a vehicle with nothing to keep).
    """
    prev = np.asarray(prev_col, dtype=np.int64)
    cols = np.arange(k)[None, :]
    change = (prev[:, None] >= 0) & (cols != prev[:, None])
    return np.asarray(np.where(change, weight, 0.0), dtype=np.float64)


class RewardModel:
    """The assignment matrix R of eq 15 (maximise) for one ETA matrix, at any t and t_last.

    The planner prices the same ETAs several times a step (now, rule 2's longer
    horizon, backup rounds with re-priced targets): the inputs are validated and
    everything that depends only on the ETAs and the penalties (the feasible
    mask, the revisit term, the divisor or the alpha cost, the switch penalty)
    is computed once here; `matrix` evaluates the rest, with the same arithmetic
    as the functions above, in place where it can. Arguments are those of
    `reward_matrix`; `recent` may be None when `revisit` is False; `penalty`
    may pass `switch_penalty(prev_col, K, switch_weight)` computed beforehand.
    ``fresh`` takes `stale_after_tau` and `stale_weight` (`staleness_bonus`).
    """

    def __init__(
        self,
        objective: str,
        eta: F64,
        *,
        info: F64,
        tau_s: F64,
        appears_s: F64,
        eta_max: F64,
        prev_col: I64,
        recent: B | None,
        switch_weight: float,
        revisit: bool = True,
        eta_floor_s: float = 1.0,
        penalty: F64 | None = None,
        stale_after_tau: float = 1.5,
        stale_weight: float = 2.0,
    ) -> None:
        if objective not in ASSIGNED_OBJECTIVES:
            raise MatrixError(
                f"objective {objective!r} has no reward matrix "
                f"(use {', '.join(ASSIGNED_OBJECTIVES)})"
            )
        e = validate_eta(eta)
        n, k = e.shape
        self.objective = objective
        self.info = _vector("info", info, k)
        self.tau = _vector("tau_s", tau_s, k)
        if k and float(self.tau.min()) <= 0:  # (a NaN passes, as with (tau <= 0).any())
            raise MatrixError("tau_s: time constants must be positive")
        self.appears = _vector("appears_s", appears_s, k)
        emax = _vector("eta_max", eta_max, n)
        rec = None if recent is None else np.asarray(recent, dtype=bool)
        if rec is not None and rec.shape != (n, k):
            raise MatrixError(f"recent: expected shape {(n, k)}, got {rec.shape}")
        if rec is None and revisit:
            raise MatrixError("recent: needed for the revisit penalty")
        self._args: dict[str, Any] = {
            "eta": e, "eta_max": emax, "prev_col": np.asarray(prev_col), "recent": recent,
            "switch_weight": switch_weight, "revisit": revisit, "eta_floor_s": eta_floor_s,
            "stale_after_tau": stale_after_tau, "stale_weight": stale_weight,
        }  # fmt: skip
        e_rev = revisit_eta(e, rec) if rec is not None and revisit else e
        # ETAs are >= 0 (validated), so they are all finite iff the largest is.
        self.all_finite = not e.size or float(e.max()) < math.inf
        """Every pair feasible (the usual case): no masking needed."""
        self._finite = None if self.all_finite else np.isfinite(e)

        def zeroed(m: F64) -> F64:
            return m if self._finite is None else np.where(self._finite, m, 0.0)

        self.eta0 = zeroed(e)
        """ETA with 0 for the infeasible pairs (eq 7 is evaluated on it)."""
        self._neg_info = -self.info[None, :]
        self._neg_tau = -self.tau[None, :]
        if objective == "paper":
            self._paper_eta = zeroed(e_rev)
            self._cost = alpha(self.info, emax) * self._paper_eta
        elif objective == "gain":
            self._cost = alpha(self.info, emax) * zeroed(e_rev)
        else:
            self._cost = np.maximum(zeroed(e_rev), eta_floor_s)
        if penalty is None:
            penalty = switch_penalty(prev_col, k, switch_weight)
        elif penalty.shape != (n, k):
            raise MatrixError(f"penalty: expected shape {(n, k)}, got {penalty.shape}")
        self.penalty = penalty

    def matrix(self, t_s: float, t_last_s: F64) -> F64:
        """R at time t_s with last visits `t_last_s` (K,) (NaN = never)."""
        t_last = _vector("t_last_s", t_last_s, self.info.size)
        if self.objective == "paper":
            t_lv = np.where(np.isnan(t_last), self.appears, t_last)
            expo = np.minimum(
                -(t_s - t_lv[None, :] - self._paper_eta) / self.tau[None, :], _EXP_CAP
            )
            ri = np.maximum(self.info[None, :] * np.exp(expo) - self._cost, 0.0)
        else:
            ri = self._gain(t_last, t_s)
            if self.objective in ("rate", "fresh"):
                np.divide(ri, self._cost, out=ri)
            else:
                np.subtract(ri, self._cost, out=ri)
                np.maximum(ri, 0.0, out=ri)
        if self.all_finite:
            lo, hi = float(ri.min()), float(ri.max())
            if math.isfinite(lo) and math.isfinite(hi):  # then every entry is finite
                return self._plus_bonus(_rescale_minus(ri, lo, hi, self.penalty), t_s, t_last)
        return self._plus_bonus(_normalized_minus(ri, self.finite, self.penalty), t_s, t_last)

    def _plus_bonus(self, r: F64, t_s: float, t_last: F64) -> F64:
        """``fresh``: the staleness bonus added to each column, in place (NEVER stays)."""
        if self.objective != "fresh":
            return r
        after = np.where(np.isnan(t_last), 0.0, self._args["stale_after_tau"])
        idle = idle_s(t_s, t_last, self.appears)
        r += staleness_bonus(idle, self.tau, after, self._args["stale_weight"])[None, :]
        return r

    @property
    def finite(self) -> B:
        """(N, K) feasible pairs (finite ETA)."""
        return np.ones(self.eta0.shape, dtype=bool) if self._finite is None else self._finite

    def select(self, rows: I64) -> RewardModel:
        """The model of the vehicles `rows` only (eq 14 and the revisit term over them)."""
        return RewardModel(
            self.objective,
            self._args["eta"][rows],
            info=self.info,
            tau_s=self.tau,
            appears_s=self.appears,
            eta_max=self._args["eta_max"][rows],
            prev_col=self._args["prev_col"][rows],
            recent=None if self._args["recent"] is None else self._args["recent"][rows],
            switch_weight=self._args["switch_weight"],
            revisit=self._args["revisit"],
            eta_floor_s=self._args["eta_floor_s"],
            penalty=self.penalty[rows],
            stale_after_tau=self._args["stale_after_tau"],
            stale_weight=self._args["stale_weight"],
        )

    def _gain(self, t_last: F64, t_s: float) -> F64:
        """`info_gain` (eq 7 on arrival) with this model's constants, a new array."""
        g = t_s + self.eta0
        g -= t_last[None, :]  # NaN (never visited) columns are overwritten below
        np.maximum(g, 0.0, out=g)
        np.divide(g, self._neg_tau, out=g)  # -(x / tau) == x / -tau exactly
        np.expm1(g, out=g)
        np.multiply(self._neg_info, g, out=g)
        np.copyto(g, self.info[None, :], where=np.isnan(t_last)[None, :])
        return g


def _rescale_minus(ri: F64, lo: float, hi: float, penalty: F64) -> F64:
    """Eq 14 on an all-finite `ri` (its min lo and max hi), minus the penalty, in place."""
    span = hi - lo
    ri -= lo
    ri *= 2.0 / span if span > 0.0 else 0.0
    ri -= 1.0 if span > 0.0 else 0.0
    ri -= penalty
    return ri


def _normalized_minus(ri: F64, finite: B, penalty: F64) -> F64:
    """normalize(where(finite, ri, NEVER)) - penalty, in fewer passes (same arithmetic)."""
    ok = finite & np.isfinite(ri)
    vals = ri[ok]
    if vals.size == 0:
        return np.asarray(np.where(finite, ri, NEVER) - penalty, dtype=np.float64)
    lo, hi = float(vals.min()), float(vals.max())
    out = _rescale_minus(np.where(ok, ri, lo), lo, hi, penalty)
    return np.asarray(np.where(ok, out, NEVER), dtype=np.float64)


def reward_matrix(
    objective: str,
    eta: F64,
    *,
    info: F64,
    tau_s: F64,
    t_last_s: F64,
    appears_s: F64,
    t_s: float,
    eta_max: F64,
    prev_col: I64,
    recent: B,
    switch_weight: float,
    revisit: bool = True,
    eta_floor_s: float = 1.0,
) -> F64:
    """The assignment matrix R of eq 15 (maximise): normalised RI minus penalties.

    `t_last_s` (K,) is NaN for a never-visited target; `recent` (N, K) marks
    targets the same vehicle visited less than tau_j ago; `prev_col` (N,) the
    current assignment column (-1 none). Infeasible pairs come out as NEVER.
    One evaluation of `RewardModel`.
    """
    model = RewardModel(
        objective,
        eta,
        info=info,
        tau_s=tau_s,
        appears_s=appears_s,
        eta_max=eta_max,
        prev_col=prev_col,
        recent=recent,
        switch_weight=switch_weight,
        revisit=revisit,
        eta_floor_s=eta_floor_s,
    )
    return model.matrix(t_s, t_last_s)


def greedy_scores(
    eta: F64, *, info: F64, tau_s: F64, t_last_s: F64, t_s: float, eta_floor_s: float = 1.0
) -> F64:
    """The greedy baseline (maximise per row): information gain per second of ETA.

    No coordination: each vehicle takes its own row's argmax. ETA is floored at
    `eta_floor_s` so a vehicle already at a target does not divide by zero.
    """
    e = validate_eta(eta)
    _, k = e.shape
    info_ = _vector("info", info, k)
    tau = _vector("tau_s", tau_s, k)
    t_last = _vector("t_last_s", t_last_s, k)
    finite = np.isfinite(e)
    ef = np.where(finite, e, 0.0)
    score = info_gain(ef, info_, tau, t_last, t_s) / np.maximum(ef, eta_floor_s)
    return np.asarray(np.where(finite, score, NEVER), dtype=np.float64)


def greedy_choice(scores: F64) -> I64:
    """(N,) each row's best feasible column, -1 when the row has none."""
    s = validate_matrix("scores", scores)
    if s.shape[1] == 0:
        return np.full(s.shape[0], -1, dtype=np.int64)
    best = np.argmax(s, axis=1)
    ok = np.isfinite(s[np.arange(s.shape[0]), best])
    return np.asarray(np.where(ok, best, -1), dtype=np.int64)
