"""WGS84 <-> local metres for the ground station, around one mission origin.

This is a thin scalar-friendly wrapper over `planner.geometry.geodesy.LocalFrame`, the one
projection (azimuthal equidistant on WGS84, pyproj) that `sitl_mock` also uses,
so the GCS's view of a vehicle and the mock's ground truth agree exactly. Do not
add a second projection here.

Local frame (DESIGN §3): x = east, y = north, metres; altitudes are metres
above the origin's altitude unless a name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.geometry.geodesy import LocalFrame, Origin

__all__ = ["GeoFrame", "Origin"]


@dataclass(frozen=True)
class GeoFrame:
    """Converts single points between WGS84 degrees and local east/north metres."""

    origin: Origin
    """The mission origin (fleet.yaml's `origin`, else the scenario's)."""
    _frame: LocalFrame = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_frame", LocalFrame(self.origin))

    @property
    def local_frame(self) -> LocalFrame:
        """The underlying batched `planner.geometry.geodesy.LocalFrame`."""
        return self._frame

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """WGS84 degrees -> (x_m east, y_m north)."""
        x, y = self._frame.to_local(lat_deg, lon_deg)
        return float(x), float(y)

    def to_geodetic(self, x_m: float, y_m: float) -> tuple[float, float]:
        """(x_m east, y_m north) -> (lat_deg, lon_deg)."""
        lat, lon = self._frame.to_geodetic(x_m, y_m)
        return float(lat), float(lon)

    def to_int_e7(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(x_m, y_m) -> (lat, lon) in MAVLink's degrees * 1e7 integers (COMMAND_INT x, y)."""
        lat, lon = self.to_geodetic(x_m, y_m)
        return round(lat * 1e7), round(lon * 1e7)

    def amsl_to_relative_m(self, alt_amsl_m: float) -> float:
        """Altitude above mean sea level -> altitude above the origin, metres."""
        return alt_amsl_m - self.origin.alt_m
