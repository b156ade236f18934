"""MAVSDK 4.x (C++ core via ctypes) as an independent client of `uavplan-mock`.

Compared with what MAVSDK 4.1 reports for real ArduPlane SITL: autopilot
ARDUPILOT, vehicle FIXED_WING, health all true, flight mode UNKNOWN in GUIDED
(MAVSDK has no GUIDED). Two differences are deliberate and asserted here:
real SITL left MAVSDK's `home` and `in_air` waiting (it streams neither
HOME_POSITION nor EXTENDED_SYS_STATE to a plain plane's GCS link), while the
issue asks the mock to stream both, so MAVSDK does get them from the mock.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any, TypeVar

import pytest
from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.telemetry import FlightMode, LandedState

from planner.geometry.geodesy import LocalFrame, Origin

pytestmark = pytest.mark.integration

SITL_HOME = Origin(-35.363261, 149.165230, 584.0)
T = TypeVar("T")


async def _next(gen: AsyncIterator[T], pred: Any = None, timeout_s: float = 15.0) -> T:
    async def first() -> T:
        async for item in gen:
            if pred is None or pred(item):
                return item
        raise AssertionError("subscription ended")

    try:
        return await asyncio.wait_for(first(), timeout_s)
    finally:
        await gen.aclose()  # type: ignore[attr-defined]


async def _connect(port: int) -> tuple[Mavsdk, Any]:
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await sdk.add_any_connection(f"tcpout://127.0.0.1:{port}")
    system = await sdk.first_autopilot(timeout_s=20.0)
    assert system is not None, "MAVSDK found no autopilot"
    return sdk, system


def _mode_in_trace(proc: Any, mode: int, timeout_s: float = 15.0) -> dict[str, Any]:
    """Wait for the mock's ground truth to show vehicle 1 in `mode`."""
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        lines = proc.trace()
        if lines and lines[-1]["uavs"][0]["mode"] == mode:
            return dict(lines[-1]["uavs"][0])
        time.sleep(0.1)
    raise AssertionError(f"trace never showed mode {mode}")


async def test_mavsdk_sees_a_grounded_arduplane_arms_it_and_changes_its_mode(mock) -> None:
    proc = mock(["--vehicles", "1", "--speedup", "4", "--trace-interval", "0.2"])
    sdk, system = await _connect(proc.port(0))
    async with sdk:
        assert await system.autopilot_type() == Autopilot.ARDUPILOT
        assert await system.vehicle_type() == Vehicle.FIXED_WING
        assert await system.get_system_id() == 1
        tel, act = TelemetryAsync(system), ActionAsync(system)

        fields = (
            "is_gyrometer_calibration_ok",
            "is_accelerometer_calibration_ok",
            "is_magnetometer_calibration_ok",
            "is_local_position_ok",
            "is_global_position_ok",
            "is_home_position_ok",
            "is_armable",
        )
        # MAVSDK starts from all-false and fills health in from SYS_STATUS / position.
        health = await _next(tel.subscribe_health(), lambda h: all(getattr(h, f) for f in fields))
        assert all(getattr(health, f) for f in fields)
        assert await _next(tel.subscribe_armed()) is False
        assert await _next(tel.subscribe_flight_mode()) == FlightMode.MANUAL
        assert await _next(tel.subscribe_in_air()) is False

        # Position against ground truth: the trace says where the vehicle truly is.
        truth = proc.trace()[-1]["uavs"][0]
        lat, lon = LocalFrame(SITL_HOME).to_geodetic(truth["x"], truth["y"])
        pos = await _next(tel.subscribe_position())
        assert pos.latitude_deg == pytest.approx(float(lat), abs=1e-6)
        assert pos.longitude_deg == pytest.approx(float(lon), abs=1e-6)
        assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.01)
        assert pos.absolute_altitude_m == pytest.approx(SITL_HOME.alt_m, abs=0.01)
        home = await _next(tel.subscribe_home())
        assert home.latitude_deg == pytest.approx(SITL_HOME.lat_deg, abs=1e-6)

        await act.arm()
        assert await _next(tel.subscribe_armed(), lambda a: a) is True
        assert _mode_in_trace(proc, 0)["armed"] is True

        await act.hold()  # ArduPlane LOITER
        assert await _next(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
        _mode_in_trace(proc, 12)
        await act.return_to_launch()
        assert await _next(tel.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH)
        _mode_in_trace(proc, 11)


async def test_mavsdk_heading_and_position_match_ground_truth_in_flight(
    mock, mav_client, tmp_path: Path
) -> None:
    scenario = tmp_path / "one.yaml"
    scenario.write_text(
        "name: one\nduration_s: 600\nregion: {x_min: 0, y_min: 0, x_max: 20000, y_max: 20000}\n"
        "origin: {lat_deg: 39.9, lon_deg: 32.8, alt_m: 900}\n"
        "uavs:\n  - {id: 1, x: 5000, y: 5000, heading_deg: 135, speed_mps: 25, max_bank_deg: 30}\n",
        encoding="utf-8",
    )
    proc = mock(["--scenario", str(scenario), "--speedup", "4", "--trace-interval", "0.1"])
    frame = LocalFrame(Origin(39.9, 32.8, 900))
    sdk, system = await _connect(proc.port(0))
    async with sdk:
        tel = TelemetryAsync(system)
        assert await _next(tel.subscribe_in_air()) is True
        assert await _next(tel.subscribe_armed()) is True
        heading = await _next(tel.subscribe_heading())
        assert heading.heading_deg == pytest.approx(135.0, abs=0.5)

        pos = await _next(tel.subscribe_position())
        x, y = frame.to_local(pos.latitude_deg, pos.longitude_deg)
        # The reported point lies on the true track (trace every 0.1 s = 2.5 m apart).
        track = [(u["x"], u["y"]) for line in proc.trace() for u in line["uavs"]]
        nearest = min(math.hypot(float(x) - tx, float(y) - ty) for tx, ty in track)
        assert nearest < 2.0
        assert pos.relative_altitude_m == pytest.approx(100.0, abs=0.5)

        # LOITER first (MAVSDK: HOLD), then GUIDED set by another client on the same
        # vehicle: MAVSDK calls GUIDED UNKNOWN, as it does for real ArduPlane SITL.
        await ActionAsync(system).hold()
        assert await _next(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD)
        with mav_client(proc.port(0)) as other:
            other.wait_heartbeat()
            assert other.set_mode(15).result == 0
        assert _mode_in_trace(proc, 15)["mode"] == 15
        assert (
            await _next(tel.subscribe_flight_mode(), lambda m: m != FlightMode.HOLD)
            == FlightMode.UNKNOWN
        )
        assert await _next(tel.subscribe_landed_state()) == LandedState.IN_AIR
