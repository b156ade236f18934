"""Timing a GUIDED 90° course change as a MAVLink client sees it (mock and real SITL alike).

Times are on the vehicle clock (time_boot_ms), so host load does not enter them.
`client` is a `conftest.MavClient` in GUIDED flight with GLOBAL_POSITION_INT streaming.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.units import G_MPS2

CHANGE_HEADING = 43002  # MAV_CMD_GUIDED_CHANGE_HEADING


def angdiff(a: float, b: float) -> float:
    """|a - b| on the compass, degrees in [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def hold_course(client: Any, course: float, settle_s: float = 6.0, bank_deg: float = 45.0) -> None:
    """Command a course and wait (vehicle time) until it has flown straight for `settle_s`."""
    limit = G_MPS2 * math.tan(math.radians(bank_deg))
    assert client.command_int(CHANGE_HEADING, 0, course, limit).result == 0
    steady_since = None
    for _ in range(20_000):
        m = client.recv("GLOBAL_POSITION_INT", timeout_s=10)
        if angdiff(m.hdg / 100.0, course) < 0.5:
            steady_since = m.time_boot_ms if steady_since is None else steady_since
            if m.time_boot_ms - steady_since >= settle_s * 1000:
                return
        else:
            steady_since = None
    raise AssertionError(f"never settled on course {course}")


def time_90_deg_turn(client: Any, course: float, bank_deg: float, stream_hz: float) -> float:
    """Vehicle seconds from the heading command to within 5° of course + 90.

    The command's vehicle time is bracketed without depending on link latency: the
    vehicle handles it just before it sends the COMMAND_ACK, and the first
    GLOBAL_POSITION_INT after the ACK in the (ordered) TCP stream is stamped within one
    stream interval after that (half of it is taken off).
    """
    new = (course + 90.0) % 360.0
    client.drain()
    client.send(
        mav.MAVLink_command_int_message(
            client.target_system, 1, 0, CHANGE_HEADING, 0, 0, 0, new,
            G_MPS2 * math.tan(math.radians(bank_deg)), 0, 0, 0, 0,
        )
    )  # fmt: skip
    t_cmd_ms = None
    acked = False
    for m in client.messages(timeout_s=120):
        if m.get_type() == "COMMAND_ACK" and m.command == CHANGE_HEADING:
            assert m.result == 0
            acked = True
        elif m.get_type() == "GLOBAL_POSITION_INT" and acked:
            if t_cmd_ms is None:
                t_cmd_ms = m.time_boot_ms - 500.0 / stream_hz
            if angdiff(m.hdg / 100.0, new) <= 5.0:
                return (m.time_boot_ms - t_cmd_ms) / 1000.0
    raise AssertionError("unreachable")


def turn_times(client: Any, banks_deg: list[float], stream_hz: float) -> dict[float, float]:
    """Bank limit -> 90° turn time, turning right by 90° from north, one bank after another."""
    course, times = 0.0, {}
    for bank in banks_deg:
        hold_course(client, course)
        times[bank] = time_90_deg_turn(client, course, bank, stream_hz)
        course = (course + 90.0) % 360.0
    return times


def take_off_into_guided(client: Any, inst: Any, speed_mps: float, stream_hz: float) -> None:
    """Real SITL (`inst`, an arduplane_sitl.SitlInstance) from the ground into GUIDED.

    TAKEOFF mode and arm, retried until the pre-arm checks pass (GPS and EKF need
    20-30 vehicle-s after boot); climb to 40 m; GUIDED; airspeed `speed_mps`;
    GLOBAL_POSITION_INT at `stream_hz` on the client's link.
    """
    client.wait_heartbeat(30.0)
    inst.truth.wait_for(lambda r: bool(r), 120.0, "a GPS position")
    for _ in range(120):
        assert client.set_mode(13).result == 0  # TAKEOFF
        if client.command_long(400, 1).result == 0:  # MAV_CMD_COMPONENT_ARM_DISARM
            break
        n = len(inst.truth.rows())
        inst.truth.wait_for(lambda r, n=n: len(r) > n + 4, 30.0, "1 vehicle-s more")
    else:
        raise AssertionError(f"never armed: {inst.output()[-500:]}")
    inst.truth.wait_for(lambda r: r[-1]["uavs"][0]["alt_m"] > 40.0, 120.0, "climbed to 40 m")
    assert client.set_mode(15).result == 0  # GUIDED
    assert client.command_int(43000, 0, speed_mps, 0).result == 0  # GUIDED_CHANGE_SPEED
    assert client.message_interval(33, stream_hz).result == 0  # GLOBAL_POSITION_INT
