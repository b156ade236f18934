"""A small, consistent ArduPlane-like parameter table (PARAM_* protocol).

Names and defaults follow ArduPlane 4.7 (AIRSPEED_CRUISE in m/s, ROLL_LIMIT_DEG
in degrees, MAV_SYSID and MAV_GCS_SYSID where 4.6 had SYSID_THISMAV and
SYSID_MYGCS). The order is fixed, so `param_index` is stable and `param_count`
is right. Values that have a meaning in the mock have their effect, because the
vehicle reads them from this table whenever it needs them (ROLL_LIMIT_DEG is
the bank limit, WP_LOITER_RAD the loiter radius, AIRSPEED_CRUISE the cruise
speed, TKOFF_ALT the takeoff altitude, ...).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from sitl_mock.enums import ParamType


@dataclass(frozen=True)
class ParamDef:
    """One parameter's name, type and default."""

    name: str
    type: ParamType
    default: float
    """Default value (in the parameter's own units)."""


# ArduPlane defaults except where noted.
_TABLE: tuple[ParamDef, ...] = (
    ParamDef("MAV_SYSID", ParamType.INT16, 1),
    ParamDef("MAV_GCS_SYSID", ParamType.INT16, 255),
    ParamDef("FORMAT_VERSION", ParamType.INT16, 13),
    ParamDef("INITIAL_MODE", ParamType.INT8, 0),
    ParamDef("ARMING_CHECK", ParamType.INT32, 1),
    ParamDef("AIRSPEED_CRUISE", ParamType.REAL32, 22.0),
    ParamDef("AIRSPEED_MIN", ParamType.INT16, 10),
    # ArduPlane's default is 22; the mock allows the paper's 25 m/s UAVs.
    ParamDef("AIRSPEED_MAX", ParamType.INT16, 30),
    ParamDef("ROLL_LIMIT_DEG", ParamType.REAL32, 45.0),
    ParamDef("PTCH_LIM_MAX_DEG", ParamType.REAL32, 20.0),
    ParamDef("PTCH_LIM_MIN_DEG", ParamType.REAL32, -25.0),
    ParamDef("TECS_CLMB_MAX", ParamType.REAL32, 5.0),
    ParamDef("TECS_SINK_MAX", ParamType.REAL32, 5.0),
    ParamDef("TKOFF_ALT", ParamType.REAL32, 50.0),
    ParamDef("TKOFF_DIST", ParamType.REAL32, 200.0),
    ParamDef("WP_LOITER_RAD", ParamType.INT16, 60),
    ParamDef("WP_RADIUS", ParamType.INT16, 90),
    ParamDef("RTL_ALTITUDE", ParamType.REAL32, 100.0),
    ParamDef("RTL_RADIUS", ParamType.INT16, 0),
    ParamDef("RALLY_LIMIT_KM", ParamType.REAL32, 5.0),
    ParamDef("RALLY_INCL_HOME", ParamType.INT8, 0),
    ParamDef("FS_SHORT_ACTN", ParamType.INT8, 0),
    ParamDef("FS_SHORT_TIMEOUT", ParamType.REAL32, 1.5),
    ParamDef("FS_LONG_ACTN", ParamType.INT8, 0),
    ParamDef("FS_LONG_TIMEOUT", ParamType.REAL32, 5.0),
    ParamDef("FS_GCS_ENABL", ParamType.INT8, 0),
    ParamDef("FENCE_ENABLE", ParamType.INT8, 0),
    ParamDef("FENCE_TYPE", ParamType.INT8, 4),
    ParamDef("FENCE_ACTION", ParamType.INT8, 1),
    ParamDef("SIM_SPEEDUP", ParamType.REAL32, 1.0),
)

_INT_RANGES: dict[ParamType, tuple[int, int]] = {
    ParamType.UINT8: (0, 255),
    ParamType.INT8: (-128, 127),
    ParamType.INT16: (-32768, 32767),
    ParamType.INT32: (-(2**31), 2**31 - 1),
}


def _coerce(ptype: ParamType, value: float) -> float:
    """What the autopilot stores when asked to set `value` (integers round and saturate)."""
    if not math.isfinite(value):
        raise ValueError("parameter values must be finite")
    if ptype == ParamType.REAL32:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    lo, hi = _INT_RANGES[ptype]
    return float(min(hi, max(lo, round(value))))


class ParamTable:
    """The parameter values of one vehicle, in a fixed order (ArduPlane's unless `defs`)."""

    def __init__(
        self,
        overrides: dict[str, float] | None = None,
        defs: tuple[ParamDef, ...] | None = None,
    ) -> None:
        self._defs = _TABLE if defs is None else defs
        self._index = {d.name: i for i, d in enumerate(self._defs)}
        self._values = [_coerce(d.type, d.default) for d in self._defs]
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def __len__(self) -> int:
        return len(self._defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def index_of(self, name: str) -> int:
        return self._index[name]

    def entry(self, index: int) -> tuple[str, float, ParamType]:
        """(name, value, type) of the parameter at `index`; IndexError if out of range."""
        if not 0 <= index < len(self._defs):
            raise IndexError(index)
        d = self._defs[index]
        return d.name, self._values[index], d.type

    def set(self, name: str, value: float) -> float:
        """Set a parameter; returns the stored value. KeyError for unknown names."""
        i = self._index[name]
        stored = _coerce(self._defs[i].type, value)
        self._values[i] = stored
        return stored
