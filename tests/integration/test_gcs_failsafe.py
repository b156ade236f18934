"""A GCS killed with SIGKILL mid-mission: the autopilots' own failsafe and fence take over.

uavplan-gcs flies uavplan-mock's vehicles on scenario 1 with the fleet file's
default `fence:` and `failsafe:` sections; it is SIGKILLed mid-mission. Every
check is made on the mock's ground-truth trace (mission time, mode per UAV) or
by reading the fence back from the mock over MAVLink, as another GCS would.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from processes import stop
from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.geometry.geodesy import LocalFrame
from planner.scenario import load_scenario
from sitl_mock.ports import free_base_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
GCS_EXE = Path(sys.executable).with_name("uavplan-gcs")
MOCK_EXE = Path(sys.executable).with_name("uavplan-mock")
SCENARIO = ROOT / "configs" / "scenarios" / "scenario-1.yaml"
SPEEDUP = 10.0
FS_LONG_TIMEOUT_S = 5.0
"""The fleet file's default `failsafe.long_timeout_s`."""
KILL_AFTER_S = 150.0
"""Mission seconds of guided flight before the GCS is killed."""
WATCH_S = 300.0
GUIDED, RTL = 15, 11


def _fleet(path: Path, base_port: int, n: int) -> Path:
    fleet = {
        "mission": str(SCENARIO),
        "gcs": {"system_id": 255, "heartbeat_timeout_s": 3.0},
        "vehicles": [
            {"id": i + 1, "connection": f"tcp:127.0.0.1:{base_port + 10 * i}", "speed_mps": 25,
             "max_bank_deg": 30, "altitude_m": 100, "calibrate_turn": False}
            for i in range(n)
        ],
    }  # fmt: skip
    path.write_text(yaml.safe_dump(fleet), encoding="utf-8")
    return path


def _trace(path: Path) -> list[dict[str, Any]]:
    out = []
    if path.exists():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                break  # a line still being written
    return out


def _trace_until(path: Path, t_s: float, timeout_s: float = 240.0) -> list[dict[str, Any]]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rows = _trace(path)
        if rows and rows[-1]["t"] >= t_s:
            return rows
        time.sleep(0.2)
    raise TimeoutError(f"the mock never reached t={t_s}")


@pytest.fixture(scope="module")
def killed_gcs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A mission flown until KILL_AFTER_S of guided flight, the GCS SIGKILLed, then watched."""
    tmp = tmp_path_factory.mktemp("failsafe")
    scenario = load_scenario(SCENARIO)
    n = len(scenario.uavs)
    base = free_base_port(10 * n)
    truth = tmp / "truth.jsonl"
    procs: list[subprocess.Popen[bytes]] = []
    with (tmp / "mock.err").open("wb") as err:
        procs.append(subprocess.Popen(
            [str(MOCK_EXE), "--scenario", str(SCENARIO), "--speedup", str(SPEEDUP),
             "--base-port", str(base), "--trace", str(truth)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT,
        ))  # fmt: skip
    fleet = _fleet(tmp / "fleet.yaml", base, n)
    with (tmp / "gcs.out").open("wb") as out:
        gcs = subprocess.Popen(
            [str(GCS_EXE), "--fleet", str(fleet), "--log-dir", str(tmp / "gcs"),
             "--duration", "3000"],
            stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
        )  # fmt: skip
    procs.append(gcs)
    try:
        # Mission time from the mock's truth: every UAV in GUIDED, then flown for a while.
        t_guided = None
        t_probe = 30.0
        while t_guided is None:
            rows = _trace_until(truth, t_probe)
            t_guided = next(
                (r["t"] for r in rows if all(u["mode"] == GUIDED for u in r["uavs"])), None
            )
            assert gcs.poll() is None, (tmp / "gcs.out").read_text()
            t_probe += 30.0
        _trace_until(truth, t_guided + KILL_AFTER_S)
        gcs.send_signal(signal.SIGKILL)
        gcs.wait(10)
        t_kill = _trace(truth)[-1]["t"]  # the kill happened at or before this mission time
        rows = _trace_until(truth, t_kill + FS_LONG_TIMEOUT_S + 10.0 + WATCH_S)
        yield {"base": base, "scenario": scenario, "t_kill": t_kill, "rows": rows}
    finally:
        for proc in reversed(procs):
            stop(proc, grace_s=10.0)


def test_every_vehicle_leaves_guided_for_rtl_within_the_failsafe_timeout(
    killed_gcs: dict[str, Any],
) -> None:
    t_kill, rows = killed_gcs["t_kill"], killed_gcs["rows"]
    bound = t_kill + FS_LONG_TIMEOUT_S + 10.0
    for uid in {u["id"] for u in rows[0]["uavs"]}:
        after = [
            (r["t"], u["mode"])
            for r in rows
            if r["t"] > t_kill
            for u in r["uavs"]
            if u["id"] == uid
        ]
        first = next((t, mode) for t, mode in after if mode != GUIDED)
        assert first[0] <= bound and first[1] == RTL, (uid, first, t_kill)


def test_no_vehicle_enters_a_zone_or_flies_away_after_the_gcs_dies(
    killed_gcs: dict[str, Any],
) -> None:
    t_kill, rows, scenario = killed_gcs["t_kill"], killed_gcs["rows"], killed_gcs["scenario"]
    at_kill = {u["id"]: (u["x"], u["y"]) for u in next(r for r in rows if r["t"] >= t_kill)["uavs"]}
    watched = [r for r in rows if t_kill <= r["t"] <= t_kill + FS_LONG_TIMEOUT_S + 10.0 + WATCH_S]
    assert watched[-1]["t"] >= t_kill + WATCH_S
    worst: dict[int, float] = {}
    for r in watched:
        for u in r["uavs"]:
            for z in scenario.forbidden:
                d = ((u["x"] - z.x_m) ** 2 + (u["y"] - z.y_m) ** 2) ** 0.5 - z.radius_m
                worst[u["id"]] = min(worst.get(u["id"], d), d)
                assert d > 0.0, (u["id"], r["t"], z.id, d)
            x0, y0 = at_kill[u["id"]]
            # RTL went to the rally point near the vehicle, not 5-10 km home across the map
            assert ((u["x"] - x0) ** 2 + (u["y"] - y0) ** 2) ** 0.5 < 2000.0, (u["id"], r["t"])
    assert worst  # every UAV was checked against every zone


def test_fence_read_back_from_the_mock_equals_the_zones(
    killed_gcs: dict[str, Any], mav_client: Callable[..., Any]
) -> None:
    base, scenario = killed_gcs["base"], killed_gcs["scenario"]
    assert scenario.origin is not None
    frame = LocalFrame(scenario.origin)
    for i in range(len(scenario.uavs)):
        with mav_client(base + 10 * i, system=250) as c:
            c.send(mav.MAVLink_mission_request_list_message(i + 1, 1, 1))
            n = c.recv("MISSION_COUNT", lambda x: x.mission_type == 1).count
            got = []
            for seq in range(n):
                c.send(mav.MAVLink_mission_request_int_message(i + 1, 1, seq, 1))
                it = c.recv("MISSION_ITEM_INT", lambda x, s=seq: x.seq == s and x.mission_type == 1)
                x, y = frame.to_local(it.x / 1e7, it.y / 1e7)
                got.append((it.command, round(float(x)), round(float(y)), round(it.param1, 2)))
        want = [
            (5004, round(z.x_m), round(z.y_m), round(z.radius_m, 2)) for z in scenario.forbidden
        ]
        assert got == want
