"""pymavlink's `mavutil` as an independent client of `uavplan-mock`: heartbeat, parameters, ACKs."""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_FAILED = 4
MAV_RESULT_UNSUPPORTED = 3


def _connect(port: int) -> mavutil.mavfile:
    m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, autoreconnect=False)
    m.wait_heartbeat(timeout=15)
    return m


def _ack(m: mavutil.mavfile, command: int) -> int:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=1)
        if ack is not None and ack.command == command:
            return int(ack.result)
    raise TimeoutError(f"no COMMAND_ACK for {command}")


def _heartbeat(m: mavutil.mavfile, pred=lambda hb: True):
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
        if hb is not None and pred(hb):
            return hb
    raise TimeoutError("no matching HEARTBEAT")


def test_mavutil_sees_each_vehicle_as_arduplane_system_index_plus_one(mock) -> None:
    proc = mock(["--vehicles", "2", "--speedup", "5"])
    for index in (0, 1):
        m = _connect(proc.port(index))
        try:
            hb = _heartbeat(m)
            assert (hb.get_srcSystem(), hb.get_srcComponent()) == (index + 1, 1)
            assert hb.type == mavutil.mavlink.MAV_TYPE_FIXED_WING
            assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert hb.custom_mode == 0  # MANUAL: ArduPlane's INITIAL_MODE
            assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.system_status == mavutil.mavlink.MAV_STATE_STANDBY
            assert m.flightmode == "MANUAL"  # mavutil's own ArduPlane mode table agrees
        finally:
            m.close()


def test_mavutil_fetches_the_full_consistent_parameter_list(mock) -> None:
    proc = mock(["--vehicles", "1", "--speedup", "5"])
    m = _connect(proc.port(0))
    try:
        m.param_fetch_all()
        seen: dict[int, tuple[str, float]] = {}
        count = None
        deadline = time.monotonic() + 15
        while (count is None or len(seen) < count) and time.monotonic() < deadline:
            pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
            if pv is None:
                continue
            count = pv.param_count
            seen[pv.param_index] = (pv.param_id, pv.param_value)
        assert count is not None and sorted(seen) == list(range(count))
        names = {name: value for name, value in seen.values()}
        assert len(names) == count
        for required in ("MAV_SYSID", "TKOFF_ALT", "WP_LOITER_RAD", "AIRSPEED_CRUISE"):
            assert required in names
        assert names["MAV_SYSID"] == 1
        assert "ROLL_LIMIT_DEG" in names
        # mavutil's own param table fills from the same stream
        assert m.params["MAV_SYSID"] == 1

        m.param_set_send("WP_LOITER_RAD", 120)
        pv = m.recv_match(
            type="PARAM_VALUE",
            blocking=True,
            timeout=10,
            condition="PARAM_VALUE.param_id=='WP_LOITER_RAD'",
        )
        assert pv is not None and pv.param_value == 120
        assert 0 <= pv.param_index < count
    finally:
        m.close()


def test_mavutil_commands_get_arduplane_acks(mock) -> None:
    proc = mock(["--vehicles", "1", "--speedup", "5"])
    m = _connect(proc.port(0))
    try:
        mav = m.mav
        # GUIDED-only commands fail outside GUIDED, as in ArduPlane.
        mav.command_int_send(1, 1, 0, 43002, 0, 0, 0, 90, 3, 0, 0, 0, 0)
        assert _ack(m, 43002) == MAV_RESULT_FAILED
        # A plain ArduPlane has no NAV_TAKEOFF: FAILED (use TAKEOFF mode).
        mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 50)
        assert _ack(m, 22) == MAV_RESULT_FAILED
        mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
        assert _ack(m, 31000) == MAV_RESULT_UNSUPPORTED
        # The SET_MODE message: ArduPilot acks it with a COMMAND_ACK for "command" 11.
        mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
        assert _ack(m, 11) == MAV_RESULT_ACCEPTED
        _heartbeat(m, lambda hb: hb.custom_mode == 12)
        # mavutil's set_mode by name sends DO_SET_MODE (176) from its ArduPlane mode table.
        m.set_mode("TAKEOFF")
        assert _ack(m, 176) == MAV_RESULT_ACCEPTED
        m.arducopter_arm()
        assert _ack(m, 400) == MAV_RESULT_ACCEPTED
        hb = _heartbeat(m, lambda hb: hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.custom_mode == 13
        assert hb.system_status == mavutil.mavlink.MAV_STATE_ACTIVE
        assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        mav.command_long_send(1, 1, 176, 0, 1, 15, 0, 0, 0, 0, 0)
        assert _ack(m, 176) == MAV_RESULT_ACCEPTED
        _heartbeat(m, lambda hb: hb.custom_mode == 15)
        assert m.flightmode == "GUIDED"
        mav.command_int_send(1, 1, 0, 43002, 0, 0, 0, 90, 3, 0, 0, 0, 0)
        assert _ack(m, 43002) == MAV_RESULT_ACCEPTED
    finally:
        m.close()
