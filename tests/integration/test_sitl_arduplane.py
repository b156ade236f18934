"""uavplan-gcs flying real ArduPlane SITL (ARDUPLANE_SITL), judged on each instance's SERIAL1.

The missions take off from the ground as the ArduPlane strategy does it (TAKEOFF,
arm, climb, GUIDED, calibration turn). All three fly at once (six instances), so
the file costs one mission's wall time (about 2 minutes at speedup 10 on an idle
2-core host, 4-5 on a loaded one):

- A: scenario 1 (two clusters of two targets, a zone between the targets of each),
  two vehicles, 600 mission-s;
- B: scenario 2 (the same geometry, three vehicles: one for the west cluster, two
  sharing the east one); vehicle 3's instance is SIGKILLed at KILL_AT_S and its
  partner takes its targets over. (With two vehicles the survivor, under 'gain',
  stays on its own cluster: uavplan-sim does the same, so that is the planner's
  fairness, not the link's.)
- C: a fleet of two whose vehicle 2 points at a port where nothing listens: vehicle 1
  flies the mission alone.

Truth is the truth recorder's GLOBAL_POSITION_INT trace of each instance, put on the
GCS's mission clock with the offsets in its mission record (`merge_truth`), and
judged by planner.sim.metrics (`ground_truth.judge`). All pin the 'gain' objective. The
harness keeps each fleet's instances in lockstep (within 1 vehicle-s), as one clock
would; free-running instances on a loaded host drift tens of seconds apart.
"""

from __future__ import annotations

import contextlib
import math
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from arduplane_sitl import (
    Home,
    SitlFleet,
    SitlInstance,
    clock_offsets,
    fleet_entry,
    merge_truth,
    mission_clock_at,
)
from ground_truth import Truth, assigned_targets, derived_scenario, judge
from processes import stop

from link.geo import GeoFrame
from link.missionlog import DB_NAME, read_events, read_missions
from planner.scenario import Scenario, load_scenario
from sitl_mock.ports import free_base_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
SCENARIOS = ROOT / "configs" / "scenarios"
SPEEDUP = 10.0
HEARTBEAT_TIMEOUT_S = 5.0
"""Vehicle-clock seconds of silence before a vehicle is lost."""
HOST_LAG_S = 3.0
"""Mission-s a loaded host may delay the GCS's loss detection (see the loss test)."""
END_A_S = 600.0
KILL_AT_S = 300.0
END_B_S = 900.0
"""600 mission-s after the kill. 450 were not always enough under 'gain': in a CI run
vehicle 2 flew west to target 2, then 6 km east to target 4 (393-616 s), and was on its
way around zone 2 to target 3 when the mission ended at 750 s. A survivor may serve one
other target first, and each leg may cross the region (up to ~240 s)."""
END_C_S = 300.0
WALL_LIMIT_S = 900.0
"""Host seconds the missions may take in all."""


@dataclass
class SitlMission:
    """One mission flown on SITL: its record, the GCS's console, each instance's truth."""

    scenario: Scenario
    log_dir: Path
    instances: dict[int, SitlInstance]
    """Vehicle id -> its instance (only the vehicles that have one)."""
    gcs: subprocess.Popen[bytes] | None = None
    out_path: Path | None = None
    raw: dict[int, list[dict[str, Any]]] = field(default_factory=dict)
    """Vehicle id -> truth rows on the instance's own clock, copied at the end."""
    killed_at_s: float | None = None
    """Mission time (the GCS's record) when the instance was killed (B)."""
    _offsets: dict[int, float] | None = None

    @property
    def db(self) -> Path:
        return self.log_dir / DB_NAME

    @property
    def rc(self) -> int | None:
        return None if self.gcs is None else self.gcs.returncode

    @property
    def out(self) -> str:
        return "" if self.out_path is None else self.out_path.read_text(errors="replace")

    def elapsed_s(self) -> float:
        try:
            ms = read_missions(self.db)
        except Exception:  # the GCS may not have created its record yet
            return 0.0
        return ms[-1].elapsed_s if ms else 0.0

    def truth(self, t_to_s: float | None = None) -> Truth:
        """All instances' truth on the mission clock, from mission t 0 to t_to_s (else
        the mission's end), judged."""
        end = read_missions(self.db)[-1].elapsed_s if t_to_s is None else t_to_s
        return judge(self.scenario, merge_truth(self.raw, clock_offsets(self.db), t_to_s=end))

    def mission_time(self, vid: int, boot_s: float) -> float:
        """A vehicle's clock reading on the mission clock (offsets read once, at the end)."""
        if self._offsets is None:
            self._offsets = clock_offsets(self.db)
        return boot_s - self._offsets[vid]

    def mission_clock_at(self, wall_s: float) -> float:
        if self._offsets is None:
            self._offsets = clock_offsets(self.db)
        return mission_clock_at(self.raw, self._offsets, wall_s)


