"""The wind estimate: the triangle average, WIND_COV preferred, through the real codec."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.adapters.mavlink.tracker import VehicleTracker, WindFromTelemetry
from companion.core.geometry import GeodeticOrigin
from tracking_dialect import mavlink

ORIGIN = GeodeticOrigin(math.radians(47.397742), math.radians(8.545594), 488.0)
TX = mavlink.MAVLink(None, 1, 1)


def _codec(msg: object) -> object:
    """Encode with the autopilot's ids and decode again, as the link would."""
    rx = mavlink.MAVLink(None, 255, 191)
    return rx.decode(bytearray(msg.pack(TX)))  # type: ignore[attr-defined]


def _orbit(t_s: float, wind_ne: tuple[float, float], airspeed_m_s: float = 25.0,
           radius_m: float = 200.0) -> tuple[float, float, float, float, float, float]:
    """An air-relative circle drifting with the wind: position, ground velocity, yaw, rate."""
    omega = airspeed_m_s / radius_m
    psi = omega * t_s
    north = radius_m * math.sin(psi) + wind_ne[0] * t_s
    east = -radius_m * math.cos(psi) + wind_ne[1] * t_s
    vn = airspeed_m_s * math.cos(psi) + wind_ne[0]
    ve = airspeed_m_s * math.sin(psi) + wind_ne[1]
    return north, east, vn, ve, math.remainder(psi, 2.0 * math.pi), omega


@settings(max_examples=60, deadline=None)
@given(st.floats(-15.0, 15.0), st.floats(-15.0, 15.0), st.floats(12.0, 35.0),
       st.floats(-math.pi, math.pi))
def test_noiseless_triangle_gives_the_wind_exactly(wn: float, we: float, airspeed: float,
                                                   yaw0: float) -> None:
    est = WindFromTelemetry(time_constant_s=5.0)
    for i in range(100):
        yaw = yaw0 + 0.1 * i
        est.sample(0.1 * i, airspeed * math.cos(yaw) + wn, airspeed * math.sin(yaw) + we,
                   airspeed, yaw)
    assert est.ready
    assert (est.north_m_s, est.east_m_s) == (pytest.approx(wn, abs=1e-9),
                                             pytest.approx(we, abs=1e-9))


def test_noisy_samples_on_an_orbit_average_to_the_wind() -> None:
    # Airspeed error 1 m/s and heading error 3 deg per sample (seeded): single
    # samples are off by ~1.6 m/s; the 20 s average over an orbit is not.
    rng = np.random.default_rng(4)
    wind = (0.0, 8.0)
    est = WindFromTelemetry(time_constant_s=20.0)
    for i in range(1200):  # 120 s at 10 Hz
        t = 0.1 * i
        _, _, vn, ve, yaw, _ = _orbit(t, wind)
        est.sample(t, vn, ve, 25.0 + rng.normal(0.0, 1.0), yaw + rng.normal(0.0, 0.05))
        if t < 19.9:
            assert not est.ready
    assert est.ready
    assert math.hypot(est.north_m_s - wind[0], est.east_m_s - wind[1]) < 0.5


def test_unusable_samples_are_ignored_and_a_long_gap_starts_again() -> None:
    est = WindFromTelemetry(time_constant_s=10.0)
    assert not est.sample(0.0, 20.0, 0.0, 2.0, 0.0)  # not flying on the wing
    assert not est.sample(0.0, math.nan, 0.0, 20.0, 0.0)
    assert est.sample(0.0, 20.0, 0.0, 18.0, 0.0)
    assert not est.sample(0.0, 20.0, 0.0, 18.0, 0.0)  # no time passed
    for i in range(1, 120):
        est.sample(0.1 * i, 20.0, 0.0, 18.0, 0.0)
    assert est.ready and est.north_m_s == pytest.approx(2.0)
    est.sample(100.0, 20.0, 0.0, 25.0, 0.0)  # 88 s later: the old average is dropped
    assert not est.ready and est.north_m_s == pytest.approx(-5.0)


def _feed_orbit(tr: VehicleTracker, t0_s: float, t1_s: float,
                wind: tuple[float, float]) -> float:
    """Telemetry as ArduPilot sends it: ATTITUDE and GLOBAL_POSITION_INT at 10 Hz, VFR_HUD
    at 2 Hz, ATTITUDE 30 ms before the fix."""
    t = t0_s
    while t < t1_s:
        north, east, vn, ve, yaw, rate = _orbit(t - 0.03, wind)
        tr.handle(_codec(TX.attitude_encode(0, 0.3, 0.0, yaw, 0.0, 0.0, rate)), t - 0.03)
        if round(t * 10) % 5 == 0:
            tr.handle(_codec(TX.vfr_hud_encode(25.0, math.hypot(vn, ve), 0, 45, 100.0, 0.0)),
                      t - 0.02)
        north, east, vn, ve, _, _ = _orbit(t, wind)
        lat, lon, alt = ORIGIN.to_geodetic(north, east, -100.0)
        tr.handle(_codec(TX.global_position_int_encode(
            0, round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7),
            round(alt * 1000), 100_000, round(vn * 100), round(ve * 100), 0, 0)), t)
        t = round(t + 0.1, 6)
    return t


def test_tracker_estimates_the_wind_from_telemetry_and_prefers_wind_cov() -> None:
    tr = VehicleTracker(sysid=1, personality="ardupilot", origin=ORIGIN,
                        wind_time_constant_s=20.0)
    assert tr.wind(0.0).source == "none" and tr.wind(0.0).north_m_s == 0.0
    wind = (-3.0, 8.0)
    t = _feed_orbit(tr, 0.0, 90.0, wind)
    w = tr.wind(t)
    assert w.source == "telemetry"
    # Exact but for the cm/s and 1e-7 deg quantisation and the low-pass lag.
    assert math.hypot(w.north_m_s - wind[0], w.east_m_s - wind[1]) < 0.15
    tr.handle(_codec(TX.wind_cov_encode(0, 1.0, 2.0, 0.0, 0.5, 0.5, 100.0, 0.5, 0.5)), t)
    assert tr.wind(t + 1.0).source == "wind_cov"
    assert (tr.wind(t + 1.0).north_m_s, tr.wind(t + 1.0).east_m_s) == (1.0, 2.0)
    # WIND_COV gone quiet: back to the triangle (still fed meanwhile).
    t = _feed_orbit(tr, t, t + 5.0, wind)
    assert tr.wind(t).source == "telemetry"
    tr.handle(_codec(TX.wind_cov_encode(0, math.nan, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
              t)
    assert tr.wind(t).source == "telemetry"  # PX4 sends NaN before its estimator runs
