"""The wind triangle and its low-pass: pure, time an argument."""

from __future__ import annotations

import math

import pytest

from companion.core.wind import WindFromTelemetry, wind_triangle


def test_triangle_is_ground_velocity_minus_air_velocity() -> None:
    assert wind_triangle(25.0, 0.0, 25.0, 0.0) == (0.0, 0.0)
    wn, we = wind_triangle(3.0, 20.0, 20.0, math.pi / 2)
    assert (wn, we) == (pytest.approx(3.0), pytest.approx(0.0, abs=1e-12))


def test_low_pass_reaches_a_constant_wind_and_is_ready_after_one_time_constant() -> None:
    est = WindFromTelemetry(time_constant_s=2.0)
    for i in range(40):  # 4 s at 10 Hz, heading turning: the same 4 m/s wind north
        yaw = 0.2 * i
        assert est.sample(0.1 * i, 18.0 * math.cos(yaw) + 4.0, 18.0 * math.sin(yaw), 18.0, yaw)
        assert est.ready or i <= 20  # covered 0.1 i s after sample i
        assert not est.ready or i >= 19
    assert (est.north_m_s, est.east_m_s) == (pytest.approx(4.0), pytest.approx(0.0, abs=1e-9))
    assert est.last_t_s == pytest.approx(3.9)


def test_time_constant_must_be_positive() -> None:
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError):
            WindFromTelemetry(bad)
