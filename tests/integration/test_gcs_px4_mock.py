"""uavplan-gcs flying PX4-like uavplan-mock vehicles (`--autopilot px4`) over UDP on 127.0.0.1.

One mission: scenario 1 (two vehicles, the 'gain' objective so both cycle through
the targets), 400 mission-s at 10x, steered by the px4-plane strategy's default
guidance (OFFBOARD, streamed position setpoints). Checked on the mock's ground truth, the
GCS's record and its .tlog: exit 0, every target visited, no zone entered after the
start, OFFBOARD throughout the mission with setpoints at 10 Hz or more of the vehicle's
clock, and the failsafes set up (NAV_DLL_ACT Hold, the hold radius in NAV_LOITER_RAD,
COM_OBL_RC_ACT Hold) and put back.
"""

from __future__ import annotations

import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from ground_truth import (
    derived_scenario,
    ground_truth,
    hold_sent_before_slow_steps,
    judge,
    zone_entries,
)
from processes import stop
from pymavlink import mavutil

from link.missionlog import DB_NAME, read_events, read_missions
from planner.scenario import Scenario, load_scenario
from sitl_mock.ports import free_base_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
SPEEDUP = 10.0
DURATION_S = 400.0
GUIDED_IN_TRACE = 15
"""The mock's trace records its flight model's mode: PX4's Hold (AUTO_LOITER) and OFFBOARD
fly as that model's guided mode (15; `sitl_mock/px4.py`)."""
OFFBOARD = 6 << 16
"""HEARTBEAT.custom_mode of PX4's OFFBOARD (main mode 6)."""


@dataclass
class Flown:
    scenario: Scenario
    truth: Path
    log_dir: Path
    out: str
    rc: int

    @property
    def db(self) -> Path:
        return self.log_dir / DB_NAME


@pytest.fixture(scope="module")
def px4_mock_mission(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flown]:
    tmp = tmp_path_factory.mktemp("gcs_px4_mock")
    sc_path = derived_scenario(
        ROOT / "configs" / "scenarios" / "scenario-1.yaml",
        tmp / "scenario-1.yaml",
        planner={"objective": "gain"},
    )
    sc = load_scenario(sc_path)
    base = free_base_port(len(sc.uavs), stride=1, udp=True)
    # where the vehicles send before a GCS talks: a port of this test's, not 14550
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    fleet = {
        "mission": str(sc_path),
        "gcs": {"system_id": 255, "heartbeat_timeout_s": 3.0},
        "failsafe": {"long_timeout_s": 60.0},
        "vehicles": [
            {"id": u.id, "connection": f"udpout:127.0.0.1:{base + i}", "autopilot": "px4-plane",
             "speed_mps": 25, "max_bank_deg": 30, "altitude_m": 100, "calibrate_turn": False}
            for i, u in enumerate(sc.uavs)
        ],
    }  # fmt: skip
    fleet_path = tmp / "fleet.yaml"
    fleet_path.write_text(yaml.safe_dump(fleet), encoding="utf-8")
    err = tmp / "mock.stderr"
    with err.open("wb") as f:
        mock = subprocess.Popen(
            [str(BIN / "uavplan-mock"), "--autopilot", "px4", "--scenario", str(sc_path),
             "--speedup", str(SPEEDUP), "--base-port", str(base),
             "--udp-out", f"127.0.0.1:{sink.getsockname()[1]}",
             "--trace", str(tmp / "truth.jsonl")],
            stdin=subprocess.DEVNULL, stdout=f, stderr=f, cwd=ROOT,
        )  # fmt: skip
    gcs: subprocess.Popen[bytes] | None = None
    try:
        sink.settimeout(30.0)
        sink.recv(512)  # the mock is up: its vehicles stream heartbeats
        out_path = tmp / "gcs.out"
        with out_path.open("wb") as out:
            gcs = subprocess.Popen(
                [str(BIN / "uavplan-gcs"), "--fleet", str(fleet_path), "--duration",
                 str(DURATION_S), "--log-dir", str(tmp / "gcs"), "--progress", "100",
                 "--no-figures", "--min-vehicles", str(len(sc.uavs))],
                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
            )  # fmt: skip
        gcs.wait(240.0)
        time.sleep(1.0)  # the hand-over's last seconds into the trace
    finally:
        if gcs is not None:
            stop(gcs)
        stop(mock, grace_s=5.0)
        sink.close()
    yield Flown(
        sc, tmp / "truth.jsonl", tmp / "gcs", out_path.read_text(errors="replace"), gcs.returncode
    )


