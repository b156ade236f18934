"""WGS84 <-> local east/north metres around one mission origin.

One projection for the whole product, so that the mock vehicles' ground truth
and the ground station's view of them agree to the millimetre: an azimuthal
equidistant projection on the WGS84 ellipsoid centred on the origin (distances
and bearings from the origin are exact; at 50 km the scale error is ~1e-5).
pyproj does the geodesy; this module only fixes the choice. `link.geo` and
`sitl_mock` both use it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import CRS, Transformer


@dataclass(frozen=True)
class Origin:
    """The geodetic anchor of a mission's local frame."""

    lat_deg: float
    """Latitude, degrees north (WGS84)."""
    lon_deg: float
    """Longitude, degrees east (WGS84)."""
    alt_m: float = 0.0
    """Altitude of the origin above mean sea level, metres (ground level for the mission)."""


@dataclass(frozen=True)
class LocalFrame:
    """Converts between WGS84 and local metres (x = east, y = north) around `origin`."""

    origin: Origin
    _fwd: Transformer = field(init=False, repr=False, compare=False)
    _inv: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.origin.lat_deg <= 90.0 and -180.0 <= self.origin.lon_deg <= 180.0):
            raise ValueError(f"origin out of range: {self.origin}")
        local = CRS.from_proj4(
            f"+proj=aeqd +lat_0={self.origin.lat_deg!r} +lon_0={self.origin.lon_deg!r} "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        geo = CRS.from_epsg(4326)
        object.__setattr__(self, "_fwd", Transformer.from_crs(geo, local, always_xy=True))
        object.__setattr__(self, "_inv", Transformer.from_crs(local, geo, always_xy=True))

    def to_local(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """WGS84 degrees -> (x_m east, y_m north)."""
        x, y = self._fwd.transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)

    def to_geodetic(
        self, x_m: ArrayLike, y_m: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(x_m east, y_m north) -> (lat_deg, lon_deg) on WGS84."""
        lon, lat = self._inv.transform(np.asarray(x_m, float), np.asarray(y_m, float))
        return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
