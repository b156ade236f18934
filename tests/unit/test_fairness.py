"""planner.sim.metrics fairness keys (DESIGN §5): coverage, idle times, shares, Jain's index.

Hand-built sample streams with known answers, the per-target figures against an
independent derivation (idle gaps from the visited stretches; a lone target's share
from eq 7's own integral), and recomputation from traces, the mock's included.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.scenario import parse_scenario
from planner.sim.metrics import MissionMetrics, TargetSample, UavSample, summary_from_trace
from planner.sim.motion import advance_targets

FAIRNESS_KEYS = {"coverage", "worst_idle_s", "worst_idle_tau", "jain", "min_share", "per_target"}
FAR = UavSample(99, -1e6, -1e6)
"""A UAV far from every target."""


def target(j: int, active: bool = True) -> TargetSample:
    """Target j: a 10 m disk at (100 j, 0)."""
    return TargetSample(j, 100.0 * j, 0.0, 10.0, active)


def at(j: int, uav_id: int = 1) -> UavSample:
    """A UAV on target j's centre."""
    return UavSample(uav_id, 100.0 * j, 0.0)


def test_one_never_visited_target_lowers_coverage_and_idles_the_whole_mission() -> None:
    m = MissionMetrics([], {1: (1.0, 100.0), 2: (1.0, 100.0), 3: (1.0, 50.0)})
    for k in range(301):
        m.update(float(k), [at(1, 1), at(2, 2)], [target(1), target(2), target(3)])
    s = m.summary("x", "o")
    assert set(s) >= FAIRNESS_KEYS
    assert s["coverage"] == pytest.approx(2 / 3)
    assert s["worst_idle_s"] == 300.0 and s["worst_idle_tau"] == 6.0  # tau 50
    assert s["per_target"]["3"] == {"visits": 0, "share": 0.0, "worst_idle_s": 300.0}
    assert s["per_target"]["1"]["worst_idle_s"] == 0.0 and s["per_target"]["1"]["visits"] == 1
    assert s["min_share"] == 0.0
    assert s["jain"] == pytest.approx(2 / 3)


@settings(max_examples=40, deadline=None)
@given(
    k_total=st.integers(1, 7),
    data=st.data(),
    dt=st.sampled_from([0.1, 0.5, 1.0]),
    steps=st.integers(2, 80),
)
def test_k_of_k_targets_served_equally_give_jain_k_over_k(
    k_total: int, data: st.DataObject, dt: float, steps: int
) -> None:
    served = data.draw(st.integers(1, k_total))
    m = MissionMetrics([], {j: (1.0, 80.0) for j in range(1, k_total + 1)})
    targets = [target(j) for j in range(1, k_total + 1)]
    for k in range(steps + 1):
        m.update(k * dt, [at(j, j) for j in range(1, served + 1)], targets)
    f = m.fairness()
    assert f.jain == pytest.approx(served / k_total, rel=1e-9)
    assert f.coverage == served / k_total
    shares = [f.per_target[j].share for j in range(1, k_total + 1)]
    assert len(set(shares[:served])) == 1 and 0.99 < shares[0] <= 1.0
    assert f.min_share == (shares[0] if served == k_total else 0.0)


def test_pop_up_counts_from_its_appearance() -> None:
    m = MissionMetrics([], {1: (1.0, 100.0), 2: (1.0, 100.0)}, appears_s={2: 40.0})
    for k in range(101):
        t = float(k)
        uav = at(2) if 70 <= k <= 75 else at(1)
        m.update(t, [uav], [target(1), target(2, active=t >= 40.0)])
    s = m.summary("x", "o")
    # target 2: appeared at 40, first visited at 70, left after 75, idle 76 .. 100
    assert s["per_target"]["2"]["worst_idle_s"] == 30.0
    # target 1: left at 69, back at 76
    assert s["per_target"]["1"]["worst_idle_s"] == 7.0
    assert s["worst_idle_s"] == 30.0 and s["worst_idle_tau"] == 0.3
    # share of 2 is averaged over its 60 s, not the mission's 100 s: the five 1 s intervals
    # between its six visited samples, then the decay from 75 s to the end
    share_2 = (5 * 100.0 * -math.expm1(-0.01) + 100.0 * -math.expm1(-25.0 / 100.0)) / 60.0
    assert s["per_target"]["2"]["share"] == pytest.approx(share_2, rel=1e-6)


def test_never_visited_pop_up_idles_from_appearance_to_the_end() -> None:
    m = MissionMetrics([], appears_s={1: 600.0})
    for k in range(0, 1001, 10):
        m.update(float(k), [FAR], [target(1, active=k >= 600)])
    s = m.summary("x", "o")
    assert s["coverage"] == 0.0 and s["jain"] == 0.0 and s["worst_idle_s"] == 400.0


def test_appearance_between_samples_counts_from_appears_s() -> None:
    m = MissionMetrics([], appears_s={1: 10.55})
    for k in range(201):
        t = round(k * 0.1, 9)
        m.update(t, [FAR], [target(1, active=t >= 10.55)])
    assert m.summary("x", "o")["worst_idle_s"] == pytest.approx(20.0 - 10.55)


