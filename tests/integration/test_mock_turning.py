"""Turning and loitering as a client sees them: GUIDED course changes and DO_REPOSITION loiters.

The measured reference (real ArduPlane SITL, plane model, ~23.5 m/s, MAV_CMD_GUIDED_CHANGE_HEADING
with param3 = g tan(bank), time to within 5 deg of the new course): 20 deg 16 s, 30 deg 13 s,
45 deg 11 s, 65 deg 8-9 s. Times here are simulated (time_boot_ms), so load does not matter.
"""

from __future__ import annotations

import itertools
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.geodesy import LocalFrame, Origin
from planner.units import G_MPS2

pytestmark = pytest.mark.integration

SPEED = 23.5
MEASURED_S = {20.0: 16.0, 30.0: 13.0, 45.0: 11.0, 65.0: 8.5}
SITL_HOME = Origin(-35.363261, 149.165230, 584.0)
GPI = 33  # GLOBAL_POSITION_INT


def _angdiff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _hold_course(c, course: float, settle_s: float = 6.0) -> None:
    """Command a course and wait (in simulated time) until flown straight for `settle_s`."""
    assert c.command_int(43002, 0, course, G_MPS2 * math.tan(math.radians(45))).result == 0
    steady_since = None
    for _ in range(20_000):
        m = c.recv("GLOBAL_POSITION_INT", timeout_s=10)
        if _angdiff(m.hdg / 100.0, course) < 0.5:
            steady_since = m.time_boot_ms if steady_since is None else steady_since
            if m.time_boot_ms - steady_since >= settle_s * 1000:
                return
        else:
            steady_since = None
    raise AssertionError(f"never settled on course {course}")


def _time_90_deg_turn(c, course: float, bank_deg: float) -> float:
    """Simulated seconds from the heading command to within 5 deg of course + 90.

    The command's simulated time is bracketed without depending on link latency: the
    vehicle handles it just before it sends the COMMAND_ACK, and the first
    GLOBAL_POSITION_INT after the ACK in the (ordered) TCP stream is stamped within one
    stream interval (50 ms) after that.
    """
    new = (course + 90.0) % 360.0
    c.drain()
    c.send(
        mav.MAVLink_command_int_message(
            c.target_system, 1, 0, 43002, 0, 0, 0, new,
            G_MPS2 * math.tan(math.radians(bank_deg)), 0, 0, 0, 0,
        )
    )  # fmt: skip
    t_cmd_ms = None
    acked = False
    for m in c.messages(timeout_s=60):
        if m.get_type() == "COMMAND_ACK" and m.command == 43002:
            assert m.result == 0
            acked = True
        elif m.get_type() == "GLOBAL_POSITION_INT" and acked:
            if t_cmd_ms is None:
                t_cmd_ms = m.time_boot_ms - 25
            if _angdiff(m.hdg / 100.0, new) <= 5.0:
                return (m.time_boot_ms - t_cmd_ms) / 1000.0
    raise AssertionError("unreachable")


def _turn_times(mock, mav_client, extra: list[str]) -> dict[float, float]:
    args = ["--vehicles", "1", "--airborne", "--speed", str(SPEED), "--max-bank", "70"]
    proc = mock([*args, "--speedup", "30", *extra], trace=False)
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    assert c.message_interval(GPI, 20).result == 0
    assert c.set_mode(15).result == 0
    course, times = 0.0, {}
    for bank in MEASURED_S:
        _hold_course(c, course)
        times[bank] = _time_90_deg_turn(c, course, bank)
        course = (course + 90.0) % 360.0
    return times


def test_guided_90_degree_turn_takes_the_ideal_time_under_ideal_kinematics(
    mock, mav_client
) -> None:
    times = _turn_times(mock, mav_client, ["--ideal-kinematics"])
    for bank, t in times.items():
        omega = G_MPS2 * math.tan(math.radians(bank)) / SPEED
        assert t == pytest.approx(math.radians(85.0) / omega, rel=0.10), (bank, times)


def test_guided_90_degree_turn_takes_arduplane_sitl_times_by_default(mock, mav_client) -> None:
    times = _turn_times(mock, mav_client, [])
    for bank, t in times.items():
        assert t == pytest.approx(MEASURED_S[bank], rel=0.30), (bank, times)
    # and it is clearly slower than an ideal Dubins turn, as real aircraft are
    ideal_45 = math.radians(85.0) / (G_MPS2 * math.tan(math.radians(45.0)) / SPEED)
    assert times[45.0] > 1.5 * ideal_45


def _circle_stats(points: list[tuple[float, float]], cx: float, cy: float) -> tuple[float, float]:
    """(mean distance from the centre, signed swept angle in radians: + = CCW)."""
    d = [math.hypot(x - cx, y - cy) for x, y in points]
    swept = 0.0
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        a0, a1 = math.atan2(y0 - cy, x0 - cx), math.atan2(y1 - cy, x1 - cx)
        swept += (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
    return sum(d) / len(d), swept


def test_do_reposition_ends_in_a_loiter_of_the_requested_radius(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--airborne", "--speed", "22", "--speedup", "50"])
    frame = LocalFrame(SITL_HOME)
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    cx, cy = 800.0, 1500.0
    lat, lon = frame.to_geodetic(cx, cy)
    x, y = round(float(lat) * 1e7), round(float(lon) * 1e7)
    # Outside GUIDED and without MAV_DO_REPOSITION_FLAGS_CHANGE_MODE: FAILED, as ArduPlane.
    assert c.command_int(192, -1, 0, 250, 0, frame=6, x=x, y=y, z=120).result == 4
    # With the flag: accepted, the vehicle switches to GUIDED and loiters there (CW).
    assert c.command_int(192, -1, 1, 250, 0, frame=6, x=x, y=y, z=120).result == 0
    assert c.recv("HEARTBEAT", lambda hb: hb.custom_mode == 15).custom_mode == 15
    t0 = proc.trace()[-1]["t"]
    lines = proc.trace_until(t0 + 200)
    pts = [(u["x"], u["y"]) for ln in lines if ln["t"] >= t0 + 120 for u in ln["uavs"]]
    radius, swept = _circle_stats(pts, cx, cy)
    assert radius == pytest.approx(250.0, rel=0.05)
    assert swept < -math.pi  # clockwise, more than half a lap in 80 s
    assert lines[-1]["uavs"][0]["alt_m"] == pytest.approx(120.0, abs=2.0)

    # param4 != 0 asks for a counter-clockwise loiter; GUIDED already, so no flag needed.
    assert c.command_int(192, -1, 0, 150, 1, frame=6, x=x, y=y, z=120).result == 0
    t1 = lines[-1]["t"]
    lines = proc.trace_until(t1 + 160)
    pts = [(u["x"], u["y"]) for ln in lines if ln["t"] >= t1 + 100 for u in ln["uavs"]]
    radius, swept = _circle_stats(pts, cx, cy)
    assert radius == pytest.approx(150.0, rel=0.05)
    assert swept > math.pi