def test_gcs_flies_px4_mock_vehicles_to_every_target_clear_of_the_zones(
    px4_mock_mission: Flown,
) -> None:
    m = px4_mock_mission
    assert m.rc == 0, m.out
    [rec] = read_missions(m.db)
    assert rec.status == "finished" and rec.elapsed_s >= DURATION_S - 5.0, m.out
    truth = ground_truth(m)
    t_start = next(e.t_s for e in read_events(m.db, rec.id) if e.kind == "start")
    rows = [r for r in truth.rows if t_start <= r["t"] <= DURATION_S]
    flown = judge(m.scenario, rows)
    assert flown.summary["fr_violation_s"] == 0.0, zone_entries(m.scenario, rows)
    assert {v.target_id for v in flown.visits} == {t.id for t in m.scenario.targets}
    assert {v.uav_id for v in flown.visits} == {u.id for u in m.scenario.uavs}
    # steered in the flight model's guided mode throughout (PX4 has no GUIDED)
    assert {u["mode"] for r in rows for u in r["uavs"]} == {GUIDED_IN_TRACE}


def _tlog(path: Path) -> tuple[list[tuple[float, int]], list[float]]:
    """(vehicle s, HEARTBEAT.custom_mode) of the vehicle's heartbeats and the vehicle s at
    each setpoint the GCS sent (the latest GLOBAL_POSITION_INT's time_boot_ms before it)."""
    modes: list[tuple[float, int]] = []
    sent: list[float] = []
    boot_s = 0.0
    conn = mavutil.mavlink_connection(str(path))
    try:
        while (msg := conn.recv_match()) is not None:
            kind = msg.get_type()
            if kind == "GLOBAL_POSITION_INT":
                boot_s = msg.time_boot_ms / 1000.0
            elif kind == "HEARTBEAT" and msg.get_srcSystem() != 255:
                modes.append((boot_s, int(msg.custom_mode)))
            elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
                sent.append(boot_s)
    finally:
        conn.close()
    return modes, sent


def test_px4_mock_vehicles_fly_the_mission_in_offboard_with_streamed_setpoints(
    px4_mock_mission: Flown,
) -> None:
    m = px4_mock_mission
    [rec] = read_missions(m.db)
    t_start = next(e.t_s for e in read_events(m.db, rec.id) if e.kind == "start")
    for u in m.scenario.uavs:
        modes, sent = _tlog(m.log_dir / f"vehicle-{u.id}.tlog")
        # The mission clock starts at the GCS's "start"; the vehicle clock is the same
        # mock clock, so the window is [start, end] of both (the hand-over after it is Hold).
        during = [mode for t, mode in modes if t_start + 2.0 <= t <= DURATION_S - 2.0]
        assert during and set(during) == {OFFBOARD}, sorted(set(during))
        window = [t for t in sent if t_start <= t <= DURATION_S]
        rate_hz = len(window) / (DURATION_S - t_start)
        assert rate_hz >= 10.0, rate_hz


def test_px4_hold_failsafe_set_up_and_put_back(px4_mock_mission: Flown) -> None:
    m = px4_mock_mission
    with sqlite3.connect(f"file:{m.db}?mode=ro", uri=True) as conn:
        rows = conn.execute(
            "SELECT vehicle_id, name, value, restored_wall_s FROM settings ORDER BY vehicle_id"
        ).fetchall()
    got = {(vid, name): (value, restored) for vid, name, value, restored in rows}
    for u in m.scenario.uavs:
        assert got[(u.id, "NAV_DLL_ACT")][0] == 1.0  # Hold
        # 1.25 x the ideal turn at 25 m/s and 30 degrees (110 m), rounded
        assert got[(u.id, "NAV_LOITER_RAD")][0] == 138.0
        assert got[(u.id, "COM_OBL_RC_ACT")][0] == 5.0  # setpoints lost: Hold
        assert all(got[k][1] is not None for k in got if k[0] == u.id), got  # put back


def test_px4_vehicles_found_flying_are_held_before_parameters_and_fence(
    px4_mock_mission: Flown,
) -> None:
    # The scenario's vehicles spawn flying: the hold point goes out before the slow steps.
    for u in px4_mock_mission.scenario.uavs:
        hold_sent_before_slow_steps(px4_mock_mission.log_dir / f"vehicle-{u.id}.tlog")