def _frame(sc: Scenario) -> GeoFrame:
    assert sc.origin is not None
    return GeoFrame(sc.origin)


def _launch(
    stack: contextlib.ExitStack,
    binary: Path,
    tmp: Path,
    scenario: str,
    duration_s: float,
    dead: tuple[int, ...] = (),
) -> SitlMission:
    """Instances at the scenario's UAV positions (none for ids in `dead`), then the GCS.

    The mission clock starts once every live vehicle is up (--min-vehicles).
    """
    sc_path = derived_scenario(
        SCENARIOS / f"{scenario}.yaml", tmp / f"{scenario}.yaml", planner={"objective": "gain"}
    )
    sc = load_scenario(sc_path)
    frame = _frame(sc)
    fleet = stack.enter_context(SitlFleet(binary, tmp / "sitl", frame, speedup=SPEEDUP))
    live = [u for u in sc.uavs if u.id not in dead]
    started = fleet.start([Home.local(frame, u.x_m, u.y_m, u.heading_deg) for u in live])
    by_vid = {u.id: inst for u, inst in zip(live, started, strict=True)}
    vehicles = []
    for u in sc.uavs:
        if u.id in by_vid:
            assert by_vid[u.id].sysid == u.id
            vehicles.append(fleet_entry(by_vid[u.id]))
        else:  # a port where nothing listens
            dead_port = free_base_port(1)
            vehicles.append({**fleet_entry(started[0]), "id": u.id,
                             "connection": f"tcp:127.0.0.1:{dead_port}"})  # fmt: skip
    fleet_path = tmp / "fleet.yaml"
    fleet_path.write_text(
        yaml.safe_dump(
            {
                "mission": str(sc_path),
                "gcs": {"system_id": 255, "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S},
                # FS_LONG_TIMEOUT counts the vehicle's clock: the default 5 s is 0.5 host-s
                # at speedup 10, which a loaded host's stalls exceed (a false RTL across the
                # zones); 30 s is 3 host-s. test_sitl_failsafe.py tests the failsafe itself.
                "failsafe": {"long_timeout_s": 30.0},
                "vehicles": vehicles,
            }
        ),
        encoding="utf-8",
    )
    out_path = tmp / "gcs.out"
    mission = SitlMission(sc, tmp / "gcs", by_vid, out_path=out_path)
    with out_path.open("wb") as out:
        mission.gcs = subprocess.Popen(
            [str(BIN / "uavplan-gcs"), "--fleet", str(fleet_path), "--duration", str(duration_s),
             "--log-dir", str(mission.log_dir), "--progress", "100", "--no-figures",
             "--min-vehicles", str(len(live))],
            stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
        )  # fmt: skip
    stack.callback(stop, mission.gcs, grace_s=20.0)
    return mission


@pytest.fixture(scope="module")
def missions(
    arduplane_binary: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[str, SitlMission]]:
    """Missions A, B and C flown side by side; instances stopped by PID at the end."""
    with contextlib.ExitStack() as stack:

        def launch(name: str, scenario: str, end_s: float, dead: tuple[int, ...] = ()) -> Any:
            tmp = tmp_path_factory.mktemp(f"sitl_{name}")
            return _launch(stack, arduplane_binary, tmp, scenario, end_s, dead)

        flown = {
            "A": launch("a", "scenario-1", END_A_S),
            "B": launch("b", "scenario-2", END_B_S),
            "C": launch("c", "scenario-1", END_C_S, dead=(2,)),
        }
        b = flown["B"]
        deadline = time.monotonic() + WALL_LIMIT_S
        while any(m.gcs is not None and m.gcs.poll() is None for m in flown.values()):
            if b.killed_at_s is None and b.elapsed_s() >= KILL_AT_S:
                b.killed_at_s = b.elapsed_s()
                b.instances[3].kill()
            if time.monotonic() > deadline:
                break
            time.sleep(0.2)
        for m in flown.values():
            assert m.gcs is not None
            stop(m.gcs, grace_s=20.0)
            m.raw = {vid: inst.truth.rows() for vid, inst in m.instances.items()}
        yield flown


# ---- A: two vehicles from the ground ----------------------------------------------------


def _zone_clearance_m(sc: Scenario, rows: list[dict[str, Any]]) -> float:
    """Smallest distance outside any forbidden zone over the rows (negative = inside)."""
    best = math.inf
    for row in rows:
        for u in row["uavs"]:
            for z in sc.forbidden:
                best = min(best, math.hypot(u["x"] - z.x_m, u["y"] - z.y_m) - z.radius_m)
    return best


def test_two_sitl_vehicles_take_off_and_fly_the_whole_mission(
    missions: dict[str, SitlMission],
) -> None:
    a = missions["A"]
    assert a.rc == 0, a.out
    [m] = read_missions(a.db)
    assert m.status == "finished" and m.elapsed_s >= END_A_S - 10.0, a.out
    for vid, rows in a.raw.items():
        # booted on the ground, took off in TAKEOFF, flew the mission in GUIDED at height
        assert rows[0]["uavs"][0]["alt_m"] < 5.0
        assert "TAKEOFF" in {r["uavs"][0]["mode"] for r in rows}
        # (up to the hand-over at the end: the instances' clocks agree to a second or two)
        flying = [r for r in rows if 0.0 <= a.mission_time(vid, r["t"]) <= m.elapsed_s - 10.0]
        assert flying and a.mission_time(vid, flying[-1]["t"]) >= END_A_S - 12.0
        assert all(r["uavs"][0]["alt_m"] > 60.0 for r in flying), vid
        assert {r["uavs"][0]["mode"] for r in flying} == {"GUIDED"}, vid


def test_sitl_mission_has_zero_zone_seconds(missions: dict[str, SitlMission]) -> None:
    a = missions["A"]
    truth = a.truth()
    assert truth.t_end_s >= END_A_S - 10.0
    assert truth.summary["fr_violation_s"] == 0.0
    # and never, from take-off to the hand-over at the end, on each instance's own truth
    assert _zone_clearance_m(a.scenario, [r for rows in a.raw.values() for r in rows]) > 0.0


def test_every_target_is_visited_on_sitl(missions: dict[str, SitlMission]) -> None:
    a = missions["A"]
    truth = a.truth()
    assert {v.target_id for v in truth.visits} == {t.id for t in a.scenario.targets}, truth.summary
    assert {v.uav_id for v in truth.visits} == {1, 2}  # each vehicle does its share


# ---- B: an instance killed mid-mission --------------------------------------------------


def test_killed_sitl_instance_is_lost_within_the_heartbeat_timeout(
    missions: dict[str, SitlMission],
) -> None:
    b = missions["B"]
    assert b.killed_at_s is not None, b.out
    mid = read_missions(b.db)[-1].id
    lost = [e.t_s for e in read_events(b.db, mid) if e.kind == "lost" and e.vehicle_id == 3]
    assert lost, b.out
    # The GCS heard vehicle 3 last within one telemetry period after its last truth sample;
    # "lost" is due HEARTBEAT_TIMEOUT_S of mission time after that, give or take 1 s: of the
    # mission clock, the furthest instance's, where it was when that sample came (a starved
    # instance's own clock falls behind the others'). Beyond that only host lag: the GCS
    # checks every 0.1 host-s, but a loaded host stalls it (2.6 mission-s late seen at load
    # 23, where 10x ran at 4x: 0.65 host-s); HOST_LAG_S allows it.
    due = b.mission_clock_at(b.raw[3][-1]["wall_s"]) + HEARTBEAT_TIMEOUT_S
    assert due - 0.5 <= lost[0] <= due + 1.0 + HOST_LAG_S, (lost[0], due)


def test_killed_sitl_instances_targets_are_visited_by_the_others(
    missions: dict[str, SitlMission],
) -> None:
    b = missions["B"]
    assert b.rc == 0, b.out
    t_kill = b.mission_time(3, b.raw[3][-1]["t"])
    before = assigned_targets(b.db, 3, t_kill - 200.0, t_kill)
    assert before
    visits = b.truth().visits
    after = {v.target_id for v in visits if v.uav_id != 3 and v.t_s > t_kill}
    assert before <= after, (before, after)
    later = assigned_targets(b.db, 3, t_kill + HEARTBEAT_TIMEOUT_S + 2.0, 1e9)
    assert later == set()  # a lost vehicle gets nothing
    assert b.truth().summary["fr_violation_s"] == 0.0


# ---- C: one vehicle of the fleet never answers ------------------------------------------


def test_fleet_with_a_dead_port_flies_with_the_others(missions: dict[str, SitlMission]) -> None:
    c = missions["C"]
    assert c.rc == 0, c.out
    ms = read_missions(c.db)
    assert ms and ms[-1].status == "finished", c.out
    assert "vehicle 2: start-up attempt" in c.out  # the dead one is named, and retried
    assert ms[-1].elapsed_s >= END_C_S - 10.0
    truth = c.truth()
    assert truth.summary["fr_violation_s"] == 0.0
    assert {v.uav_id for v in truth.visits} == {1}
    assert len({v.target_id for v in truth.visits}) >= 1
