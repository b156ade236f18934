"""uavplan-gcs flying uavplan-mock vehicles: real processes, MAVLink over 127.0.0.1, at speedup.

Every check is made on the MOCK's ground-truth trace (recomputed with
planner.metrics), or on the GCS's mission record where the behaviour is the
GCS's own (events, resume). Missions are combined so the whole file stays
within its wall-time budget:

- A: scenario 2 (scenario 1's geometry, 3 UAVs), 900 mission-s, UAV 3 killed at 350 s;
- B: scenario 8 with its pop-ups moved to 150 s, a bad link (10 % loss, 50 ms real
  latency each way) and a 12 s link outage of UAV 2;
- C: scenario 1, the GCS SIGKILLed mid-mission and restarted on the same --log-dir;
  UAV 2 steered by DO_REPOSITION look-ahead points instead of course commands.

All three pin the 'gain' objective: the planner's default ('rate') may let a UAV camp on
one target when that pays more, and these checks need UAVs that cycle through targets.
"""

from __future__ import annotations

import json
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from link.missionlog import DB_NAME, read_events, read_missions, read_targets, read_visits
from planner.metrics import (
    MissionMetrics,
    TargetSample,
    UavSample,
    Visit,
    read_trace,
    summary_from_trace,
)
from planner.motion import advance_targets
from planner.scenario import Scenario, load_scenario
from sitl_mock.ports import free_base_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
SCENARIOS = ROOT / "configs" / "scenarios"
HEARTBEAT_TIMEOUT_S = 3.0
CYCLE = {"objective": "gain"}
"""An objective that cycles the UAVs through every target, so visits and take-overs show
(the planner's default, 'rate', lets a UAV camp on one target when that pays more)."""
SUMMARY_KEYS = {
    "scenario", "duration_s", "objective", "mean_information", "final_information",
    "fr_violation_s", "min_fr_clearance_m", "visits", "visit_sequence", "plan_time_ms",
    "replans", "coverage", "worst_idle_s", "worst_idle_tau", "jain", "min_share", "per_target",
}  # fmt: skip


# ---- processes -------------------------------------------------------------------------


def wait_listening(ports: Sequence[int], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    for port in ports:
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"nothing listening on 127.0.0.1:{port}") from None
                time.sleep(0.05)


def write_fleet(
    path: Path, scenario_path: Path, base_port: int, n: int, reposition: Sequence[int] = ()
) -> Path:
    """A fleet file for the mock's n vehicles; ids in `reposition` steer by DO_REPOSITION."""
    fleet = {
        "mission": str(scenario_path),
        "gcs": {"system_id": 255, "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S},
        "vehicles": [
            {
                "id": i + 1,
                "connection": f"tcp:127.0.0.1:{base_port + 10 * i}",
                "autopilot": "ardupilot-plane",
                "speed_mps": 25,
                "max_bank_deg": 30,
                "altitude_m": 100,
                "calibrate_turn": False,
                "guidance": "reposition" if i + 1 in reposition else "heading",
                # a look-ahead point well beyond the autopilot's loiter radius, or it orbits it
                "lookahead_s": 20.0,
            }
            for i in range(n)
        ],
    }
    path.write_text(yaml.safe_dump(fleet), encoding="utf-8")
    return path


@dataclass
class Mission:
    """One flown mission: where its files are and what the processes said."""

    scenario: Scenario
    truth: Path
    """The mock's ground-truth trace."""
    log_dir: Path
    gcs_out: str
    gcs_rc: int

    @property
    def db(self) -> Path:
        return self.log_dir / DB_NAME


def _stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGTERM) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(15)


