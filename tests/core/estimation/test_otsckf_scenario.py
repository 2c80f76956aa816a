"""OTSCKF on the paper's turning target (section 5.1, the F1 turn), seeded, open loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.core.estimation import EstimatorConfig, make_estimator
from companion.core.estimation.models import (
    constant_turn,
    constant_turn_bias_jacobian,
    non_negative_speed,
)
from companion.core.estimation.otsckf import OTSCKF
from tests.core.estimation._otsckf_covariance import CovarianceOTSCKF
from tests.core.estimation._scenario import orbit_detections


def _run(name: str, seed: int) -> tuple[float, list[tuple[float, float, float]]]:
    est = make_estimator(name)
    data = orbit_detections(seed=seed, duration_s=70.0, t_start_s=85.0)
    truth0, det0 = data[0]
    state = est.initialise(det0, speed_m_s=truth0.speed_m_s + 1.0,
                           heading_rad=truth0.heading_rad - 0.15, speed_sigma_m_s=2.0,
                           heading_sigma_rad=0.2)
    sq = []
    turn = []
    for truth, det in data[1:]:
        res = est.update(state, det)
        state = res.state if res.accepted else est.predict(state, det.t_s)
        e = est.estimate(state)
        if truth.t_s >= 95.0:
            sq.append((e.north_m - truth.north_m) ** 2 + (e.east_m - truth.east_m) ** 2)
        turn.append((truth.t_s, e.turn_rate_rad_s, truth.turn_rate_rad_s))
    return math.sqrt(float(np.mean(sq))), turn


def test_turning_target_f1_otsckf_tracks_and_learns_the_turn_rate() -> None:
    rmse, turn = _run("otsckf", seed=21)
    assert rmse < 4.0, rmse
    late_turn = [est for t, est, _ in turn if 125.0 <= t < 150.0]
    # F1 = -0.0349 rad/s: the estimate settles on it (the filter had no turn-rate prior).
    assert np.mean(late_turn) == pytest.approx(-0.0349, abs=0.01)
    before = [est for t, est, _ in turn if 90.0 <= t < 100.0]
    assert abs(float(np.mean(before))) < 0.015


def test_turning_target_f1_otsckf_matches_its_augmented_oracle() -> None:
    # The two-stage filter linearises the bias coupling statistically; single short
    # runs differ from the joint cubature by a few per cent, the mean by less.
    seeds = (21, 22, 23)
    r_two_stage = [_run("otsckf", s)[0] for s in seeds]
    r_aug = [_run("ckf_aug", s)[0] for s in seeds]
    assert np.mean(r_two_stage) == pytest.approx(np.mean(r_aug), rel=0.05)
    assert max(abs(a / b - 1.0) for a, b in zip(r_two_stage, r_aug, strict=True)) < 0.1


def test_bias_jacobian_matches_finite_differences() -> None:
    x = np.array([10.0, -5.0, 0.8, 9.0])
    for omega in (0.0, 1e-6, 0.03, -0.3):
        for dt in (0.1, 2.0):
            h = 1e-6
            fp = constant_turn(x[None, :], omega + h, dt)[0]
            fm = constant_turn(x[None, :], omega - h, dt)[0]
            fd = (fp - fm) / (2 * h)
            assert np.allclose(constant_turn_bias_jacobian(x, omega, dt), fd, atol=1e-6)


def test_constant_turn_step_is_exact_and_composes() -> None:
    x = np.array([[0.0, 0.0, 0.3, 5.0]])
    whole = constant_turn(x, 0.1, 10.0)
    halves = constant_turn(constant_turn(x, 0.1, 5.0), 0.1, 5.0)
    assert np.allclose(whole, halves, atol=1e-12)
    full_circle = constant_turn(x, 2 * math.pi / 50.0, 50.0)
    assert np.allclose(full_circle[0, :2], [0.0, 0.0], atol=1e-12)


def test_reversed_speed_is_the_same_motion_and_the_same_distribution() -> None:
    rng = np.random.default_rng(3)
    x = np.array([5.0, 7.0, 2.9, -6.0, 0.02])
    M = rng.standard_normal((5, 5))
    P = M @ M.T + np.eye(5)
    y, Py = non_negative_speed(x, P)
    assert y[3] == 6.0 and -math.pi < y[2] <= math.pi
    assert np.allclose(constant_turn(x[None, :], 0.02, 3.0)[0, :2],
                       constant_turn(y[None, :], 0.02, 3.0)[0, :2])
    # Samples mapped through the reparametrisation have the new covariance (linear map).
    J = np.diag([1.0, 1.0, 1.0, -1.0, 1.0])
    assert np.allclose(Py, J @ P @ J.T)
    same, same_P = non_negative_speed(y, Py)
    assert same is y and same_P is Py


def test_square_root_otsckf_equals_the_covariance_form_recursion() -> None:
    """The production filter propagates Sbar by QR; the oracle propagates Pbar itself."""
    cov_form = CovarianceOTSCKF(EstimatorConfig(gate_probability=1.0 - 1e-15))
    sqrt_form = OTSCKF(EstimatorConfig(gate_probability=1.0 - 1e-15))
    data = orbit_detections(seed=5, duration_s=200.0, t_start_s=90.0)
    truth0, det0 = data[0]
    prior = {"speed_m_s": 7.5, "heading_rad": truth0.heading_rad + 0.1,
             "speed_sigma_m_s": 2.0, "heading_sigma_rad": 0.2}
    a = sqrt_form.initialise(det0, **prior)
    b = cov_form.initialise(det0, **prior)
    worst = 0.0
    for _, det in data[1:]:
        ra, rb = sqrt_form.update(a, det), cov_form.update(b, det)
        assert ra.accepted and rb.accepted
        a, b = ra.state, rb.state
        ea, eb = sqrt_form.estimate(a), cov_form.estimate(b)
        dx = ea.mean - eb.mean
        dx[2] = math.remainder(dx[2], 2 * math.pi)
        worst = max(worst, float(np.linalg.norm(dx) / np.linalg.norm(eb.mean)),
                    float(np.linalg.norm(ea.covariance - eb.covariance)
                          / np.linalg.norm(eb.covariance)),
                    abs(ea.turn_rate_rad_s - eb.turn_rate_rad_s) / 0.35)
    print(f"square-root vs covariance OTSCKF, worst relative difference: {worst:.2e}")
    assert worst < 1e-9
    # The factor is triangular and reproduces Pbar.
    assert np.allclose(np.triu(a.Sbar, 1), 0.0)
    assert np.allclose(a.Sbar @ a.Sbar.T, b.Pbar, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("name", ["otsckf", "ckf_aug", "ckf_cv", "imm"])
def test_default_prior_acquires_a_target_45_deg_off_its_heading(name: str) -> None:
    """No velocity information at all (speed 0 +- 10 m/s, heading 0 +- 1 rad) against
    the paper's target at 45 deg: every filter acquires it within 30 s."""
    est = make_estimator(name)
    data = orbit_detections(seed=8, duration_s=60.0)
    state = est.initialise(data[0][1])
    sq = []
    for truth, det in data[1:]:
        res = est.update(state, det)
        state = res.state if res.accepted else est.predict(state, det.t_s)
        e = est.estimate(state)
        if truth.t_s >= 30.0:
            sq.append((e.north_m - truth.north_m) ** 2 + (e.east_m - truth.east_m) ** 2)
            assert abs(math.remainder(e.heading_rad - truth.heading_rad, 2 * math.pi)) < 0.5
    assert math.sqrt(float(np.mean(sq))) < 6.0
