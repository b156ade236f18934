"""uavplan-gcs flying `objective: patrol` over MAVLink: uavplan-mock vehicles on 127.0.0.1.

Scenario 1 (two UAVs, targets {1, 2} and {3, 4} in two clusters) with the
scenario's `planner: {objective: patrol}`; the mock kills UAV 2 at 700 s. Checked
on the mock's ground-truth trace: no zone entered, each UAV on its own cluster
before the kill, and the survivor serving both clusters after it.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from processes import wait_listening

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
KILL_AT_S = 700.0
"""The vehicles take off first (the mission starts near 300 s on a loaded machine), then
fly their sub-tours (about 290 s each) for a while."""
END_S = 1400.0
"""After the kill the survivor flies one cycle over all four targets (800 s): by the end it
has crossed to the lost UAV's cluster and come back to its own."""
SPEEDUP = 20.0
"""At 30x on the 2-core machine at load average 30 the GCS's course commands lagged the
ArduPlane-like mock enough that one UAV, in a loiter fallback beside zone 2, went 4 m into
it on the mock's truth (the GCS's own telemetry kept 11 m); 20x keeps the lag smaller."""


@dataclass
class Flown:
    rows: list[dict[str, Any]]
    """The mock's ground truth, one row per physics step."""
    targets: dict[int, tuple[float, float, float]]
    summary: dict[str, Any]
    gcs_rc: int
    gcs_out: str


def visits(flown: Flown) -> list[tuple[float, int, int]]:
    """(t, uav id, target id) whenever a live UAV enters a target's disk (ground truth)."""
    out, inside = [], set()
    for row in flown.rows:
        now = set()
        for u in row["uavs"]:
            if not u["alive"]:
                continue
            for j, (x, y, r) in flown.targets.items():
                if math.hypot(u["x"] - x, u["y"] - y) <= r:
                    now.add((int(u["id"]), j))
        out += [(float(row["t"]), i, j) for i, j in sorted(now - inside)]
        inside = now
    return out


@pytest.fixture(scope="module")
def flown(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[Flown]:
    tmp = tmp_path_factory.mktemp("gcs_patrol")
    raw = yaml.safe_load((ROOT / "configs/scenarios/scenario-1.yaml").read_text())
    raw["planner"] = {"objective": "patrol"}
    scenario = tmp / "scenario.yaml"
    scenario.write_text(yaml.safe_dump(raw))
    from sitl_mock.ports import free_base_port

    base = free_base_port(20)
    truth = tmp / "truth.jsonl"
    mock = subprocess.Popen(
        [str(BIN / "uavplan-mock"), "--scenario", str(scenario), "--speedup", str(SPEEDUP),
         "--base-port", str(base), "--trace", str(truth), "--kill", f"2@{KILL_AT_S}"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    fleet = tmp / "fleet.yaml"
    fleet.write_text(yaml.safe_dump({
        "mission": str(scenario),
        "gcs": {"system_id": 255, "heartbeat_timeout_s": 3.0},
        "vehicles": [
            {"id": i + 1, "connection": f"tcp:127.0.0.1:{base + 10 * i}",
             "autopilot": "ardupilot-plane", "speed_mps": 25, "max_bank_deg": 30,
             "altitude_m": 100, "calibrate_turn": False}
            for i in range(2)
        ],
    }))  # fmt: skip
    try:
        wait_listening([base, base + 10])
        gcs = subprocess.run(
            [str(BIN / "uavplan-gcs"), "--fleet", str(fleet), "--duration", str(END_S),
             "--log-dir", str(tmp / "gcs")],
            stdin=subprocess.DEVNULL, capture_output=True, text=True, cwd=ROOT, timeout=240,
        )  # fmt: skip
    finally:
        mock.terminate()
        mock.wait(15)
    rows = [json.loads(line) for line in truth.read_text().splitlines() if line.strip()]
    summaries = list((tmp / "gcs").rglob("summary*.json"))
    summary = json.loads(summaries[0].read_text()) if summaries else {}
    targets = {int(t["id"]): (float(t["x"]), float(t["y"]), float(t["radius_m"]))
               for t in raw["targets"]}  # fmt: skip
    yield Flown(rows, targets, summary, gcs.returncode, gcs.stdout + gcs.stderr)


def test_gcs_flies_patrol_to_the_end_and_names_it(flown: Flown) -> None:
    assert flown.gcs_rc == 0, flown.gcs_out[-2000:]
    assert flown.summary.get("objective") == "patrol"
    assert float(flown.rows[-1]["t"]) >= END_S - 5.0


def test_no_zone_is_entered(flown: Flown) -> None:
    raw = yaml.safe_load((ROOT / "configs/scenarios/scenario-1.yaml").read_text())
    zones = [(z["x"], z["y"], z["radius_m"]) for z in raw["forbidden"]]
    worst = min(
        math.hypot(u["x"] - x, u["y"] - y) - r
        for row in flown.rows
        for u in row["uavs"]
        if u["alive"]
        for x, y, r in zones
    )
    assert worst > 0.0


def test_each_uav_has_its_cluster_and_the_survivor_takes_both(flown: Flown) -> None:
    seen = visits(flown)
    clusters = ({1, 2}, {3, 4})
    before = [{j for t, u, j in seen if u == uav and t < KILL_AT_S} for uav in (1, 2)]
    assert all(b for b in before), seen
    assert {min(b) > 2 for b in before} == {False, True}, seen
    assert all(b <= clusters[0] or b <= clusters[1] for b in before), "one cluster each"
    after = {j for t, u, j in seen if u == 1 and t > KILL_AT_S + 5.0}
    assert after & clusters[0] and after & clusters[1], "the survivor serves both clusters"
