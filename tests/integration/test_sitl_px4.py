"""uavplan-gcs flying real PX4 SITL (PX4_SITL, SIH fixed-wing), judged on PX4's own state.

Every vehicle takes off from the ground as the px4-plane strategy does it (MANUAL
work-around, NAV_TAKEOFF, arm, Hold, calibration turn) and is then steered in OFFBOARD
(the px4-plane default guidance). Two missions, one at a time:

- The PX4 mission: scenario 2, three PX4 vehicles. A MAVSDK client (PX4's own SDK),
  connected to vehicle 1's API link as a companion computer, watches it throughout.
  Vehicle 3's instance is SIGKILLed at KILL_AT_S, and the two others take its targets
  over; they fly the mission to END_S (600 s: every target visited, 0 zone seconds).
  Then, once a survivor passes a zone closely, the GCS itself is SIGKILLed, and the
  survivors are watched for 300 vehicle-s: the setpoints stop, PX4's offboard-loss action
  (COM_OBL_RC_ACT Hold, COM_OF_LOSS_T later) and then its data-link-loss Hold keep each
  circling where it was, on a path the planner keeps 100 m or more from every zone (a
  Hold circle that crossed one tripped the geofence, whose Return flew home across zones).
  One mission checks all of that: flown as two (a whole mission, then the kills), it took
  350 s of CI time, and the PX4 tests are kept to about 5 minutes.

- The mixed mission: one ArduPlane and one PX4 vehicle in one fleet (also
  ARDUPLANE_SITL), to a clean end.

Truth is each instance's HIL_STATE_QUATERNION (the simulator's state) on its own
clock, put on the GCS's mission clock with the offsets in the mission record
(`merge_truth`) and judged by planner.sim.metrics (`ground_truth.judge`). All pin the
'gain' objective.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from arduplane_sitl import (
    Home,
    SitlFleet,
    clock_offsets,
    fleet_entry,
    merge_truth,
    mission_clock_at,
    sitl_binary,
)
from ground_truth import Truth, assigned_targets, derived_scenario, judge, zone_entries
from processes import stop
from px4_sitl import PX4_ENV, Px4Fleet, Px4Instance, px4_binary, px4_fleet_entry

from link.geo import GeoFrame
from link.missionlog import DB_NAME, read_events, read_missions
from planner.scenario import Scenario, load_scenario

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
SCENARIOS = ROOT / "configs" / "scenarios"
SPEEDUP = 6.0
"""PX4_SIM_SPEED_FACTOR (lockstep: PX4's clock ran at 5.57x the host's, three instances
side by side on the ground, each taking 0.38 of a core)."""
HEARTBEAT_TIMEOUT_S = 5.0
OF_LOSS_S = 1.0 * SPEEDUP
"""COM_OF_LOSS_T as PX4's SITL start script sets it: one host second, in vehicle-s."""
DL_LOSS_S = 30.0
"""failsafe.long_timeout_s -> COM_DL_LOSS_T (vehicle-s; 5 host-s at 6x)."""
END_S = 600.0
"""The mission the survivors fly to the end: every target visited, 0 zone seconds."""
WALL_LIMIT_S = 900.0
KILL_NEAR_M = 250.0
KILL_WAIT_S = 300.0
"""The GCS is SIGKILLed after END_S, once a survivor passes a zone within KILL_NEAR_M (by
END_S + KILL_WAIT_S whatever the distance, which the test then reports)."""
KILL_AT_S = 120.0
"""Vehicle 3's instance is SIGKILLed at this mission time."""
WATCH_S = 270.0
"""Vehicle-s watched after the data-link-loss failsafe started: 300 after the GCS's kill."""


def _frame(sc: Scenario) -> GeoFrame:
    assert sc.origin is not None
    return GeoFrame(sc.origin)


