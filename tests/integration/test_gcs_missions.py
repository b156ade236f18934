"""uavplan-gcs flying uavplan-mock vehicles: real processes, MAVLink over 127.0.0.1, at speedup.

Every check is made on the MOCK's ground-truth trace (recomputed with
planner.sim.metrics), or on the GCS's mission record where the behaviour is the
GCS's own (events, resume). Missions are combined so the whole file stays
within its wall-time budget:

- A: scenario 2 (scenario 1's geometry, 3 UAVs), 900 mission-s, UAV 3 killed at 350 s;
- B: scenario 8 with its pop-ups moved to 150 s, a bad link (10 % loss, 50 ms real
  latency each way) and a 12 s link outage of UAV 2;
- C: scenario 1, the GCS SIGKILLed mid-mission and restarted on the same --log-dir;
  UAV 2 steered by DO_REPOSITION look-ahead points instead of course commands;
- D: scenario 2 with --min-vehicles 2, a fourth vehicle on a dead port and UAV 3's link
  up only after the mission started (it joins as a rejoin); stopped by SIGTERM;
- E: scenario 1 on the planner's default objective, UAV 2 killed: the survivor serves
  both clusters.

A to D pin the 'gain' objective, whose UAVs cycle through every target, so visits and
take-overs show whatever the default objective is.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from ground_truth import (
    assigned_targets,
    derived_scenario,
    first_index,
    gcs_sends,
    ground_truth,
    hold_sent_before_slow_steps,
    lost_events,
    zone_entries,
)
from processes import stop, wait_listening

from link.missionlog import DB_NAME, read_events, read_missions, read_targets, read_visits
from planner.scenario import Scenario, load_scenario
from planner.sim.metrics import summary_from_trace
from sitl_mock.enums import PlaneMode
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


FAILSAFE_LONG_S = 60.0
"""FS_LONG_TIMEOUT in these fleets, vehicle-s. The default 5 s is 0.25 s of host time at 20x,
which a loaded host's stalls exceed: the vehicles went RTL mid-mission (straight home, across
zones). 60 s is 2-3 host-s here; the failsafe itself is tested in test_gcs_failsafe.py."""


def write_fleet(
    path: Path, scenario_path: Path, base_port: int, n: int, reposition: Sequence[int] = ()
) -> Path:
    """A fleet file for the mock's n vehicles; ids in `reposition` steer by DO_REPOSITION."""
    fleet = {
        "mission": str(scenario_path),
        "gcs": {"system_id": 255, "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S},
        "failsafe": {"long_timeout_s": FAILSAFE_LONG_S},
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
                # a look-ahead point beyond 3 x the autopilot's loiter radius (WP_LOITER_RAD
                # 60 m), which it flies straight at; nearer, it would loiter round it
                "lookahead_s": 10.0,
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

    def gcs(
        self, fleet: Path, duration_s: float, log_dir: Path, extra: Sequence[str] = ()
    ) -> subprocess.Popen[bytes]:
        """Start uavplan-gcs, its console into a file (read it with `wait_gcs`)."""
        k = len(self.procs)
        with (self.tmp / f"gcs{k}.out").open("wb") as out:
            proc = subprocess.Popen(
                [str(BIN / "uavplan-gcs"), "--fleet", str(fleet), "--duration", str(duration_s),
                 "--log-dir", str(log_dir), "--progress", "100", *extra],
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
            stop(p)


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
        # the whole fleet from the start (these missions check every vehicle from t = 0)
        gcs = runner.gcs(
            fleet, duration_s, tmp / "gcs", ["--min-vehicles", str(len(scenario.uavs))]
        )
        out = runner.wait_gcs(gcs, timeout_s)
    finally:
        runner.close()
    return Mission(scenario, tmp / "truth.jsonl", tmp / "gcs", out, gcs.returncode)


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
    # `replans` counts the plans in the record (one per planning period the host kept up
    # with: how many that is at 30x is a speed property of the host, not asserted here)
    # and plans after the loss at KILL_AT_S: the loop went on planning through the mission
    with sqlite3.connect(mission_a.db) as db:
        [(planned, first, last)] = db.execute(
            "SELECT COUNT(DISTINCT t_s), MIN(t_s), MAX(t_s) FROM decisions WHERE mission_id = ?",
            (m.id,),
        ).fetchall()
    assert summary["replans"] == planned > 0
    assert t_start <= first < KILL_AT_S < last, (t_start, first, last)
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
    # The record dates a loss HEARTBEAT_TIMEOUT_S of vehicle clock after the vehicle was last
    # heard, which was before the kill: that is a fact of the mock's clock, whatever the host's
    # load (a pass that noticed it late, 356.35 s in a CI run, says so in the detail).
    assert KILL_AT_S <= lost[0] <= KILL_AT_S + HEARTBEAT_TIMEOUT_S + 0.25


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

POPUP_AT_S = 400.0
OUTAGE = (450.0, 462.0)
"""Both after the GCS's start-up: over this link (10 % loss) the fence upload and the
parameters alone take 100-250 mission-s at 20x."""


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
    # 800 s: after the outage a rejoined vehicle may be sent to the far side of the central
    # zone (a ~5 km detour, ~210 mission-s) before its next visit.
    yield fly(tmp, sc, 800.0, 20.0, args)


def test_bad_link_mission_has_zero_zone_entries(mission_b: Mission) -> None:
    assert mission_b.gcs_rc == 0, mission_b.gcs_out
    truth = ground_truth(mission_b)
    assert truth.t_end_s >= 640.0
    # Each vehicle from the moment the GCS has it in GUIDED: before that it flies its own
    # mode (the mock spawns them in CRUISE; scenario 8's UAV 2 holds a course into zone 3
    # by t = 121 s). Over this link the fence and the parameters take 100-250 mission-s,
    # so start-up takes each vehicle into a zone-clear guided hold first: a start-up that
    # took GUIDED only after them found UAV 2 inside zone 2 (its fence RTL had crossed it)
    # and circled it there.
    taken: dict[int, float] = {}
    rows = []
    for row in truth.rows:
        for u in row["uavs"]:
            if u["mode"] == PlaneMode.GUIDED:
                taken.setdefault(int(u["id"]), float(row["t"]))
        ours = [u for u in row["uavs"] if int(u["id"]) in taken]
        rows.append({**row, "uavs": ours})
    assert set(taken) == {u.id for u in mission_b.scenario.uavs}, taken
    entries = zone_entries(mission_b.scenario, rows)
    assert entries == [], (taken, entries, mission_b.gcs_out[-3000:])


def test_vehicles_found_flying_are_held_before_the_fence_and_parameters(
    mission_b: Mission,
) -> None:
    for u in mission_b.scenario.uavs:
        tlog = mission_b.log_dir / f"vehicle-{u.id}.tlog"
        hold = hold_sent_before_slow_steps(tlog)
        guided = first_index(gcs_sends(tlog), "COMMAND_LONG", command=176)  # DO_SET_MODE
        assert 0 <= guided < hold, (u.id, guided, hold)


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

RUN_ON_AFTER_RESTART_S = 700.0
"""Mission-s after the kill at which the restarted GCS ends (its --duration). The restart
itself costs mission time, the new GCS's start-up at 30x (up to 290 s seen at load average
20; with 250 the resumed run once began after its own end), and while no GCS flies them
the vehicles are in the autopilot's failsafe (RTL to a rally point, FS_LONG_TIMEOUT after
the kill). With 400, UAV 2 had 236 s of guided flight after a 164 s restart, one visit of
target 3 and none of target 4, under load: this leaves it time to fly both."""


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
        first = runner.gcs(fleet, 3000.0, log_dir, ["--min-vehicles", "2"])
        # Guards against a hang only: under load (average 25 on 2 cores) the first planning
        # cycle, which loads the compiled kernels, alone took over 40 s of wall time.
        deadline = time.monotonic() + 240.0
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
        second = runner.gcs(fleet, end_s, log_dir, ["--min-vehicles", "2"])
        out = runner.wait_gcs(second, 240.0)
    finally:
        runner.close()
    yield {
        "killed": killed,
        "end_s": end_s,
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
    # The GCS watches until the end it was given; the record's elapsed time goes on through
    # the hand-over after it (LOITER/RTL commands), when no visit is watched for any more
    # (seen under load: end 788 s, elapsed 889 s, a true visit at 811 s).
    t_end = min(mission_c["end_s"], read_missions(mission_c["db"])[0].elapsed_s)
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


# ---- mission D: degraded start-up ------------------------------------------------------

FLY_ON_AFTER_JOIN_S = 100.0
"""Mission-s flown after the late vehicle joined, before the GCS is stopped (SIGTERM)."""


def _event(db: Path, kind: str, vehicle_id: int | None = None) -> Any:
    """The first event of `kind` (for `vehicle_id`) in the latest mission, or None."""
    try:
        ms = read_missions(db)
        events = read_events(db, ms[-1].id) if ms else []
    except sqlite3.Error:
        return None
    return next((e for e in events if e.kind == kind and vehicle_id in (None, e.vehicle_id)), None)


def _elapsed(db: Path) -> float:
    try:
        ms = read_missions(db)
    except sqlite3.Error:
        return 0.0
    return ms[-1].elapsed_s if ms else 0.0


class LateLink:
    """A TCP forwarder to a mock vehicle's port that starts listening only when opened.

    Until `open()`, nothing listens on `port` (a vehicle whose link is not up yet); then
    every connection to it is relayed to `target`. One simulator keeps every vehicle on
    one clock (two mock processes drift apart on a loaded host).
    """

    def __init__(self, target: int) -> None:
        self.port = free_base_port(10)
        self.target = target
        self._server: socket.socket | None = None
        self._threads: list[threading.Thread] = []

    def open(self) -> None:
        self._server = socket.create_server(("127.0.0.1", self.port))
        self._spawn(self._accept, self._server)

    def close(self) -> None:
        if self._server is not None:
            self._server.close()

    def _spawn(self, fn: Callable[..., None], *args: Any) -> None:
        t = threading.Thread(target=fn, args=args, daemon=True)
        t.start()
        self._threads.append(t)

    def _accept(self, server: socket.socket) -> None:
        while True:
            try:
                client, _ = server.accept()
            except OSError:
                return  # closed
            upstream = socket.create_connection(("127.0.0.1", self.target))
            self._spawn(self._pipe, client, upstream)
            self._spawn(self._pipe, upstream, client)

    @staticmethod
    def _pipe(src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for sock in (src, dst):
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)


@pytest.fixture(scope="module")
def mission_d(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """Scenario 2 (UAV 3 spawned heading west, clear of the zones), --min-vehicles 2. UAV 3's
    link comes up only once the mission has started (`LateLink`); a fourth vehicle points
    at a port nothing listens on. Stopped by SIGTERM once UAV 3 has been in the plan for
    100 mission-s."""
    tmp = tmp_path_factory.mktemp("gcs_d")
    src = yaml.safe_load((SCENARIOS / "scenario-2.yaml").read_text(encoding="utf-8"))
    src["uavs"][2]["heading_deg"] = 270
    sc_path = derived_scenario(
        SCENARIOS / "scenario-2.yaml", tmp / "scenario-2.yaml", planner=CYCLE, uavs=src["uavs"]
    )
    runner = Fly(tmp)
    log_dir = tmp / "gcs"
    db = log_dir / DB_NAME
    late: LateLink | None = None
    try:
        base = runner.mock(sc_path, 30.0)
        late, dead_port = LateLink(base + 20), free_base_port(10)
        fleet = write_fleet(tmp / "fleet.yaml", sc_path, base, 3)
        doc = yaml.safe_load(fleet.read_text(encoding="utf-8"))
        doc["vehicles"][2]["connection"] = f"tcp:127.0.0.1:{late.port}"
        doc["vehicles"].append(
            {**doc["vehicles"][0], "id": 4, "connection": f"tcp:127.0.0.1:{dead_port}"}
        )
        fleet.write_text(yaml.safe_dump(doc), encoding="utf-8")
        gcs = runner.gcs(fleet, 3000.0, log_dir, ["--min-vehicles", "2", "--no-figures"])
        deadline = time.monotonic() + 180.0  # a bound for a stuck run, not a timing

        def wait_for(what: str, done: Callable[[], bool]) -> None:
            while not done():
                assert gcs.poll() is None, runner.wait_gcs(gcs, 5.0)
                assert time.monotonic() < deadline, what
                time.sleep(0.05)

        wait_for("the mission did not start", lambda: _event(db, "start") is not None)
        late.open()
        wait_for("vehicle 3 did not join", lambda: _event(db, "rejoined", 3) is not None)
        joined_s = _event(db, "rejoined", 3).t_s
        wait_for("no flight after the join", lambda: _elapsed(db) >= joined_s + FLY_ON_AFTER_JOIN_S)
        gcs.send_signal(signal.SIGTERM)
        out = runner.wait_gcs(gcs, 90.0)  # the hand-over, then the summary
    finally:
        runner.close()
        if late is not None:
            late.close()
    yield {
        "rc": gcs.returncode,
        "out": out,
        "db": db,
        "dead_port": dead_port,
        "joined_s": joined_s,
        "mission": Mission(load_scenario(sc_path), tmp / "truth.jsonl", log_dir, out, 0),
    }


def test_dead_vehicle_does_not_stop_the_mission(mission_d: dict[str, Any]) -> None:
    assert mission_d["rc"] == 0, mission_d["out"]
    start = _event(mission_d["db"], "start")
    assert json.loads(start.detail)["vehicles"] == [1, 2]
    assert "mission stopped" in mission_d["out"]
    assert "NOT handed over" not in mission_d["out"]
    assert ground_truth(mission_d["mission"]).summary["fr_violation_s"] == 0.0


def test_dead_vehicles_failures_are_logged_with_the_reason(mission_d: dict[str, Any]) -> None:
    reason = f"cannot connect to tcp:127.0.0.1:{mission_d['dead_port']}"
    lines = [ln for ln in mission_d["out"].splitlines() if "vehicle 4: start-up attempt" in ln]
    assert len(lines) >= 2 and all(reason in ln for ln in lines), mission_d["out"]


def test_late_vehicle_joins_as_a_rejoin_and_is_planned(mission_d: dict[str, Any]) -> None:
    joined = _event(mission_d["db"], "rejoined", 3)
    assert "came up late" in joined.detail
    assert joined.t_s > _event(mission_d["db"], "start").t_s
    t = mission_d["joined_s"]
    assert assigned_targets(mission_d["db"], 3, t, t + FLY_ON_AFTER_JOIN_S)
    # and in truth it is steered: on average it closes on whichever target it is assigned
    with sqlite3.connect(f"file:{mission_d['db']}?mode=ro", uri=True) as conn:
        plan = conn.execute(
            "SELECT t_s, target_id FROM decisions WHERE vehicle_id = 3 AND t_s >= ? ORDER BY t_s",
            (t,),
        ).fetchall()
    where = {g.id: (g.x_m, g.y_m) for g in mission_d["mission"].scenario.targets}

    def assigned(at: float) -> int | None:
        return next((tid for ts, tid in reversed(plan) if ts <= at), None)

    track = [
        (float(r["t"]), u["x"], u["y"])
        for r in ground_truth(mission_d["mission"]).rows
        if t <= r["t"] <= t + FLY_ON_AFTER_JOIN_S
        for u in r["uavs"]
        if u["id"] == 3
    ]
    closed_m = flown_s = 0.0
    for (t0, x0, y0), (t1, x1, y1) in itertools.pairwise(track):
        tid = assigned(t0)
        if tid is None or tid != assigned(t1):
            continue
        tx, ty = where[tid]
        closed_m += math.hypot(x0 - tx, y0 - ty) - math.hypot(x1 - tx, y1 - ty)
        flown_s += t1 - t0
    assert flown_s > 0.5 * FLY_ON_AFTER_JOIN_S and closed_m / flown_s > 8.0, (closed_m, flown_s)


# ---- mission E: the default objective, two clusters, one vehicle killed ----------------

KILL_E_S = 350.0
"""Late enough for both vehicles to be in GUIDED on a loaded machine (the take-off climb
and start-up took up to 300 mission-s at 20x with the machine's other jobs running)."""
END_E_S = 1500.0
"""GCS mission seconds: after the kill, one vehicle alone has two clusters' four targets
to tour (each leg 3.6-6 km with the zones' detours)."""


@pytest.fixture(scope="module")
def mission_e(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Mission]:
    # Scenario 1 is two clusters (targets 1, 2 west of x = 5 km, 3, 4 east), one UAV each;
    # no planner override: the planner's default objective.
    tmp = tmp_path_factory.mktemp("gcs_e")
    sc = derived_scenario(SCENARIOS / "scenario-1.yaml", tmp / "scenario-1.yaml")
    yield fly(tmp, sc, END_E_S, 20.0, ["--kill", f"2@{KILL_E_S}"], timeout_s=240.0)


def test_default_objective_survivor_serves_both_clusters(mission_e: Mission) -> None:
    assert mission_e.gcs_rc == 0, mission_e.gcs_out
    sc = mission_e.scenario
    truth = ground_truth(mission_e)
    assert truth.summary["fr_violation_s"] == 0.0
    west = {t.id for t in sc.targets if t.x_m < 5000.0}
    east = {t.id for t in sc.targets if t.x_m > 5000.0}
    assert west and east
    lost = [t for kind, vid, t in lost_events(mission_e) if kind == "lost" and vid == 2]
    assert lost, lost_events(mission_e)
    after = [v for v in truth.visits if v.t_s > lost[0] and v.uav_id == 1]
    # The survivor (UAV 1) alone visits every target of both clusters after the loss.
    assert {v.target_id for v in after} == west | east, after
