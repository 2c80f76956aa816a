from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.fusion import covariance_intersection, fuse_all, predict_estimate
from companion.core.types import TargetEstimate


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return a @ a.T + 0.1 * np.eye(n)


def test_identical_estimates_are_not_made_more_confident() -> None:
    p = np.diag([100.0, 100.0, 0.01, 1.0])
    x = np.array([10.0, 20.0, 0.5, 8.0])
    xf, pf, _ = covariance_intersection(x, p, x, p)
    np.testing.assert_allclose(xf, x, atol=1e-9)
    np.testing.assert_allclose(pf, p, rtol=1e-6)


def test_complementary_estimates_shrink_each_axis() -> None:
    # One UAV sees the target well in north, the other in east (orthogonal bearings).
    pa = np.diag([4.0, 400.0, 0.01, 1.0])
    pb = np.diag([400.0, 4.0, 0.01, 1.0])
    x = np.zeros(4)
    _, pf, w = covariance_intersection(x, pa, x, pb)
    assert 0.0 < w < 1.0
    assert np.trace(pf) < min(np.trace(pa), np.trace(pb))
    assert pf[0, 0] < 10.0 and pf[1, 1] < 10.0


def test_headings_are_fused_across_the_wrap() -> None:
    p = np.diag([1.0, 1.0, 0.01, 1.0])
    xa = np.array([0.0, 0.0, math.pi - 0.05, 8.0])
    xb = np.array([0.0, 0.0, -math.pi + 0.05, 8.0])
    xf, _, _ = covariance_intersection(xa, p, xb, p)
    # The fused heading lies on the short arc between the two, across +-pi...
    assert abs(math.remainder(xf[2] - math.pi, 2 * math.pi)) <= 0.05 + 1e-9
    # ...and equals what the unwrapped equivalent gives.
    xu, _, _ = covariance_intersection(xa, p, xb + np.array([0, 0, 2 * math.pi, 0]), p)
    assert math.remainder(xf[2] - xu[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_fusion_is_consistent_with_unknown_correlation() -> None:
    """Monte Carlo: strongly correlated errors; the CI NEES stays within its dof."""
    rng = np.random.default_rng(7)
    pa = np.diag([25.0, 100.0, 0.02, 1.0])
    pb = np.diag([100.0, 25.0, 0.02, 1.0])
    la, lb = np.linalg.cholesky(pa), np.linalg.cholesky(pb)
    nees = []
    for _ in range(300):
        common = rng.normal(size=4)
        ea = la @ (0.8 * common + 0.6 * rng.normal(size=4))
        eb = lb @ (0.8 * common + 0.6 * rng.normal(size=4))
        xf, pf, _ = covariance_intersection(ea, pa, eb, pb)
        nees.append(float(xf @ np.linalg.solve(pf, xf)))
    assert float(np.mean(nees)) < 4.0


@given(st.integers(min_value=0, max_value=2**31))
def test_fused_covariance_is_spd_and_no_worse_than_the_best_input(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pa, pb = _random_spd(rng, 4), _random_spd(rng, 4)
    xf, pf, w = covariance_intersection(rng.normal(size=4), pa, rng.normal(size=4), pb)
    assert np.all(np.isfinite(xf)) and 0.0 <= w <= 1.0
    np.testing.assert_allclose(pf, pf.T)
    assert np.all(np.linalg.eigvalsh(pf) > 0.0)
    assert np.trace(pf) <= min(np.trace(pa), np.trace(pb)) * (1 + 1e-6)


def test_fuse_all_needs_an_estimate() -> None:
    with pytest.raises(ValueError):
        fuse_all([])
    x = np.ones(4)
    p = np.eye(4)
    xf, pf = fuse_all([(x, p), (x, 2 * p), (x, 3 * p)])
    np.testing.assert_allclose(xf, x)
    assert np.trace(pf) <= 4.0 + 1e-9


def test_predict_estimate_follows_the_turn_and_grows_the_covariance() -> None:
    # 8 m/s heading north, turning clockwise at 0.04 rad/s: a quarter circle in 39.27 s.
    est = TargetEstimate(10.0, np.array([0.0, 0.0, 0.0, 8.0]), np.diag([4.0, 4.0, 1e-4, 0.01]),
                         0.04, 1e-6)
    out = predict_estimate(est, 10.0 + (math.pi / 2) / 0.04)
    r = 8.0 / 0.04
    # (the cubature mean over the heading spread sits ~1 cm inside the nominal arc)
    np.testing.assert_allclose(out.mean[:2], [r, r], atol=0.05)
    assert out.mean[2] == pytest.approx(math.pi / 2, abs=1e-9)
    assert np.all(np.diag(out.covariance) > np.diag(est.covariance))
    assert predict_estimate(est, 10.0) is est
    with pytest.raises(ValueError):
        predict_estimate(est, 9.0)


@given(st.integers(min_value=0, max_value=2**31))
def test_intersection_matches_the_textbook_form_on_a_grid_of_weights(seed: int) -> None:
    """Oracle: P^-1 = w Pa^-1 + (1-w) Pb^-1 with explicit inverses, w on a fine grid."""
    rng = np.random.default_rng(seed)
    pa, pb = _random_spd(rng, 4), _random_spd(rng, 4)
    xa, xb = rng.normal(size=4), rng.normal(size=4)
    xb[2] = xa[2] + 0.5  # the two headings close: no alignment across the wrap
    ia, ib = np.linalg.inv(pa), np.linalg.inv(pb)
    grid = np.linspace(0.0, 1.0, 2001)
    traces = [np.trace(np.linalg.inv(w * ia + (1 - w) * ib)) for w in grid]
    w_ref = float(grid[int(np.argmin(traces))])
    xf, pf, w = covariance_intersection(xa, pa, xb, pb)
    p_w = np.linalg.inv(w * ia + (1 - w) * ib)
    np.testing.assert_allclose(pf, p_w, rtol=1e-9, atol=1e-12)
    x_ref = p_w @ (w * ia @ xa + (1 - w) * ib @ xb)
    x_ref[2] = math.remainder(x_ref[2], 2 * math.pi)  # the fused heading comes wrapped
    np.testing.assert_allclose(xf, x_ref, rtol=1e-9, atol=1e-12)
    assert np.trace(pf) <= min(traces) * (1 + 1e-6)
    assert abs(w - w_ref) < 0.02 or np.trace(pf) <= min(traces) * (1 + 1e-9)