@dataclass
class Px4Mission:
    """One mission flown on PX4 SITL: its record, the GCS's console, each instance's truth."""

    scenario: Scenario
    log_dir: Path
    instances: dict[int, Px4Instance]
    gcs: subprocess.Popen[bytes] | None = None
    out_path: Path | None = None
    raw: dict[int, list[dict[str, Any]]] = field(default_factory=dict)
    observer: MavsdkObserver | None = None
    killed_at_s: float | None = None
    """Mission time at which vehicle 3's instance was SIGKILLed (B)."""
    gcs_killed_boot_s: dict[int, float] = field(default_factory=dict)
    """Vehicle id -> its own clock (truth) when the GCS was SIGKILLed (B)."""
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
        except Exception:  # the record may not exist yet
            return 0.0
        return ms[-1].elapsed_s if ms else 0.0

    def truth(self, t_to_s: float | None = None) -> Truth:
        end = read_missions(self.db)[-1].elapsed_s if t_to_s is None else t_to_s
        return judge(self.scenario, merge_truth(self.raw, clock_offsets(self.db), t_to_s=end))

    def mission_time(self, vid: int, boot_s: float) -> float:
        if self._offsets is None:
            self._offsets = clock_offsets(self.db)
        return boot_s - self._offsets[vid]

    def mission_clock_at(self, wall_s: float) -> float:
        if self._offsets is None:
            self._offsets = clock_offsets(self.db)
        return mission_clock_at(self.raw, self._offsets, wall_s)


class MavsdkObserver:
    """A MAVSDK client on one instance's API link, sampling armed, flight mode and position.

    Runs its own event loop in a thread. It connects as a companion computer, so PX4
    does not take its heartbeats for a GCS's (the data-link-loss failsafe watches those).
    """

    def __init__(self, port: int) -> None:
        self.port = port
        self.samples: list[dict[str, Any]] = []
        """{"wall_s", "armed", "mode" (a FlightMode value), "lat", "lon", "rel_alt_m"} every
        ~0.2 host-s."""
        self.autopilot: Any = None
        """What MAVSDK says the autopilot is (`mavsdk.asyncio.Autopilot`)."""
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavsdk-observer", daemon=True)

    def start(self) -> MavsdkObserver:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(20.0)

    def _run(self) -> None:
        try:
            asyncio.run(self._observe())
        except BaseException as exc:  # reported by the test
            self.error = exc

    async def _observe(self) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        await sdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        async with sdk:
            system = await sdk.first_autopilot(timeout_s=60.0)
            assert system is not None, "MAVSDK found no autopilot"
            self.autopilot = await system.autopilot_type()
            tel = TelemetryAsync(system)
            state: dict[str, Any] = {}

            async def follow(gen: Any, put: Any) -> None:
                async for item in gen:
                    put(item)

            tasks = [
                asyncio.create_task(follow(tel.subscribe_armed(), lambda a: state.update(armed=a))),
                asyncio.create_task(
                    follow(tel.subscribe_flight_mode(), lambda m: state.update(mode=int(m)))
                ),
                asyncio.create_task(
                    follow(
                        tel.subscribe_position(),
                        lambda p: state.update(
                            lat=p.latitude_deg, lon=p.longitude_deg, rel_alt_m=p.relative_altitude_m
                        ),
                    )
                ),
            ]
            try:
                while not self._stop.is_set():
                    await asyncio.sleep(0.2)
                    if {"armed", "mode", "lat"} <= state.keys():
                        self.samples.append({"wall_s": time.time(), **state})
            finally:
                for t in tasks:
                    t.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)


def _write_fleet(tmp: Path, sc_path: Path, vehicles: list[dict[str, Any]]) -> Path:
    path = tmp / "fleet.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "mission": str(sc_path),
                # command_timeout_s 3 host-s: a loaded 2-core host delays answers past 1 s
                "gcs": {
                    "system_id": 255,
                    "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S,
                    "command_timeout_s": 3.0,
                },
                "failsafe": {"long_timeout_s": DL_LOSS_S},
                "vehicles": vehicles,
            }
        ),
        encoding="utf-8",
    )
    return path


def _start_gcs(
    stack: contextlib.ExitStack, mission: Px4Mission, fleet_path: Path, duration_s: float, n: int
) -> None:
    assert mission.out_path is not None
    with mission.out_path.open("wb") as out:
        mission.gcs = subprocess.Popen(
            [str(BIN / "uavplan-gcs"), "--fleet", str(fleet_path), "--duration", str(duration_s),
             "--log-dir", str(mission.log_dir), "--progress", "100", "--no-figures",
             "--min-vehicles", str(n)],
            stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
        )  # fmt: skip
    stack.callback(stop, mission.gcs, grace_s=20.0)


