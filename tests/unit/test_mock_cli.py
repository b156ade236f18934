"""`uavplan-mock` command line: bad input exits 2 with one line naming the fix; --help teaches."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from sitl_mock.cli import main


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        ([], "--scenario --vehicles is required"),
        (["--vehicles", "0"], "--vehicles"),
        (["--vehicles", "2", "--speedup", "0"], "--speedup"),
        (["--vehicles", "1", "--home", "91,0,0"], "--home"),
        (["--vehicles", "1", "--home", "nope"], "LAT,LON,ALT"),
        (["--vehicles", "1", "--kill", "1at5"], "ID@T"),
        (["--vehicles", "1", "--kill", "3@5"], "UAV 3"),
        (["--vehicles", "1", "--outage", "1@9-3"], "end time"),
        (["--vehicles", "1", "--loss", "1.5"], "--loss"),
        (["--vehicles", "1", "--signing-key", "abcd"], "64 hex digits"),
        (["--vehicles", "1", "--udp-out", "localhost"], "HOST:PORT"),
        (["--vehicles", "1", "--trace", "/no/such/dir/t.jsonl"], "does not exist"),
        (["--vehicles", "3", "--base-port", "65530"], "--base-port"),
        (["--scenario", "/no/such/file.yaml"], "file.yaml"),
        (["--vehicles", "2", "--on-ground"], "--on-ground needs --scenario"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv: list[str], needle: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("uavplan-mock: error:")
    assert needle in err and "Traceback" not in err


def test_a_bad_scenario_is_reported_with_its_entry_and_field(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "name: b\nduration_s: 10\nregion: {x_min: 0, y_min: 0, x_max: 10, y_max: 10}\n"
        "uavs:\n  - {id: 1, x: 1, y: 1, speed_mps: 20, max_bank_deg: 30, colour: red}\n",
        encoding="utf-8",
    )
    assert main(["--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "colour" in err and len(err.splitlines()) == 1


def test_a_busy_port_exits_2(free_port_block, capsys) -> None:
    base = free_port_block(10)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", base))
        busy.listen()
        assert main(["--vehicles", "1", "--base-port", str(base), "--duration", "1"]) == 2
    assert "cannot bind" in capsys.readouterr().err


def test_help_teaches_ports_modes_and_faults(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for needle in ("BASE_PORT + 10*i", "TAKEOFF (13)", "GUIDED (15)", "--kill", "--outage",
                   "--signing-key", "--ideal-kinematics", "--speedup"):  # fmt: skip
        assert needle in out


def test_a_short_run_exits_0_and_reports_its_speedup(tmp_path: Path, free_port_block) -> None:
    stats = tmp_path / "s.json"
    base = free_port_block(20)
    argv = ["--vehicles", "2", "--speedup", "50", "--duration", "5", "--base-port", str(base)]
    assert main([*argv, "--stats", str(stats)]) == 0
    import json

    data = json.loads(stats.read_text())
    assert data["vehicles"] == 2 and data["sim_s"] == pytest.approx(5.0)
    assert data["speedup_achieved"] > 0
