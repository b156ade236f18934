"""Real ArduPlane SITL: the fence the GCS uploads, and what the aircraft does when the GCS dies.

One instance (the harness in arduplane_sitl.py) at speedup 10 flies a one-UAV copy
of scenario 1 with the fleet file's default `fence:` and `failsafe:`; the GCS is
SIGKILLed after 150 s of guided flight. Truth is the instance's own telemetry on
SERIAL1 (the harness's recorder); the fence is read back on SERIAL2 by a client of
our own, as another ground station would. Skips without ARDUPLANE_SITL.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from arduplane_sitl import Home, SitlFleet, fleet_entry, sitl_binary
from pymavlink.dialects.v20 import ardupilotmega as mav

from link.geo import GeoFrame, Origin
from planner.scenario import load_scenario

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
GCS_EXE = Path(sys.executable).with_name("uavplan-gcs")
SCENARIO = ROOT / "configs" / "scenarios" / "scenario-1.yaml"
ORIGIN = Origin(-35.363261, 149.165230, 584.0)
"""SITL's CMAC home: the mission origin, and where the aircraft takes off."""
FS_LONG_TIMEOUT_S = 5.0
KILL_AFTER_S = 150.0
WATCH_S = 300.0


@pytest.fixture(scope="module")
def sitl_gcs_killed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    binary = sitl_binary()
    if binary is None:
        pytest.skip("ARDUPLANE_SITL is not set: the path of ArduPilot's `arduplane` SITL binary")
    tmp = tmp_path_factory.mktemp("sitl-failsafe")
    raw = yaml.safe_load(SCENARIO.read_text(encoding="utf-8"))
    raw.update(name="sitl-failsafe", uavs=raw["uavs"][:1])
    raw["origin"] = {"lat_deg": ORIGIN.lat_deg, "lon_deg": ORIGIN.lon_deg, "alt_m": ORIGIN.alt_m}
    scenario_path = tmp / "scenario.yaml"
    scenario_path.write_text(yaml.safe_dump(raw), encoding="utf-8")
    frame = GeoFrame(ORIGIN)
    with SitlFleet(binary, tmp / "sitl", frame, speedup=10) as fleet:
        (inst,) = fleet.start([Home.local(frame, 0.0, 0.0, 0.0)])
        fleet_path = tmp / "fleet.yaml"
        fleet_path.write_text(
            yaml.safe_dump({"mission": str(scenario_path), "vehicles": [fleet_entry(inst)]}),
            encoding="utf-8",
        )
        with (tmp / "gcs.out").open("wb") as out:
            gcs = subprocess.Popen(
                [str(GCS_EXE), "--fleet", str(fleet_path), "--log-dir", str(tmp / "gcs"),
                 "--duration", "3000"],
                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
            )  # fmt: skip
        try:
            rows = inst.truth.wait_for(
                lambda r: any(row["uavs"][0]["mode"] == "GUIDED" for row in r), 400.0, "GUIDED"
            )
            t_guided = next(row["t"] for row in rows if row["uavs"][0]["mode"] == "GUIDED")
            inst.truth.wait_for(
                lambda r: (
                    r[-1]["t"] >= t_guided + KILL_AFTER_S and r[-1]["uavs"][0]["mode"] == "GUIDED"
                ),
                400.0,
                "guided flight",
            )
            assert gcs.poll() is None, (tmp / "gcs.out").read_text()
            gcs.send_signal(signal.SIGKILL)
            gcs.wait(10)
            t_kill = inst.truth.rows()[-1]["t"]
            end = t_kill + FS_LONG_TIMEOUT_S + 10.0 + WATCH_S
            rows = inst.truth.wait_for(lambda r: r[-1]["t"] >= end, 300.0, "watched")
            yield {
                "inst": inst,
                "rows": rows,
                "t_kill": t_kill,
                "scenario": load_scenario(scenario_path),
            }
        finally:
            if gcs.poll() is None:
                gcs.kill()
                gcs.wait(10)


def test_sitl_leaves_guided_for_rtl_within_the_failsafe_timeout_and_keeps_out_of_zones(
    sitl_gcs_killed: dict[str, Any],
) -> None:
    rows, t_kill = sitl_gcs_killed["rows"], sitl_gcs_killed["t_kill"]
    zones = sitl_gcs_killed["scenario"].forbidden
    after = [(r["t"], r["uavs"][0]) for r in rows if r["t"] > t_kill]
    t_left, u_left = next((t, u) for t, u in after if u["mode"] != "GUIDED")
    assert t_left <= t_kill + FS_LONG_TIMEOUT_S + 10.0 and u_left["mode"] == "RTL", (t_left, t_kill)
    x0, y0 = after[0][1]["x"], after[0][1]["y"]
    for t, u in after:
        if t > t_kill + FS_LONG_TIMEOUT_S + 10.0 + WATCH_S:
            break
        for z in zones:
            assert math.hypot(u["x"] - z.x_m, u["y"] - z.y_m) > z.radius_m, (t, z.id, u)
        # RTL went to the rally point near the aircraft, not straight home across the map
        assert math.hypot(u["x"] - x0, u["y"] - y0) < 2000.0, (t, u)


def test_sitl_fence_read_back_equals_the_zones(
    sitl_gcs_killed: dict[str, Any], mav_client: Callable[..., Any]
) -> None:
    inst, zones = sitl_gcs_killed["inst"], sitl_gcs_killed["scenario"].forbidden
    frame = GeoFrame(ORIGIN)
    c = mav_client(inst.spare_port, system=247)
    c.send(mav.MAVLink_mission_request_list_message(inst.sysid, 1, 1))
    n = c.recv("MISSION_COUNT", lambda m: m.mission_type == 1).count
    got = []
    for seq in range(n):
        c.send(mav.MAVLink_mission_request_int_message(inst.sysid, 1, seq, 1))
        it = c.recv("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s and m.mission_type == 1)
        x, y = frame.to_local(it.x / 1e7, it.y / 1e7)
        got.append((it.command, round(x), round(y), round(it.param1, 2)))
    c.send(mav.MAVLink_mission_ack_message(inst.sysid, 1, 0, 1))
    assert got == [(5004, round(z.x_m), round(z.y_m), round(z.radius_m, 2)) for z in zones]
