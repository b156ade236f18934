"""Turning and loitering as a client sees them: GUIDED course changes and DO_REPOSITION loiters.

The measured reference (real ArduPlane SITL, plane model, 23.5 m/s demanded,
MAV_CMD_GUIDED_CHANGE_HEADING with param3 = g tan(bank), time to within 5 deg of the new
course, median of 3 runs on 18 Dec 2026): 20 deg 17.0 s, 30 deg 13.1 s, 45 deg 11.1 s,
65 deg 9.1 s. Times here are simulated (time_boot_ms), so load does not matter.
"""

from __future__ import annotations

import itertools
import math

import pytest
from guided_turns import turn_times

from planner.geometry.geodesy import LocalFrame, Origin
from planner.units import G_MPS2

pytestmark = pytest.mark.integration

SPEED = 23.5
MEASURED_S = {20.0: 17.0, 30.0: 13.1, 45.0: 11.1, 65.0: 9.1}
TOLERANCE = {20.0: 0.05, 30.0: 0.05, 45.0: 0.05, 65.0: 0.15}
"""The mock's model is fitted at 20-45 deg (docs/sitl.md); at 65 deg it turns 1.2 s slower."""
SITL_HOME = Origin(-35.363261, 149.165230, 584.0)
GPI = 33  # GLOBAL_POSITION_INT


def _turn_times(mock, mav_client, extra: list[str]) -> dict[float, float]:
    args = ["--vehicles", "1", "--airborne", "--speed", str(SPEED), "--max-bank", "70"]
    proc = mock([*args, "--speedup", "30", *extra], trace=False)
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    assert c.message_interval(GPI, 20).result == 0
    assert c.set_mode(15).result == 0
    return turn_times(c, list(MEASURED_S), stream_hz=20.0)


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
        assert t == pytest.approx(MEASURED_S[bank], rel=TOLERANCE[bank]), (bank, times)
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
