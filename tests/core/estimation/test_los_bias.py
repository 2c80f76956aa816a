"""The camera's line-of-sight bias carried as two states by every estimator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.core.estimation import ESTIMATOR_NAMES, EstimatorConfig, make_estimator
from companion.core.estimation.los_bias import LosBiasedModel, widened_for_prior
from companion.core.estimation.measurements import measurement_model
from companion.core.estimation.models import constant_turn
from companion.core.estimation.otsckf import otsckf
from companion.core.types import Detection, LineOfSight

BIAS_RAD = (math.radians(-1.2), math.radians(0.8))  # azimuth, depression
HEIGHT_M = 100.0
LOS_SIGMA_RAD = math.radians(0.2)


def _sight(t_s: float, target: tuple[float, float], camera: tuple[float, float],
           rng: np.random.Generator, bias: tuple[float, float] = BIAS_RAD) -> LineOfSight:
    dn, de = target[0] - camera[0], target[1] - camera[1]
    az = math.atan2(de, dn) + bias[0] + LOS_SIGMA_RAD * float(rng.standard_normal())
    dep = math.atan2(HEIGHT_M, math.hypot(dn, de)) + bias[1] \
        + LOS_SIGMA_RAD * float(rng.standard_normal())
    return LineOfSight(t_s, az, dep, LOS_SIGMA_RAD, LOS_SIGMA_RAD, camera[0], camera[1],
                       HEIGHT_M)


def _fly(name: str, config: EstimatorConfig, duration_s: float = 400.0
         ) -> tuple[float, np.ndarray | None]:
    """A target at 6 m/s heading east, a camera circling it at 200 m (25 m/s, 10 Hz):
    the position RMSE after 60 s, and the last state's bias components (None without)."""
    rng = np.random.default_rng(7)
    est = make_estimator(name, config)
    rate = 25.0 / 200.0
    state = None
    errs = []
    for k in range(int(duration_s * 10) + 1):
        t = 0.1 * k
        target = (0.0, 6.0 * t)
        camera = (target[0] + 200.0 * math.cos(rate * t), target[1] - 200.0 * math.sin(rate * t))
        m = _sight(t, target, camera, rng)
        if state is None:
            state = est.initialise(m, speed_m_s=6.0, heading_rad=math.pi / 2,
                                   speed_sigma_m_s=2.0, heading_sigma_rad=0.2)
            continue
        res = est.update(state, m)
        state = res.state if res.accepted else est.predict(state, t)
        e = est.estimate(state)
        if t >= 60.0:
            errs.append(math.hypot(e.mean[0] - target[0], e.mean[1] - target[1]))
    assert state is not None
    bias = None
    learnt = est.los_bias(state)  # None without the bias states
    if learnt is not None:
        bias = np.asarray(learnt[0])
    return float(np.sqrt(np.mean(np.square(errs)))), bias


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_every_estimator_learns_the_bias_and_its_orbit_error_goes(name: str) -> None:
    # Without the states, the bias's apparent target circles the true one in step with the
    # camera (about 9 m of range at 100 m height); with them the estimate stays on it.
    plain, _ = _fly(name, EstimatorConfig())
    biased, bias = _fly(name, EstimatorConfig(los_bias_sigma_rad=math.radians(1.0)))
    assert bias is not None
    assert plain > 5.0
    assert biased < 0.5 * plain
    # The target's own model leaves some of it open (measured: 0.2-0.3 deg for the
    # constant-turn filters, 0.01 for the IMM, whose CV mode is the stiffer).
    assert bias[0] == pytest.approx(BIAS_RAD[0], abs=math.radians(0.4))
    assert bias[1] == pytest.approx(BIAS_RAD[1], abs=math.radians(0.4))


def test_biased_otsckf_generic_predict_is_the_fast_path_at_four_states() -> None:
    f = otsckf()
    s = f.initialise(Detection(0.0, 300.0, 0.3, 20.0, 0.01, 0.0, 0.0), speed_m_s=8.0,
                     heading_rad=0.5, turn_rate_rad_s=0.05)
    for k in range(1, 30):
        res = f.update(s, Detection(0.1 * k, 300.0 + k, 0.3 + 0.002 * k, 20.0, 0.01, 5.0 * k,
                                    0.0))
        assert res.accepted
        s = res.state
    fast = f.predict(s, s.t_s + 0.7)
    generic = f._predict_generic(s, s.t_s + 0.7, 0.7, f.config.turn_rate_noise_rad2_s3)
    assert np.allclose(fast.xbar, generic.xbar, atol=1e-10)
    assert np.allclose(fast.bias_free_covariance, generic.bias_free_covariance, atol=1e-9)
    assert np.allclose(fast.V, generic.V, atol=1e-10)
    assert fast.Pb == pytest.approx(generic.Pb)