class Fly:
    """Starts a mock and GCS runs; kills whatever is left at the end."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[subprocess.Popen[bytes]] = []
        self._out: dict[int, Path] = {}

    def mock(self, scenario_path: Path, speedup: float, extra: Sequence[str] = ()) -> int:
        n = len(load_scenario(scenario_path).uavs)
        base = free_base_port(10 * n)
        with (self.tmp / "mock.stderr").open("wb") as err:
            proc = subprocess.Popen(
                [str(BIN / "uavplan-mock"), "--scenario", str(scenario_path), "--speedup",
                 str(speedup), "--base-port", str(base), "--trace", str(self.tmp / "truth.jsonl"),
                 *extra],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT,
            )  # fmt: skip
        self.procs.append(proc)
        wait_listening([base + 10 * i for i in range(n)])
        return base

    def gcs(self, fleet: Path, duration_s: float, log_dir: Path) -> subprocess.Popen[bytes]:
        """Start uavplan-gcs, its console into a file (read it with `wait_gcs`)."""
        k = len(self.procs)
        with (self.tmp / f"gcs{k}.out").open("wb") as out:
            proc = subprocess.Popen(
                [str(BIN / "uavplan-gcs"), "--fleet", str(fleet), "--duration", str(duration_s),
                 "--log-dir", str(log_dir), "--progress", "100"],
                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
            )  # fmt: skip
        self.procs.append(proc)
        self._out[proc.pid] = self.tmp / f"gcs{k}.out"
        return proc

    def wait_gcs(self, proc: subprocess.Popen[bytes], timeout_s: float) -> str:
        """Wait for a GCS to exit; its console output."""
        proc.wait(timeout_s)
        return self._out[proc.pid].read_text(encoding="utf-8", errors="replace")

    def close(self) -> None:
        for p in reversed(self.procs):
            _stop(p)


def fly(
    tmp: Path,
    scenario_path: Path,
    duration_s: float,
    speedup: float,
    mock_args: Sequence[str] = (),
    timeout_s: float = 120.0,
) -> Mission:
    runner = Fly(tmp)
    try:
        base = runner.mock(scenario_path, speedup, mock_args)
        scenario = load_scenario(scenario_path)
        fleet = write_fleet(tmp / "fleet.yaml", scenario_path, base, len(scenario.uavs))
        gcs = runner.gcs(fleet, duration_s, tmp / "gcs")
        out = runner.wait_gcs(gcs, timeout_s)
    finally:
        runner.close()
    return Mission(scenario, tmp / "truth.jsonl", tmp / "gcs", out, gcs.returncode)


def derived_scenario(src: Path, dst: Path, **changes: Any) -> Path:
    """A copy of a paper scenario with top-level keys replaced / targets edited."""
    raw = yaml.safe_load(src.read_text(encoding="utf-8"))
    popup_at = changes.pop("popup_at", None)
    if popup_at is not None:
        for t in raw["targets"]:
            if t.get("appears_s", 0) > 0:
                t["appears_s"] = popup_at
    raw.update(changes)
    dst.write_text(yaml.safe_dump(raw), encoding="utf-8")
    return dst


# ---- ground truth ----------------------------------------------------------------------


@dataclass
class Truth:
    summary: dict[str, Any]
    visits: list[Visit]
    t_end_s: float
    rows: list[dict[str, Any]]


def ground_truth(mission: Mission) -> Truth:
    """The mock trace replayed through planner.metrics, targets moved as the mission says."""
    sc = mission.scenario
    metrics = MissionMetrics.for_scenario(sc)
    targets = sc.initial_world().targets
    visits: list[Visit] = []
    rows = list(read_trace(mission.truth))
    t_prev = 0.0
    for row in rows:
        t = float(row["t"])
        targets = advance_targets(targets, sc.region, t - t_prev, t_s=t_prev)
        t_prev = t
        uavs = [UavSample(int(u["id"]), u["x"], u["y"], bool(u["alive"])) for u in row["uavs"]]
        tgts = [TargetSample(g.id, g.x_m, g.y_m, g.radius_m, g.active(t)) for g in targets]
        visits.extend(metrics.update(t, uavs, tgts))
    return Truth(metrics.summary(sc.name, "paper"), visits, t_prev, rows)


def lost_events(mission: Mission) -> list[tuple[str, int, float]]:
    mid = read_missions(mission.db)[-1].id
    return [
        (e.kind, int(e.vehicle_id), e.t_s)
        for e in read_events(mission.db, mid)
        if e.kind in ("lost", "rejoined") and e.vehicle_id is not None
    ]


def assigned_targets(db: Path, vehicle_id: int, t_from: float, t_to: float) -> set[int]:
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        rows = conn.execute(
            "SELECT DISTINCT target_id FROM decisions WHERE vehicle_id = ? AND t_s >= ?"
            " AND t_s <= ? AND target_id IS NOT NULL",
            (vehicle_id, t_from, t_to),
        )
        return {int(r[0]) for r in rows}


# ---- mission A: baseline + kill --------------------------------------------------------

KILL_AT_S = 350.0
END_A_S = 900.0
"""Long enough after the kill for the others to cross the region to the lost UAV's targets."""


