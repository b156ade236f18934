"""Telemetry messages of one mock vehicle, built from its true state, and their stream rates.

Every builder returns a pymavlink message object (the dialect used as a codec
only); `protocol.py` packs it once per output channel. Rates are in simulated
time, as in SITL, where the scheduler runs on the simulated clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl_mock.enums import (
    GUIDED_FLAG_MODES,
    MANUAL_INPUT_MODES,
    Capability,
    DataStream,
    MavAutopilot,
    MavState,
    MavType,
    ModeFlag,
    PlaneMode,
    SysSensor,
)
from sitl_mock.vehicle import MockVehicle

FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255
"""ArduPlane 4.5.7, FIRMWARE_VERSION_TYPE_OFFICIAL."""
CAPABILITIES = (
    Capability.MISSION_FLOAT
    | Capability.PARAM_FLOAT
    | Capability.MISSION_INT
    | Capability.COMMAND_INT
    | Capability.SET_POSITION_TARGET_GLOBAL_INT
    | Capability.MAVLINK2
    | Capability.MISSION_FENCE
    | Capability.MISSION_RALLY
)
SENSORS = (
    SysSensor.GYRO_3D
    | SysSensor.ACCEL_3D
    | SysSensor.MAG_3D
    | SysSensor.ABSOLUTE_PRESSURE
    | SysSensor.DIFFERENTIAL_PRESSURE
    | SysSensor.GPS
    | SysSensor.ANGULAR_RATE_CONTROL
    | SysSensor.ATTITUDE_STABILIZATION
    | SysSensor.YAW_POSITION
    | SysSensor.Z_ALTITUDE_CONTROL
    | SysSensor.XY_POSITION_CONTROL
    | SysSensor.MOTOR_OUTPUTS
    | SysSensor.RC_RECEIVER
    | SysSensor.AHRS
    | SysSensor.LOGGING
    | SysSensor.BATTERY
    | SysSensor.PREARM_CHECK
)


@dataclass
class GeoState:
    """A vehicle's WGS84 position, refreshed by the server after each batch of physics steps."""

    lat_deg: float
    lon_deg: float
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    """Home altitude above mean sea level, metres (the origin's altitude)."""
    unix_epoch_s: float
    """Real Unix time at simulated t = 0 (SYSTEM_TIME.time_unix_usec = this + t)."""


def base_mode(v: MockVehicle) -> int:
    """HEARTBEAT.base_mode as ArduPlane computes it (GCS_MAVLINK_Plane::base_mode)."""
    flags = ModeFlag.CUSTOM_MODE_ENABLED
    if v.mode in MANUAL_INPUT_MODES:
        flags |= ModeFlag.MANUAL_INPUT_ENABLED
    elif v.mode in GUIDED_FLAG_MODES:
        flags |= ModeFlag.GUIDED_ENABLED | ModeFlag.STABILIZE_ENABLED
    else:
        flags |= ModeFlag.STABILIZE_ENABLED
    if v.mode != PlaneMode.MANUAL:
        flags |= ModeFlag.STABILIZE_ENABLED
    if v.armed:
        flags |= ModeFlag.SAFETY_ARMED
    return int(flags)


