"""Naming a system-id mismatch: a vehicle that answers on its link under another id.

Two autopilots on one machine both answer as system 1 unless told otherwise; the
GCS then hears heartbeats on a vehicle's link, but none from the id the fleet file
expects. `MavConnection` keeps the latest HEARTBEAT and AUTOPILOT_VERSION of every
system id nobody registered (`foreign`); `describe_mismatch` turns them into the
one line the user needs: the id seen, the id expected, and the parameter to set.

The parameter: ArduPilot 4.7 renamed `SYSID_THISMAV` to `MAV_SYSID` (the 4.7
ArduPlane SITL binary knows only `MAV_SYSID`); PX4 calls it `MAV_SYS_ID`.
AUTOPILOT_VERSION.flight_sw_version is (major << 24 | minor << 16 | patch << 8 |
release type), as the MAVLink definition and ArduPilot's AP_Common/AP_FWVersion
encode it.
"""

from __future__ import annotations

from typing import Any

from link.codec import dialect

ARDUPILOT_RENAME = (4, 7)
"""The first ArduPilot release whose system-id parameter is MAV_SYSID."""


def autopilot_heartbeat(msg: Any) -> bool:
    """True for the heartbeat of an autopilot (not a GCS, camera or companion computer)."""
    return (
        msg.get_type() == "HEARTBEAT"
        and msg.get_srcComponent() == 1
        and msg.autopilot != dialect.MAV_AUTOPILOT_INVALID
        and msg.type != dialect.MAV_TYPE_GCS
    )


def version_tuple(flight_sw_version: int) -> tuple[int, int, int]:
    """(major, minor, patch) of AUTOPILOT_VERSION.flight_sw_version."""
    v = int(flight_sw_version)
    return (v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF


def sysid_parameter(autopilot: int, flight_sw_version: int | None) -> str:
    """The parameter that sets an autopilot's MAVLink system id, as the user should read it.

    `autopilot` is HEARTBEAT.autopilot (MAV_AUTOPILOT); an unknown or missing version
    (0 or None) of ArduPilot names both of its spellings.
    """
    if autopilot == dialect.MAV_AUTOPILOT_ARDUPILOTMEGA:
        if not flight_sw_version:
            return "MAV_SYSID (ArduPilot 4.7+; SYSID_THISMAV before 4.7)"
        major, minor, patch = version_tuple(flight_sw_version)
        name = "MAV_SYSID" if (major, minor) >= ARDUPILOT_RENAME else "SYSID_THISMAV"
        return f"{name} (ArduPilot {major}.{minor}.{patch})"
    if autopilot == dialect.MAV_AUTOPILOT_PX4:
        return "MAV_SYS_ID (PX4)"
    return "the autopilot's MAVLink system id parameter"


def describe_mismatch(
    connection: str,
    expected: int,
    seen: int,
    heartbeat: Any,
    version: Any | None = None,
    *,
    fleet_field: str | None = None,
) -> str:
    """One line: system `seen` answers on `connection` where `expected` was configured.

    `heartbeat` is the foreign HEARTBEAT; `version`, if heard, its AUTOPILOT_VERSION;
    `fleet_field`, if given, the fleet-file field that could take `seen` instead.
    """
    sw = None if version is None else int(version.flight_sw_version)
    param = sysid_parameter(int(heartbeat.autopilot), sw)
    other = "" if fleet_field is None else f", or {fleet_field}: {seen} in the fleet file"
    return (
        f"heartbeat from system id {seen} on {connection}, expected system id {expected}: "
        f"set {param} to {expected} on that autopilot (and reboot it){other}"
    )
