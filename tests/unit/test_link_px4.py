"""The px4-plane strategy's pieces that need no autopilot: config, modes, parameter encoding."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from link.autopilots import STRATEGIES, Px4PlaneStrategy
from link.autopilots.px4_plane import HOLD, MANUAL, OFFBOARD, RTL, mode_name, px4_mode
from link.autopilots.px4_safety import (
    GF_ACTION_VALUES,
    NAV_DLL_ACT_VALUES,
    _int_to_raw,
    _raw_to_int,
)
from link.config import FenceAction, GuidanceMode, LongAction, load_fleet
from link.errors import AutopilotMismatch, ConfigError

FLEET = """
mission: s1.yaml
vehicles:
  - {id: 1, connection: "udpout:127.0.0.1:18570", system_id: 1, autopilot: px4-plane,
     speed_mps: 22, max_bank_deg: 45, altitude_m: 110, parameters: {FW_AIRSPD_TRIM: 22}}
  - {id: 2, connection: "tcp:127.0.0.1:5760", system_id: 2, autopilot: ardupilot-plane,
     speed_mps: 25, max_bank_deg: 30, altitude_m: 120}
"""


def _write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "s1.yaml").write_text("name: x\n")
    p = tmp_path / "fleet.yaml"
    p.write_text(text)
    return p


def test_a_mixed_fleet_loads_with_px4_parameters(tmp_path: Path) -> None:
    fleet = load_fleet(_write(tmp_path, FLEET))
    px4, ardu = fleet.vehicles
    assert (px4.autopilot, ardu.autopilot) == ("px4-plane", "ardupilot-plane")
    assert px4.parameters == {"FW_AIRSPD_TRIM": 22.0} and ardu.parameters == {}
    assert STRATEGIES["px4-plane"] is Px4PlaneStrategy
    assert fleet.failsafe.px4_hold is True


def test_px4_defaults_to_offboard_with_a_3_s_lookahead_and_ardupilot_to_heading(
    tmp_path: Path,
) -> None:
    px4, ardu = load_fleet(_write(tmp_path, FLEET)).vehicles
    assert (px4.guidance, px4.lookahead_s) == (GuidanceMode.OFFBOARD, 3.0)
    assert (ardu.guidance, ardu.lookahead_s) == (GuidanceMode.HEADING, 8.0)
    # Given values win, and a guidance's own look-ahead default follows the guidance.
    text = FLEET.replace("autopilot: px4-plane,", "autopilot: px4-plane, guidance: reposition,")
    px4, _ = load_fleet(_write(tmp_path, text)).vehicles
    assert (px4.guidance, px4.lookahead_s) == (GuidanceMode.REPOSITION, 8.0)
    text = FLEET.replace("autopilot: px4-plane,", "autopilot: px4-plane, lookahead_s: 5,")
    px4, _ = load_fleet(_write(tmp_path, text)).vehicles
    assert (px4.guidance, px4.lookahead_s) == (GuidanceMode.OFFBOARD, 5.0)


def test_offboard_guidance_on_an_ardupilot_vehicle_is_one_line_naming_the_field(
    tmp_path: Path,
) -> None:
    text = FLEET.replace("autopilot: ardupilot-plane,", "autopilot: ardupilot-plane, "
                         "guidance: offboard,")  # fmt: skip
    with pytest.raises(ConfigError) as info:
        load_fleet(_write(tmp_path, text))
    msg = str(info.value)
    assert info.value.field == "vehicles[1].guidance"
    assert "offboard is px4-plane only" in msg and "'ardupilot-plane'" in msg and "\n" not in msg


def test_unknown_autopilot_names_the_field_and_the_value_seen(tmp_path: Path) -> None:
    p = _write(tmp_path, FLEET.replace("autopilot: px4-plane", "autopilot: px4-copter"))
    with pytest.raises(ConfigError) as info:
        load_fleet(p)
    msg = str(info.value)
    assert info.value.field == "vehicles[0].autopilot"
    assert "'px4-copter'" in msg and "px4-plane" in msg and "\n" not in msg


def test_a_parameter_name_longer_than_mavlink_allows_is_refused(tmp_path: Path) -> None:
    p = _write(tmp_path, FLEET.replace("FW_AIRSPD_TRIM", "FW_AIRSPD_TRIM_TOO_LONG"))
    with pytest.raises(ConfigError) as info:
        load_fleet(p)
    assert info.value.field.startswith("vehicles[0].parameters")


def test_px4_custom_modes_pack_main_and_sub_mode() -> None:
    # What real PX4 SITL sends: 50593792 in Hold (main 4 AUTO, sub 3 LOITER), 65536 MANUAL.
    assert HOLD == 50593792 and MANUAL == 65536
    assert OFFBOARD == 6 << 16 and RTL == (4 << 16 | 5 << 24)
    assert px4_mode(4, 2) == 33816576  # AUTO_TAKEOFF, as seen on the binary
    assert mode_name(HOLD) == "HOLD" and mode_name(px4_mode(9, 9)) == "PX4:9/9"


@pytest.mark.parametrize("value", [0, 1, 2, 30, 80, 255, 100000])
def test_int32_parameters_travel_bytewise(value: int) -> None:
    raw = _int_to_raw(value)
    assert _raw_to_int(raw) == value
    if value:
        assert raw != float(value)  # PX4 does not send the value as a float


def test_every_fence_and_failsafe_action_has_a_px4_value() -> None:
    assert set(GF_ACTION_VALUES) == set(FenceAction)
    assert set(NAV_DLL_ACT_VALUES) == set(LongAction)
    assert NAV_DLL_ACT_VALUES[LongAction.RTL] == 2 and GF_ACTION_VALUES[FenceAction.RTL] == 3


def test_autopilot_mismatch_is_one_line_naming_vehicle_field_and_what_was_seen() -> None:
    err = AutopilotMismatch(1, "vehicles[0].autopilot", "px4-plane", 3)
    msg = str(err)
    assert "\n" not in msg and "vehicle 1" in msg and "vehicles[0].autopilot" in msg
    assert "autopilot 3 (ArduPilot)" in msg and not math.isnan(err.seen)


def _segment_clear(x0: float, y0: float, x: float, y: float, zones: list[tuple]) -> bool:
    return all(
        math.hypot(x0 + (x - x0) * k / 50 - zx, y0 + (y - y0) * k / 50 - zy) > zr
        for k in range(51)
        for zx, zy, zr in zones
    )


@pytest.mark.parametrize("bearing_deg", [0.0, 10.0, -15.0, 45.0])
def test_reposition_points_keep_the_line_to_them_out_of_every_zone(bearing_deg: float) -> None:
    """PX4 flies straight to the point and drops one inside its geofence."""
    from types import SimpleNamespace

    zones = [(0.0, 700.0, 300.0), (900.0, 200.0, 200.0)]
    hold_r = 60.0
    fake = SimpleNamespace(
        safety_plan=SimpleNamespace(zones_xyr=tuple(zones)),
        min_point_m=Px4PlaneStrategy.min_point_m,
        hold_radius_m=hold_r,
        hold_slack_m=Px4PlaneStrategy.hold_slack_m,
    )
    x, y = Px4PlaneStrategy._clear_point(fake, 0.0, 0.0, math.radians(bearing_deg), 500.0)  # type: ignore[arg-type]
    assert _segment_clear(0.0, 0.0, x, y, zones), (x, y)
    assert math.hypot(x, y) >= Px4PlaneStrategy.min_point_m - 1e-6
    # the data-link-loss Hold circles the last point at NAV_LOITER_RAD: clear of every zone
    for zx, zy, zr in zones:
        assert math.hypot(x - zx, y - zy) - zr >= hold_r + Px4PlaneStrategy.hold_slack_m, (x, y)
