from __future__ import annotations

import math

import pymap3d
from hypothesis import given
from hypothesis import strategies as st

from companion.core.geometry import GeodeticOrigin, bearing_rad, wrap_angle, wrap_angles

EARTH_RADIUS_M = 6.371e6  # enough to express an angle error in metres
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@given(finite)
def test_wrap_angle_is_idempotent_and_in_range(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert wrap_angle(w) == w
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-6)
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-6)


def test_wrap_angle_maps_minus_pi_to_pi() -> None:
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angles([-math.pi, 3 * math.pi])[0] == math.pi


def test_bearing_is_clockwise_from_north() -> None:
    assert bearing_rad(1.0, 0.0) == 0.0
    assert math.isclose(bearing_rad(0.0, 1.0), math.pi / 2)
    assert math.isclose(bearing_rad(0.0, -1.0), -math.pi / 2)


def test_geodetic_round_trip_and_axes() -> None:
    origin = GeodeticOrigin(math.radians(47.397742), math.radians(8.545594), 488.0)
    lat, lon, alt = origin.to_geodetic(500.0, -300.0, -100.0)
    assert lat > origin.lat_rad and lon < origin.lon_rad
    assert math.isclose(alt, 588.0, abs_tol=0.05)
    n, e, d = origin.to_ned(lat, lon, alt)
    assert math.isclose(n, 500.0, abs_tol=1e-6)
    assert math.isclose(e, -300.0, abs_tol=1e-6)
    assert math.isclose(d, -100.0, abs_tol=1e-6)


@given(lat0=st.floats(-1.4, 1.4), lon0=st.floats(-math.pi, math.pi), h0=st.floats(-100.0, 4000.0),
       north=st.floats(-50_000.0, 50_000.0), east=st.floats(-50_000.0, 50_000.0),
       down=st.floats(-5000.0, 200.0))
def test_tangent_plane_matches_pymap3d_to_a_millimetre_over_50_km(
        lat0: float, lon0: float, h0: float, north: float, east: float, down: float) -> None:
    origin = GeodeticOrigin(lat0, lon0, h0)
    lat, lon, h = origin.to_geodetic(north, east, down)
    ref = pymap3d.ned2geodetic(north, east, down, lat0, lon0, h0, deg=False)
    ref_lat, ref_lon, ref_h = (float(v) for v in ref)
    assert abs(lat - ref_lat) * EARTH_RADIUS_M < 1e-3
    assert abs(wrap_angle(lon - ref_lon)) * EARTH_RADIUS_M * math.cos(lat) < 1e-3
    assert abs(h - ref_h) < 1e-3
    n, e, d = origin.to_ned(ref_lat, ref_lon, ref_h)
    assert math.dist((n, e, d), (north, east, down)) < 1e-3
