"""ArduPlane strategy message contents and fallbacks, against a scripted fake autopilot."""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import Any

import pytest

from link.autopilots import ArduPlaneStrategy, Guidance, make_strategy
from link.codec import CodecStats, Decoder, Encoder, dialect
from link.commands import MavCmd, MavResult
from link.config import FailsafeConfig, FenceConfig, VehicleConfig
from link.geo import GeoFrame, Origin
from link.safety import SafetyPlan
from link.vehicle import Vehicle
from planner.units import G_MPS2

FRAME = GeoFrame(Origin(39.9, 32.8, 900.0))


class ScriptedAutopilot:
    """A MavConnection stand-in: ACKs every command with `results.get(cmd, ACCEPTED)`."""

    system_id = 255

    def __init__(self, results: dict[int, int]) -> None:
        self.results = results
        self.gcs = Encoder(255, 190)
        self.veh = Encoder(1, 1)
        self.dec = Decoder(CodecStats())
        self.sent: list[Any] = []
        self.sink: Any = None

    @property
    def mav(self) -> Any:
        return self.gcs.mav

    def attach(self, system_id: int, sink: Any) -> None:
        self.sink = sink

    def feed(self, msg: Any) -> None:
        for m in self.dec.decode(self.veh.encode(msg)):
            self.sink(m)

    def send(self, msg: Any, system_id: int | None = None) -> None:
        self.gcs.encode(msg)
        self.sent.append(msg)
        if msg.get_type() in ("COMMAND_INT", "COMMAND_LONG"):
            result = self.results.get(msg.command, MavResult.ACCEPTED)
            self.feed(self.veh.mav.command_ack_encode(msg.command, result, 0, 0, 255, 190))


def setup(results: dict[int, int], **cfg: Any) -> tuple[ScriptedAutopilot, ArduPlaneStrategy]:
    ap_conn = ScriptedAutopilot(results)
    v = Vehicle(1, ap_conn, FRAME, command_timeout_s=0.05, command_retries=1)
    lat, lon = FRAME.to_geodetic(1000.0, 2000.0)
    ap_conn.feed(
        ap_conn.veh.mav.global_position_int_encode(
            1000, round(lat * 1e7), round(lon * 1e7), 1_050_000, 150_000, 2200, 0, 0, 0
        )
    )
    base: dict[str, Any] = {"id": 1, "connection": "tcp:127.0.0.1:5760", "speed_mps": 22.0}
    base |= {"max_bank_deg": 30.0, "altitude_m": 150.0} | cfg
    strat = make_strategy(VehicleConfig.model_validate(base), v)
    assert isinstance(strat, ArduPlaneStrategy)
    return ap_conn, strat


def commands(conn: ScriptedAutopilot) -> list[Any]:
    return [m for m in conn.sent if m.get_type() in ("COMMAND_INT", "COMMAND_LONG")]


async def test_course_command_is_43002_cog_with_the_bank_derived_lateral_acceleration() -> None:
    conn, ap = setup({})
    await ap.command_course(-90.0)
    (cmd,) = commands(conn)
    assert cmd.get_type() == "COMMAND_INT" and cmd.command == MavCmd.GUIDED_CHANGE_HEADING
    assert cmd.param1 == 0.0 and cmd.param2 == pytest.approx(270.0)
    assert cmd.param3 == pytest.approx(G_MPS2 * math.tan(math.radians(30.0)), rel=1e-6)


async def test_unsupported_heading_falls_back_to_a_reposition_point_ahead_on_the_course() -> None:
    conn, ap = setup({MavCmd.GUIDED_CHANGE_HEADING: MavResult.UNSUPPORTED}, lookahead_s=10.0)
    await ap.command_course(90.0)
    await ap.command_course(90.0)
    sent = [c.command for c in commands(conn)]
    assert sent == [MavCmd.GUIDED_CHANGE_HEADING, MavCmd.DO_REPOSITION, MavCmd.DO_REPOSITION]
    rep = commands(conn)[-1]
    x, y = FRAME.to_local(rep.x / 1e7, rep.y / 1e7)
    assert x == pytest.approx(1000.0 + 220.0, abs=1.0) and y == pytest.approx(2000.0, abs=1.0)
    assert rep.z == 150.0 and int(rep.param2) & 1 == 0  # never grabs GUIDED by itself


async def test_reposition_guidance_uses_the_given_lookahead_point() -> None:
    conn, ap = setup({}, guidance="reposition")
    await ap.guide(Guidance(course_deg=0.0, lookahead_xy_m=(-500.0, 700.0)))
    (rep,) = commands(conn)
    assert rep.command == MavCmd.DO_REPOSITION and rep.frame == 3
    x, y = FRAME.to_local(rep.x / 1e7, rep.y / 1e7)
    assert (x, y) == (pytest.approx(-500.0, abs=0.05), pytest.approx(700.0, abs=0.05))


async def test_guided_targets_fall_back_to_do_change_speed_and_altitude() -> None:
    conn, ap = setup(
        {
            MavCmd.GUIDED_CHANGE_SPEED: MavResult.UNSUPPORTED,
            MavCmd.GUIDED_CHANGE_ALTITUDE: MavResult.UNSUPPORTED,
        }
    )
    await ap._apply_guided_targets()
    sent = [(c.command, c.get_type()) for c in commands(conn)]
    assert sent == [
        (MavCmd.GUIDED_CHANGE_SPEED, "COMMAND_INT"),
        (MavCmd.DO_CHANGE_SPEED, "COMMAND_LONG"),
        (MavCmd.GUIDED_CHANGE_ALTITUDE, "COMMAND_INT"),
        (MavCmd.DO_CHANGE_ALTITUDE, "COMMAND_LONG"),
    ]
    alt = commands(conn)[2]
    # ArduPlane: altitude in z (COMMAND_INT), climb rate param3 = 0 ("as fast as it can").
    assert alt.z == 150.0 and alt.param3 == 0.0 and alt.frame == 3
    assert commands(conn)[1].param2 == 22.0 and commands(conn)[3].param1 == 150.0


