"""link.config: fleet.yaml validation with one-line errors that name the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from link.config import GuidanceMode, OnExit, load_fleet
from link.errors import ConfigError, LinkError
from link.turning import predicted_turn_radius_m
from planner.units import min_turn_radius_m

GOOD = """
mission: scen/s1.yaml
origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}
gcs: {system_id: 255, heartbeat_timeout_s: 3.0, signing_key_hex: null}
vehicles:
  - {id: 1, connection: "tcp:127.0.0.1:5760", autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 150}
  - {id: 2, connection: "udpin:0.0.0.0:14550", speed_mps: 22, max_bank_deg: 35,
     altitude_m: 120, guidance: reposition, on_exit: rtl, turn_radius_m: 180}
  - {id: 3, connection: "udpin:0.0.0.0:14550", system_id: 13, speed_mps: 22,
     max_bank_deg: 35, altitude_m: 120}
"""


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "scen").mkdir(exist_ok=True)
    (tmp_path / "scen" / "s1.yaml").write_text("name: x\n")
    p = tmp_path / "fleet.yaml"
    p.write_text(text)
    return p


def test_good_fleet_loads_with_paths_relative_to_the_fleet_file(tmp_path: Path) -> None:
    fleet = load_fleet(write(tmp_path, GOOD))
    assert fleet.mission == (tmp_path / "scen" / "s1.yaml").resolve()
    assert fleet.origin is not None and fleet.origin.alt_m == 900
    v1, v2, v3 = fleet.vehicles
    assert v1.guidance is GuidanceMode.HEADING and v1.on_exit is OnExit.LOITER
    assert v2.guidance is GuidanceMode.REPOSITION and v2.on_exit is OnExit.RTL
    assert (v1.mav_system_id, v3.mav_system_id) == (1, 13)
    assert fleet.signing_key_for(v1) is None


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("speed_mps: 25,", "speed_mps: 25, colour: red,", "vehicles[0].colour"),
        ("speed_mps: 25,", "speed_mps: -3,", "vehicles[0].speed_mps"),
        ('"tcp:127.0.0.1:5760"', '"carrier-pigeon"', "vehicles[0].connection"),
        ("signing_key_hex: null", "signing_key_hex: abc", "gcs.signing_key_hex"),
        ("heartbeat_timeout_s: 3.0", "heartbeat_timeout_s: 0", "gcs.heartbeat_timeout_s"),
        ("autopilot: ardupilot-plane", "autopilot: betaflight", "vehicles[0].autopilot"),
        ("system_id: 13", "system_id: 2", "vehicles[2].system_id"),
        ("{id: 3,", "{id: 2,", "vehicles[2].id"),
        ("mission: scen/s1.yaml", "mission: nowhere.yaml", "mission"),
    ],
)
def test_bad_fields_give_one_line_errors_naming_the_field(
    tmp_path: Path, old: str, new: str, field: str
) -> None:
    assert old in GOOD
    p = write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ConfigError) as info:
        load_fleet(p)
    err = info.value
    assert isinstance(err, LinkError)
    assert err.field == field
    assert "\n" not in str(err) and str(p) in str(err) and field in str(err)


def test_vehicles_sharing_a_connection_must_share_a_key(tmp_path: Path) -> None:
    text = GOOD.replace(
        "max_bank_deg: 35, altitude_m: 120}",
        f'max_bank_deg: 35, altitude_m: 120, signing_key_hex: "{"ab" * 32}"}}',
        1,
    )
    with pytest.raises(ConfigError, match="share one signing key"):
        load_fleet(write(tmp_path, text))


def test_not_yaml_and_missing_file_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_fleet(tmp_path / "absent.yaml")
    with pytest.raises(ConfigError, match="YAML"):
        load_fleet(write(tmp_path, "vehicles: [\n"))


def test_planner_turn_radius_prefers_measured_then_configured_then_the_arduplane_model(
    tmp_path: Path,
) -> None:
    v1, v2, _ = load_fleet(write(tmp_path, GOOD)).vehicles
    assert v2.planner_turn_radius_m(None) == 180.0
    assert v2.planner_turn_radius_m(240.0) == 240.0
    # a measurement tighter than the bank limit allows is wrong: the next source decides
    assert v2.planner_turn_radius_m(0.5 * v2.ideal_turn_radius_m()) == 180.0
    model_r = v1.planner_turn_radius_m(None)
    assert model_r == pytest.approx(predicted_turn_radius_m(25.0, 30.0))
    # Never the ideal Dubins radius at the bank limit: real ArduPlane cannot fly it.
    assert model_r > 1.3 * float(min_turn_radius_m(25.0, 30.0))
    eff = v1.model_copy(update={"effective_bank_deg": 20.0})
    assert eff.planner_turn_radius_m(None) == pytest.approx(float(min_turn_radius_m(25.0, 20.0)))