def _launch(
    stack: contextlib.ExitStack, binary: Path, tmp: Path, scenario: str, duration_s: float
) -> Px4Mission:
    sc_path = derived_scenario(
        SCENARIOS / f"{scenario}.yaml", tmp / f"{scenario}.yaml", planner={"objective": "gain"}
    )
    sc = load_scenario(sc_path)
    fleet = stack.enter_context(Px4Fleet(binary, tmp / "px4", _frame(sc), speedup=SPEEDUP))
    started = fleet.start([(u.x_m, u.y_m) for u in sc.uavs], [u.id for u in sc.uavs])
    by_vid = {inst.uav_id: inst for inst in started}
    fleet_path = _write_fleet(tmp, sc_path, [px4_fleet_entry(i) for i in started])
    mission = Px4Mission(sc, tmp / "gcs", by_vid, out_path=tmp / "gcs.out")
    _start_gcs(stack, mission, fleet_path, duration_s, len(started))
    return mission


PX4_EXPORT_HANG = "parameter export to parameters.bson failed"
"""What PX4 SITL logged before it hung (seen once in CI, 18 Dec 2026): its parameter file's
read-back after a PARAM_SET disagreed with memory ("verify: 'NAV_LOITER_RAD' invalid BSON
value 100.000 (expected 62.000)"), and from that moment its simulation and every link were
silent while the process lived on."""


def _hung_px4(m: Px4Mission) -> list[str]:
    """The PX4 instances of `m` that hung after a failed parameter export: their truth
    stopped 30 vehicle-s or more before the mission's furthest truth."""
    t_end = max((rows[-1]["t"] for rows in m.raw.values() if rows), default=0.0)
    hung = []
    for vid, inst in m.instances.items():
        rows = m.raw.get(vid) or []
        t_last = rows[-1]["t"] if rows else 0.0
        if PX4_EXPORT_HANG in inst.output() and t_last < t_end - 30.0:
            hung.append(f"vehicle {vid} (PX4 instance {inst.instance}) at vehicle-t {t_last} s")
    return hung


def _fly_once_more_if_px4_hung(
    fly: Callable[[Path], Px4Mission], tmp_path_factory: pytest.TempPathFactory, name: str
) -> Px4Mission:
    """`fly(tmp)`, and once more, from new instances, if a PX4 instance hung after a failed
    parameter export (a PX4 SITL defect, not the GCS's: it stops answering anyone). The
    retry is reported as a warning in the test summary."""
    m = fly(tmp_path_factory.mktemp(name))
    hung = _hung_px4(m)
    if hung:
        warnings.warn(
            f"{name}: PX4 SITL hung after '{PX4_EXPORT_HANG}' ({'; '.join(hung)}); "
            f"mission flown again on new instances (first try: {m.log_dir})",
            stacklevel=1,
        )
        m = fly(tmp_path_factory.mktemp(name))
    return m


@pytest.fixture(scope="module")
def px4_binary_path() -> Path:
    path = px4_binary()
    if path is None:
        pytest.skip(
            f"{PX4_ENV} is not set: the path of the PX4 SITL binary bin/px4 "
            "(.ci/run sets it where the PX4 SITL binary is installed)"
        )
    if not path.is_file():
        pytest.fail(f"{PX4_ENV}={path}: no such file")
    return path


