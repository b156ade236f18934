"""The fast reward and assignment paths compute exactly what the reference functions do.

`RewardModel` (the planner's per-step pricing, in place and without masks when
every pair is feasible) must give bit-identical matrices to the composition of
the documented terms: eq 8 / gain / rate, eq 14 normalisation, eq 15 penalties.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.assign import assign
from planner.reward import (
    NEVER,
    RewardModel,
    alpha,
    gain_ri,
    normalize,
    paper_ri,
    rate_ri,
    revisit_eta,
    reward_matrix,
    switch_penalty,
)


def reference(objective: str, eta, info, tau, t_last, appears, t, emax, prev, recent, w, revisit):
    """eq 15 from the separate terms, the way reward_matrix first composed them."""
    a = alpha(info, emax)
    e_rev = revisit_eta(eta, recent) if revisit else eta
    if objective == "paper":
        t_lv = np.where(np.isnan(t_last), appears, t_last)
        ri = paper_ri(e_rev, info, tau, t_lv, t, a)
    elif objective == "gain":
        ri = gain_ri(eta, info, tau, t_last, t, a, e_rev)
    else:
        ri = rate_ri(eta, info, tau, t_last, t, e_rev, 1.0)
    return normalize(ri) - switch_penalty(prev, eta.shape[1], w)


@st.composite
def problems(draw):
    n = draw(st.integers(1, 6))
    k = draw(st.integers(1, 7))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    eta = rng.uniform(0.0, 600.0, (n, k))
    if draw(st.booleans()):
        eta[rng.random((n, k)) < 0.3] = np.inf  # infeasible pairs
    t_last = np.where(rng.random(k) < 0.3, np.nan, rng.uniform(0.0, 1000.0, k))
    return {
        "objective": draw(st.sampled_from(["paper", "gain", "rate"])),
        "eta": eta,
        "info": rng.uniform(0.5, 2.0, k),
        "tau": rng.uniform(30.0, 300.0, k),
        "t_last": t_last,
        "appears": rng.uniform(0.0, 100.0, k),
        "t": float(rng.uniform(1000.0, 1200.0)),
        "emax": rng.uniform(500.0, 1500.0, n),
        "prev": rng.integers(-1, k, n),
        "recent": rng.random((n, k)) < 0.3,
        "w": draw(st.sampled_from([0.0, 0.1, 0.25])),
        "revisit": draw(st.booleans()),
    }


def model(p) -> RewardModel:
    return RewardModel(
        p["objective"],
        p["eta"],
        info=p["info"],
        tau_s=p["tau"],
        appears_s=p["appears"],
        eta_max=p["emax"],
        prev_col=p["prev"],
        recent=p["recent"],
        switch_weight=p["w"],
        revisit=p["revisit"],
        eta_floor_s=1.0,
    )


def ref_of(p, rows=None, t=None):
    sel = slice(None) if rows is None else rows
    return reference(
        p["objective"], p["eta"][sel], p["info"], p["tau"], p["t_last"], p["appears"],
        p["t"] if t is None else t, p["emax"][sel], p["prev"][sel], p["recent"][sel], p["w"],
        p["revisit"],
    )  # fmt: skip


@settings(max_examples=150, deadline=None)
@given(problems())
def test_reward_model_is_bit_identical_to_the_reference_terms(p) -> None:
    m = model(p)
    got = m.matrix(p["t"], p["t_last"])
    np.testing.assert_array_equal(got, ref_of(p))
    # Rule 2 evaluates the same model later; the t_last passed in wins, the model is reusable.
    np.testing.assert_array_equal(m.matrix(p["t"] + 30.0, p["t_last"]), ref_of(p, t=p["t"] + 30.0))
    np.testing.assert_array_equal(m.matrix(p["t"], p["t_last"]), got)
    assert (got[~np.isfinite(p["eta"])] == NEVER).all()


@settings(max_examples=80, deadline=None)
@given(problems(), st.data())
def test_selected_rows_are_priced_as_their_own_matrix(p, data) -> None:
    n = p["eta"].shape[0]
    rows = np.array(sorted(data.draw(st.sets(st.integers(0, n - 1), min_size=1))), dtype=np.int64)
    got = model(p).select(rows).matrix(p["t"], p["t_last"])
    np.testing.assert_array_equal(got, ref_of(p, rows=rows))


def test_reward_matrix_is_one_model_evaluation() -> None:
    eta = np.array([[10.0, np.inf, 30.0], [5.0, 50.0, 200.0]])
    kw = dict(
        info=np.ones(3), tau_s=np.full(3, 100.0), t_last_s=np.array([np.nan, 900.0, 950.0]),
        appears_s=np.zeros(3), t_s=1000.0, eta_max=np.full(2, 800.0),
        prev_col=np.array([0, -1]), recent=np.zeros((2, 3), bool), switch_weight=0.1,
    )  # fmt: skip
    r = reward_matrix("rate", eta, **kw)
    assert r[0, 1] == NEVER
    assert r.max() == 1.0  # eq 14 puts the best feasible pair at +1 (no penalty on row 1)


def reference_assign(r: np.ndarray) -> np.ndarray:
    """assign() with the sentinel on every matrix (the path before the all-feasible shortcut)."""
    from scipy.optimize import linear_sum_assignment

    n, _ = r.shape
    out = np.full(n, -1, dtype=np.int64)
    feasible = np.isfinite(r)
    if not feasible.any():
        return out
    vals = r[feasible]
    spread = float(vals.max() - vals.min()) + float(np.abs(vals).max()) + 1.0
    work = np.where(feasible, r, float(vals.min()) - spread * (min(r.shape) + 1))
    rows, cols = linear_sum_assignment(work, maximize=True)
    ok = feasible[rows, cols]
    out[rows[ok]] = cols[ok]
    return out


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 7), st.integers(1, 7), st.integers(0, 2**32 - 1), st.booleans())
def test_assign_shortcut_matches_the_sentinel_path(n, k, seed, holes) -> None:
    rng = np.random.default_rng(seed)
    r = np.round(rng.uniform(-1.0, 1.0, (n, k)), 1)  # ties on purpose
    if holes:
        r[rng.random((n, k)) < 0.3] = -np.inf
    expected = reference_assign(r)
    np.testing.assert_array_equal(assign(r), expected)
    np.testing.assert_array_equal(assign(r, validate=False), expected)
