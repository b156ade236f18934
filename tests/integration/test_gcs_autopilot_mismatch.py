"""A px4-plane vehicle behind a link that answers as ArduPilot: exit 2, one line.

uavplan-mock's vehicles send HEARTBEAT.autopilot 3 (ArduPilot). A fleet entry that
calls one of them `px4-plane` would command PX4 modes an ArduPilot does not have;
uavplan-gcs stops at its first heartbeat instead of retrying. (The reverse, an
`ardupilot-plane` entry behind real PX4, is in test_sitl_px4.py.)
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from processes import stop, wait_listening

from sitl_mock.ports import free_base_port

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
GCS_EXE = Path(sys.executable).with_name("uavplan-gcs")
MOCK_EXE = Path(sys.executable).with_name("uavplan-mock")
SCENARIO = ROOT / "configs" / "scenarios" / "scenario-1.yaml"


def test_px4_entry_behind_an_ardupilot_heartbeat_exits_2(tmp_path: Path) -> None:
    base = free_base_port(20)
    mock = subprocess.Popen(
        [str(MOCK_EXE), "--scenario", str(SCENARIO), "--speedup", "5", "--base-port", str(base)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    try:
        wait_listening([base, base + 10], timeout_s=90.0)
        fleet = tmp_path / "fleet.yaml"
        # vehicle 2 of the mock alone (a fleet of one, so nothing else speaks on stderr)
        vehicles = [
            {"id": 2, "connection": f"tcp:127.0.0.1:{base + 10}", "speed_mps": 25,
             "max_bank_deg": 30, "altitude_m": 100, "autopilot": "px4-plane"}
        ]  # fmt: skip
        fleet.write_text(yaml.safe_dump({"mission": str(SCENARIO), "vehicles": vehicles}))
        done = subprocess.run(
            [str(GCS_EXE), "--fleet", str(fleet), "--log-dir", str(tmp_path / "gcs"),
             "--duration", "600", "--no-figures"],
            capture_output=True, text=True, timeout=180, cwd=ROOT,
        )  # fmt: skip
    finally:
        stop(mock)
    err = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    errors = [line for line in err if "error:" in line]
    assert len(errors) == 1 and errors == err[-1:], err
    assert "vehicles[0].autopilot" in err[-1] and "px4-plane" in err[-1], err
    assert "autopilot 3 (ArduPilot)" in err[-1] and "vehicle 2" in err[-1], err
