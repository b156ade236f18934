"""The mission record survives a SIGKILL and resumes; the .tlog is what pymavlink reads."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from link.missionlog import (
    DB_NAME,
    MissionLog,
    TargetRecord,
    TlogWriter,
    read_missions,
    read_targets,
    read_visits,
)


def _open(log_dir: Path, name: str = "scenario-1") -> MissionLog:
    return MissionLog.open(log_dir, name=name, scenario_path="s.yaml", fleet_path="f.yaml")


def test_committed_state_survives_sigkill_and_the_mission_resumes(tmp_path: Path) -> None:
    # A child process writes two planning periods, commits only the first, then SIGKILLs itself.
    child = textwrap.dedent(
        f"""
        import os, signal
        from pathlib import Path
        from link.missionlog import MissionLog, TargetRecord
        log = MissionLog.open(Path({str(tmp_path)!r}), name="scenario-1",
                              scenario_path="s.yaml", fleet_path="f.yaml")
        log.set_clock(1, 0.0, 41.0)
        log.set_target(TargetRecord(3, 10.0, 20.0, 1.5, 37.0))
        log.add_visit(30.0, 3, 1)
        log.add_decision(41.0, 1, 3, "target", 90.0, 0.4)
        log.checkpoint(41.0)
        log.add_visit(42.0, 4, 2)  # never committed
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    proc = subprocess.run([sys.executable, "-c", child], check=False, timeout=60)
    assert proc.returncode == -9

    with _open(tmp_path) as log:
        assert log.resumed
        assert log.elapsed_s == 41.0
        assert log.targets()[3] == TargetRecord(3, 10.0, 20.0, 1.5, 37.0)
        assert log.clocks()[1].last_boot_s == 41.0
        assert [(v.t_s, v.target_id) for v in log.visits()] == [(30.0, 3)]
        assert log.mission().starts == 2
    missions = read_missions(tmp_path / DB_NAME)
    assert len(missions) == 1


def test_a_finished_mission_is_not_resumed(tmp_path: Path) -> None:
    with _open(tmp_path) as log:
        log.checkpoint(100.0)
        log.finish("finished", {"mean_information": 1.5})
    with _open(tmp_path) as log:
        assert not log.resumed
        assert log.elapsed_s == 0.0
    missions = read_missions(tmp_path / DB_NAME)
    assert [m.status for m in missions] == ["finished", "running"]
    assert missions[0].summary == {"mean_information": 1.5}


def test_a_stopped_mission_is_resumed(tmp_path: Path) -> None:
    with _open(tmp_path) as log:
        log.checkpoint(100.0)
        log.finish("stopped", {"mean_information": 1.5})
    with _open(tmp_path) as log:
        assert log.resumed
        assert log.elapsed_s == 100.0
        assert log.mission().status == "running"


def test_a_different_mission_in_the_same_directory_starts_afresh(tmp_path: Path) -> None:
    with _open(tmp_path, "scenario-1") as log:
        log.checkpoint(10.0)
    with _open(tmp_path, "scenario-4") as log:
        assert not log.resumed


def test_elapsed_time_never_goes_backwards(tmp_path: Path) -> None:
    with _open(tmp_path) as log:
        log.checkpoint(50.0)
        log.checkpoint(20.0)
        assert log.elapsed_s == 50.0


def test_trace_rows_group_vehicle_states_by_time(tmp_path: Path) -> None:
    with _open(tmp_path) as log:
        log.add_vehicle_state(1.0, 1, 10.0, 20.0, 90.0, 25.0, True, 3)
        log.add_vehicle_state(1.0, 2, 30.0, 40.0, 180.0, 25.0, False, None)
        log.add_vehicle_state(2.0, 1, 35.0, 20.0, 90.0, 25.0, True, 3)
        rows = list(log.trace_rows())
    assert [r["t"] for r in rows] == [1.0, 2.0]
    assert [u["id"] for u in rows[0]["uavs"]] == [1, 2]
    assert rows[0]["uavs"][1] == {
        "id": 2, "x": 30.0, "y": 40.0, "heading_deg": 180.0, "alive": False, "target": None,
    }  # fmt: skip


def test_read_only_helpers_see_committed_rows(tmp_path: Path) -> None:
    with _open(tmp_path) as log:
        log.add_visit(5.0, 7, 2)
        log.set_target(TargetRecord(7, 1.0, 2.0, 0.0, 5.0))
        log.checkpoint(5.0)
        mid = log.mission_id
        assert [(v.target_id, v.vehicle_id) for v in read_visits(tmp_path / DB_NAME, mid)] == [
            (7, 2)
        ]
        assert read_targets(tmp_path / DB_NAME, mid)[7].last_visit_s == 5.0


def _frame(seq: int, t_ms: int) -> bytes:
    codec = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    codec.seq = seq
    msg = mav.MAVLink_global_position_int_message(
        t_ms, 399000000, 328000000, 1050000, 150000, 0, 0, 0, 9000
    )
    return bytes(msg.pack(codec))


def test_tlog_is_readable_by_pymavlink_with_our_timestamps(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-1.tlog"
    with TlogWriter(path) as tlog:
        tlog.write(_frame(0, 1000), wall_s=1_700_000_000.25)
        tlog.write(_frame(1, 2000), wall_s=1_700_000_001.5)
    with TlogWriter(path) as tlog:  # a restarted GCS appends to the same file
        tlog.write(_frame(2, 3000), wall_s=1_700_000_002.0)

    conn = mavutil.mavlink_connection(str(path))
    try:
        got = []
        while (m := conn.recv_match(type="GLOBAL_POSITION_INT")) is not None:
            got.append((m.time_boot_ms, round(m._timestamp, 3)))
    finally:
        conn.close()
    assert got == [(1000, 1_700_000_000.25), (2000, 1_700_000_001.5), (3000, 1_700_000_002.0)]


def test_mavlogdump_prints_every_frame(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-1.tlog"
    with TlogWriter(path) as tlog:
        for i in range(3):
            tlog.write(_frame(i, 1000 * (i + 1)), wall_s=1_700_000_000.0 + i)
    tool = Path(sys.executable).parent / "mavlogdump.py"
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    out = subprocess.run(
        [sys.executable, str(tool), "--types", "GLOBAL_POSITION_INT", str(path)],
        capture_output=True, text=True, timeout=60, check=True, env=env,
    )  # fmt: skip
    assert out.stdout.count("GLOBAL_POSITION_INT") == 3
