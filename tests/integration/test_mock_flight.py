"""Flying a mock ArduPlane as a GCS would: takeoff, parameters with effects, rates, the clock."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from planner.geometry.geodesy import LocalFrame, Origin
from planner.kinematics import ArduPlaneLike
from sitl_mock.vehicle import ARDUPLANE_SITL_AIRFRAME, LOITER_SLACK

pytestmark = pytest.mark.integration

SITL_HOME = Origin(-35.363261, 149.165230, 584.0)


def test_takeoff_mode_climbs_to_tkoff_alt_then_loiters_ahead(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--speedup", "40", "--trace-interval", "0.5"])
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    assert c.recv("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    # Armed in MANUAL on the ground nothing happens; TAKEOFF mode launches it.
    assert c.set_mode(13).result == 0
    assert c.command_long(400, 1).result == 0
    c.recv("EXTENDED_SYS_STATE", lambda m: m.landed_state == mav.MAV_LANDED_STATE_TAKEOFF, 20)
    c.recv("EXTENDED_SYS_STATE", lambda m: m.landed_state == mav.MAV_LANDED_STATE_IN_AIR, 20)
    c.drain()
    gpi = c.recv("GLOBAL_POSITION_INT")
    assert gpi.relative_alt / 1000 == pytest.approx(50.0, abs=3.0)  # TKOFF_ALT
    t0 = proc.trace()[-1]["t"]
    lines = proc.trace_until(t0 + 150)
    # Loiter around the point TKOFF_DIST (200 m) north of the launch point (heading 0).
    pts = [(u["x"], u["y"]) for ln in lines if ln["t"] > t0 + 60 for u in ln["uavs"]]
    dist = [math.hypot(x - 0.0, y - 200.0) for x, y in pts]
    assert sum(dist) / len(dist) == pytest.approx(_loiter_flown_m(22.0, 45.0), rel=0.15)
    assert max(abs(u["alt_m"] - 50.0) for ln in lines[-20:] for u in ln["uavs"]) < 1.0
    assert c.recv("HEARTBEAT").custom_mode == 13  # ArduPlane stays in TAKEOFF, loitering


def test_roll_limit_deg_bounds_the_bank_of_a_guided_turn(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--airborne", "--speedup", "20"], trace=False)
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    c.send(mav.MAVLink_param_set_message(1, 1, b"ROLL_LIMIT_DEG", 15.0, 9))
    assert c.recv("PARAM_VALUE", lambda p: p.param_id == "ROLL_LIMIT_DEG").param_value == 15.0
    assert c.message_interval(mav.MAVLINK_MSG_ID_ATTITUDE, 20).result == 0
    assert c.set_mode(15).result == 0
    # Ask for a 60-degree-bank turn: the vehicle may only bank ROLL_LIMIT_DEG.
    assert c.command_int(43002, 0, 180, 9.80665 * math.tan(math.radians(60))).result == 0
    rolls = [abs(math.degrees(m.roll)) for m in c.collect(1.5) if m.get_type() == "ATTITUDE"]
    assert len(rolls) > 100
    assert 14.0 < max(rolls) <= 15.0 + 1e-3


def test_message_intervals_and_data_streams_set_the_rates(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--speedup", "20"], trace=False)
    c = mav_client(proc.port(0))
    c.wait_heartbeat()

    def rate_hz(mtype: str) -> float:
        c.drain()
        stamps = [m.time_boot_ms for m in c.collect(1.0) if m.get_type() == mtype]
        return 1000.0 * (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 2 else 0.0

    assert rate_hz("GLOBAL_POSITION_INT") == pytest.approx(4.0, rel=0.15)  # default
    assert c.message_interval(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10).result == 0
    assert rate_hz("GLOBAL_POSITION_INT") == pytest.approx(10.0, rel=0.15)
    assert c.command_long(511, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1).result == 0
    assert rate_hz("GLOBAL_POSITION_INT") == 0.0
    ack = c.command_long(510, mav.MAVLINK_MSG_ID_ATTITUDE)
    assert ack.result == 0 and c.recv("MESSAGE_INTERVAL").interval_us == 250_000
    # REQUEST_DATA_STREAM (MAV_DATA_STREAM_EXTRA1 = ATTITUDE) at 2 Hz
    c.send(mav.MAVLink_request_data_stream_message(1, 1, 10, 2, 1))
    assert rate_hz("ATTITUDE") == pytest.approx(2.0, rel=0.15)
    # MAV_CMD_REQUEST_MESSAGE: AUTOPILOT_VERSION with MISSION_INT and COMMAND_INT
    assert c.command_long(512, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    caps = c.recv("AUTOPILOT_VERSION").capabilities
    assert caps & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert caps & mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    assert c.command_long(512, 9999).result == mav.MAV_RESULT_UNSUPPORTED


def test_time_boot_ms_and_positions_follow_the_simulated_truth(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--airborne", "--speedup", "20", "--trace-interval", "0.05"])
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    st = c.recv("SYSTEM_TIME")
    real0, boot0 = time.monotonic(), st.time_boot_ms
    c.drain()
    gpi = c.recv("GLOBAL_POSITION_INT")
    elapsed_sim = (gpi.time_boot_ms - boot0) / 1000.0
    assert elapsed_sim >= 0
    # simulated time runs faster than real time (the speedup's exact value is a benchmark)
    c.collect(1.0)
    later = c.recv("SYSTEM_TIME")
    assert (later.time_boot_ms - boot0) / 1000.0 > 2.0 * (time.monotonic() - real0)
    # the reported position is the trace's true position at the same simulated time
    lines = {round(ln["t"], 2): ln for ln in proc.trace()}
    truth = lines[round(gpi.time_boot_ms / 1000.0, 2)]["uavs"][0]
    x, y = LocalFrame(SITL_HOME).to_local(gpi.lat / 1e7, gpi.lon / 1e7)
    assert math.hypot(float(x) - truth["x"], float(y) - truth["y"]) < 0.05
    assert gpi.hdg / 100.0 == pytest.approx(truth["heading_deg"], abs=0.02)


def test_mission_item_int_current_2_is_a_guided_point_answered_by_mission_ack(
    mock, mav_client
) -> None:
    proc = mock(["--vehicles", "1", "--airborne", "--speedup", "40", "--trace-interval", "0.5"])
    c = mav_client(proc.port(0))
    c.wait_heartbeat()
    lat, lon = LocalFrame(SITL_HOME).to_geodetic(-600.0, 900.0)

    def goto() -> int:
        c.send(
            mav.MAVLink_mission_item_int_message(
                1, 1, 0, 6, 16, 2, 1, 0, 0, 0, 0,
                round(float(lat) * 1e7), round(float(lon) * 1e7), 80.0,
            )
        )  # fmt: skip
        return int(c.recv("MISSION_ACK").type)

    assert goto() == mav.MAV_MISSION_ERROR  # ArduPlane takes guided points only in GUIDED
    assert c.set_mode(15).result == 0
    assert goto() == mav.MAV_MISSION_ACCEPTED
    t0 = proc.trace()[-1]["t"]
    lines = proc.trace_until(t0 + 120)
    late = [u for ln in lines if ln["t"] > t0 + 80 for u in ln["uavs"]]
    dist = [math.hypot(u["x"] + 600.0, u["y"] - 900.0) for u in late]
    assert sum(dist) / len(dist) == pytest.approx(_loiter_flown_m(22.0, 45.0), rel=0.15)
    assert late[-1]["alt_m"] == pytest.approx(80.0, abs=1.0)


def test_scenario_on_ground_puts_each_uav_at_its_own_home_and_takes_off_on_its_heading(
    mock, mav_client
) -> None:
    """`--scenario --on-ground` starts a fleet as SITL instances booted at the scenario's
    positions: on the ground, disarmed, in MANUAL; TAKEOFF + arm launches each one
    along its spawn heading from its own spot."""
    from pathlib import Path

    from planner.scenario import load_scenario

    path = Path(__file__).resolve().parents[2] / "configs" / "scenarios" / "scenario-2.yaml"
    uavs = load_scenario(path).uavs
    proc = mock(["--scenario", str(path), "--on-ground", "--speedup", "40"])
    first = proc.trace_until(1.0)[-1]["uavs"]
    for u, got in zip(uavs, first, strict=True):
        assert (got["id"], got["armed"], got["alt_m"]) == (u.id, False, 0.0)
        assert math.hypot(got["x"] - u.x_m, got["y"] - u.y_m) < 0.5
    c = mav_client(proc.port(1))
    hb = c.wait_heartbeat()
    assert (hb.custom_mode, hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED) == (0, 0)  # MANUAL
    assert c.recv("EXTENDED_SYS_STATE").landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    assert c.set_mode(13).result == 0
    assert c.command_long(400, 1).result == 0
    c.recv("EXTENDED_SYS_STATE", lambda m: m.landed_state == mav.MAV_LANDED_STATE_IN_AIR, 20)
    t0 = proc.trace()[-1]["t"]
    lines = [ln for ln in proc.trace_until(t0 + 120) if ln["t"] > t0 + 60]
    # It circles about TKOFF_DIST (200 m) ahead of its own launch point on heading 0:
    # north of its spot, 2 km from the next UAV's. The circle is the tightest that 25 m/s
    # at a 30° bank allows (WP_LOITER_RAD's 60 m is tighter), times the mock's slack.
    u = uavs[1]
    pts = np.array([(ln["uavs"][1]["x"], ln["uavs"][1]["y"]) for ln in lines])
    cx, cy, radius = _fit_circle(pts)
    assert math.hypot(cx - u.x_m, cy - u.y_m - 200.0) < 100.0, (cx, cy)
    assert radius == pytest.approx(_loiter_flown_m(25.0, 30.0), rel=0.05)
    r = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
    assert r.max() - r.min() < 10.0
    # the others were left where they stand
    assert all(
        m["alt_m"] == 0.0 and not m["armed"] for k, m in enumerate(lines[-1]["uavs"]) if k != 1
    )


def _loiter_flown_m(airspeed_mps: float, bank_deg: float) -> float:
    """The mock's loiter for WP_LOITER_RAD = 60 m: tighter than it can fly at its ground speed
    (ground_per_airspeed x the airspeed) and bank limit, so its tightest circle with slack."""
    speed = airspeed_mps * ARDUPLANE_SITL_AIRFRAME.ground_per_airspeed
    tightest = ArduPlaneLike(math.radians(bank_deg)).steady_turn_radius_m(speed)
    assert tightest > 60.0
    return LOITER_SLACK * tightest


def _fit_circle(pts: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle through points (the algebraic fit): centre x, y and radius."""
    a = np.c_[2.0 * pts, np.ones(len(pts))]
    b = (pts**2).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    return float(cx), float(cy), float(math.sqrt(c + cx * cx + cy * cy))
