"""The PX4 personality (`sitl_mock.px4`) on a controllable clock: exact timeouts and tables.

The wire-level behaviour is in tests/integration/test_mock_px4.py; here the link
is driven directly (a recording sink, a clock the test sets), so timeouts are
pinned to the physics step.
"""

from __future__ import annotations

import functools
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.geometry.geodesy import LocalFrame, Origin
from sitl_mock.cli import build_parser, config_from_args, main
from sitl_mock.faults import FaultPlan
from sitl_mock.params import ParamTable
from sitl_mock.protocol import Channel
from sitl_mock.px4 import (
    HOLD,
    MANUAL,
    OFFBOARD,
    RTL,
    TAKEOFF,
    Px4Link,
    Px4Mode,
    px4_params,
)
from sitl_mock.telemetry import GeoState
from sitl_mock.vehicle import MockVehicle, Spawn

HOME = Origin(47.397742, 8.545594, 489.0)


@functools.cache
def _frame() -> LocalFrame:
    """The mock's local frame around HOME (built once: a projection is costly)."""
    return LocalFrame(HOME)


STEP_S = 0.05


class _Clock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s


class _Recorder:
    def __init__(self) -> None:
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.msgs: list[Any] = []

    def send_bytes(self, data: bytes) -> None:
        self.msgs += self.parser.parse_buffer(data) or []

    def flush(self) -> None:
        pass

    def of(self, mtype: str) -> list[Any]:
        return [m for m in self.msgs if m.get_type() == mtype]


