"""The OTSCKF with interacting bias modes: its algebra, its limit case, its modes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.core.estimation import EstimatorConfig
from companion.core.estimation.otsckf import BiasScalars, FirstStage, bias_stage_update, otsckf
from companion.core.estimation.otsckf_imm import OTSCKFIMM, BiasMode, otsckf_imm, transition
from tests.core.estimation._scenario import orbit_detections


@pytest.mark.parametrize("m", [2, 3, 4])
def test_the_scalar_bias_update_is_the_direct_one(m: int) -> None:
    # Sherman-Morrison: the second stage from N(b0, P) on the innovation nu + S d, through
    # the four numbers, equals C = Pzz + P S S^T inverted, for any d.
    rng = np.random.default_rng(m)
    for _ in range(20):
        A = rng.normal(size=(m, m))
        pzz = A @ A.T + 0.1 * np.eye(m)
        nu, s = rng.normal(size=m), rng.normal(size=m)
        b0, P, d = float(rng.normal()), float(rng.uniform(1e-6, 1.0)), float(rng.normal())
        form = (float(pzz[0, 0]), float(pzz[0, 1]), float(pzz[1, 1])) if m == 2 else pzz
        vec = (lambda v: (float(v[0]), float(v[1]))) if m == 2 else (lambda v: v)
        stage = FirstStage(0.0, None, [], [], np.zeros((1, 1)), vec(nu), vec(s),  # type: ignore[arg-type]
                           form, 0.0)
        info = stage.bias_scalars()
        assert isinstance(info, BiasScalars)
        got = info.update(b0, P, d)
        want = bias_stage_update(b0, P, vec(nu + s * d), vec(s), form)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_modes_alike_are_the_otsckf() -> None:
    # Every mode the OTSCKF's own random walk: mixing changes nothing and each mode's
    # update is the OTSCKF's, so the filter is the OTSCKF to round-off.
    cfg = EstimatorConfig()
    q = cfg.turn_rate_noise_rad2_s3
    one = otsckf(cfg)
    many = OTSCKFIMM(cfg, modes=(BiasMode(q, 30.0), BiasMode(q, 5.0), BiasMode(q, 60.0)))
    data = orbit_detections(seed=3, duration_s=80.0, t_start_s=90.0)
    prior = {"speed_m_s": 7.0, "heading_rad": 0.9, "speed_sigma_m_s": 2.0,
             "heading_sigma_rad": 0.3}
    a, b = one.initialise(data[0][1], **prior), many.initialise(data[0][1], **prior)
    for _, det in data[1:]:
        ra, rb = one.update(a, det), many.update(b, det)
        assert ra.accepted == rb.accepted
        a = ra.state if ra.accepted else one.predict(a, det.t_s)
        b = rb.state if rb.accepted else many.predict(b, det.t_s)
        ea, eb = one.estimate(a), many.estimate(b)
        assert np.allclose(ea.mean, eb.mean, rtol=1e-9, atol=1e-9)
        assert np.allclose(ea.covariance, eb.covariance, rtol=1e-7, atol=1e-12)
        assert eb.turn_rate_rad_s == pytest.approx(ea.turn_rate_rad_s, abs=1e-12)


def test_the_modes_follow_the_target() -> None:
    # paper-5.1: straight until 100 s, then a turn of -0.035 rad/s held from 100 s to
    # 150 s (F1). The straight mode leads on the straight; in the held turn the straight
    # mode has lost it to the turning ones.
    est = otsckf_imm()
    data = orbit_detections(seed=5, duration_s=150.0)
    state = est.initialise(data[0][1], speed_m_s=8.0, heading_rad=math.pi / 4,
                           speed_sigma_m_s=2.0, heading_sigma_rad=0.3)
    straight, turning = [], []
    for tr, det in data[1:]:
        res = est.update(state, det)
        state = res.state if res.accepted else est.predict(state, det.t_s)
        if 60.0 <= tr.t_s < 100.0:
            straight.append(state.probs[0])
        elif 120.0 <= tr.t_s < 150.0:
            turning.append(state.probs[0])
    assert float(np.mean(straight)) > 0.5
    assert float(np.mean(turning)) < 0.3
    assert float(np.mean(straight)) > 2.0 * float(np.mean(turning))
    assert sum(state.probs) == pytest.approx(1.0)


def test_the_transition_is_a_markov_chain() -> None:
    modes = (BiasMode(0.0, 60.0, 1e-3), BiasMode(1e-6, 60.0), BiasMode(2e-3, 10.0))
    pi = np.array(transition(modes, 0.1))
    assert np.allclose(pi.sum(axis=1), 1.0)
    assert (pi >= 0.0).all()
    # Leaving mode i within dt: about dt / sojourn_i.
    for i, m in enumerate(modes):
        assert 1.0 - pi[i, i] == pytest.approx(0.1 / m.sojourn_s, rel=0.02)
    # Two steps are one step of twice the length.
    assert np.allclose(np.array(transition(modes, 0.2)), pi @ pi)


def test_bad_modes_are_refused() -> None:
    with pytest.raises(ValueError, match="two modes"):
        OTSCKFIMM(EstimatorConfig(), modes=(BiasMode(1e-4, 10.0),))
    with pytest.raises(ValueError, match="sojourn"):
        OTSCKFIMM(EstimatorConfig(), modes=(BiasMode(1e-4, 10.0), BiasMode(1e-4, 0.0)))


def test_modes_without_a_random_walk_still_predict() -> None:
    # Every mode pinned or q = 0: the first stage still gets a (tiny) bias walk.
    est = OTSCKFIMM(EstimatorConfig(), modes=(BiasMode(0.0, 60.0, 1e-3), BiasMode(0.0, 20.0)))
    data = orbit_detections(seed=2, duration_s=5.0)
    state = est.initialise(data[0][1], speed_m_s=8.0)
    for _, det in data[1:]:
        res = est.update(state, det)
        state = res.state if res.accepted else est.predict(state, det.t_s)
    assert est.estimate(state).is_finite()


def test_long_intervals_use_the_exact_chain() -> None:
    modes = (BiasMode(0.0, 60.0, 1e-3), BiasMode(1e-6, 60.0), BiasMode(2e-3, 10.0))
    # Far beyond every sojourn: each row is the stationary distribution.
    pi = np.array(transition(modes, 5000.0))
    assert np.allclose(pi, np.array([[60.0, 60.0, 10.0]]) / 130.0, atol=1e-9)
    # The series (0.099 s, 0.002 s) and the uniformisation (0.101 s) are one semigroup
    # where the one hands over to the other.
    a = np.array(transition(modes, 0.099)) @ np.array(transition(modes, 0.002))
    assert np.allclose(a, np.array(transition(modes, 0.101)), rtol=0.0, atol=1e-9)
