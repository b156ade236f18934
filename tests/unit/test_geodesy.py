"""The one local projection shared by the mock and the ground station."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from pyproj import Geod

from planner.geometry.geodesy import LocalFrame, Origin

FRAME = LocalFrame(Origin(39.9, 32.8, 900.0))


@given(
    st.floats(min_value=-50_000, max_value=50_000, allow_nan=False),
    st.floats(min_value=-50_000, max_value=50_000, allow_nan=False),
)
def test_round_trip_is_centimetre_accurate_at_50_km(x_m: float, y_m: float) -> None:
    lat, lon = FRAME.to_geodetic(x_m, y_m)
    x2, y2 = FRAME.to_local(lat, lon)
    assert np.hypot(x2 - x_m, y2 - y_m) < 0.01


def test_local_distance_and_bearing_agree_with_the_geodesic() -> None:
    lat, lon = FRAME.to_geodetic(30_000.0, 40_000.0)  # 50 km at bearing atan2(30, 40)
    az, _, dist = Geod(ellps="WGS84").inv(32.8, 39.9, float(lon), float(lat))
    assert abs(dist - 50_000.0) < 0.01
    assert abs(az - np.degrees(np.arctan2(30_000.0, 40_000.0))) < 1e-6


def test_east_is_plus_x_and_north_is_plus_y() -> None:
    x, y = FRAME.to_local(39.9, 32.81)
    assert x > 800 and abs(y) < 5
    x, y = FRAME.to_local(39.91, 32.8)
    assert y > 1000 and abs(x) < 1e-6
