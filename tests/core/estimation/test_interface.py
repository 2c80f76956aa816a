"""Every estimator behind one interface: bad inputs rejected with reasons, states untouched,
covariances symmetric positive definite, predict semantics, the registry."""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.estimation import (
    ESTIMATOR_NAMES,
    EstimatorConfig,
    RejectionReason,
    make_estimator,
)
from companion.core.estimation.base import gate_threshold
from companion.core.types import Detection
from tests.core.estimation._checks import assert_estimate_invariants, states_equal

BASE = Detection(t_s=10.0, range_m=600.0, bearing_rad=0.7, sigma_range_m=20.0,
                 sigma_bearing_rad=0.01, observer_north_m=0.0, observer_east_m=0.0)


def _started(name: str) -> tuple[Any, Any]:
    est = make_estimator(name)
    s = est.initialise(BASE, speed_m_s=8.0, heading_rad=0.5, speed_sigma_m_s=2.0,
                       heading_sigma_rad=0.3)
    # A couple of good updates so that every part of the state is populated.
    for k in (1, 2):
        res = est.update(s, replace(BASE, t_s=10.0 + 0.1 * k))
        assert res.accepted
        s = res.state
    return est, s


def _snapshot(state: Any) -> Any:
    return copy.deepcopy(state)


BAD_INPUTS: list[tuple[str, dict[str, float], RejectionReason]] = [
    ("nan_range", {"range_m": math.nan}, RejectionReason.NON_FINITE),
    ("inf_bearing", {"bearing_rad": math.inf}, RejectionReason.NON_FINITE),
    ("nan_time", {"t_s": math.nan}, RejectionReason.NON_FINITE),
    ("nan_observer", {"observer_east_m": math.nan}, RejectionReason.NON_FINITE),
    ("negative_range", {"range_m": -5.0}, RejectionReason.NEGATIVE_RANGE),
    ("older_than_estimate", {"t_s": 9.0}, RejectionReason.OUT_OF_ORDER),
    ("zero_sigma_range", {"sigma_range_m": 0.0}, RejectionReason.BAD_SIGMA),
    ("negative_sigma_bearing", {"sigma_bearing_rad": -0.01}, RejectionReason.BAD_SIGMA),
    ("nan_sigma", {"sigma_range_m": math.nan}, RejectionReason.BAD_SIGMA),
    ("outlier_300_m", {"range_m": 900.0, "t_s": 10.3}, RejectionReason.GATED),
    ("outlier_bearing", {"bearing_rad": 0.9, "t_s": 10.3}, RejectionReason.GATED),
    ("overflight", {"range_m": 0.2, "t_s": 10.3}, RejectionReason.SINGULAR),
]


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
@pytest.mark.parametrize(("case", "fields", "reason"), BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_is_rejected_with_its_reason_and_state_unchanged(
        name: str, case: str, fields: dict[str, float], reason: RejectionReason) -> None:
    est, state = _started(name)
    before = _snapshot(state)
    res = est.update(state, replace(BASE, **fields))
    assert not res.accepted
    assert res.rejection is not None
    assert res.rejection.reason is reason, res.rejection
    assert res.rejection.message
    assert res.state is state
    assert states_equal(state, before)
    if reason is RejectionReason.GATED:
        assert res.nis > gate_threshold(0.999)
    # The filter still works afterwards.
    assert est.update(state, replace(BASE, t_s=10.4)).accepted


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_update_and_predict_never_mutate_their_inputs(name: str) -> None:
    est, state = _started(name)
    before = _snapshot(state)
    det = replace(BASE, t_s=11.0, range_m=605.0)
    est.predict(state, 12.0)
    est.update(state, det)
    est.estimate(state)
    assert states_equal(state, before)


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_predict_semantics(name: str) -> None:
    est, state = _started(name)
    assert est.predict(state, state.t_s) is state
    later = est.predict(state, state.t_s + 3.0)
    assert later.t_s == pytest.approx(state.t_s + 3.0)
    # Prediction grows position uncertainty.
    assert np.trace(est.estimate(later).covariance[:2, :2]) > np.trace(
        est.estimate(state).covariance[:2, :2])
    with pytest.raises(ValueError, match="back in time"):
        est.predict(state, state.t_s - 0.5)
    with pytest.raises(ValueError):
        est.predict(state, math.nan)
    # update predicts to the detection's own time first.
    res = est.update(state, replace(BASE, t_s=state.t_s + 1.0))
    assert res.accepted and res.state.t_s == pytest.approx(state.t_s + 1.0)


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_initialise_from_a_detection(name: str) -> None:
    est = make_estimator(name)
    s = est.initialise(BASE, speed_m_s=8.0, heading_rad=4.0)
    e = est.estimate(s)
    assert e.t_s == BASE.t_s
    assert e.north_m == pytest.approx(600.0 * math.cos(0.7))
    assert e.east_m == pytest.approx(600.0 * math.sin(0.7))
    assert e.heading_rad == pytest.approx(4.0 - 2 * math.pi)
    assert e.speed_m_s == 8.0
    # Cross-range variance (r sigma_phi)^2 = 36 m^2, down-range sigma_r^2 = 400 m^2.
    assert np.linalg.eigvalsh(e.covariance[:2, :2]) == pytest.approx([36.0, 400.0])
    assert e.covariance[3, 3] == pytest.approx(100.0)
    with pytest.raises(ValueError):
        est.initialise(replace(BASE, sigma_range_m=0.0))
    with pytest.raises(ValueError):
        est.initialise(BASE, speed_sigma_m_s=0.0)


def test_registry_and_config_validation() -> None:
    assert set(ESTIMATOR_NAMES) == {"otsckf", "otsckf_imm", "ckf_aug", "ckf_cv", "imm"}
    for name in ESTIMATOR_NAMES:
        assert make_estimator(name).name == name
    with pytest.raises(ValueError, match="unknown estimator"):
        make_estimator("ekf")
    with pytest.raises(ValueError):
        EstimatorConfig(gate_probability=1.0)
    with pytest.raises(ValueError):
        EstimatorConfig(turn_rate_noise_rad2_s3=-1.0)
    with pytest.raises(ValueError):
        EstimatorConfig(speed_noise_m2_s3=math.nan)
    assert gate_threshold(0.999) == pytest.approx(13.815510557964274)


@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(ESTIMATOR_NAMES),
       seed=st.integers(0, 2**31 - 1),
       steps=st.lists(st.tuples(st.floats(0.01, 5.0), st.floats(30.0, 3000.0),
                                st.floats(-math.pi, math.pi)), min_size=1, max_size=25),
       sigma_r=st.floats(0.5, 100.0), sigma_b=st.floats(1e-4, 0.2))
def test_covariances_stay_symmetric_positive_definite(
        name: str, seed: int, steps: list[tuple[float, float, float]], sigma_r: float,
        sigma_b: float) -> None:
    est = make_estimator(name)
    rng = np.random.default_rng(seed)
    det0 = replace(BASE, sigma_range_m=sigma_r, sigma_bearing_rad=sigma_b)
    state = est.initialise(det0, speed_m_s=float(rng.uniform(0, 20)),
                           heading_rad=float(rng.uniform(-math.pi, math.pi)))
    t = det0.t_s
    for dt, r, phi in steps:
        t += dt
        obs = rng.uniform(-500, 500, size=2)
        det = Detection(t, r, phi, sigma_r, sigma_b, float(obs[0]), float(obs[1]))
        res = est.update(state, det)
        state = res.state if res.accepted else est.predict(state, t)
        assert_estimate_invariants(est.estimate(state))