def heartbeat(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    status = MavState.ACTIVE if v.armed else MavState.STANDBY
    return mav.MAVLink_heartbeat_message(
        MavType.FIXED_WING, MavAutopilot.ARDUPILOTMEGA, base_mode(v), int(v.mode), status, 3
    )


def sys_status(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    return mav.MAVLink_sys_status_message(
        int(SENSORS), int(SENSORS), int(SENSORS), 150, 12600, 1000, 95, 0, 0, 0, 0, 0, 0
    )


def system_time(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    return mav.MAVLink_system_time_message(int((g.unix_epoch_s + t_s) * 1e6), _boot_ms(t_s))


def _boot_ms(t_s: float) -> int:
    return round(t_s * 1000.0) & 0xFFFFFFFF


def _alt_amsl_m(v: MockVehicle, g: GeoState) -> float:
    return g.home_alt_amsl_m + v.alt_rel_m


def _vel_ne_cms(v: MockVehicle) -> tuple[int, int]:
    # theta is CCW from east: east = V cos, north = V sin.
    return (
        round(100.0 * v.speed_mps * math.sin(v.theta_rad)),
        round(100.0 * v.speed_mps * math.cos(v.theta_rad)),
    )


def _cdeg(v: MockVehicle) -> int:
    return round(v.heading_deg * 100.0) % 36000


def global_position_int(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    vn, ve = _vel_ne_cms(v)
    return mav.MAVLink_global_position_int_message(
        _boot_ms(t_s),
        round(g.lat_deg * 1e7),
        round(g.lon_deg * 1e7),
        round(_alt_amsl_m(v, g) * 1000.0),
        round(v.alt_rel_m * 1000.0),
        vn,
        ve,
        round(-100.0 * v.climb_mps),
        _cdeg(v),
    )


def gps_raw_int(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    return mav.MAVLink_gps_raw_int_message(
        int(t_s * 1e6),
        3,
        round(g.lat_deg * 1e7),
        round(g.lon_deg * 1e7),
        round(_alt_amsl_m(v, g) * 1000.0),
        121,
        200,
        round(v.speed_mps * 100.0),
        _cdeg(v),
        10,
    )


def attitude(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    yaw = math.radians(v.heading_deg)
    if yaw > math.pi:
        yaw -= 2.0 * math.pi
    turn_rate = 0.0 if v.on_ground else v.turn_rate_rad_s
    pitch = math.atan2(v.climb_mps, max(v.speed_mps, 1.0))
    # ArduPilot roll is positive right-wing-down (a right, clockwise, turn); our bank is CCW.
    return mav.MAVLink_attitude_message(
        _boot_ms(t_s), -v.bank_rad, pitch, yaw, 0.0, 0.0, -turn_rate
    )


def vfr_hud(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    throttle = 0 if not v.armed or (v.on_ground and v.speed_mps == 0.0) else 55
    return mav.MAVLink_vfr_hud_message(
        v.airspeed_mps,
        v.speed_mps,
        round(v.heading_deg) % 360,
        throttle,
        _alt_amsl_m(v, g),
        v.climb_mps,
    )


def extended_sys_state(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    return mav.MAVLink_extended_sys_state_message(0, int(v.landed_state))


def home_position(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    return mav.MAVLink_home_position_message(
        round(g.home_lat_deg * 1e7),
        round(g.home_lon_deg * 1e7),
        round(g.home_alt_amsl_m * 1000.0),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        int(t_s * 1e6),
    )


def autopilot_version(v: MockVehicle, g: GeoState, t_s: float) -> mav.MAVLink_message:
    return mav.MAVLink_autopilot_version_message(
        int(CAPABILITIES),
        FLIGHT_SW_VERSION,
        0,
        0,
        0,
        [0] * 8,
        [0] * 8,
        [0] * 8,
        0,
        0,
        v.sysid,
        [0] * 18,
    )


Builder = Callable[[MockVehicle, GeoState, float], mav.MAVLink_message]

BUILDERS: dict[int, Builder] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mav.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mav.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mav.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mav.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}
"""Every message the mock can send on request (MAV_CMD_REQUEST_MESSAGE) or stream."""

DEFAULT_INTERVALS_S: dict[int, float] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 0.5,
    mav.MAVLINK_MSG_ID_ATTITUDE: 0.25,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.25,
    mav.MAVLINK_MSG_ID_VFR_HUD: 0.25,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
}
"""Default stream intervals, simulated seconds (HEARTBEAT 1 Hz; position and attitude 4 Hz)."""

STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    DataStream.EXTENDED_STATUS: (
        mav.MAVLINK_MSG_ID_SYS_STATUS,
        mav.MAVLINK_MSG_ID_GPS_RAW_INT,
        mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    ),
    DataStream.POSITION: (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,),
    DataStream.EXTRA1: (mav.MAVLINK_MSG_ID_ATTITUDE,),
    DataStream.EXTRA2: (mav.MAVLINK_MSG_ID_VFR_HUD,),
    DataStream.EXTRA3: (mav.MAVLINK_MSG_ID_SYSTEM_TIME,),
}
"""REQUEST_DATA_STREAM groups -> the messages they rate (ArduPilot's SRn_ groups, reduced)."""