@pytest.fixture(scope="module")
def mission_a(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Mission]:
    tmp = tmp_path_factory.mktemp("gcs_a")
    sc = derived_scenario(SCENARIOS / "scenario-2.yaml", tmp / "scenario-2.yaml", planner=CYCLE)
    yield fly(tmp, sc, END_A_S, 30.0, ["--kill", f"3@{KILL_AT_S}"])


def test_gcs_exits_zero_and_writes_the_summary_and_record(mission_a: Mission) -> None:
    assert mission_a.gcs_rc == 0, mission_a.gcs_out
    summary = json.loads((mission_a.log_dir / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS
    assert summary["scenario"] == "scenario-2"
    [m] = read_missions(mission_a.db)
    assert m.status == "finished" and m.elapsed_s >= END_A_S - 10.0
    t_start = next(e.t_s for e in read_events(mission_a.db, m.id) if e.kind == "start")
    # one plan per planning period (some skipped when a loaded machine lags the 40x clock)
    assert summary["replans"] >= 0.7 * (END_A_S - t_start)
    assert (mission_a.log_dir / "paths.png").stat().st_size > 10_000
    assert "alive 3/3" in mission_a.gcs_out  # progress lines
    assert re.search(r"coverage [0-4]/4  worst idle \d+ s \(target [1-4]\)", mission_a.gcs_out)
    # the summary's fairness keys are the GCS trace's, recomputed independently
    again = summary_from_trace(mission_a.log_dir / "trace.jsonl", mission_a.scenario, "gain")
    fairness = ("coverage", "worst_idle_s", "worst_idle_tau", "jain", "min_share", "per_target")
    assert {k: summary[k] for k in fairness} == {k: again[k] for k in fairness}
    assert set(summary["per_target"]) == {str(t.id) for t in mission_a.scenario.targets}
    assert summary["coverage"] == len(summary["visits"]) / 4 and 0.0 < summary["jain"] <= 1.0


def test_three_vehicles_fly_600_s_without_entering_a_zone(mission_a: Mission) -> None:
    truth = ground_truth(mission_a)
    assert truth.t_end_s >= 600.0
    assert truth.summary["fr_violation_s"] == 0.0
    assert truth.summary["min_fr_clearance_m"] > 0.0


def test_every_target_is_visited(mission_a: Mission) -> None:
    truth = ground_truth(mission_a)
    assert {int(k) for k in truth.summary["visits"]} == {t.id for t in mission_a.scenario.targets}


def test_killed_vehicle_is_declared_lost_within_the_heartbeat_timeout(mission_a: Mission) -> None:
    lost = [t for kind, vid, t in lost_events(mission_a) if kind == "lost" and vid == 3]
    assert lost, lost_events(mission_a)
    # Detection is due at most HEARTBEAT_TIMEOUT_S after the kill (the last heartbeat came
    # before it); the rest is host lag. 1 mission-s of it is 33 ms of wall time at 30x,
    # which a loaded machine exceeds (354.55 s seen): allow 2 mission-s (67 ms).
    assert KILL_AT_S <= lost[0] <= KILL_AT_S + HEARTBEAT_TIMEOUT_S + 2.0


def test_killed_vehicles_targets_are_visited_by_the_others(mission_a: Mission) -> None:
    before = assigned_targets(mission_a.db, 3, KILL_AT_S - 200.0, KILL_AT_S)
    assert before
    after = {v.target_id for v in ground_truth(mission_a).visits if v.t_s > KILL_AT_S + 5.0}
    assert before <= after
    later = assigned_targets(mission_a.db, 3, KILL_AT_S + HEARTBEAT_TIMEOUT_S + 2.0, 1e9)
    assert later == set()  # a lost vehicle gets nothing


def test_tlogs_hold_the_vehicles_telemetry(mission_a: Mission) -> None:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(mission_a.log_dir / "vehicle-1.tlog"))
    try:
        n = 0
        while conn.recv_match(type="GLOBAL_POSITION_INT") is not None:
            n += 1
    finally:
        conn.close()
    assert n > 100


# ---- mission B: bad link, outage, pop-up -----------------------------------------------

POPUP_AT_S = 150.0
OUTAGE = (250.0, 262.0)


@pytest.fixture(scope="module")
def mission_b(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Mission]:
    tmp = tmp_path_factory.mktemp("gcs_b")
    sc = derived_scenario(
        SCENARIOS / "scenario-8.yaml",
        tmp / "scenario-8-early.yaml",
        popup_at=POPUP_AT_S,
        planner=CYCLE,
    )
    args = ["--loss", "0.1", "--latency", "50", "--seed", "7",
            "--outage", f"2@{OUTAGE[0]:g}-{OUTAGE[1]:g}"]  # fmt: skip
    # 600 s: after the outage a rejoined vehicle may be sent to the far side of the central
    # zone (a ~5 km detour, ~210 mission-s) before its next visit.
    yield fly(tmp, sc, 600.0, 20.0, args)


def test_bad_link_mission_has_zero_zone_entries(mission_b: Mission) -> None:
    assert mission_b.gcs_rc == 0, mission_b.gcs_out
    truth = ground_truth(mission_b)
    assert truth.t_end_s >= 440.0
    assert truth.summary["fr_violation_s"] == 0.0


def test_popup_target_is_visited_soon_after_it_appears(mission_b: Mission) -> None:
    popups = {t.id for t in mission_b.scenario.targets if t.appears_s > 0}
    assert popups
    first = {
        tid: min(
            (v.t_s for v in ground_truth(mission_b).visits if v.target_id == tid), default=None
        )
        for tid in popups
    }
    # The region is 10 km wide: any UAV reaches any point within ~300 s at 25 m/s.
    assert any(t is not None and t - POPUP_AT_S <= 300.0 for t in first.values()), first
    mid = read_missions(mission_b.db)[-1].id
    events = {(e.kind, e.target_id) for e in read_events(mission_b.db, mid)}
    assert {("popup", tid) for tid in popups} <= events


def test_vehicle_rejoins_the_plan_after_a_link_outage(mission_b: Mission) -> None:
    ev = [(kind, t) for kind, vid, t in lost_events(mission_b) if vid == 2]
    kinds = [k for k, _ in ev]
    assert "lost" in kinds and "rejoined" in kinds, ev
    t_rejoin = max(t for k, t in ev if k == "rejoined")
    assert OUTAGE[0] < t_rejoin < OUTAGE[1] + 5.0
    assert assigned_targets(mission_b.db, 2, t_rejoin, t_rejoin + 30.0)
    # and in truth it goes on visiting targets after the outage
    assert any(v.uav_id == 2 and v.t_s > t_rejoin for v in ground_truth(mission_b).visits)


# ---- mission C: SIGKILL and restart ----------------------------------------------------

RUN_ON_AFTER_RESTART_S = 250.0
"""Mission-s the restarted GCS flies (its --duration is set from where the first stopped)."""


def _ready_to_kill(db: Path) -> bool:
    """At least 200 mission-s flown and some target visited (so there is state to carry)."""
    try:
        ms = read_missions(db)
        if not ms or ms[-1].elapsed_s < 200.0:
            return False
        return any(t.last_visit_s is not None for t in read_targets(db, ms[-1].id).values())
    except sqlite3.Error:
        return False


@pytest.fixture(scope="module")
def mission_c(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("gcs_c")
    sc_path = derived_scenario(
        SCENARIOS / "scenario-1.yaml", tmp / "scenario-1.yaml", planner=CYCLE
    )
    runner = Fly(tmp)
    log_dir = tmp / "gcs"
    try:
        base = runner.mock(sc_path, 30.0)
        # UAV 2 is steered by look-ahead points (MAV_CMD_DO_REPOSITION), UAV 1 by course
        fleet = write_fleet(tmp / "fleet.yaml", sc_path, base, 2, reposition=[2])
        first = runner.gcs(fleet, 3000.0, log_dir)
        deadline = time.monotonic() + 60.0
        while not _ready_to_kill(log_dir / DB_NAME):
            assert first.poll() is None, runner.wait_gcs(first, 5.0)
            assert time.monotonic() < deadline, "first GCS did not reach t=200 s and a visit"
            time.sleep(0.05)
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        killed = {
            "mission": read_missions(log_dir / DB_NAME)[-1],
            "targets": read_targets(log_dir / DB_NAME, 1),
            "visits": read_visits(log_dir / DB_NAME, 1),
        }
        # the user may give the resumed mission a new end; here: a fixed time after the kill
        end_s = killed["mission"].elapsed_s + RUN_ON_AFTER_RESTART_S
        second = runner.gcs(fleet, end_s, log_dir)
        out = runner.wait_gcs(second, 90.0)
    finally:
        runner.close()
    yield {
        "killed": killed,
        "rc": second.returncode,
        "out": out,
        "db": log_dir / DB_NAME,
        "mission": Mission(load_scenario(sc_path), tmp / "truth.jsonl", log_dir, out, 0),
    }


def test_restart_resumes_the_same_mission(mission_c: dict[str, Any]) -> None:
    assert mission_c["rc"] == 0, mission_c["out"]
    missions = read_missions(mission_c["db"])
    assert len(missions) == 1
    assert missions[0].starts == 2 and missions[0].status == "finished"
    assert "resuming scenario-1" in mission_c["out"]


def test_restart_keeps_elapsed_time_and_last_visit_times(mission_c: dict[str, Any]) -> None:
    killed = mission_c["killed"]
    events = read_events(mission_c["db"], 1)
    [resume] = [e for e in events if e.kind == "resume"]
    detail = json.loads(resume.detail)
    assert detail["elapsed_s"] == killed["mission"].elapsed_s >= 200.0
    assert resume.t_s >= killed["mission"].elapsed_s  # did not start again from zero
    carried = {int(k): v for k, v in detail["last_visit_s"].items()}
    assert carried == {tid: t.last_visit_s for tid, t in killed["targets"].items()}
    assert any(v is not None for v in carried.values())
    final = read_targets(mission_c["db"], 1)
    for tid, t in killed["targets"].items():
        if t.last_visit_s is not None:
            assert final[tid].last_visit_s is not None
            assert final[tid].last_visit_s >= t.last_visit_s


def test_restart_loses_no_visit(mission_c: dict[str, Any]) -> None:
    killed = mission_c["killed"]
    after = read_visits(mission_c["db"], 1)
    assert after[: len(killed["visits"])] == killed["visits"]
    # every true visit while a GCS was running is in the record
    events = read_events(mission_c["db"], 1)
    t_start = next(e.t_s for e in events if e.kind == "start")
    t_resume = next(e.t_s for e in events if e.kind == "resume")
    t_kill = killed["mission"].elapsed_s
    t_end = read_missions(mission_c["db"])[0].elapsed_s
    up = [(t_start + 5.0, t_kill - 5.0), (t_resume + 5.0, t_end - 5.0)]
    truth = ground_truth(mission_c["mission"])
    recorded = [(v.t_s, v.target_id) for v in after]
    for v in truth.visits:
        if any(lo <= v.t_s <= hi for lo, hi in up):
            assert any(tid == v.target_id and abs(t - v.t_s) <= 5.0 for t, tid in recorded), (
                v,
                recorded,
            )


def test_reposition_guided_vehicle_visits_targets(mission_c: dict[str, Any]) -> None:
    truth = ground_truth(mission_c["mission"])
    assert len({v.target_id for v in truth.visits if v.uav_id == 2}) >= 2
