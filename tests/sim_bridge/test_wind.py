"""Wind: constant mean, and gusts with the Ornstein-Uhlenbeck statistics they claim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.world.wind import GustState, WindModel, initial_gust, step_gust, wind_ne_m_s


def _series(model: WindModel, dt_s: float, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = initial_gust(model, rng)
    out = np.empty((n, 2))
    for i in range(n):
        out[i] = wind_ne_m_s(model, g)
        g = step_gust(model, g, dt_s, rng)
    return out


def test_constant_wind_without_gusts_is_exactly_the_mean() -> None:
    w = _series(WindModel(3.0, -4.0), 0.02, 100, seed=1)
    assert np.all(w == np.array([3.0, -4.0]))


def test_gusts_have_the_stationary_sigma_and_correlation_time() -> None:
    sigma, tau, dt = 2.0, 5.0, 0.5
    model = WindModel(1.0, 0.0, sigma, tau)
    w = _series(model, dt, 40_000, seed=7)
    g = w - np.array([1.0, 0.0])
    # 40 000 samples at dt = tau / 10: about 2000 independent ones, so the sample
    # std is within ~3 % and the lag-tau autocorrelation within ~0.05 (4 sigma).
    assert np.std(g, axis=0) == pytest.approx([sigma, sigma], rel=0.06)
    lag = round(tau / dt)
    for k in range(2):
        x = g[:, k]
        rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
        assert rho == pytest.approx(math.exp(-1.0), abs=0.08)
    # Components are independent.
    assert abs(np.corrcoef(g[:, 0], g[:, 1])[0, 1]) < 0.1


def test_transition_is_exact_for_any_step() -> None:
    # Two half steps have the same conditional mean and variance as one full step.
    model = WindModel(0.0, 0.0, 1.5, 4.0)
    start = GustState(2.0, -1.0)
    one = np.array([[step_gust(model, start, 2.0, np.random.default_rng(s)).north_m_s]
                    for s in range(4000)])
    two = np.array([[step_gust(model, step_gust(model, start, 1.0, rng := np.random.default_rng(
        10_000 + s)), 1.0, rng).north_m_s] for s in range(4000)])
    mean = 2.0 * math.exp(-0.5)
    var = 1.5**2 * (1.0 - math.exp(-1.0))
    for x in (one, two):
        assert float(np.mean(x)) == pytest.approx(mean, abs=4 * math.sqrt(var / 4000))
        assert float(np.var(x)) == pytest.approx(var, rel=0.1)


def test_same_seed_same_gusts() -> None:
    model = WindModel(0.0, 0.0, 1.0, 3.0)
    assert np.array_equal(_series(model, 0.1, 50, 3), _series(model, 0.1, 50, 3))
    assert not np.array_equal(_series(model, 0.1, 50, 3), _series(model, 0.1, 50, 4))


def test_invalid_models_are_refused() -> None:
    with pytest.raises(ValueError, match="gust_sigma"):
        WindModel(gust_sigma_m_s=-1.0)
    with pytest.raises(ValueError, match="time_constant"):
        WindModel(gust_time_constant_s=0.0)