@pytest.fixture(scope="module")
def px4_mission(
    px4_binary_path: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Px4Mission]:
    """The PX4 mission, watched by the MAVSDK observer: vehicle 3's instance SIGKILLed at
    KILL_AT_S, the GCS SIGKILLed after END_S, the survivors watched in their failsafe."""

    def fly(tmp: Path) -> Px4Mission:
        with contextlib.ExitStack() as stack:
            m = _launch(stack, px4_binary_path, tmp, "scenario-2", 3000.0)
            m.observer = MavsdkObserver(m.instances[1].api_port).start()
            stack.callback(m.observer.stop)
            assert m.gcs is not None
            survivors = {vid: inst for vid, inst in m.instances.items() if vid != 3}
            deadline = time.monotonic() + WALL_LIMIT_S
            watch_until: float | None = None
            while time.monotonic() < deadline:
                t = m.elapsed_s()
                if m.killed_at_s is None and t >= KILL_AT_S:
                    m.killed_at_s = t
                    m.instances[3].kill()
                latest = [inst.truth.rows()[-1:] for inst in survivors.values()]
                near = _zone_clearance_m(m.scenario, [r for rows in latest for r in rows])
                if not m.gcs_killed_boot_s and (
                    (t >= END_S and near < KILL_NEAR_M) or t >= END_S + KILL_WAIT_S
                ):
                    m.gcs.send_signal(signal.SIGKILL)
                    m.gcs.wait(10)
                    m.gcs_killed_boot_s = {
                        vid: inst.truth.rows()[-1]["t"] for vid, inst in survivors.items()
                    }
                    watch_until = max(m.gcs_killed_boot_s.values()) + DL_LOSS_S + WATCH_S
                if m.gcs.poll() is not None and not m.gcs_killed_boot_s:
                    break  # the GCS ended on its own: the tests say why
                if watch_until is not None and all(
                    inst.truth.rows()[-1]["t"] >= watch_until for inst in survivors.values()
                ):
                    break
                time.sleep(0.2)
            stop(m.gcs, grace_s=5.0)
            m.raw = {vid: inst.truth.rows() for vid, inst in m.instances.items()}
            m.observer.stop()
        return m  # the instances are stopped before the next mission starts

    yield _fly_once_more_if_px4_hung(fly, tmp_path_factory, "px4")


def _zone_clearance_m(sc: Scenario, rows: list[dict[str, Any]]) -> float:
    """Smallest distance outside any forbidden zone over the rows (negative = inside)."""
    best = math.inf
    for row in rows:
        for u in row["uavs"]:
            for z in sc.forbidden:
                best = min(best, math.hypot(u["x"] - z.x_m, u["y"] - z.y_m) - z.radius_m)
    return best


# ---- from the ground to the end of the mission --------------------------------------


def _gone(m: Px4Mission) -> float:
    """Mission time of the GCS's SIGKILL (vehicle 1's clock at it)."""
    assert m.gcs_killed_boot_s, m.out
    return m.mission_time(1, m.gcs_killed_boot_s[1])


def test_px4_vehicles_take_off_and_fly_the_whole_mission(px4_mission: Px4Mission) -> None:
    m = px4_mission
    gone = _gone(m)  # the GCS flew past END_S, and was killed only then
    [rec] = read_missions(m.db)
    assert rec.elapsed_s >= END_S and gone >= END_S - 2.0, (rec.elapsed_s, gone, m.out)
    for rows in m.raw.values():
        assert rows[0]["uavs"][0]["alt_m"] < 5.0  # booted on the ground
        assert "TAKEOFF" in {r["uavs"][0]["mode"] for r in rows}
    for vid in m.gcs_killed_boot_s:  # the two survivors, to the GCS's kill
        rows = m.raw[vid]
        flying = [r for r in rows if 0.0 <= m.mission_time(vid, r["t"]) <= gone]
        assert flying and m.mission_time(vid, flying[-1]["t"]) >= END_S - 2.0
        assert all(r["uavs"][0]["alt_m"] > 60.0 for r in flying), vid
        # Steered in OFFBOARD (the px4-plane default). A GCS stalled for COM_OF_LOSS_T (one
        # host second) sends PX4 to Hold, and the GCS takes it back: rare, not the rule.
        modes = [r["uavs"][0]["mode"] for r in flying]
        assert set(modes) <= {"OFFBOARD", "HOLD"}, (vid, set(modes))
        assert modes.count("OFFBOARD") >= 0.95 * len(modes), (vid, modes.count("HOLD"))


