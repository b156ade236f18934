"""The 'fresh' objective's staleness terms on hand numbers (planner.reward)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.assign import assign
from planner.reward import NEVER, RewardModel, idle_s, staleness_bonus


def a1(*v: float) -> np.ndarray:
    return np.array(v, dtype=np.float64)


def test_staleness_bonus_is_zero_until_the_threshold_then_linear_without_bound() -> None:
    # tau 100 s, threshold 1.5 tau, 2 per tau beyond it.
    assert staleness_bonus(120.0, 100.0, 1.5, 2.0) == 0.0
    assert staleness_bonus(150.0, 100.0, 1.5, 2.0) == 0.0
    assert staleness_bonus(250.0, 100.0, 1.5, 2.0) == pytest.approx(2.0)
    assert staleness_bonus(1e6, 100.0, 1.5, 2.0) == pytest.approx(2.0 * (1e4 - 1.5))


def test_staleness_bonus_counts_idle_time_in_each_targets_own_tau() -> None:
    # The same 200 s idle is 4 tau for a 50 s target and 2 tau for a 100 s one.
    b = staleness_bonus(a1(200.0, 200.0), a1(50.0, 100.0), 1.5, 1.0)
    assert b.tolist() == pytest.approx([2.5, 0.5])


def test_idle_counts_from_the_last_visit_or_from_appearance() -> None:
    # t = 300: target 0 last visited at 100 -> 200 s; target 1 never visited, appeared at
    # 250 -> 50 s; target 2's t_last lies ahead (a backup round's re-priced cover) -> -50 s.
    idle = idle_s(300.0, a1(100.0, np.nan, 350.0), a1(0.0, 250.0, 0.0))
    assert idle.tolist() == pytest.approx([200.0, 50.0, -50.0])
    assert staleness_bonus(idle[2], 100.0, 0.0, 2.0) == 0.0


def _fresh(eta: np.ndarray, t_s: float, t_last: np.ndarray, **kw: float) -> np.ndarray:
    k = eta.shape[1]
    model = RewardModel(
        "fresh",
        eta,
        info=np.ones(k),
        tau_s=np.full(k, 100.0),
        appears_s=np.zeros(k),
        eta_max=np.full(eta.shape[0], 800.0),
        prev_col=np.full(eta.shape[0], -1),
        recent=None,
        switch_weight=0.1,
        revisit=False,
        **kw,  # type: ignore[arg-type]
    )
    return model.matrix(t_s, t_last)


def test_fresh_is_rate_plus_a_column_bonus_after_eq14() -> None:
    eta = np.array([[10.0, 200.0], [40.0, 250.0]])
    t_last = a1(990.0, 700.0)
    r = _fresh(eta, 1000.0, t_last)
    # rate: gain / ETA, gain = 1 - exp(-age/100), age = t + ETA - t_last.
    ri = (1.0 - np.exp(-(1000.0 + eta - t_last[None, :]) / 100.0)) / eta
    norm = 2 * (ri - ri.min()) / (ri.max() - ri.min()) - 1
    # Target 1: idle 300 s = 3 tau -> 2 * (3 - 1.5) = 3 on its whole column.
    assert r == pytest.approx(norm + np.array([[0.0, 3.0]]))
    # Without the bonus both vehicles' best is target 0; with it target 1 is certain to be
    # served, by the vehicle that loses least by taking it.
    assert int(np.argmax(norm[1])) == 0
    assert sorted(assign(r).tolist()) == [0, 1]


def test_fresh_keeps_infeasible_pairs_never_and_the_bonus_where_reachable() -> None:
    eta = np.array([[10.0, np.inf], [30.0, 400.0]])
    r = _fresh(eta, 2000.0, a1(1990.0, 0.0))
    assert r[0, 1] == NEVER
    # Target 1: idle 2000 s = 20 tau -> 2 * 18.5 = 37.
    assert math.isfinite(r[1, 1]) and r[1, 1] > 35.0
    assert assign(r).tolist() == [0, 1]


def test_fresh_weight_and_threshold_are_the_models_parameters() -> None:
    eta = np.array([[10.0, 20.0]])
    t_last = a1(995.0, 780.0)  # target 1: idle 220 s = 2.2 tau
    base = _fresh(eta, 1000.0, t_last, stale_after_tau=3.0)
    steep = _fresh(eta, 1000.0, t_last, stale_after_tau=2.0, stale_weight=5.0)
    assert steep[0, 1] - base[0, 1] == pytest.approx(5.0 * 0.2)
    assert steep[0, 0] == base[0, 0]
