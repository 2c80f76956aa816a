"""The emulator's tangent-plane geodesy against pymap3d (an independent oracle)."""

from __future__ import annotations

import math

import pymap3d
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.autopilot.geo import GeoOrigin

M_PER_DEG_LAT = 111_320.0  # enough to express a latitude error in metres


@given(lat0=st.floats(-80.0, 80.0), lon0=st.floats(-180.0, 180.0), h0=st.floats(-100.0, 4000.0),
       north=st.floats(-50_000.0, 50_000.0), east=st.floats(-50_000.0, 50_000.0),
       alt=st.floats(-200.0, 5000.0))
def test_to_geodetic_matches_pymap3d_to_a_millimetre_over_50_km(
        lat0: float, lon0: float, h0: float, north: float, east: float, alt: float) -> None:
    origin = GeoOrigin(lat0, lon0, h0)
    lat, lon, h = origin.to_geodetic(north, east, alt)
    lat_ref, lon_ref, h_ref = pymap3d.ned2geodetic(north, east, -alt, lat0, lon0, h0, deg=True)
    dlon = (lon - float(lon_ref) + 180.0) % 360.0 - 180.0
    assert abs(lat - float(lat_ref)) * M_PER_DEG_LAT < 1e-3
    assert abs(dlon) * M_PER_DEG_LAT * math.cos(math.radians(lat)) < 1e-3
    assert abs(h - float(h_ref)) < 1e-3


@given(north=st.floats(-30_000.0, 30_000.0), east=st.floats(-30_000.0, 30_000.0),
       alt=st.floats(0.0, 3000.0))
def test_to_local_inverts_to_geodetic(north: float, east: float, alt: float) -> None:
    origin = GeoOrigin()
    n, e, a = origin.to_local(*origin.to_geodetic(north, east, alt))
    assert math.dist((n, e, a), (north, east, alt)) < 1e-3


def test_origin_is_its_own_point() -> None:
    origin = GeoOrigin(47.397742, 8.545594, 488.0)
    lat, lon, alt = origin.to_geodetic(0.0, 0.0, 0.0)
    assert abs(lat - 47.397742) < 1e-10 and abs(lon - 8.545594) < 1e-10
    assert abs(alt - 488.0) < 1e-6
