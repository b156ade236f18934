"""planner.scenario: DESIGN §4 files load; bad files fail naming file, entry and field."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from planner.errors import ScenarioError
from planner.scenario import load_scenario, parse_scenario

BASE = """\
name: t
duration_s: 100
region: {x_min: 0, y_min: 0, x_max: 5000, y_max: 4000}
uavs:
  - {id: 1, x: 100, y: 100, heading_deg: 90, speed_mps: 25, max_bank_deg: 30}
  - {id: 2, x: 200, y: 100, heading_deg: 0, speed_mps: 25, max_bank_deg: 30}
targets:
  - {id: 1, x: 3000, y: 2000, radius_m: 300}
  - {id: 7, x: 4000, y: 1000, radius_m: 300, speed_mps: 4, heading_deg: 270, appears_s: 50}
forbidden:
  - {id: 3, x: 1500, y: 1500, radius_m: 400}
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "x.yaml"
    p.write_text(text)
    return p


def error_of(tmp_path: Path, text: str) -> ScenarioError:
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    assert str(p) in str(info.value)
    return info.value


def test_every_shipped_scenario_loads(scenarios_dir: Path) -> None:
    files = sorted(scenarios_dir.glob("scenario-*.yaml"))
    assert files
    for f in files:
        s = load_scenario(f)
        assert s.name and s.uavs and s.duration_s > 0


def test_defaults_and_conversions(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, BASE))
    assert s.step_s == 1.0 and s.origin is None and s.events == ()
    t1, t7 = s.targets
    assert (t7.speed_mps, t7.appears_s) == (4.0, 50.0)
    assert (t1.info, t1.tau_s, t1.speed_mps, t1.appears_s) == (1.0, 100.0, 0.0, 0.0)
    w = s.initial_world()
    assert w.t_s == 0.0
    # Compass 90 (east) is theta 0; compass 0 (north) is theta pi/2.
    assert math.isclose(w.vehicles[0].theta_rad, 0.0, abs_tol=1e-12)
    assert math.isclose(w.vehicles[1].theta_rad, math.pi / 2)
    # Heading 270 (west) for the moving target.
    assert math.isclose(abs(w.targets[1].theta_rad), math.pi)
    # The pop-up target is present but inactive at t = 0.
    assert [t.id for t in w.active_targets()] == [1]
    assert w.targets[1].active(50.0)
    assert w.zone_array.shape == (1, 3)


def test_unknown_key_names_entry_and_field(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("radius_m: 300}", "radius_m: 300, colour: red}", 1))
    assert (e.entry, e.field) == ("targets[0] (id 1)", "colour")
    assert "unknown key" in e.reason


def test_unknown_top_level_key(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE + "wind: 3\n")
    assert e.field == "wind" and "unknown key" in e.reason


def test_missing_required_key(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("speed_mps: 25, max_bank_deg: 30}", "speed_mps: 25}", 1))
    assert (e.entry, e.field) == ("uavs[0] (id 1)", "max_bank_deg")
    assert "missing" in e.reason


def test_missing_top_level_key(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("duration_s: 100\n", ""))
    assert e.field == "duration_s"


def test_negative_radius(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("radius_m: 400", "radius_m: -400"))
    assert (e.entry, e.field) == ("forbidden[0] (id 3)", "radius_m")


def test_duplicate_ids(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("{id: 2, x: 200", "{id: 1, x: 200"))
    assert (e.entry, e.field) == ("uavs[1] (id 1)", "id")
    assert "duplicate" in e.reason


def test_uav_inside_zone(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("{id: 2, x: 200, y: 100", "{id: 2, x: 1600, y: 1400"))
    assert str(e).endswith("uavs[1] (id 2), x: starts inside forbidden zone 3")


def test_target_inside_zone(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("x: 3000, y: 2000", "x: 1500, y: 1600"))
    assert e.entry == "targets[0] (id 1)" and "forbidden zone 3" in e.reason


def test_uav_outside_region(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("{id: 2, x: 200", "{id: 2, x: 9000"))
    assert (e.entry, e.field) == ("uavs[1] (id 2)", "x") and "outside the region" in e.reason


def test_yaml_syntax_error_names_line(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("region: {", "region: {{", 1))
    assert "YAML syntax error" in e.reason and "line" in e.entry


def test_not_a_mapping(tmp_path: Path) -> None:
    e = error_of(tmp_path, "- 1\n- 2\n")
    assert "mapping" in e.reason


def test_wrong_type(tmp_path: Path) -> None:
    e = error_of(
        tmp_path,
        BASE.replace("speed_mps: 25, max_bank_deg: 30}", "speed_mps: fast, max_bank_deg: 30}", 1),
    )
    assert (e.entry, e.field) == ("uavs[0] (id 1)", "speed_mps")


def test_lost_uav_must_exist(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE + "events:\n  - {t_s: 10, lose_uav: 9}\n")
    assert (e.entry, e.field) == ("events[0]", "lose_uav")


def test_events_sorted_by_time(tmp_path: Path) -> None:
    s = parse_scenario(BASE + "events:\n  - {t_s: 50, lose_uav: 2}\n  - {t_s: 10, lose_uav: 1}\n")
    assert [e.lose_uav for e in s.events] == [1, 2]


def test_missing_file() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("/nonexistent/s.yaml")
    assert "/nonexistent/s.yaml" in str(info.value) and "cannot read" in str(info.value)


def test_region_must_be_ordered(tmp_path: Path) -> None:
    e = error_of(tmp_path, BASE.replace("x_max: 5000", "x_max: -5"))
    assert e.entry == "region"


def test_scenario_is_frozen(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, BASE + "planner: {objective: gain}\n"))
    with pytest.raises(AttributeError):
        s.name = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        s.planner["objective"] = "paper"  # type: ignore[index]
    assert s.planner["objective"] == "gain"


def test_unknown_objective_names_the_valid_ones(tmp_path: Path) -> None:
    from planner.reward import OBJECTIVES

    e = error_of(tmp_path, BASE + "planner: {objective: fastest}\n")
    assert (e.entry, e.field) == ("planner", "objective")
    assert "'fastest'" in e.reason and all(name in e.reason for name in OBJECTIVES)