def test_px4_mission_has_zero_zone_seconds(px4_mission: Px4Mission) -> None:
    m = px4_mission
    truth = m.truth(t_to_s=_gone(m))
    assert truth.t_end_s >= END_S - 2.0
    assert truth.summary["fr_violation_s"] == 0.0, zone_entries(m.scenario, truth.rows)
    # and on every row of every instance, the failsafe's included
    assert _zone_clearance_m(m.scenario, [r for rows in m.raw.values() for r in rows]) > 0.0


def test_every_target_is_visited_on_px4(px4_mission: Px4Mission) -> None:
    """Every target within the 600 s by the two vehicles that fly all of it: vehicle 3,
    lost at 120 s, is not counted, so its targets must be theirs too (they visited all
    four by 422 s and 443 s in two runs of 18 Dec 2026)."""
    m = px4_mission
    truth = m.truth(t_to_s=END_S)
    theirs = [v for v in truth.visits if v.uav_id in (1, 2)]
    assert {v.target_id for v in theirs} == {t.id for t in m.scenario.targets}, truth.visits
    assert {v.uav_id for v in theirs} == {1, 2}, truth.visits


def test_mavsdk_observer_sees_the_vehicle_armed_in_offboard_where_the_gcs_says(
    px4_mission: Px4Mission,
) -> None:
    """PX4's own SDK, on another link, agrees with the GCS's telemetry (its .tlog)."""
    from pymavlink import mavutil

    a = px4_mission
    obs = a.observer
    assert obs is not None and obs.error is None, obs and obs.error
    from mavsdk.asyncio import Autopilot
    from mavsdk.plugins.telemetry import FlightMode

    assert obs.autopilot == Autopilot.PX4, obs.autopilot
    assert obs.samples, "MAVSDK saw nothing"
    # The GCS's view: every GLOBAL_POSITION_INT of vehicle 1 in its .tlog, stamped on receipt.
    tlog = mavutil.mavlink_connection(str(a.log_dir / "vehicle-1.tlog"))
    gcs: list[tuple[float, float, float]] = []
    try:
        while (msg := tlog.recv_match(type="GLOBAL_POSITION_INT")) is not None:
            gcs.append((msg._timestamp, msg.lat / 1e7, msg.lon / 1e7))
    finally:
        tlog.close()
    assert gcs
    frame = _frame(a.scenario)
    t_lo, t_hi = gcs[0][0], gcs[-1][0]
    flying = [
        s
        for s in obs.samples
        if s["rel_alt_m"] > 60.0
        and t_lo <= s["wall_s"] <= t_hi
        and s["mode"] == FlightMode.OFFBOARD
    ]
    assert len(flying) > 50, {s["mode"] for s in obs.samples}
    assert all(s["armed"] for s in flying)
    # MAVSDK's samples are stamped when its stream reaches this process, which a loaded
    # host delays by seconds: each must lie on the GCS's track of vehicle 1 (the nearest
    # segment within 30 host-s either side), not at the GCS's position of the same instant.
    track = np.array([(t, *frame.to_local(lat, lon)) for t, lat, lon in gcs])
    near = 0
    for s in flying:
        seg = track[np.abs(track[:, 0] - s["wall_s"]) <= 30.0]
        if len(seg) < 2:
            continue
        p = np.array(frame.to_local(s["lat"], s["lon"]))
        a0, a1 = seg[:-1, 1:], seg[1:, 1:]
        d = a1 - a0
        u = np.clip(
            np.einsum("ij,ij->i", p - a0, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-9), 0, 1
        )
        gap = float(np.min(np.hypot(*(a0 + u[:, None] * d - p).T)))
        # (worst seen: 67 m off the GCS's track, cause not yet known; vehicle 2 flies 2 km
        # away, so 100 m still tells the two vehicles apart)
        assert gap < 100.0, (s, gap)
        near += 1
    assert near > 20


# ---- an instance killed, then the GCS ----------------------------------------------------


