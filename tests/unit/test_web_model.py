"""link.web.model: frames folded into trails, events, 'so far' figures and bounded messages."""

from __future__ import annotations

import json
import math

import numpy as np

from link.web.model import (
    TRAIL_S,
    DashboardModel,
    EventView,
    Frame,
    Layout,
    TargetSpec,
    TargetView,
    VehicleView,
)


def layout(n_targets: int = 2, appears: float = 0.0) -> Layout:
    return Layout(
        name="t",
        region=(0.0, 0.0, 10000.0, 10000.0),
        zones=((1, 5000.0, 5000.0, 500.0),),
        targets=tuple(
            TargetSpec(i + 1, 300.0, 1.0, 100.0, appears if i == n_targets - 1 else 0.0)
            for i in range(n_targets)
        ),
        duration_s=3000.0,
    )


def frame(
    t: float,
    x: float,
    alive: bool = True,
    lv: tuple[float | None, ...] = (None, None),
    appears: tuple[float, ...] = (0.0, 0.0),
) -> Frame:
    return Frame(
        t,
        [VehicleView(1, x, 0.0, 90.0, 25.0, alive=alive, target_id=2)],
        [TargetView(i + 1, 1000.0 * (i + 1), 0.0, t >= appears[i], v) for i, v in enumerate(lv)],
    )


def test_trail_holds_the_last_120_s_and_deltas_carry_only_new_points() -> None:
    m = DashboardModel(layout())
    for k in range(400):
        m.apply(frame(float(k), 25.0 * k))
    full = m.full()
    trail = full["trails"]["1"]
    times = trail[0::3]
    assert times[-1] >= 399.0 - 2.0 and times[0] >= 399.0 - TRAIL_S
    assert len(times) < TRAIL_S  # sent decimated
    m.delta()
    m.apply(frame(400.0, 10000.0))
    m.apply(frame(401.0, 10025.0))
    d = m.delta()
    assert d["trails"]["1"][0::3] == [400.0]  # one new point (2 s spacing), nothing repeated
    assert d["state"]["vehicles"][0][1] == 10025


def test_loss_rejoin_visit_and_popup_are_found_from_the_frames() -> None:
    m = DashboardModel(layout(appears=50.0))
    late = (0.0, 50.0)
    m.apply(frame(0.0, 0.0, lv=(None, None), appears=late))
    m.apply(frame(10.0, 250.0, lv=(10.0, None), appears=late))  # target 1 visited from t=10
    m.apply(frame(11.0, 275.0, lv=(11.0, None), appears=late))  # still inside: no new visit
    m.apply(frame(20.0, 500.0, alive=False, lv=(11.0, None), appears=late))
    assert m.link_state(1, 20.0) == "lost"
    m.apply(frame(30.0, 500.0, alive=True, lv=(11.0, None), appears=late))
    assert m.link_state(1, 30.0) == "rejoined"
    assert m.link_state(1, 200.0) == "ok"
    m.apply(
        Frame(
            60.0,
            [VehicleView(1, 0.0, 0.0, 0.0)],
            [TargetView(2, 0, 0, True, None)],
            (EventView(60.0, "stop"),),
        )
    )
    kinds = [(e[2], e[3], e[4]) for e in m.full()["events"]]
    assert kinds == [
        ("visit", 1, 1),
        ("lost", 1, None),
        ("rejoined", 1, None),
        ("stop", None, None),
        ("popup", None, 2),
    ]
    assert m.visits == 1


def test_coverage_and_worst_idle_so_far() -> None:
    m = DashboardModel(layout())
    m.apply(frame(0.0, 0.0, lv=(None, None)))
    m.apply(frame(100.0, 0.0, lv=(100.0, None)))  # target 1 waited 100 s for its first visit
    assert m.coverage() == 0.5
    assert m.worst_idle_s == 100.0
    m.apply(frame(250.0, 0.0, lv=(100.0, 250.0)))  # target 2 waited 250 s
    assert m.coverage() == 1.0
    assert m.worst_idle_s == 250.0 and m.worst_idle_target == 2
    m.apply(frame(300.0, 0.0, lv=(100.0, 300.0)))  # target 1 idle 200 s now: worst stays 250
    assert m.worst_idle_s == 250.0
    kpi = m.delta()["state"]["kpi"]
    expected = math.exp(-200.0 / 100.0) + 1.0
    assert kpi["information"] == round(expected, 3)


class _Line:
    """A straight planned path (what the model needs of planner.geometry.avoid.SafePath)."""

    def __init__(self, x: float, y: float, length: float) -> None:
        self.x, self.y, self.length_m = x, y, length

    def pose_at(self, s: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arr = np.asarray(s, dtype=float)
        return self.x + arr, np.full_like(arr, self.y), np.zeros_like(arr)


def test_messages_stay_under_64_kb_with_100_vehicles() -> None:
    n_v, n_t = 100, 200
    lay = Layout(
        name="load",
        region=(0.0, 0.0, 40000.0, 40000.0),
        zones=tuple((i, 400.0 * i, 300.0 * i, 300.0) for i in range(1, 41)),
        targets=tuple(TargetSpec(i, 250.0, 1.0, 100.0, 0.0) for i in range(1, n_t + 1)),
        duration_s=3600.0,
    )
    m = DashboardModel(lay)
    sizes = []
    for k in range(600):
        t = float(k)
        vs = [
            VehicleView(
                v,
                12345.6 + 25 * t + v,
                23456.7 + v * 10,
                123.4,
                25.0,
                150.0,
                "GUIDED",
                "target",
                True,
                v % n_t + 1,
                1234.0,
                _Line(100.0 * v + t, 200.0 * v, 8000.0),
                10.0,
            )
            for v in range(1, n_v + 1)
        ]
        ts = [TargetView(i, 30000.5 - i, 1000.5 + i, True, t - i % 50) for i in range(1, n_t + 1)]
        m.apply(Frame(t, vs, ts))
        if k % 7 == 0:
            sizes.append(len(json.dumps(m.delta(), separators=(",", ":"))))
    full = len(json.dumps(m.full(), separators=(",", ":")))
    assert max(sizes) < 64 * 1024
    assert full < 64 * 1024