def test_no_target_appeared_gives_null_fairness() -> None:
    m = MissionMetrics([])
    m.update(0.0, [FAR], [target(1, active=False)])
    m.update(1.0, [FAR], [target(1, active=False)])
    s = m.summary("x", "o")
    assert {k: s[k] for k in FAIRNESS_KEYS} == {
        "coverage": None, "worst_idle_s": None, "worst_idle_tau": None, "jain": None,
        "min_share": None, "per_target": {},
    }  # fmt: skip
    json.dumps(s, allow_nan=False)


def _gaps(mask: list[bool], times: list[float]) -> float:
    """Worst idle from the unvisited stretches: each ends when a visit starts (or at the end)."""
    worst, since = 0.0, times[0]
    for i, inside in enumerate(mask):
        if inside and (i == 0 or not mask[i - 1]):
            worst = max(worst, times[i] - since)
        if inside:
            since = times[i]
    return worst if mask[-1] else max(worst, times[-1] - since)


@settings(max_examples=60, deadline=None)
@given(
    mask=st.lists(st.booleans(), min_size=2, max_size=60),
    dts=st.lists(st.sampled_from([0.1, 0.3, 1.0, 2.5]), min_size=60, max_size=60),
    tau=st.sampled_from([20.0, 100.0]),
)
def test_lone_target_idle_and_share_agree_with_independent_accounts(
    mask: list[bool], dts: list[float], tau: float
) -> None:
    times = [0.0]
    for dt in dts[: len(mask) - 1]:
        times.append(times[-1] + dt)
    m = MissionMetrics([], {1: (1.0, tau)})
    for t, inside in zip(times, mask, strict=True):
        m.update(t, [at(1) if inside else FAR], [target(1)])
    f = m.fairness()
    assert f.worst_idle_s == pytest.approx(_gaps(mask, times), abs=1e-9)
    # With I = 1 and the target there from the start, its share is eq 7's time average.
    assert f.per_target[1].share == pytest.approx(m.mean_information, rel=1e-9, abs=1e-12)
    assert f.coverage == (1.0 if any(mask) else 0.0)


@settings(max_examples=30, deadline=None)
@given(
    visits=st.lists(st.lists(st.integers(0, 3), min_size=1, max_size=3), min_size=5, max_size=50),
    info=st.lists(st.sampled_from([0.5, 1.0, 2.0]), min_size=4, max_size=4),
)
def test_shares_weighted_by_information_add_up_to_the_mean_information(
    visits: list[list[int]], info: list[float]
) -> None:
    """sum_j I_j share_j = mean_information when every target is there all mission."""
    params = {j: (info[j - 1], 30.0 * j) for j in range(1, 5)}
    m = MissionMetrics([], params)
    for k, where in enumerate(visits):
        uavs = [at(j + 1, u) if j else FAR for u, j in enumerate(where, start=1)]
        m.update(2.0 * k, uavs, [target(j) for j in range(1, 5)])
    f = m.fairness()
    weighted = sum(params[j][0] * t.share for j, t in f.per_target.items())
    assert weighted == pytest.approx(m.mean_information, rel=1e-9, abs=1e-12)
    assert f.jain is not None and 0.0 <= f.jain <= 1.0 + 1e-12


SCEN = """\
name: fair
duration_s: 60
region: {x_min: 0, y_min: 0, x_max: 2000, y_max: 2000}
uavs: [{id: 1, x: 100, y: 1000, heading_deg: 90, speed_mps: 30, max_bank_deg: 30}]
targets:
  - {id: 1, x: 500, y: 1000, radius_m: 60, tau_s: 40}
  - {id: 2, x: 1000, y: 1000, radius_m: 60, speed_mps: 1, heading_deg: 0}
  - {id: 3, x: 1500, y: 1000, radius_m: 60, appears_s: 20}
"""


def _trace(path: Path, with_targets: bool) -> Path:
    """A UAV flying east along y = 1000 at 30 m/s; targets moved by the scenario's model."""
    sc = parse_scenario(SCEN)
    targets, t_prev, rows = sc.initial_world().targets, 0.0, []
    for k in range(121):
        t = k * 0.5
        targets = advance_targets(targets, sc.region, t - t_prev, t_s=t_prev)
        t_prev = t
        row = {
            "t": t,
            "uavs": [{"id": 1, "x": 100.0 + 30.0 * t, "y": 1000.0, "alive": True}],
            "targets": [
                {"id": g.id, "x": g.x_m, "y": g.y_m, "radius_m": g.radius_m, "active": g.active(t)}
                for g in targets
            ]
            if with_targets
            else [],
        }
        rows.append(json.dumps(row))
    path.write_text("\n".join(rows) + "\n")
    return path


def test_mock_trace_without_targets_moves_the_scenarios_targets(tmp_path: Path) -> None:
    sc = parse_scenario(SCEN)
    full = summary_from_trace(_trace(tmp_path / "gcs.jsonl", True), sc, "o")
    mock = summary_from_trace(_trace(tmp_path / "mock.jsonl", False), sc, "o")
    assert mock == full
    # The moving target has drifted 30 m north when the UAV passes (t = 30 s): still hit.
    assert mock["visits"] == {"1": 1, "2": 1, "3": 1} and mock["coverage"] == 1.0
    # Target 3 pops up at 20 s and is entered at the 45 s sample (x = 1450 m).
    assert mock["per_target"]["3"]["worst_idle_s"] == 25.0
    # Target 1 was last inside at 15 s (x = 550 m): idle for the 45 s to the end.
    assert mock["worst_idle_s"] == 45.0 and mock["worst_idle_tau"] == 45.0 / 40.0
