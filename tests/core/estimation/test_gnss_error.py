"""A cooperative target's correlated GNSS error carried as two states by every estimator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.core.estimation import ESTIMATOR_NAMES, EstimatorConfig
from companion.core.estimation.ckf import TurnRateStateModel
from companion.core.estimation.gnss_error import (
    GnssErrorModel,
    gnss_error_sigma,
    gnss_widened_for_prior,
)
from companion.core.estimation.measurements import measurement_model
from companion.core.estimation.models import constant_turn
from companion.core.types import GnssFix, LineOfSight
from companion.eval import estimation
from companion.eval.metrics import state_errors


def test_the_error_states_decay_and_add_to_the_position_only() -> None:
    model = GnssErrorModel(TurnRateStateModel(0.01, 0.05, 5e-4), sigma_m=2.0, tau_s=30.0)
    X = np.array([[200.0, 100.0, 0.3, 5.0, 0.01, 1.5, -2.0]])
    Y = model.propagate(X, 3.0)
    a = math.exp(-3.0 / 30.0)
    assert np.allclose(Y[:, :5], constant_turn(X[:, :5], X[:, 4], 3.0))
    assert np.allclose(Y[:, 5:], a * X[:, 5:])
    Q = model.noise(3.0)
    assert np.allclose(np.diag(Q)[5:], 4.0 * (1.0 - a * a))
    fix = GnssFix(0.0, 200.0, 100.0, 4.0, 1.0, 1.0, 0.3)
    Z = measurement_model(fix, gnss_error=True).h(X)
    assert np.allclose(Z, measurement_model(fix).h(X) + np.array([[1.5, -2.0, 0.0, 0.0]]))
    los = LineOfSight(0.0, 0.5, 0.4, 0.01, 0.01, 0.0, 0.0, 100.0)
    assert np.allclose(measurement_model(los, gnss_error=True).h(X), measurement_model(los).h(X))
    assert gnss_error_sigma(3.0, 1.0) == pytest.approx(math.sqrt(8.0))
    assert gnss_error_sigma(1.0, 2.0) == 0.0
    wide = gnss_widened_for_prior(fix, 2.0)
    assert isinstance(wide, GnssFix) and wide.sigma_position_m == pytest.approx(math.sqrt(5.0))
    assert gnss_widened_for_prior(los, 2.0) is los


def test_config_refuses_two_sensors_error_states_and_a_bad_time_constant() -> None:
    with pytest.raises(ValueError, match="one sensor's error states"):
        EstimatorConfig(los_bias_sigma_rad=0.01, gnss_error_sigma_m=2.0)
    with pytest.raises(ValueError, match="gnss_error_tau_s"):
        EstimatorConfig(gnss_error_sigma_m=2.0, gnss_error_tau_s=0.0)
    with pytest.raises(ValueError, match="gnss_error_sigma_m"):
        EstimatorConfig(gnss_error_sigma_m=-1.0)
    assert EstimatorConfig(gnss_error_sigma_m=2.0).error_states


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_every_estimator_is_closer_with_the_receivers_error_as_states(name: str) -> None:
    # The emulator's receiver (3 m per axis, 1 m white, 30 s Gauss-Markov) on paper-5.1's
    # first 200 s; the filters' time constant is the default 60 s, not the receiver's.
    sc = replace(estimation.scenario("paper-5.1"), sensor="cooperative", duration_s=200.0)
    truth = estimation.simulate_truth(sc)
    keep = truth.t_s > sc.skip_s
    rmse = {}
    for tau in (0.0, 60.0):
        s = replace(sc, gnss_error_tau_s=tau)
        sq = 0.0
        for run in range(2):
            res = estimation.run_once(s, (name,), seed=4, run=run, truth=truth)
            err = state_errors(res.tracks[name].mean, truth.state[:, :4])
            sq += float(np.mean(err[keep, 0] ** 2 + err[keep, 1] ** 2))
        rmse[tau] = math.sqrt(sq / 2)
    assert rmse[60.0] < 0.85 * rmse[0.0], rmse
