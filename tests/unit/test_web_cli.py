"""--web on the command lines: bad addresses and busy ports exit 2 with one line, --help teaches."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
FLEET = ROOT / "configs" / "fleet.yaml"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*map(str, args)], capture_output=True, text=True, timeout=120, cwd=ROOT, check=False
    )


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_gcs_refuses_a_non_loopback_dashboard_without_a_token() -> None:
    r = run(BIN / "uavplan-gcs", "--fleet", FLEET, "--web", "0.0.0.0:8080")
    assert r.returncode == 2
    assert "--web-token" in one_line(r.stderr)


def test_gcs_exits_2_with_one_line_when_the_dashboard_port_is_in_use(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = run(BIN / "uavplan-gcs", "--fleet", FLEET, "--log-dir", tmp_path, "--web", f"{port}")
    assert r.returncode == 2
    assert f"127.0.0.1:{port}: the port is in use" in one_line(r.stderr)


def test_replay_of_a_missing_source_exits_2_with_one_line(tmp_path: Path) -> None:
    r = run(BIN / "uavplan-replay", tmp_path / "nowhere")
    assert r.returncode == 2
    assert "nowhere: no such file or directory" in one_line(r.stderr)
    r = run(BIN / "uavplan-replay", tmp_path, "--web", "10.1.2.3:80")
    assert r.returncode == 2
    assert "--web-token" in one_line(r.stderr)


def test_help_names_the_sources_and_the_web_options() -> None:
    r = run(BIN / "uavplan-replay", "--help")
    assert r.returncode == 0
    for word in ("LOGDIR", "TRACE.jsonl", "--web", "--web-token", "--speed", "--scenario"):
        assert word in r.stdout
    r = run(BIN / "uavplan-gcs", "--help")
    assert "--web [HOST:]PORT" in r.stdout and "--web-token" in r.stdout
