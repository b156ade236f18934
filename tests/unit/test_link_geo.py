"""link.geo: the GCS's conversions are the shared planner projection, accurate to 1 cm."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from link.geo import GeoFrame, Origin
from planner.geometry.geodesy import LocalFrame

ORIGIN = Origin(39.9, 32.8, 900.0)


@given(
    st.floats(min_value=0.0, max_value=50_000.0),
    st.floats(min_value=0.0, max_value=2 * math.pi),
    st.sampled_from([Origin(39.9, 32.8, 900.0), Origin(-35.36, 149.16), Origin(64.0, -21.9)]),
)
def test_round_trip_is_within_a_centimetre_out_to_50_km(
    dist_m: float, bearing_rad: float, origin: Origin
) -> None:
    g = GeoFrame(origin)
    x, y = dist_m * math.cos(bearing_rad), dist_m * math.sin(bearing_rad)
    lat, lon = g.to_geodetic(x, y)
    x2, y2 = g.to_local(lat, lon)
    assert math.hypot(x2 - x, y2 - y) < 0.01


def test_it_is_the_same_projection_as_planner_geodesy() -> None:
    g = GeoFrame(ORIGIN)
    ref = LocalFrame(ORIGIN)
    for x, y in [(0.0, 0.0), (12000.0, 8000.0), (-30000.0, 45000.0)]:
        lat, lon = ref.to_geodetic(x, y)
        assert g.to_geodetic(x, y) == (float(lat), float(lon))


def test_local_axes_are_east_and_north() -> None:
    g = GeoFrame(ORIGIN)
    lat_n, lon_n = g.to_geodetic(0.0, 1000.0)
    lat_e, lon_e = g.to_geodetic(1000.0, 0.0)
    assert lat_n > ORIGIN.lat_deg and abs(lon_n - ORIGIN.lon_deg) < 1e-9
    assert lon_e > ORIGIN.lon_deg and abs(lat_e - ORIGIN.lat_deg) < 1e-4


def test_int_e7_conversion_rounds_to_about_a_centimetre() -> None:
    g = GeoFrame(ORIGIN)
    lat_e7, lon_e7 = g.to_int_e7(5000.0, -7000.0)
    x, y = g.to_local(lat_e7 / 1e7, lon_e7 / 1e7)
    assert math.hypot(x - 5000.0, y + 7000.0) < 0.02