class _Rig:
    """One Px4Link with a recording channel and a GCS encoder to talk to it."""

    def __init__(self, airborne: bool = True) -> None:
        self.clock = _Clock()
        spawn = Spawn(1, 0.0, 0.0, 0.0, 22.0, 50.0, airborne=airborne)
        self.vehicle = MockVehicle(0, spawn, ParamTable())
        geo = GeoState(HOME.lat_deg, HOME.lon_deg, HOME.lat_deg, HOME.lon_deg, HOME.alt_m, 0.0)
        self.link = Px4Link(
            self.vehicle, _frame(), geo, FaultPlan(), self.clock, px4_params(1, 22.0, 50.0)
        )
        self.channel = Channel(1, 0, None)
        self.rec = _Recorder()
        self.channel.sinks.append(self.rec)
        self.link.channels.append(self.channel)
        self.gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self._decode = mav.MAVLink(None)

    def send(self, msg: Any) -> None:
        for decoded in self._decode.parse_buffer(msg.pack(self.gcs)) or []:
            self.link.receive(decoded, self.channel)

    def command(self, cmd: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mav.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        return int(self.rec.of("COMMAND_ACK")[-1].result)

    def setpoint(self) -> None:
        lat, lon = _frame().to_geodetic(1000.0, 0.0)
        self.send(
            mav.MAVLink_set_position_target_global_int_message(
                0,
                1,
                1,
                6,
                0b110111111000,
                round(float(lat) * 1e7),
                round(float(lon) * 1e7),
                100.0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        )

    def run_until(self, t_s: float, each: Any = None) -> None:
        while self.clock.t_s + STEP_S <= t_s + 1e-9:
            self.clock.t_s = round(self.clock.t_s + STEP_S, 6)
            if each is not None:
                each()
            self.link.check_safety()

    def set_param(self, name: str, value: int) -> None:
        wire = struct.unpack("<f", struct.pack("<i", value))[0]
        self.send(mav.MAVLink_param_set_message(1, 1, name.encode(), wire, 6))


def test_custom_mode_puts_main_mode_in_bits_16_to_23_and_sub_mode_in_24_to_31() -> None:
    assert HOLD.custom_mode == 0x03040000
    assert OFFBOARD.custom_mode == 0x00060000
    assert Px4Mode.from_custom(TAKEOFF.custom_mode) == TAKEOFF
    assert Px4Mode.from_custom(0x05040000) == RTL


def test_offboard_loss_acts_exactly_com_of_loss_t_after_the_last_setpoint() -> None:
    rig = _Rig()
    rig.run_until(1.0, rig.setpoint)
    assert rig.command(176, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
    assert rig.link.mode == OFFBOARD
    rig.run_until(2.0, rig.setpoint)
    last = rig.clock.t_s
    rig.run_until(last + 1.0)  # COM_OF_LOSS_T default 1 s: still fresh at exactly 1 s
    assert rig.link.mode == OFFBOARD
    rig.run_until(last + 1.0 + STEP_S)
    assert rig.link.mode == HOLD
    assert rig.link.failsafe
    assert any("offboard" in t.text for t in rig.rec.of("STATUSTEXT"))


@pytest.mark.parametrize(
    ("action", "expected"),
    [(0, HOLD), (1, HOLD), (2, HOLD), (3, RTL), (4, HOLD), (5, HOLD), (6, HOLD), (7, None)],
)
def test_com_obl_rc_act_without_manual_control(action: int, expected: Px4Mode | None) -> None:
    rig = _Rig()
    rig.set_param("COM_OBL_RC_ACT", action)
    assert rig.link.params["COM_OBL_RC_ACT"] == action
    rig.run_until(0.5, rig.setpoint)
    assert rig.command(176, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
    rig.run_until(2.0)
    if expected is None:
        assert not rig.vehicle.armed
    else:
        assert rig.link.mode == expected


def test_data_link_loss_acts_once_com_dl_loss_t_after_the_last_gcs_heartbeat() -> None:
    rig = _Rig()
    rig.set_param("NAV_DLL_ACT", 2)
    rig.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    # Heartbeats from a non-GCS (an onboard computer) do not count.
    rig.run_until(5.0)
    rig.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0, 3))
    rig.run_until(10.0)
    assert rig.link.mode == HOLD and not rig.link.link_lost
    rig.run_until(10.0 + STEP_S)
    assert rig.link.link_lost and rig.link.mode == RTL


def test_data_link_loss_with_nav_dll_act_0_only_reports() -> None:
    rig = _Rig()
    rig.send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    rig.run_until(11.0)
    assert rig.link.link_lost and rig.link.mode == HOLD and not rig.link.failsafe


def test_manual_modes_need_sticks_once_flying() -> None:
    flying = _Rig(airborne=True)
    assert flying.command(176, 1, 1, 0) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert flying.link.mode == HOLD
    grounded = _Rig(airborne=False)
    assert grounded.link.mode == MANUAL
    assert grounded.command(176, 1, 4, 3) == mav.MAV_RESULT_ACCEPTED
    assert grounded.command(176, 1, 1, 0) == mav.MAV_RESULT_ACCEPTED


def test_param_set_takes_the_four_bytes_in_the_parameters_own_type() -> None:
    rig = _Rig()
    # As PX4: an INT32 sent as a float 2.0 is stored as the float's bit pattern.
    rig.send(mav.MAVLink_param_set_message(1, 1, b"NAV_DLL_ACT", 2.0, 9))
    assert rig.link.params["NAV_DLL_ACT"] == 0x40000000
    rig.set_param("NAV_DLL_ACT", 2)
    assert rig.link.params["NAV_DLL_ACT"] == 2
    echo = rig.rec.of("PARAM_VALUE")[-1]
    assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 2


def test_px4_parameters_reach_the_vehicle_model() -> None:
    rig = _Rig()
    rig.send(mav.MAVLink_param_set_message(1, 1, b"NAV_LOITER_RAD", 120.0, 9))
    rig.send(mav.MAVLink_param_set_message(1, 1, b"FW_R_LIM", 35.0, 9))
    assert rig.vehicle.params["WP_LOITER_RAD"] == 120
    assert rig.vehicle.params["ROLL_LIMIT_DEG"] == pytest.approx(35.0)


def test_cli_px4_defaults_and_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    cfg = config_from_args(build_parser().parse_args(["--autopilot", "px4", "--vehicles", "2"]))
    assert (cfg.autopilot, cfg.base_port, cfg.api_port) == ("px4", 18570, None)
    assert cfg.spawns[0].max_bank_deg == 50.0
    ardu = config_from_args(build_parser().parse_args(["--vehicles", "2"]))
    assert (ardu.autopilot, ardu.base_port, ardu.spawns[0].max_bank_deg) == ("ardupilot", 5760, 45)
    assert main(["--vehicles", "1", "--api-port", "14540"]) == 2
    assert "--api-port needs --autopilot px4" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--vehicles", "1", "--autopilot", "inav"])
    assert exc.value.code == 2
