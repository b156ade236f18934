"""Rules 1-4 and the exit-heading rule, each on a small case built to trigger it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.errors import PlannerError
from planner.exits import distance_order, exit_headings, next_targets
from planner.reward import NEVER
from planner.rules import (
    EMPTY_PINGPONG,
    Lock,
    RuleSet,
    apply_locks,
    detect_swaps,
    hold_is_safe,
    pingpong_pairing,
    rule1_hold_s,
    rule2_confirm,
    rule3_update,
    rule4_hold_s,
)

# --- exit heading --------------------------------------------------------------------

XY = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 300.0], [-500.0, 0.0]])


def test_distance_order_lists_other_targets_nearest_first() -> None:
    order = distance_order(XY)
    assert order.tolist()[0] == [1, 2, 3]
    assert order.tolist()[3] == [0, 2, 1]  # 500 m, 583 m, 600 m


def test_exit_heading_points_at_nearest_free_target_then_the_next_nearest() -> None:
    order = distance_order(XY)
    free = np.zeros(4, dtype=bool)
    assert next_targets(order, free)[0] == 1
    taken = np.array([False, True, False, False])
    assert next_targets(order, taken)[0] == 2  # 1 is taken -> second nearest
    th = exit_headings(XY, order, taken, np.array([[50.0, -50.0]]))
    assert th[0, 0] == pytest.approx(math.pi / 2)  # from (0,0) towards (0,300): north
    # Everything else taken: still point at the nearest one.
    assert next_targets(order, np.array([False, True, True, True]))[0] == 1


def test_single_target_exit_heading_continues_the_approach_line() -> None:
    one = np.array([[0.0, 0.0]])
    th = exit_headings(one, distance_order(one), np.zeros(1, dtype=bool), np.array([[-10.0, 0.0]]))
    assert th[0, 0] == pytest.approx(0.0)  # approached from the west: exit east


# --- rule 1 and rule 4: holds -----------------------------------------------------


def test_rule1_holds_after_visiting_the_assigned_target_for_a_speed_dependent_time() -> None:
    assigned = np.array([3, 3, 3, 5])
    recent = np.array([3, 3, 3, 3])
    inside = np.array([True, False, False, False])
    since = np.array([np.nan, 10.0, 100.0, 1.0])
    speed = np.array([25.0, 25.0, 25.0, 25.0])
    r_min = np.array([110.0, 110.0, 110.0, 110.0])
    hold = rule1_hold_s(assigned, recent, inside, since, speed, r_min, 2.0)
    dur = 2.0 * 110.0 / 25.0  # 8.8 s
    assert hold.tolist() == pytest.approx([dur, 0.0, 0.0, 0.0])
    # At twice the speed (same bank: R_min x4) the hold is twice as long.
    fast = rule1_hold_s(assigned, recent, inside, since, 2 * speed, 4 * r_min, 2.0)
    assert fast[0] == pytest.approx(2 * dur)
    assert fast[1] == pytest.approx(2 * dur - 10.0)


def test_rule4_forbids_turning_back_into_the_target_just_left() -> None:
    assigned = np.array([3, 3, 4, 3])
    recent = np.array([3, 3, 3, 3])
    inside = np.array([False, False, False, True])
    since = np.array([5.0, 20.0, 5.0, np.nan])
    hold = rule4_hold_s(assigned, recent, inside, since, 15.0)
    # Re-entry within 15 s of leaving -> proceed for the remaining 10 s; other targets and
    # vehicles still inside are not affected.
    assert hold.tolist() == [10.0, 0.0, 0.0, 0.0]


def test_hold_is_unsafe_when_the_straight_run_heads_into_a_zone() -> None:
    zones = np.array([[1000.0, 0.0, 200.0]])
    x = np.array([0.0, 0.0, 0.0])
    y = np.array([0.0, 0.0, 1000.0])
    course = np.array([0.0, 0.0, 0.0])
    speed = np.array([25.0, 25.0, 25.0])
    r = np.array([100.0, 100.0, 100.0])
    # 10 s east ends 250 m in: stays > R_min from the zone, turning circles clear.
    # 30 s east would run to within R_min of the zone; heading east 1000 m north is clear.
    hold = np.array([10.0, 30.0, 60.0])
    assert hold_is_safe(x, y, course, speed, hold, r, zones).tolist() == [True, False, True]


def test_hold_needs_one_clear_turning_circle_at_its_end() -> None:
    # Straight run clear, but zones on both sides of the end point block both turn circles.
    zones = np.array([[0.0, 250.0, 100.0], [0.0, -250.0, 100.0]])
    ok = hold_is_safe(
        np.array([-10.0]),
        np.array([0.0]),
        np.array([0.0]),
        np.array([10.0]),
        np.array([1.0]),
        np.array([100.0]),
        zones,
    )
    assert ok.tolist() == [False]
    assert hold_is_safe(
        np.array([-10.0]),
        np.array([0.0]),
        np.array([0.0]),
        np.array([10.0]),
        np.array([1.0]),
        np.array([100.0]),
        zones[:1],
    ).tolist() == [True]


# --- rule 2 -------------------------------------------------------------------------


def test_rule2_keeps_the_current_target_unless_the_longer_horizon_agrees() -> None:
    prev = np.array([0, 1, 2, -1])
    short = np.array([3, 4, 2, 6])
    long = np.array([0, 5, 2, 1])
    out = rule2_confirm(prev, short, long)
    # Vehicle 0: long horizon keeps target 0 -> change refused. Vehicle 1: long horizon
    # also changes -> change made now. Vehicle 2 unchanged; vehicle 3 had nothing to keep.
    assert out.tolist() == [0, 4, 2, 6]


def test_rule2_never_gives_one_target_to_two_vehicles() -> None:
    # Vehicle 0 would like to keep target 0, but the short horizon gave 0 to vehicle 1.
    out = rule2_confirm(np.array([0, 1]), np.array([1, 0]), np.array([0, 0]))
    assert out.tolist() == [1, 0]


# --- rule 3 -------------------------------------------------------------------------


def test_detect_swaps_finds_two_vehicles_exchanging_targets() -> None:
    assert detect_swaps({1: 10, 2: 20, 3: 30}, {1: 20, 2: 10, 3: 30}) == [((1, 2), 10, 20)]
    assert detect_swaps({1: 10, 2: 20}, {1: 20, 2: 30}) == []


def test_rule3_reports_a_ping_pong_after_three_swaps_running() -> None:
    a = {1: 10, 2: 20, 3: 30}
    b = {1: 20, 2: 10, 3: 30}
    state = EMPTY_PINGPONG
    seq = [a, b, a, b]
    hits_at = []
    for k in range(1, len(seq)):
        state, hits = rule3_update(state, seq[k - 1], seq[k], 3)
        hits_at.append(hits)
    assert hits_at[0] == [] and hits_at[1] == []
    assert hits_at[2] == [((1, 2), frozenset({10, 20}))]
    assert state.counts == {}


def test_rule3_count_resets_when_a_vehicle_changes_in_another_way() -> None:
    a = {1: 10, 2: 20, 3: 30}
    b = {1: 20, 2: 10, 3: 30}
    c = {1: 30, 2: 10, 3: 20}  # vehicle 1 leaves the ping-pong
    state, _ = rule3_update(EMPTY_PINGPONG, a, b, 3)
    state, _ = rule3_update(state, b, a, 3)
    assert state.counts[(1, 2)][1] == 2
    state, hits = rule3_update(state, a, c, 3)
    assert hits == [] and (1, 2) not in state.counts


def test_rule3_pairing_and_locks_fix_each_vehicle_to_one_target() -> None:
    assert pingpong_pairing(np.array([[0.9, 0.1], [0.2, 0.8]])) is True
    assert pingpong_pairing(np.array([[0.1, 0.9], [0.8, 0.2]])) is False
    assert pingpong_pairing(np.array([[NEVER, 0.9], [0.8, 0.2]])) is False
    r = np.array([[0.5, 0.9, 0.1], [0.2, 0.3, 0.4]])
    locked = apply_locks(r, {7: 0, 8: 1}, {10: 0, 20: 1, 30: 2}, [Lock(7, 10, 100.0)])
    assert locked[0].tolist() == [0.5, NEVER, NEVER]
    assert locked[1].tolist() == r[1].tolist()
    # A lock on an infeasible pair is ignored.
    r[0, 0] = NEVER
    assert apply_locks(r, {7: 0}, {10: 0}, [Lock(7, 10, 100.0)])[0, 1] == 0.9


def test_ruleset_rejects_bad_parameters() -> None:
    with pytest.raises(PlannerError, match="horizon_s"):
        RuleSet(horizon_s=-1.0)
    with pytest.raises(PlannerError, match="pingpong_swaps"):
        RuleSet(pingpong_swaps=0)
    with pytest.raises(PlannerError, match="rule1"):
        RuleSet(rule1="yes")  # type: ignore[arg-type]