def test_killed_px4_instance_is_lost_and_its_targets_reassigned(
    px4_mission: Px4Mission,
) -> None:
    b = px4_mission
    assert b.killed_at_s is not None and b.gcs_killed_boot_s, b.out
    t_last = b.mission_time(3, b.raw[3][-1]["t"])
    mid = read_missions(b.db)[-1].id
    events = [e for e in read_events(b.db, mid) if e.vehicle_id == 3]
    assert events and events[-1].kind == "lost", [(e.t_s, e.kind) for e in events]
    # The record dates the loss HEARTBEAT_TIMEOUT_S of mission clock after vehicle 3 was
    # last heard, which is within a telemetry period or two of its last truth sample. The
    # mission clock is the furthest instance's, so vehicle 3's moment is where that clock
    # was when its last sample came (its own clock may have fallen behind the others').
    due = b.mission_clock_at(b.raw[3][-1]["wall_s"]) + HEARTBEAT_TIMEOUT_S
    # Within 1 s either way, as the ArduPlane test (the issue's "timeout + 1 s"): the truth
    # recorder's wall time of that sample is itself a host-load estimate (a CI run dated
    # the loss 0.53 s after it: 136.375 against 135.844, noticed at 136.4 s).
    assert due - 1.0 <= events[-1].t_s <= due + 1.0, (events[-1].t_s, due)
    gone = _gone(b)
    before = assigned_targets(b.db, 3, t_last - 200.0, t_last)
    after = assigned_targets(b.db, 2, due, gone) | assigned_targets(b.db, 1, due, gone)
    assert before and before <= after, (before, after)
    assert assigned_targets(b.db, 3, due + 2.0, 1e9) == set()  # a lost vehicle gets nothing
    assert b.truth(t_to_s=gone).summary["fr_violation_s"] == 0.0


def test_gcs_kill_leaves_px4_vehicles_holding_clear_of_zones(px4_mission: Px4Mission) -> None:
    b = px4_mission
    assert b.gcs_killed_boot_s, b.out
    at_kill = [next(r for r in b.raw[vid] if r["t"] >= t) for vid, t in b.gcs_killed_boot_s.items()]
    # the case that matters: a vehicle next to a zone when its GCS dies
    assert _zone_clearance_m(b.scenario, at_kill) < KILL_NEAR_M + 50.0, at_kill
    gone = _gone(b)
    assert b.truth(t_to_s=gone).summary["fr_violation_s"] == 0.0
    sc = b.scenario
    for vid, t_kill in b.gcs_killed_boot_s.items():
        rows = b.raw[vid]
        after = [r for r in rows if r["t"] >= t_kill]
        assert after and after[-1]["t"] >= t_kill + DL_LOSS_S + WATCH_S - 5.0, (vid, after[-1:])
        u0 = after[0]["uavs"][0]
        for r in after:
            u = r["uavs"][0]
            # airborne, in Hold once the setpoints are lost (COM_OF_LOSS_T, 1 host-s; 5 s
            # of slack for the last truth rows in flight), never far from where it was
            assert u["alt_m"] > 60.0, (vid, r)
            if r["t"] >= t_kill + OF_LOSS_S + 5.0:
                assert u["mode"] == "HOLD", (vid, r)
            assert math.hypot(u["x"] - u0["x"], u["y"] - u0["y"]) < 800.0, (vid, r)
        # never in a zone (the Hold circle is chosen hold_slack_m, 30 m, clear of each;
        # 33-47 m measured at the nearest)
        assert _zone_clearance_m(sc, after) > 0.0, (vid, zone_entries(sc, after))
    out = "\n".join(b.instances[vid].output() for vid in b.gcs_killed_boot_s)
    # PX4's console names the failsafe and its cause (commander's notifications)
    said = out.lower()
    assert "connection to ground station lost" in said and "failsafe activated" in said, out[-2000:]


# ---- mixed fleet: ArduPlane SITL and PX4 SITL in one mission -----------------------------


