"""The GCS's mission bookkeeping: mission clock, visits, pop-ups, moving targets, resume."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from link.gcs_mission import ClockLag, MissionClock, MissionState, TraceWriter, VehicleSample
from link.missionlog import ClockRecord, TargetRecord
from planner.scenario import parse_scenario

SCENARIO = """
name: t
duration_s: 100
region: {x_min: 0, y_min: 0, x_max: 1000, y_max: 1000}
uavs:
  - {id: 1, x: 100, y: 100, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 900, y: 100, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 500, y: 500, radius_m: 50}
  - {id: 2, x: 100, y: 900, radius_m: 50, appears_s: 10}
  - {id: 3, x: 900, y: 500, radius_m: 50, speed_mps: 10, heading_deg: 90}
forbidden:
  - {id: 1, x: 500, y: 200, radius_m: 50}
"""


def _state(**kw: object) -> MissionState:
    sc = parse_scenario(SCENARIO)
    return MissionState(sc, {1: 150.0, 2: 150.0}, {1: 30.0, 2: 30.0}, **kw)  # type: ignore[arg-type]


def test_mock_clock_is_mission_time_and_a_sitl_clock_joins_at_now() -> None:
    mock = MissionClock(anchor_at_zero=True)
    assert mock.mission_time(1, 12.5) == 12.5
    sitl = MissionClock(anchor_at_zero=False, start_s=0.0)
    assert sitl.mission_time(1, 500.0) == 0.0
    assert sitl.mission_time(1, 510.0) == 10.0
    assert sitl.mission_time(2, 70.0) == 10.0  # second SITL instance booted later
    assert sitl.mission_time(2, 71.0) == 11.0


def test_restored_clock_continues_and_survives_a_vehicle_reboot() -> None:
    clock = MissionClock(anchor_at_zero=False, start_s=40.0, records={1: ClockRecord(460.0, 500.0)})
    assert clock.mission_time(1, 505.0) == 45.0
    assert clock.mission_time(1, 3.0) == 45.0  # rebooted: mission time does not jump back
    assert clock.mission_time(1, 4.0) == 46.0


def test_visit_starts_once_and_refreshes_last_visit_while_inside() -> None:
    st = _state()
    st.advance_to(1.0)
    assert st.observe([VehicleSample(1, 500.0, 490.0, 0.0, 25.0, 1.0)]) == [(1, 1)]
    st.advance_to(2.0)
    assert st.observe([VehicleSample(1, 510.0, 490.0, 0.0, 25.0, 2.0)]) == []
    tgt = {t.id: t for t in st.targets}
    assert tgt[1].last_visit_s == 2.0
    assert st.total_information() == 1.0


def test_lost_vehicle_visits_nothing() -> None:
    st = _state()
    st.advance_to(1.0)
    assert st.observe([VehicleSample(1, 500.0, 500.0, 0.0, 25.0, 1.0, alive=False)]) == []


def test_popup_target_appears_at_its_time_and_only_then_counts() -> None:
    st = _state()
    st.advance_to(5.0)
    assert st.observe([VehicleSample(1, 100.0, 900.0, 0.0, 25.0, 5.0)]) == []
    assert st.advance_to(10.0) == [2]
    assert st.advance_to(11.0) == []
    assert st.observe([VehicleSample(1, 100.0, 900.0, 0.0, 25.0, 11.0)]) == [(2, 1)]


def test_moving_target_follows_the_motion_model() -> None:
    st = _state()
    st.advance_to(20.0)
    t3 = {t.id: t for t in st.targets}[3]
    # heading 90 = east at 10 m/s from x=900: bounces off x=1000 after 10 s, back at 900.
    assert math.isclose(t3.x_m, 900.0, abs_tol=1e-6)
    assert math.isclose(t3.y_m, 500.0, abs_tol=1e-6)


def test_resumed_state_keeps_last_visits_and_positions() -> None:
    st = _state(start_s=50.0, targets={1: TargetRecord(1, 500.0, 500.0, 0.0, 42.0)})
    tgt = {t.id: t for t in st.targets}
    assert tgt[1].last_visit_s == 42.0
    assert math.isclose(st.total_information(), math.exp(-8.0 / 100.0))
    # a target that popped up before the restart is not reported again
    assert st.advance_to(51.0) == []


def test_world_plans_with_the_effective_turn_radius() -> None:
    st = _state()
    w = st.world([VehicleSample(1, 1.0, 2.0, 0.5, 25.0, 0.0)])
    assert w.vehicles[0].r_min_m == 150.0
    assert w.zone_array.shape == (1, 3)


def test_extrapolation_compensates_telemetry_age() -> None:
    s = VehicleSample(1, 0.0, 0.0, 0.0, 20.0, 10.0)
    e = s.extrapolated(10.5)
    assert math.isclose(e.x_m, 10.0) and e.y_m == 0.0
    assert s.extrapolated(100.0).x_m == 40.0  # bounded look-ahead


def test_trace_survives_a_kill_mid_line_and_stays_in_time_order(tmp_path: Path) -> None:
    path = tmp_path / "trace.jsonl"
    w = TraceWriter(path)
    w.write(1.0, [VehicleSample(1, 0.0, 0.0, 0.0, 25.0, 1.0)], {1: None}, [])
    w.close()
    with path.open("a", encoding="utf-8") as fh:
        fh.write('{"t": 2.0, "uav')  # SIGKILL mid-write
    w = TraceWriter(path)
    assert w.last_t_s == 1.0
    w.write(0.5, [VehicleSample(1, 0.0, 0.0, 0.0, 25.0, 0.5)], {1: None}, [])  # dropped
    w.write(3.0, [VehicleSample(1, 5.0, 0.0, 0.0, 25.0, 3.0)], {1: 2}, [])
    w.close()
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    assert [r["t"] for r in rows] == [1.0, 3.0]
    assert rows[1]["uavs"][0]["target"] == 2


def test_freshness_reports_coverage_and_the_worst_idle_so_far() -> None:
    still = SCENARIO.replace("speed_mps: 10, heading_deg: 90", "speed_mps: 0")
    st = MissionState(parse_scenario(still), {1: 150.0}, {1: 30.0})
    assert st.freshness().appeared == 2  # target 2 pops up at 10 s
    on_1 = VehicleSample(1, 500.0, 500.0, 0.0, 25.0, 0.0)
    st.observe([VehicleSample(1, 100.0, 100.0, 0.0, 25.0, 0.0)])  # watching from t = 0
    st.advance_to(25.0)
    st.observe([on_1])  # target 1 first visited after 25 s
    st.advance_to(30.0)
    st.observe([on_1])
    f = st.freshness()
    assert (f.visited, f.appeared) == (1, 3)
    assert (f.worst_idle_s, f.worst_target) == (30.0, 3)  # 3 idles from 0, 2 from 10
    st.advance_to(50.0)
    st.observe([VehicleSample(1, 100.0, 100.0, 0.0, 25.0, 50.0)])  # target 1 left after 30 s
    st.advance_to(60.0)
    st.observe([on_1])  # back: a 30 s gap closed
    f = st.freshness()
    assert (f.visited, f.appeared, f.worst_idle_s, f.worst_target) == (1, 3, 60.0, 3)
    st.advance_to(70.0)
    st.observe([VehicleSample(1, 900.0, 500.0, 0.0, 25.0, 70.0)])
    f = st.freshness()
    # target 3's first visit closed a 70 s gap; target 2 has idled 60 s since it appeared
    assert (f.visited, f.worst_idle_s, f.worst_target) == (2, 70.0, 3)


def test_freshness_of_a_resumed_mission_counts_from_the_carried_last_visits() -> None:
    st = _state(start_s=200.0, targets={1: TargetRecord(1, 500.0, 500.0, 0.0, 150.0)})
    st.observe([])  # this run's first look, at 200 s
    st.advance_to(210.0)
    f = st.freshness()
    assert (f.visited, f.appeared) == (1, 3)
    # target 1 last seen at 150 s; the others only since this run began watching (200 s)
    assert (f.worst_idle_s, f.worst_target) == (60.0, 1)


def test_a_visit_between_two_passes_is_recorded_at_its_own_time() -> None:
    """The GCS looks late (a long planning cycle): the reports it missed still count."""
    st = _state()
    st.advance_to(10.0)
    # vehicle 1 crosses target 1 (500, 500, r 50) between two passes 10 s apart
    track = [(10.0 + 0.2 * k, 400.0 + 5.0 * k, 500.0) for k in range(50)]  # x 400 .. 645
    started = st.observe_tracks({1: track}, {1: True, 2: True})
    assert started == [(12.0, 1, 1)]  # x = 450 m
    assert {t.id: t.last_visit_s for t in st.targets}[1] == pytest.approx(16.0)  # x = 550 m
    st.advance_to(20.0)
    # a later pass with no new report changes nothing; a lost vehicle's reports count not
    assert st.observe_tracks({1: []}, {1: True}) == []
    assert st.observe_tracks({2: [(20.0, 500.0, 500.0)]}, {1: True, 2: False}) == []
    assert st.freshness().visited == 1


def test_reports_see_a_moving_target_where_it_was_at_their_time() -> None:
    st = _state()
    st.advance_to(0.0)
    # target 3 starts at (900, 500) and moves east at 10 m/s, folding back at x = 1000 at
    # 10 s; a vehicle parked at (865, 500) is inside its disk (r 50) at 0-1 s and from 19 s
    parked = [(float(t), 865.0, 500.0) for t in range(0, 21)]
    started = st.observe_tracks({1: parked}, {1: True})
    assert [(t, tid) for t, tid, _ in started] == [(0.0, 3), (19.0, 3)]
    # and a report older than the state's time sees the targets where they are now
    st.advance_to(30.0)
    assert st.observe_tracks({2: [(25.0, 100.0, 100.0)]}, {2: True}) == []


def test_clock_maps_earlier_readings_without_moving() -> None:
    clock = MissionClock(anchor_at_zero=False, start_s=40.0)
    assert clock.earlier_time(1, 500.0) is None  # not anchored yet
    clock.mission_time(1, 510.0)
    assert clock.earlier_time(1, 505.5) == 35.5 and clock.now_s == 40.0
    assert clock.earlier_time(1, 530.0) is None  # beyond the time reached: before a reboot


def test_clock_lag_follows_a_slower_clock_and_not_a_reading_left_behind() -> None:
    lag = ClockLag(max_drift=0.25)
    # a clock at 0.94 of the mission clock, read every 0.2 of its own s: followed
    for k in range(1, 1001):
        own = 0.2 * k
        assert lag.update(own / 0.94, own) == pytest.approx(own / 0.94 - own, abs=1e-9)
    drift = lag.lag_s
    assert drift == pytest.approx(200 / 0.94 - 200)
    # its last reading, read 30 s late (the GCS was planning): 0.2 s older, not 30 s
    assert lag.update(200.2 / 0.94 + 30.0, 200.2) <= drift + 0.25 * 0.2 + 1e-9
    # the same clock sped up again (its simulator caught up): the lag falls at once
    assert lag.update(300.0, 299.5) == 0.5
    # readings that did not advance never reach `update`: nothing moves the lag
    assert lag.lag_s == 0.5
