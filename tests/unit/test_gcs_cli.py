"""uavplan-gcs command line: bad input is exit 2 with one line naming what to fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from link.cli import main


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors
        rc = int(exc.code or 0)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


def test_missing_fleet_option_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = _run([], capsys)
    assert rc == 2 and len(err) == 1 and "--fleet" in err[0]


def test_unreadable_fleet_file_names_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, err = _run(["--fleet", str(tmp_path / "nope.yaml")], capsys)
    assert rc == 2 and len(err) == 1 and "nope.yaml" in err[0]


def test_bad_vehicle_field_names_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], scenarios_dir: Path
) -> None:
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(
        f"mission: {scenarios_dir / 'scenario-1.yaml'}\n"
        "vehicles:\n"
        '  - {id: 1, connection: "tcp:127.0.0.1:5760", speed_mps: -3, max_bank_deg: 30,'
        " altitude_m: 100}\n"
    )
    rc, err = _run(["--fleet", str(fleet)], capsys)
    assert rc == 2 and len(err) == 1
    assert "vehicles[0].speed_mps" in err[0]


def test_bad_scenario_behind_the_fleet_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text("name: x\nduration_s: 10\nregion: {x_min: 0}\n")
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(
        "mission: s.yaml\nvehicles:\n"
        '  - {id: 1, connection: "tcp:127.0.0.1:5760", speed_mps: 25, max_bank_deg: 30,'
        " altitude_m: 100}\n"
    )
    rc, err = _run(["--fleet", str(fleet), "--log-dir", str(tmp_path / "log")], capsys)
    assert rc == 2 and len(err) == 1 and "s.yaml" in err[0]


def test_unknown_objective_in_the_mission_is_bad_input_before_connecting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], scenarios_dir: Path
) -> None:
    from planner.reward import OBJECTIVES

    scenario = tmp_path / "s.yaml"
    text = (scenarios_dir / "scenario-1.yaml").read_text()
    scenario.write_text(text + "\nplanner: {objective: fastest}\n")
    fleet = tmp_path / "fleet.yaml"
    # nothing listens on port 9: were the file accepted, start-up would fail on the link
    fleet.write_text(
        "mission: s.yaml\nvehicles:\n"
        '  - {id: 1, connection: "tcp:127.0.0.1:9", speed_mps: 25, max_bank_deg: 30,'
        " altitude_m: 100}\n"
    )
    rc, err = _run(["--fleet", str(fleet), "--log-dir", str(tmp_path / "log")], capsys)
    assert rc == 2 and len(err) == 1
    assert "planner, objective: unknown 'fastest'" in err[0]
    assert all(name in err[0] for name in OBJECTIVES)
    assert not (tmp_path / "log").exists()


def test_non_positive_duration_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], repo_root: Path
) -> None:
    rc, err = _run(
        ["--fleet", str(repo_root / "configs" / "fleet.yaml"), "--duration", "0"], capsys
    )
    assert rc == 2 and len(err) == 1 and "--duration" in err[0]


@pytest.mark.parametrize("value", ["0", "-1", "4", "two"])
def test_bad_min_vehicles_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], repo_root: Path, value: str
) -> None:
    fleet = repo_root / "configs" / "fleet.yaml"  # three vehicles
    argv = ["--fleet", str(fleet), "--min-vehicles", value, "--log-dir", str(tmp_path / "log")]
    rc, err = _run(argv, capsys)
    assert rc == 2 and len(err) == 1 and "--min-vehicles" in err[0]
    if value.lstrip("-").isdigit():
        assert "3 vehicles" in err[0] and value in err[0]
    assert not (tmp_path / "log").exists()  # rejected before anything was opened


def test_help_explains_start_up_and_hand_over(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert info.value.code == 0
    assert "--min-vehicles" in out and "retried" in out and "handed over" in out


@pytest.mark.parametrize(
    "name",
    ["fleet.yaml", "fleet.sitl.yaml", "fleet.compose.yaml", "fleet.px4.yaml", "fleet.mixed.yaml"],
)
def test_shipped_fleet_files_load(repo_root: Path, name: str) -> None:
    from link.config import load_fleet
    from planner.scenario import load_scenario

    fleet = load_fleet(repo_root / "configs" / name)
    scenario = load_scenario(fleet.mission)
    assert {v.id for v in fleet.vehicles} == {u.id for u in scenario.uavs}
    assert [v.mav_system_id for v in fleet.vehicles] == [1, 2, 3]
