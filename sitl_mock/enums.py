"""The MAVLink and ArduPlane constants the mock speaks, as our own IntEnums (STYLE 8).

Values are from MAVLink common.xml / ardupilotmega.xml and ArduPlane's mode.h.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag


class PlaneMode(IntEnum):
    """ArduPlane flight-mode numbers (HEARTBEAT.custom_mode)."""

    MANUAL = 0
    CIRCLE = 1
    STABILIZE = 2
    TRAINING = 3
    ACRO = 4
    FBWA = 5
    FBWB = 6
    CRUISE = 7
    AUTOTUNE = 8
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    GUIDED = 15


MANUAL_INPUT_MODES = frozenset({PlaneMode.MANUAL, PlaneMode.TRAINING, PlaneMode.ACRO})
STABILIZED_MODES = frozenset(
    {PlaneMode.STABILIZE, PlaneMode.FBWA, PlaneMode.FBWB, PlaneMode.CRUISE, PlaneMode.AUTOTUNE}
)
GUIDED_FLAG_MODES = frozenset(
    {
        PlaneMode.AUTO,
        PlaneMode.RTL,
        PlaneMode.LOITER,
        PlaneMode.GUIDED,
        PlaneMode.CIRCLE,
        PlaneMode.TAKEOFF,
    }
)


class ModeFlag(IntFlag):
    """MAV_MODE_FLAG (HEARTBEAT.base_mode)."""

    CUSTOM_MODE_ENABLED = 1
    TEST_ENABLED = 2
    AUTO_ENABLED = 4
    GUIDED_ENABLED = 8
    STABILIZE_ENABLED = 16
    HIL_ENABLED = 32
    MANUAL_INPUT_ENABLED = 64
    SAFETY_ARMED = 128


class MavType(IntEnum):
    FIXED_WING = 1
    GCS = 6


class MavAutopilot(IntEnum):
    ARDUPILOTMEGA = 3
    PX4 = 12


class MavState(IntEnum):
    BOOT = 1
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5


class MavResult(IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    COMMAND_INT_ONLY = 8
    UNSUPPORTED_MAV_FRAME = 9


class MavCmd(IntEnum):
    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_RETURN_TO_LAUNCH = 20
    NAV_TAKEOFF = 22
    DO_SET_MODE = 176
    DO_CHANGE_SPEED = 178
    DO_REPOSITION = 192
    DO_CHANGE_ALTITUDE = 186
    COMPONENT_ARM_DISARM = 400
    GET_HOME_POSITION = 410
    GET_MESSAGE_INTERVAL = 510
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    REQUEST_AUTOPILOT_CAPABILITIES = 520
    MISSION_START = 300
    GUIDED_CHANGE_SPEED = 43000
    GUIDED_CHANGE_ALTITUDE = 43001
    GUIDED_CHANGE_HEADING = 43002


class MavFrame(IntEnum):
    GLOBAL = 0
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


class HeadingType(IntEnum):
    COURSE_OVER_GROUND = 0
    HEADING = 1
    DEFAULT = 2


class SpeedType(IntEnum):
    AIRSPEED = 0
    GROUNDSPEED = 1


class LandedState(IntEnum):
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID_PARAM1 = 6
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class MissionType(IntEnum):
    """MAV_MISSION_TYPE."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


class FenceCmd(IntEnum):
    """The MAV_CMDs a fence list may hold (MAV_MISSION_TYPE_FENCE)."""

    RETURN_POINT = 5000
    POLYGON_VERTEX_INCLUSION = 5001
    POLYGON_VERTEX_EXCLUSION = 5002
    CIRCLE_INCLUSION = 5003
    CIRCLE_EXCLUSION = 5004


class FenceAction(IntEnum):
    """FENCE_ACTION values ArduPlane acts on (AC_Fence's AC_FENCE_ACTION_*)."""

    REPORT_ONLY = 0
    RTL = 1
    GUIDED = 6
    GUIDED_THROTTLE_PASS = 7


FENCE_TYPE_POLYGON = 4
"""FENCE_TYPE bit of the polygon fences, which hold the inclusion/exclusion circles."""


class LongAction(IntEnum):
    """FS_LONG_ACTN (ArduPlane)."""

    CONTINUE = 0
    RTL = 1
    GLIDE = 2
    PARACHUTE = 3
    AUTO = 4
    AUTOLAND = 5


FS_GCS_DISABLED = 0
"""FS_GCS_ENABL: off (ArduPlane's default); 1 heartbeat, 2 + RSSI, 3 heartbeat in AUTO only."""
FS_GCS_HB_AUTO = 3


class ParamType(IntEnum):
    UINT8 = 1
    INT8 = 2
    INT16 = 4
    INT32 = 6
    REAL32 = 9


class SysSensor(IntFlag):
    """MAV_SYS_STATUS_SENSOR bits the mock reports present, enabled and healthy."""

    GYRO_3D = 0x1
    ACCEL_3D = 0x2
    MAG_3D = 0x4
    ABSOLUTE_PRESSURE = 0x8
    DIFFERENTIAL_PRESSURE = 0x10
    GPS = 0x20
    ANGULAR_RATE_CONTROL = 0x400
    ATTITUDE_STABILIZATION = 0x800
    YAW_POSITION = 0x1000
    Z_ALTITUDE_CONTROL = 0x2000
    XY_POSITION_CONTROL = 0x4000
    MOTOR_OUTPUTS = 0x8000
    RC_RECEIVER = 0x10000
    AHRS = 0x200000
    LOGGING = 0x1000000
    BATTERY = 0x2000000
    PREARM_CHECK = 0x10000000


class Capability(IntFlag):
    """MAV_PROTOCOL_CAPABILITY bits in AUTOPILOT_VERSION."""

    MISSION_FLOAT = 1
    PARAM_FLOAT = 2
    MISSION_INT = 4
    COMMAND_INT = 8
    SET_POSITION_TARGET_GLOBAL_INT = 256
    PARAM_ENCODE_BYTEWISE = 4096
    MAVLINK2 = 8192
    MISSION_FENCE = 16384
    MISSION_RALLY = 32768


class DataStream(IntEnum):
    """MAV_DATA_STREAM groups (REQUEST_DATA_STREAM, deprecated but used by mavproxy et al.)."""

    ALL = 0
    RAW_SENSORS = 1
    EXTENDED_STATUS = 2
    RC_CHANNELS = 3
    RAW_CONTROLLER = 4
    POSITION = 6
    EXTRA1 = 10
    EXTRA2 = 11
    EXTRA3 = 12


DISARM_FORCE_MAGIC = 21196
"""param2 of COMPONENT_ARM_DISARM that forces a disarm in flight (ArduPilot)."""

REPOSITION_FLAG_CHANGE_MODE = 1
"""MAV_DO_REPOSITION_FLAGS_CHANGE_MODE."""
