from __future__ import annotations

import math

import pytest

from sim_bridge.dynamics.fixed_wing import (
    GRAVITY_M_S2,
    AircraftState,
    AirframeParams,
    Controls,
    step,
)


def _fly(bank_deg: float, seconds: float, wind: tuple[float, float] = (0.0, 0.0)) -> AircraftState:
    params = AirframeParams()
    s = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0)
    c = Controls(math.radians(bank_deg), 25.0, 100.0)
    for _ in range(int(seconds * 50)):
        s = step(s, c, wind, 0.02, params)
    return s


def test_steady_turn_radius_matches_coordinated_turn() -> None:
    s = _fly(30.0, 5.0)
    assert math.isclose(s.bank_rad, math.radians(30.0), rel_tol=1e-3)
    radius = 25.0**2 / (GRAVITY_M_S2 * math.tan(math.radians(30.0)))
    # Fly a full circle from steady bank; the end point comes back to the start.
    params = AirframeParams()
    start = s
    c = Controls(math.radians(30.0), 25.0, 100.0)
    period = 2 * math.pi * radius / 25.0
    for _ in range(round(period / 0.01)):
        s = step(s, c, (0.0, 0.0), 0.01, params)
    assert math.hypot(s.north_m - start.north_m, s.east_m - start.east_m) < 0.02 * radius


def test_positive_bank_turns_clockwise() -> None:
    s = _fly(20.0, 2.0)
    assert s.heading_rad > 0.0 and s.east_m > 0.0


def test_bank_is_limited_in_angle_and_rate() -> None:
    params = AirframeParams()
    s = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0)
    s1 = step(s, Controls(math.radians(89.0), 25.0, 100.0), (0.0, 0.0), 0.02, params)
    assert s1.roll_rate_rad_s <= params.roll_rate_limit_rad_s + 1e-12
    s2 = _fly(89.0, 10.0)
    assert s2.bank_rad <= params.bank_limit_rad + 1e-12


def test_wind_drifts_the_ground_track() -> None:
    s = _fly(0.0, 10.0, wind=(0.0, 5.0))
    assert math.isclose(s.east_m, 50.0, rel_tol=1e-6)
    assert math.isclose(s.groundspeed_m_s, math.hypot(25.0, 5.0), rel_tol=1e-9)


def test_invalid_params_are_refused() -> None:
    with pytest.raises(ValueError, match="bank_limit_rad"):
        AirframeParams(bank_limit_rad=2.0)