async def test_shutdown_sends_the_configured_exit_mode() -> None:
    for on_exit, mode in (("loiter", 12), ("rtl", 11)):
        conn, ap = setup({}, on_exit=on_exit)
        await ap.shutdown()
        (cmd,) = commands(conn)
        assert cmd.command == MavCmd.DO_SET_MODE and cmd.param2 == mode
        assert cmd.param1 == dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


async def test_loiter_exit_holds_the_given_zone_clear_circle_not_loiter_mode() -> None:
    from planner.geometry.loiter import LoiterCircle

    conn, ap = setup({}, on_exit="loiter")
    await ap.shutdown(LoiterCircle(1000.0, 2180.0, 180.0, ccw=True))
    cmds = commands(conn)
    assert all(c.command != MavCmd.DO_SET_MODE or c.param2 != 12 for c in cmds)  # no LOITER
    (rep,) = [c for c in cmds if c.command == MavCmd.DO_REPOSITION]
    assert rep.param3 == 180.0 and rep.param4 == 1.0  # radius, counter-clockwise
    lat, lon = FRAME.to_geodetic(1000.0, 2180.0)
    assert abs(rep.x - round(float(lat) * 1e7)) <= 1 and abs(rep.y - round(float(lon) * 1e7)) <= 1


async def test_loiter_exit_falls_back_to_loiter_mode_when_the_reposition_is_refused() -> None:
    from planner.geometry.loiter import LoiterCircle

    conn, ap = setup({MavCmd.DO_REPOSITION: MavResult.DENIED}, on_exit="loiter")
    await ap.shutdown(LoiterCircle(1000.0, 2180.0, 180.0, ccw=False))
    assert commands(conn)[-1].command == MavCmd.DO_SET_MODE and commands(conn)[-1].param2 == 12


class SilentFirstAutopilot(ScriptedAutopilot):
    """Loses the ACK of the first command (a lossy link), ACKs the rest."""

    def send(self, msg: Any, system_id: int | None = None) -> None:
        if not any(m.get_type() == "COMMAND_INT" for m in self.sent):
            self.gcs.encode(msg)
            self.sent.append(msg)
            return
        super().send(msg, system_id)


async def test_newer_guidance_is_sent_at_once_while_an_older_one_waits_for_its_ack() -> None:
    conn = SilentFirstAutopilot({})
    v = Vehicle(1, conn, FRAME, command_timeout_s=30.0, command_retries=1)
    cfg = {"id": 1, "connection": "tcp:127.0.0.1:5760", "speed_mps": 22.0}
    cfg |= {"max_bank_deg": 30.0, "altitude_m": 150.0}
    ap = make_strategy(VehicleConfig.model_validate(cfg), v)
    loop = asyncio.create_task(ap._steer_loop())
    try:
        ap.request(Guidance(course_deg=10.0))
        await asyncio.sleep(0.05)  # sent; its ACK never comes, a resend is 30 s away
        ap.request(Guidance(course_deg=200.0))
        for _ in range(100):
            if len(commands(conn)) >= 2:
                break
            await asyncio.sleep(0.01)
        courses = [round(c.param2) for c in commands(conn)]
        assert courses == [10, 200]  # the newer course went out without waiting 30 s
        assert ap.last_guidance == Guidance(course_deg=200.0)
    finally:
        loop.cancel()
        await asyncio.gather(loop, return_exceptions=True)


def _zones(*xyr: tuple[float, float, float]) -> SafetyPlan:
    return SafetyPlan(FenceConfig(), FailsafeConfig(), (), 255, tuple(xyr))


async def _calibration_command(conn: ScriptedAutopilot, ap: ArduPlaneStrategy) -> Any:
    """The one command a calibration turn starts with (the turn itself, never flown here,
    is cancelled)."""
    turn = asyncio.ensure_future(ap._calibrate())
    await asyncio.sleep(0.1)
    turn.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await turn
    (cmd,) = commands(conn)
    return cmd


async def test_calibration_turn_goes_left_where_the_right_one_would_near_a_zone() -> None:
    conn, ap = setup({})
    assert ap.vehicle.state.course_deg == pytest.approx(0.0)  # north, at (1000, 2000)
    ap.configure_safety(_zones((1250.0, 2200.0, 80.0)))  # ahead and to the right
    cmd = await _calibration_command(conn, ap)
    assert cmd.command == MavCmd.GUIDED_CHANGE_HEADING and cmd.param2 == pytest.approx(270.0)


async def test_calibration_turn_to_the_right_where_it_keeps_clear() -> None:
    conn, ap = setup({})
    ap.configure_safety(_zones((-250.0 + 1000.0, 2200.0, 80.0)))  # to the left only
    cmd = await _calibration_command(conn, ap)
    assert cmd.param2 == pytest.approx(90.0)


async def test_no_calibration_turn_between_zones_on_both_sides() -> None:
    conn, ap = setup({})
    ap.configure_safety(_zones((1250.0, 2200.0, 80.0), (750.0, 2200.0, 80.0)))
    await asyncio.wait_for(ap._calibrate(), 1.0)
    assert commands(conn) == [] and ap.measured_turn is None
    assert [s.step for s in ap._steps] == ["calibration-skipped"]
    # the planner keeps the radius predicted for the airframe
    assert ap.planner_turn_radius_m == pytest.approx(ap.config.planner_turn_radius_m(None))
