"""compose.yaml's two services, run as processes on loopback with the same arguments.

Container paths are mapped onto the checkout (/app -> repository root, /data -> a
temporary directory), the compose network onto 127.0.0.1 and the mock's ports onto
a free block. The GCS is then stopped with SIGINT, which must be a clean stop:
exit 0, vehicles told to LOITER (seen in the mock's ground truth), the record
flushed with status 'stopped' and the summary written.
"""

from __future__ import annotations

import json
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from link.missionlog import DB_NAME, read_missions
from sitl_mock.ports import free_base_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
PLANE_LOITER = 12
PLANE_GUIDED = 15


def _argv(service: dict[str, object]) -> list[str]:
    entry = service["entrypoint"]
    command = service["command"]
    assert isinstance(entry, list) and isinstance(command, list)
    return [str(a) for a in [*entry, *command]]


def _localise(argv: list[str], data_dir: Path, fleet: Path | None, base: int) -> list[str]:
    out = []
    for a in argv:
        if a == "/app/configs/fleet.compose.yaml" and fleet is not None:
            a = str(fleet)
        elif a.startswith("/app/"):
            a = str(ROOT / a.removeprefix("/app/"))
        elif a == "/data":
            a = str(data_dir)
        elif a == "0.0.0.0":
            a = "127.0.0.1"
        elif a == "5760":
            a = str(base)
        out.append(a)
    return out


def test_compose_services_fly_on_loopback_and_stop_cleanly(tmp_path: Path) -> None:
    compose = yaml.safe_load((ROOT / "compose.yaml").read_text(encoding="utf-8"))
    mock_argv, gcs_argv = _argv(compose["services"]["mock"]), _argv(compose["services"]["gcs"])
    assert mock_argv[0] == "uavplan-mock" and gcs_argv[0] == "uavplan-gcs"

    # fleet.compose.yaml with the compose host name and ports moved to loopback
    base = free_base_port(30)
    fleet = yaml.safe_load((ROOT / "configs" / "fleet.compose.yaml").read_text(encoding="utf-8"))
    fleet["mission"] = str((ROOT / "configs" / fleet["mission"]).resolve())
    for i, v in enumerate(fleet["vehicles"]):
        assert v["connection"] == f"tcp:mock:{5760 + 10 * i}"
        v["connection"] = f"tcp:127.0.0.1:{base + 10 * i}"
    fleet_path = tmp_path / "fleet.compose.yaml"
    fleet_path.write_text(yaml.safe_dump(fleet), encoding="utf-8")

    data = tmp_path / "data"
    truth = tmp_path / "truth.jsonl"
    mock_cmd = _localise(mock_argv, data, None, base)
    mock_cmd = [str(BIN / mock_cmd[0]), *mock_cmd[1:], "--trace", str(truth)]
    gcs_cmd = _localise(gcs_argv, data, fleet_path, base)
    gcs_cmd = [str(BIN / gcs_cmd[0]), *gcs_cmd[1:]]
    procs: list[subprocess.Popen[bytes]] = []
    try:
        mock = subprocess.Popen(mock_cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, cwd=ROOT)  # fmt: skip
        procs.append(mock)
        deadline = time.monotonic() + 30.0
        for i in range(3):
            while True:
                try:
                    with socket.create_connection(("127.0.0.1", base + 10 * i), timeout=1.0):
                        break
                except OSError:
                    assert mock.poll() is None and time.monotonic() < deadline
                    time.sleep(0.05)
        out_path = tmp_path / "gcs.out"
        with out_path.open("wb") as out_file:
            gcs = subprocess.Popen(gcs_cmd, stdin=subprocess.DEVNULL, stdout=out_file,
                                   stderr=subprocess.STDOUT, cwd=ROOT)  # fmt: skip
        procs.append(gcs)
        deadline = time.monotonic() + 60.0
        while True:
            try:  # the GCS may be creating the database right now
                ms = read_missions(data / DB_NAME) if (data / DB_NAME).exists() else []
            except sqlite3.Error:
                ms = []
            if ms and ms[-1].elapsed_s >= 60.0:
                break
            assert gcs.poll() is None, out_path.read_text()
            assert time.monotonic() < deadline, "the GCS did not fly 60 mission-s"
            time.sleep(0.1)
        gcs.send_signal(signal.SIGINT)
        gcs.wait(60)
        time.sleep(0.5)  # a few mission-seconds of the mock flying in the exit mode
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(10)
    assert gcs.returncode == 0, out_path.read_text()
    [m] = read_missions(data / DB_NAME)
    assert m.status == "stopped" and m.summary is not None
    summary = json.loads((data / "summary.json").read_text(encoding="utf-8"))
    assert summary == m.summary
    assert summary["scenario"] == "scenario-2"
    last = json.loads(truth.read_text(encoding="utf-8").splitlines()[-1])
    # Told to loiter: LOITER mode, or (next to a zone) a zone-clear circle held in GUIDED,
    # which the GCS says it did.
    log = out_path.read_text()
    for u in last["uavs"]:
        assert u["mode"] == PLANE_LOITER or (
            u["mode"] == PLANE_GUIDED and f"vehicle {u['id']}: mission over, loitering" in log
        ), (u, log)
