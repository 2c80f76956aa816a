"""``companion eval estimation``: the function API, the CLI outputs, metrics and the bound."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from companion.core.estimation.ckf import TurnRateStateModel
from companion.core.estimation.models import constant_turn
from companion.eval import estimation
from companion.eval.metrics import anees_band, nees, rmse, state_errors
from companion.eval.pcrlb import measurement_jacobian, motion_jacobian, pcrlb_position

SHORT = replace(estimation.scenario("paper-5.1"), name="paper-5.1-short", duration_s=40.0)


def test_truth_and_observer_follow_the_scenario() -> None:
    truth = estimation.simulate_truth(SHORT)
    assert truth.t_s[0] == 0.0 and truth.t_s[-1] == pytest.approx(40.0)
    assert len(truth.t_s) == 401
    rel = truth.observer_ne_m - truth.state[:, :2]
    assert np.allclose(np.hypot(rel[:, 0], rel[:, 1]), 200.0)
    phase = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    assert np.allclose(np.diff(phase), 25.0 / 200.0 * 0.1)  # clockwise at V/R
    static = estimation.simulate_truth(replace(estimation.scenario("paper-5.1-static"),
                                               duration_s=5.0))
    assert np.all(static.observer_ne_m == 0.0)


def test_run_once_is_seeded_and_shares_detections_between_filters() -> None:
    a = estimation.run_once(SHORT, ["otsckf", "ckf_cv"], seed=4)
    b = estimation.run_once(SHORT, ["otsckf"], seed=4)
    c = estimation.run_once(SHORT, ["otsckf"], seed=4, run=1)
    assert a.detections == b.detections
    assert np.array_equal(a.tracks["otsckf"].mean, b.tracks["otsckf"].mean)
    assert a.detections != c.detections
    track = a.tracks["otsckf"]
    assert track.mean.shape == (401, 4) and track.cov.shape == (401, 4, 4)
    err = state_errors(track.mean, a.truth.state[:, :4])
    assert rmse(np.hypot(err[100:, 0], err[100:, 1])) < 10.0


def test_cli_writes_json_report_and_plot(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(estimation.SCENARIOS, "paper-5.1", SHORT)
    parser = argparse.ArgumentParser()
    estimation.add_arguments(parser)
    args = parser.parse_args(["--scenario", "paper-5.1", "--runs", "2", "--seed", "3",
                              "--json", str(tmp_path / "e.json"), "--report",
                              str(tmp_path / "e.md"), "--plot", str(tmp_path / "e.png"),
                              "--filters", "otsckf,ckf_aug,ckf_cv,imm"])
    assert estimation.main(args) == 0
    summary = json.loads((tmp_path / "e.json").read_text())
    assert {"scenario", "runs", "seed", "pcrlb_position_m", "filters"} <= set(summary)
    assert summary["runs"] == 2 and summary["seed"] == 3
    for name in ("otsckf", "ckf_aug", "ckf_cv", "imm"):
        m = summary["filters"][name]
        assert {"position_rmse_m", "speed_rmse_m_s", "heading_rmse_rad",
                "turn_rate_rmse_rad_s", "anees", "rejected", "lost_runs",
                "position_rmse_median_run_m"} <= set(m)
        assert all(math.isfinite(m[k]) for k in ("position_rmse_m", "anees"))
    assert "| otsckf |" in (tmp_path / "e.md").read_text()
    assert "PCRLB" in (tmp_path / "e.md").read_text()
    assert (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"
    bad = parser.parse_args(["--filters", "otsckf,ekf"])
    assert estimation.main(bad) == 2


def test_anees_band_is_the_chi_square_quantile() -> None:
    lo, hi = anees_band(4, 100)
    assert lo == pytest.approx(chi2.ppf(0.025, 400) / 100)
    assert hi == pytest.approx(chi2.ppf(0.975, 400) / 100)
    assert lo < 4.0 < hi
    # NEES of errors drawn from the covariance averages to the dimension.
    rng = np.random.default_rng(0)
    P = np.diag([4.0, 9.0, 0.01, 1.0])
    e = rng.multivariate_normal(np.zeros(4), P, size=20000)
    assert nees(e, np.broadcast_to(P, (20000, 4, 4))).mean() == pytest.approx(4.0, rel=0.03)
    assert state_errors(np.array([[0, 0, 3.1, 0]]), np.array([[0, 0, -3.1, 0]]))[0, 2] \
        == pytest.approx(6.2 - 2 * math.pi)


def test_pcrlb_jacobians_match_finite_differences() -> None:
    x = np.array([100.0, -40.0, 0.7, 8.0, 0.05])
    F = motion_jacobian(x, 0.5)
    for j in range(5):
        e = np.zeros(5)
        e[j] = 1e-6
        fp = constant_turn((x + e)[None, :], x[4] + e[4], 0.5)[0]
        fm = constant_turn((x - e)[None, :], x[4] - e[4], 0.5)[0]
        assert np.allclose((fp - fm) / 2e-6, F[:, j], atol=1e-6)
    H = measurement_jacobian(x, 10.0, 20.0)
    dn, de = x[0] - 10.0, x[1] - 20.0
    assert np.allclose(H[0, :2], [dn, de] / np.hypot(dn, de))
    assert np.allclose(H[1, :2], [-de, dn] / (dn * dn + de * de))


def test_pcrlb_of_a_static_target_equals_the_information_sum() -> None:
    """Near-zero process noise, static target: the bound is the batch CRLB of the position."""
    model = TurnRateStateModel(1e-12, 1e-12, 1e-14)
    n = 50
    t = np.arange(n) * 1.0
    truth = np.tile([300.0, 400.0, 0.0, 0.0, 0.0], (n, 1))
    rng = np.random.default_rng(1)
    obs = rng.uniform(-200, 200, size=(n, 2))
    prior = np.diag([1e6, 1e6, 1.0, 1e-6, 1e-6])
    bound = pcrlb_position([truth], [obs], t, model, prior, 20.0, 0.01)
    R_inv = np.diag([1 / 400.0, 1e4])
    J = np.linalg.inv(prior)[:2, :2].copy()
    for k in range(1, n):
        H = measurement_jacobian(truth[k], obs[k, 0], obs[k, 1])[:, :2]
        J += H.T @ R_inv @ H
    assert bound[-1] == pytest.approx(math.sqrt(np.trace(np.linalg.inv(J))), rel=1e-3)
    assert np.all(np.diff(bound[1:]) <= 1e-9)
