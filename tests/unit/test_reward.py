"""Reward terms on hand-computed numbers: eq 8 as printed, gain, eq 14, eq 15, greedy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.errors import MatrixError
from planner.reward import (
    NEVER,
    alpha,
    eta_max_s,
    gain_ri,
    greedy_choice,
    greedy_scores,
    normalize,
    paper_ri,
    rate_ri,
    revisit_eta,
    reward_matrix,
    switch_penalty,
)


def a1(*v: float) -> np.ndarray:
    return np.array(v, dtype=np.float64)


def test_eta_max_is_corner_to_corner_along_the_boundary() -> None:
    # 12 km x 8 km region at 25 m/s: (12000 + 8000) / 25 = 800 s.
    assert eta_max_s(12000.0, 8000.0, a1(25.0, 50.0)).tolist() == [800.0, 400.0]
    # alpha_ij = I_j / ETA_max_i.
    assert alpha(a1(2.0, 1.0), a1(1000.0)).tolist() == [[0.002, 0.001]]


def test_paper_eq8_as_printed_on_hand_numbers() -> None:
    # I=2, tau=100, t=50, t_lv=10, ETA=20, alpha=2/1000:
    # 2 exp(-(50 - 10 - 20)/100) - 0.002*20 = 2 e^-0.2 - 0.04
    ri = paper_ri(np.array([[20.0]]), a1(2.0), a1(100.0), a1(10.0), 50.0, np.array([[0.002]]))
    assert ri[0, 0] == pytest.approx(2.0 * math.exp(-0.2) - 0.04, rel=1e-12)


def test_paper_eq8_scores_a_stale_target_lower_as_printed() -> None:
    eta = np.array([[20.0, 20.0]])
    ri = paper_ri(eta, a1(1.0, 1.0), a1(100.0, 100.0), a1(0.0, 40.0), 50.0, np.zeros((1, 2)))
    stale, fresh = ri[0]
    assert stale < fresh
    assert stale == pytest.approx(math.exp(-0.3))
    assert fresh == pytest.approx(math.exp(0.1))


def test_paper_eq8_is_clipped_at_zero_and_infeasible_is_never() -> None:
    # alpha ETA larger than the first term -> 0; inf ETA -> NEVER.
    eta = np.array([[500.0, np.inf]])
    ri = paper_ri(eta, a1(1.0, 1.0), a1(10.0, 10.0), a1(0.0, 0.0), 1000.0, np.full((1, 2), 0.01))
    assert ri[0, 0] == 0.0
    assert ri[0, 1] == NEVER


def test_gain_on_hand_numbers_and_never_visited_is_full_information() -> None:
    eta = np.array([[20.0, 20.0]])
    a = np.full((1, 2), 0.002)
    ri = gain_ri(eta, a1(2.0, 2.0), a1(100.0, 100.0), a1(10.0, np.nan), 50.0, a, eta)
    # visited at 10: arrival age 60 s -> 2 (1 - e^-0.6) - 0.04; never visited: 2 - 0.04.
    assert ri[0, 0] == pytest.approx(2.0 * (1.0 - math.exp(-0.6)) - 0.04, rel=1e-12)
    assert ri[0, 1] == pytest.approx(1.96, rel=1e-12)


def test_gain_scores_a_stale_target_higher() -> None:
    eta = np.array([[20.0, 20.0]])
    ri = gain_ri(eta, a1(1.0, 1.0), a1(100.0, 100.0), a1(0.0, 40.0), 50.0, np.zeros((1, 2)), eta)
    assert ri[0, 0] > ri[0, 1]


def test_rate_is_gain_per_second_with_the_revisit_eta_in_the_divisor() -> None:
    eta = np.array([[20.0, 0.5]])
    cost = np.array([[80.0, 0.5]])
    ri = rate_ri(eta, a1(2.0, 1.0), a1(100.0, 100.0), a1(10.0, np.nan), 50.0, cost, 1.0)
    # 2 (1 - e^-0.6) / 80 (revisit ETA in the divisor); never visited at 0.5 s -> 1 / 1 s floor.
    assert ri[0, 0] == pytest.approx(2.0 * (1.0 - math.exp(-0.6)) / 80.0, rel=1e-12)
    assert ri[0, 1] == pytest.approx(1.0)


def test_rate_prefers_the_near_target_where_gain_prefers_the_far_one() -> None:
    # Both targets visited at t = 0, tau 100 s; near one 30 s away, far one 100 s away.
    eta = np.array([[30.0, 100.0]])
    args = (a1(1.0, 1.0), a1(100.0, 100.0), a1(0.0, 0.0), 0.0)
    g = gain_ri(eta, *args, np.full((1, 2), 1.0 / 640.0), eta)
    r = rate_ri(eta, *args, eta, 1.0)
    assert g[0, 1] > g[0, 0]
    assert r[0, 0] > r[0, 1]


def test_eq14_normalisation_maps_feasible_entries_to_minus_one_one() -> None:
    ri = np.array([[0.0, 1.0], [2.0, 4.0], [NEVER, 3.0]])
    out = normalize(ri)
    assert out[:2].tolist() == [[-1.0, -0.5], [0.0, 1.0]]
    assert out[2, 0] == NEVER
    assert out[2, 1] == pytest.approx(0.5)
    # All feasible entries equal: no scale, all 0.
    assert normalize(np.array([[3.0, 3.0]])).tolist() == [[0.0, 0.0]]


def test_eq15_switch_penalty_hits_every_target_but_the_current_one() -> None:
    p = switch_penalty(np.array([1, -1]), 3, 0.1)
    assert p.tolist() == [[0.1, 0.0, 0.1], [0.0, 0.0, 0.0]]


def test_eq15_revisit_sets_eta_to_the_largest_finite_eta() -> None:
    eta = np.array([[10.0, 20.0], [30.0, np.inf]])
    recent = np.array([[True, False], [False, True]])
    assert revisit_eta(eta, recent).tolist() == [[30.0, 20.0], [30.0, np.inf]]


def _matrix(objective: str, **kw: object) -> np.ndarray:
    args: dict[str, object] = {
        "info": a1(1.0, 1.0),
        "tau_s": a1(100.0, 100.0),
        "t_last_s": a1(np.nan, np.nan),
        "appears_s": a1(0.0, 0.0),
        "t_s": 0.0,
        "eta_max": a1(100.0, 100.0),
        "prev_col": np.array([-1, -1]),
        "recent": np.zeros((2, 2), dtype=bool),
        "switch_weight": 0.1,
    }
    args.update(kw)
    eta = args.pop("eta", np.array([[10.0, 50.0], [40.0, 20.0]]))
    return reward_matrix(objective, eta, **args)  # type: ignore[arg-type]


def test_reward_matrix_gain_end_to_end_on_hand_numbers() -> None:
    # Never visited: RI = 1 - ETA/100 -> [[.9, .5], [.6, .8]]; eq 14 -> [[1, -1], [-.5, .5]];
    # vehicle 0 currently on target 1: penalty 0.1 on column 0.
    r = _matrix("gain", prev_col=np.array([1, -1]))
    assert r == pytest.approx(np.array([[0.9, -1.0], [-0.5, 0.5]]))


def test_reward_matrix_paper_uses_appearance_time_for_never_visited() -> None:
    # t = 30, appears 0 and 20: RI = exp(-(30 - a - ETA)/100) - ETA/100.
    r = _matrix("paper", t_s=30.0, appears_s=a1(0.0, 20.0))
    ri = np.array(
        [
            [math.exp(-(30 - 0 - 10) / 100) - 0.1, math.exp(-(30 - 20 - 50) / 100) - 0.5],
            [math.exp(-(30 - 0 - 40) / 100) - 0.4, math.exp(-(30 - 20 - 20) / 100) - 0.2],
        ]
    )
    expect = 2 * (ri - ri.min()) / (ri.max() - ri.min()) - 1
    assert r == pytest.approx(expect)


def test_revisit_penalty_lowers_the_gain_reward_of_the_same_vehicle_only() -> None:
    t_last = a1(0.0, np.nan)
    base = _matrix("gain", t_s=10.0, t_last_s=t_last)
    rec = np.array([[True, False], [False, False]])
    pen = _matrix("gain", t_s=10.0, t_last_s=t_last, recent=rec)
    # Vehicle 0 -> target 0: the gain term keeps the true ETA (arrival age 20 s) but the
    # cost uses the largest ETA (50 s): max(1 - e^-0.2 - 0.5, 0) = 0, the eq-14 minimum.
    assert pen[0, 0] < base[0, 0]
    assert 1.0 - math.exp(-0.2) - 0.5 < 0.0
    assert pen[0, 0] == pytest.approx(-1.0)
    # The other vehicle's entries for that target are unchanged in raw terms.
    assert pen[1, 0] == base[1, 0]


def test_infeasible_pairs_stay_never_through_the_whole_pipeline() -> None:
    eta = np.array([[10.0, np.inf], [np.inf, np.inf]])
    for obj in ("paper", "gain"):
        r = _matrix(obj, eta=eta)
        assert r[0, 0] == 0.0  # a single feasible entry normalises to 0
        assert (r[0, 1], r[1, 0], r[1, 1]) == (NEVER, NEVER, NEVER)


@pytest.mark.parametrize(
    ("eta", "msg"),
    [
        (np.array([[1.0, np.nan]]), "NaN"),
        (np.array([[1, 2]]), "float"),
        (np.array([1.0, 2.0]), "2-D"),
        (np.array([[-1.0, 2.0]]), "negative"),
        ([[1.0, 2.0]], "numpy"),
    ],
)
def test_bad_eta_matrices_raise_matrix_error(eta: object, msg: str) -> None:
    with pytest.raises(MatrixError, match=msg):
        _matrix("gain", eta=eta, prev_col=np.array([-1]), recent=np.zeros((1, 2), dtype=bool))


def test_wrong_vector_shapes_and_unknown_objective_raise_matrix_error() -> None:
    with pytest.raises(MatrixError, match="info"):
        _matrix("gain", info=a1(1.0))
    with pytest.raises(MatrixError, match="objective"):
        _matrix("greedy")
    assert _matrix("rate").shape == (2, 2)


def test_greedy_takes_best_gain_per_second_without_coordination() -> None:
    eta = np.array([[10.0, 40.0, np.inf], [12.0, 30.0, 5.0], [np.inf, np.inf, np.inf]])
    s = greedy_scores(
        eta,
        info=a1(1.0, 1.0, 1.0),
        tau_s=a1(100.0, 100.0, 100.0),
        t_last_s=a1(np.nan, 0, 0),
        t_s=0.0,
    )
    # Never-visited target 0 is worth 1 / 10 s and 1 / 12 s; target 2 (fresh) (1 - e^-.05) / 5.
    assert s[0, 0] == pytest.approx(0.1)
    assert s[1, 2] == pytest.approx((1 - math.exp(-0.05)) / 5)
    choice = greedy_choice(s)
    assert choice.tolist() == [0, 0, -1]  # both vehicles pick target 0; the third has none
