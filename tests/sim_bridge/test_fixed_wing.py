from __future__ import annotations

import math

import pytest

from sim_bridge.angles import wrap_angle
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


def _steady_turn(params: AirframeParams, bank_deg: float = 30.0, seconds: float = 20.0,
                 dt_s: float = 0.02) -> tuple[list[AircraftState], float]:
    """States of a turn at constant bank and airspeed, and the heading turned (rad, unwrapped)."""
    s = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0, bank_rad=math.radians(bank_deg))
    c = Controls(math.radians(bank_deg), 25.0, 100.0)
    states, turned = [s], 0.0
    for _ in range(round(seconds / dt_s)):
        s1 = step(s, c, (0.0, 0.0), dt_s, params)
        turned += math.remainder(s1.heading_rad - s.heading_rad, 2.0 * math.pi)
        states.append(s1)
        s = s1
    return states, turned


def test_turn_rate_ratio_0_7_turns_at_0_7_of_the_coordinated_rate() -> None:
    ideal = GRAVITY_M_S2 * math.tan(math.radians(30.0)) / 25.0
    states, turned = _steady_turn(AirframeParams(turn_rate_ratio=0.7))
    assert math.isclose(turned / 20.0, 0.7 * ideal, rel_tol=1e-6)
    assert all(math.isclose(s.bank_rad, math.radians(30.0), rel_tol=1e-12) for s in states)
    assert math.isclose(states[-1].heading_rate_rad_s, 0.7 * ideal, rel_tol=1e-12)
    # The path is the wider circle of that turn: radius V / (0.7 g tan(bank) / V), the
    # centre to the right of the initial (northward) heading.
    radius = 25.0 / (0.7 * ideal)
    for s in states:
        assert math.isclose(math.hypot(s.north_m, s.east_m - radius), radius, rel_tol=1e-6)


def test_turn_rate_ratio_1_is_the_coordinated_turn_exactly() -> None:
    omega = GRAVITY_M_S2 * math.tan(math.radians(30.0)) / 25.0
    states, _ = _steady_turn(AirframeParams(turn_rate_ratio=1.0))
    default, _ = _steady_turn(AirframeParams())
    assert states == default
    heading = 0.0
    for s in states[1:]:
        heading = wrap_angle(heading + omega * 0.02)  # the step before the ratio
        assert s.heading_rad == heading
        assert s.heading_rate_rad_s == omega


@pytest.mark.parametrize("ratio", [0.2, 1.6, math.nan, math.inf])
def test_invalid_turn_rate_ratios_are_refused(ratio: float) -> None:
    with pytest.raises(ValueError, match="turn_rate_ratio"):
        AirframeParams(turn_rate_ratio=ratio)


def test_turn_rate_ratio_bounds_are_accepted() -> None:
    assert AirframeParams(turn_rate_ratio=0.3).turn_rate_ratio == 0.3
    assert AirframeParams(turn_rate_ratio=1.5).turn_rate_ratio == 1.5