def test_the_bias_states_add_to_a_sight_only_and_stay_put() -> None:
    m = LineOfSight(0.0, 0.5, 0.4, 0.01, 0.01, 0.0, 0.0, 100.0)
    X = np.array([[200.0, 100.0, 0.0, 5.0, 0.0, 0.01, -0.02]])
    plain = measurement_model(m).h(X)
    assert np.allclose(measurement_model(m, los_bias=True).h(X), plain + np.array([[0.01, -0.02]]))
    d = Detection(0.0, 300.0, 0.3, 20.0, 0.01, 0.0, 0.0)
    assert np.allclose(measurement_model(d, los_bias=True).h(X), measurement_model(d).h(X))
    inner = make_estimator("ckf_aug").model  # type: ignore[attr-defined]
    model = LosBiasedModel(inner, 1e-6)
    Y = model.propagate(X, 2.0)
    assert np.allclose(Y[:, :5], constant_turn(X[:, :5], X[:, 4], 2.0))
    assert np.allclose(Y[:, 5:], X[:, 5:])
    assert np.allclose(np.diag(model.noise(2.0))[5:], 2e-6)


def test_a_first_sight_widens_its_prior_by_the_bias() -> None:
    m = LineOfSight(0.0, 0.5, 0.4, 0.002, 0.003, 0.0, 0.0, 100.0)
    w = widened_for_prior(m, 0.01)
    assert isinstance(w, LineOfSight)
    assert w.sigma_azimuth_rad == pytest.approx(math.hypot(0.002, 0.01))
    assert w.sigma_depression_rad == pytest.approx(math.hypot(0.003, 0.01))
    assert widened_for_prior(m, 0.0) is m
    d = Detection(0.0, 300.0, 0.3, 20.0, 0.01, 0.0, 0.0)
    assert widened_for_prior(d, 0.01) is d


def test_config_refuses_a_negative_or_right_angle_bias() -> None:
    with pytest.raises(ValueError, match="los_bias_sigma_rad"):
        EstimatorConfig(los_bias_sigma_rad=-0.1)
    with pytest.raises(ValueError, match="los_bias_sigma_rad"):
        EstimatorConfig(los_bias_sigma_rad=math.pi / 2)
    with pytest.raises(ValueError, match="los_bias_noise_rad2_s"):
        EstimatorConfig(los_bias_noise_rad2_s=-1e-9)
    assert not EstimatorConfig().los_bias
    assert replace(EstimatorConfig(), los_bias_sigma_rad=0.01).los_bias


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_a_restarted_track_keeps_the_bias_it_had_learnt(name: str) -> None:
    from companion.core.estimation.divergence import restart

    cfg = EstimatorConfig(los_bias_sigma_rad=math.radians(1.0))
    est = make_estimator(name, cfg)
    rng = np.random.default_rng(3)
    sights = [_sight(0.1 * k, (0.0, 6.0 * 0.1 * k),
                     (200.0 * math.cos(0.0125 * k), 6.0 * 0.1 * k - 200.0 * math.sin(0.0125 * k)),
                     rng) for k in range(600)]
    state = est.initialise(sights[0], speed_m_s=6.0, heading_rad=math.pi / 2,
                           speed_sigma_m_s=2.0, heading_sigma_rad=0.2)
    for m in sights[1:550]:
        res = est.update(state, m)
        state = res.state if res.accepted else est.predict(state, m.t_s)
    learnt = est.los_bias(state)
    assert learnt is not None
    assert np.all(np.sqrt(np.diag(learnt[1])) < math.radians(0.8))  # it has learnt some
    kept = restart(est, sights[550:580], state)
    fresh = restart(est, sights[550:580])
    kept_bias, fresh_bias = est.los_bias(kept), est.los_bias(fresh)
    assert kept_bias is not None and fresh_bias is not None
    assert np.allclose(kept_bias[0], learnt[0]) and np.allclose(kept_bias[1], learnt[1])
    assert np.allclose(fresh_bias[0], 0.0)
    assert np.allclose(fresh_bias[1], np.eye(2) * math.radians(1.0) ** 2)
    # Only the biases differ: the target's part of the restarted state is the same.
    a, b = est.estimate(kept), est.estimate(fresh)
    assert np.allclose(a.mean, b.mean) and np.allclose(a.covariance, b.covariance)
    # Without the states there is nothing to keep.
    plain = make_estimator(name)
    assert plain.los_bias(plain.initialise(sights[0])) is None