@pytest.fixture(scope="module")
def mixed_mission(
    px4_binary_path: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Px4Mission]:
    ardu = sitl_binary()
    if ardu is None:
        pytest.skip("ARDUPLANE_SITL is not set: the mixed fleet needs ArduPlane SITL too")

    def fly(tmp: Path) -> Px4Mission:
        sc_path = derived_scenario(
            SCENARIOS / "scenario-1.yaml", tmp / "scenario-1.yaml", planner={"objective": "gain"}
        )
        sc = load_scenario(sc_path)
        frame = _frame(sc)
        u1, u2 = sc.uavs
        with contextlib.ExitStack() as stack:
            pfleet = stack.enter_context(Px4Fleet(px4_binary_path, tmp / "px4", frame, SPEEDUP))
            [px] = pfleet.start([(u2.x_m, u2.y_m)], [u2.id])
            # PX4's system id is its instance + 1: the ArduPlane instance takes another one
            afleet = stack.enter_context(SitlFleet(ardu, tmp / "sitl", frame, speedup=SPEEDUP))
            home = Home.local(frame, u1.x_m, u1.y_m, u1.heading_deg)
            [ap] = afleet.start([home], sysids=[px.sysid + 1])
            vehicles = [
                {**fleet_entry(ap), "id": u1.id, "system_id": ap.sysid},
                px4_fleet_entry(px, system_id=px.sysid),
            ]
            fleet_path = _write_fleet(tmp, sc_path, vehicles)
            mission = Px4Mission(sc, tmp / "gcs", {u2.id: px}, out_path=tmp / "gcs.out")
            _start_gcs(stack, mission, fleet_path, 300.0, 2)
            assert mission.gcs is not None
            with contextlib.suppress(subprocess.TimeoutExpired):
                mission.gcs.wait(WALL_LIMIT_S)
            stop(mission.gcs, grace_s=20.0)
            mission.raw = {u1.id: ap.truth.rows(), u2.id: px.truth.rows()}
        return mission

    yield _fly_once_more_if_px4_hung(fly, tmp_path_factory, "px4_mixed")


def test_mixed_fleet_flies_one_mission_with_arduplane_and_px4(mixed_mission: Px4Mission) -> None:
    m = mixed_mission
    assert m.rc == 0, m.out
    [rec] = read_missions(m.db)
    assert rec.status == "finished" and rec.elapsed_s >= 290.0, m.out
    # PX4 SITL's clock ran at 4.72x beside ArduPlane SITL's 5.01x: 6 % behind, 18 s by
    # the end, which a 5 s heartbeat timeout once took for silence (lost at 88 s for good)
    lost = [(e.t_s, e.vehicle_id) for e in read_events(m.db, rec.id) if e.kind == "lost"]
    assert lost == [], (lost, m.out[-3000:])
    modes = {vid: {r["uavs"][0]["mode"] for r in rows} for vid, rows in m.raw.items()}
    assert "GUIDED" in modes[1] and "OFFBOARD" in modes[2], modes
    truth = m.truth()
    assert truth.summary["fr_violation_s"] == 0.0, (
        zone_entries(m.scenario, truth.rows),
        m.out[-3000:],
    )
    assert {v.uav_id for v in truth.visits} == {1, 2}, truth.summary


# ---- bad input: an ArduPlane entry behind real PX4 -------------------------------------


def test_ardupilot_entry_behind_px4_exits_2_with_one_line(
    px4_binary_path: Path, tmp_path: Path
) -> None:
    sc = load_scenario(SCENARIOS / "scenario-1.yaml")
    u = sc.uavs[0]
    with Px4Fleet(px4_binary_path, tmp_path / "px4", _frame(sc), speedup=SPEEDUP) as fleet:
        [inst] = fleet.start([(u.x_m, u.y_m)], [u.id])
        entry = {**px4_fleet_entry(inst), "autopilot": "ardupilot-plane"}
        fleet_path = _write_fleet(tmp_path, SCENARIOS / "scenario-1.yaml", [entry])
        done = subprocess.run(
            [str(BIN / "uavplan-gcs"), "--fleet", str(fleet_path), "--duration", "600",
             "--log-dir", str(tmp_path / "gcs"), "--no-figures"],
            capture_output=True, text=True, timeout=300, cwd=ROOT,
        )  # fmt: skip
    err = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    errors = [line for line in err if "error:" in line]
    assert len(errors) == 1 and errors == err[-1:], err
    assert "vehicles[0].autopilot" in err[-1] and "ardupilot-plane" in err[-1], err
    assert "autopilot 12 (PX4)" in err[-1], err
