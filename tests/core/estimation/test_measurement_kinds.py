"""Every estimator takes every measurement kind: closed-form references, the OTSCKF's
generic path against its fast path, typed rejections, initialisation, covariance health."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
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
from companion.core.estimation.ckf import CKFState, cv_ckf
from companion.core.estimation.imm import IMMState, imm
from companion.core.estimation.measurements import ground_position, measurement_model
from companion.core.estimation.otsckf import OTSCKFState, otsckf
from companion.core.types import (
    Detection,
    GnssFix,
    LineOfSight,
    Measurement,
    PositionFix,
    TargetEstimate,
)
from tests.core.estimation._checks import assert_estimate_invariants, states_equal
from tests.core.estimation._scenario import orbit_detections
from tests.core.estimation.test_measurements import BAD, DET, FIX, GNSS, GNSS_NO_VEL, LOS

# A target at (400, 350) moving at (3, -4) m/s, seen from (100, -50): test_measurements'
# LOS, FIX and GNSS are of it.
START = Detection(10.0, 500.0, math.atan2(400.0, 300.0), 20.0, 0.01, 100.0, -50.0)


def _started(name: str) -> tuple[Any, Any]:
    """An estimator a few range-bearing updates in (every part of its state populated)."""
    est = make_estimator(name)
    s = est.initialise(START, speed_m_s=5.0, heading_rad=math.atan2(-4.0, 3.0),
                       speed_sigma_m_s=2.0, heading_sigma_rad=0.3)
    for k in (1, 2, 3):
        res = est.update(s, replace(START, t_s=10.0 + 0.1 * k, range_m=500.0 + k))
        assert res.accepted
        s = res.state
    return est, s


def _at(m: Measurement, t_s: float) -> Measurement:
    return replace(m, t_s=t_s)


def _kalman(x: np.ndarray, P: np.ndarray, H: np.ndarray, z: np.ndarray, R: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linear Kalman update: posterior mean and covariance, innovation covariance, NIS."""
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    nu = z - H @ x
    return x + K @ nu, P - K @ S @ K.T, S, np.asarray(nu @ np.linalg.solve(S, nu))


def _position_rows(n: int) -> np.ndarray:
    H = np.zeros((2, n))
    H[0, 0] = H[1, 1] = 1.0
    return H


FIXES = [replace(FIX, t_s=10.3, north_m=410.0, east_m=342.0),
         replace(GNSS_NO_VEL, t_s=10.3, north_m=395.0, east_m=356.0)]


@pytest.mark.parametrize("fix", FIXES, ids=["position_fix", "gnss_position_only"])
@pytest.mark.parametrize("name", ["ckf_cv", "ckf_aug"])
def test_position_update_of_a_ckf_is_the_kalman_update(name: str, fix: Measurement) -> None:
    """h(x) = (n, e) is linear: the cubature update is the Kalman update exactly."""
    est, s = _started(name)
    res = est.update(s, fix)  # at the state's own time: no prediction
    assert res.accepted
    model = measurement_model(fix)
    x, P, _, nis = _kalman(s.x, s.P, _position_rows(s.x.size), model.z, model.R)
    assert np.allclose(res.state.x, x, rtol=1e-12, atol=1e-10)
    assert np.allclose(res.state.P, P, rtol=1e-10, atol=1e-12)
    assert res.nis == pytest.approx(float(nis), rel=1e-10)


@pytest.mark.parametrize("fix", FIXES, ids=["position_fix", "gnss_position_only"])
def test_position_update_of_the_otsckf_is_the_augmented_kalman_update(fix: Measurement) -> None:
    """Two-stage and augmented-state Kalman updates agree for a linear h (Hsieh & Chen);
    the OTSCKF's statistical linearisation of a linear h is that h."""
    est, s = _started("otsckf")
    e = est.estimate(s)
    x_aug = np.append(e.mean, e.turn_rate_rad_s)
    P_aug = np.zeros((5, 5))
    P_aug[:4, :4] = e.covariance
    P_aug[:4, 4] = P_aug[4, :4] = s.V * s.Pb
    P_aug[4, 4] = s.Pb
    model = measurement_model(fix)
    x, P, _, nis = _kalman(x_aug, P_aug, _position_rows(5), model.z, model.R)
    res = est.update(s, fix)
    assert res.accepted
    post = est.estimate(res.state)
    assert np.allclose(post.mean, x[:4], rtol=1e-12, atol=1e-10)
    assert np.allclose(post.covariance, P[:4, :4], rtol=1e-9, atol=1e-12)
    assert post.turn_rate_rad_s == pytest.approx(float(x[4]), abs=1e-12)
    assert post.turn_rate_var == pytest.approx(float(P[4, 4]), rel=1e-10)
    assert np.allclose(res.state.V * res.state.Pb, P[:4, 4], rtol=1e-9, atol=1e-14)
    assert res.nis == pytest.approx(float(nis), rel=1e-10)


@pytest.mark.parametrize("fix", FIXES, ids=["position_fix", "gnss_position_only"])
def test_position_update_of_the_imm_is_the_kalman_update_per_mode(fix: Measurement) -> None:
    """Each mode takes the Kalman update; the mode probabilities are re-weighted by the
    modes' Gaussian likelihoods."""
    est, s = _started("imm")
    model = measurement_model(fix)
    res = est.update(s, fix)
    assert res.accepted
    log_w = np.empty(2)
    for j in range(2):
        x, P, S, nis = _kalman(s.means[j], s.covs[j], _position_rows(5), model.z, model.R)
        assert np.allclose(res.state.means[j], x, rtol=1e-12, atol=1e-10)
        assert np.allclose(res.state.covs[j], P, rtol=1e-10, atol=1e-12)
        log_w[j] = math.log(s.probs[j]) - 0.5 * float(nis) - 0.5 * math.log(np.linalg.det(S))
    w = np.exp(log_w - log_w.max())
    assert np.allclose(res.state.probs, w / w.sum(), rtol=1e-9)


def _ekf(x: np.ndarray, P: np.ndarray, h: Callable[[np.ndarray], np.ndarray], z: np.ndarray,
         R: np.ndarray, angles: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The extended Kalman update with a central-difference Jacobian of ``h``."""
    n = x.size
    J = np.empty((z.size, n))
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = 1e-6 * max(1.0, abs(float(x[i])))
        J[:, i] = (h(x + dx) - h(x - dx)) / (2 * dx[i])
    nu = z - h(x)
    for i in angles:
        nu[i] = math.remainder(float(nu[i]), 2 * math.pi)
    S = J @ P @ J.T + R
    K = P @ J.T @ np.linalg.inv(S)
    return x + K @ nu, P - K @ S @ K.T


NEAR_LINEAR: dict[str, Measurement] = {
    # A camera 1 km up and 2 km away looking at a target known to +-0.3 m.
    "line_of_sight": LineOfSight(5.0, math.atan2(310.0, 1995.0) + 1e-4,
                                 math.atan2(1000.0, math.hypot(1995.0, 310.0)) - 1e-4,
                                 0.002, 0.002, -1495.0, -230.0, 1000.0),
    # A GNSS velocity of a target whose heading is known to 1 mrad and speed to 1 cm/s.
    "gnss": GnssFix(5.0, 500.3, 79.8, 8.0 * math.cos(0.7) + 0.01, 8.0 * math.sin(0.7) - 0.01,
                    0.5, 0.02),
}


@pytest.mark.parametrize("kind", sorted(NEAR_LINEAR))
def test_near_linear_update_matches_the_extended_kalman_update(kind: str) -> None:
    """With a small prior spread, cubature and linearisation agree (to second order)."""
    m = NEAR_LINEAR[kind]
    model = measurement_model(m)
    x0 = np.array([500.0, 80.0, 0.7, 8.0])
    P0 = np.diag([0.09, 0.09, 1e-6, 1e-4])
    P0[0, 1] = P0[1, 0] = 0.03
    ckf = cv_ckf()
    res = ckf.update(CKFState(5.0, x0, P0), m)
    assert res.accepted

    def h(v: np.ndarray) -> np.ndarray:
        return np.asarray(model.h(v[None, :])[0])

    x, P = _ekf(x0, P0, h, model.z, model.R, model.angles)
    assert np.allclose(res.state.x, x, rtol=0.0, atol=1e-4 * np.sqrt(np.diag(P0)))
    assert np.allclose(res.state.P, P, rtol=1e-3, atol=1e-3 * float(np.abs(P).max()))
    # The OTSCKF with a bias coupling: the augmented EKF over [x, b].
    V = np.array([0.5, -0.2, 1.0, 0.0])
    Pb = 1e-6
    ots = otsckf()
    res2 = ots.update(OTSCKFState(5.0, x0 - V * 0.01, np.linalg.cholesky(P0), 0.01, Pb, V), m)
    assert res2.accepted
    x_aug = np.append(x0, 0.01)
    P_aug = np.zeros((5, 5))
    P_aug[:4, :4] = P0 + Pb * np.outer(V, V)
    P_aug[:4, 4] = P_aug[4, :4] = V * Pb
    P_aug[4, 4] = Pb
    xa, Pa = _ekf(x_aug, P_aug, lambda v: h(v[:4]), model.z, model.R, model.angles)
    post = ots.estimate(res2.state)
    assert np.allclose(post.mean, xa[:4], rtol=0.0, atol=1e-4 * np.sqrt(np.diag(P0)))
    assert np.allclose(post.covariance, Pa[:4, :4], rtol=1e-3,
                       atol=1e-3 * float(np.abs(Pa).max()))
    assert post.turn_rate_var == pytest.approx(float(Pa[4, 4]), rel=1e-3)


def test_otsckf_generic_path_equals_the_fast_path_on_detections() -> None:
    """The generic numpy update run on range-bearing detections gives the float fast
    path's states to round-off, over the straight leg and the F1 turn."""
    est = otsckf()
    data = orbit_detections(seed=4, duration_s=60.0, t_start_s=90.0)
    fast = generic = est.initialise(data[0][1], speed_m_s=7.0, heading_rad=0.9,
                                    speed_sigma_m_s=2.0, heading_sigma_rad=0.3)
    worst = 0.0
    for _, det in data[1:]:
        a, b = est.update(fast, det), est.update_generic(generic, det)
        assert a.accepted == b.accepted
        assert b.nis == pytest.approx(a.nis, rel=1e-8)
        fast, generic = a.state, b.state
        for f in ("xbar", "Sbar", "V"):
            u, v = getattr(fast, f), getattr(generic, f)
            worst = max(worst, float(np.abs(u - v).max() / max(1.0, float(np.abs(u).max()))))
        worst = max(worst, abs(fast.b - generic.b), abs(fast.Pb - generic.Pb) / fast.Pb)
    print(f"generic vs fast path, worst relative difference: {worst:.1e}")
    assert worst < 1e-9


def _bad_case_measurement(m: Measurement, t_s: float) -> Measurement:
    """A BAD case at ``t_s`` unless it is a bad time itself."""
    return m if math.isnan(m.t_s) else _at(m, t_s)


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
def test_bad_measurements_of_every_kind_are_rejected_with_their_reason(name: str) -> None:
    est, state = _started(name)
    before = copy.deepcopy(state)
    t = state.t_s + 0.1
    for case, m, reason in BAD:
        res = est.update(state, _bad_case_measurement(m, t))
        assert not res.accepted, case
        assert res.rejection is not None and res.rejection.reason is reason, (case, res.rejection)
        assert res.state is state
        assert states_equal(state, before)
    for m in (LOS, FIX, GNSS):  # older than the estimate
        res = est.update(state, _at(m, state.t_s - 0.5))
        assert res.rejection is not None
        assert res.rejection.reason is RejectionReason.OUT_OF_ORDER
    for m in (LOS, FIX, GNSS, GNSS_NO_VEL):
        assert est.update(state, _at(m, t)).accepted, m


OUTLIERS: dict[str, tuple[Measurement, dict[str, float]]] = {
    "line_of_sight": (LOS, {"azimuth_rad": 0.3}),
    "position_fix": (FIX, {"north_m": 300.0}),
    "gnss_position": (GNSS_NO_VEL, {"east_m": -200.0}),
    "gnss_velocity": (GNSS, {"vel_north_m_s": 25.0}),
}


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
@pytest.mark.parametrize("kind", sorted(OUTLIERS))
def test_outliers_of_every_kind_are_gated_at_their_dof(name: str, kind: str) -> None:
    est, state = _started(name)
    base, offsets = OUTLIERS[kind]
    t = state.t_s + 0.1
    assert est.update(state, _at(base, t)).accepted
    bad = _at(replace(base, **{f: getattr(base, f) + d for f, d in offsets.items()}), t)
    res = est.update(state, bad)
    assert res.rejection is not None and res.rejection.reason is RejectionReason.GATED
    dof = measurement_model(bad).dof
    assert dof == (4 if kind == "gnss_velocity" else 2)
    assert res.nis > gate_threshold(0.999, dof)
    assert res.state is state


@pytest.mark.parametrize("name", ESTIMATOR_NAMES)
@pytest.mark.parametrize("m", [DET, LOS, FIX, GNSS, GNSS_NO_VEL],
                         ids=["range_bearing", "line_of_sight", "position_fix", "gnss",
                              "gnss_no_velocity"])
def test_initialise_from_every_kind(name: str, m: Measurement) -> None:
    est = make_estimator(name)
    s = est.initialise(m, speed_m_s=5.0, heading_rad=0.3, speed_sigma_m_s=4.0,
                       heading_sigma_rad=0.5)
    e = est.estimate(s)
    pos = ground_position(m)
    assert pos is not None
    assert e.t_s == m.t_s
    assert (e.north_m, e.east_m) == pytest.approx(pos[:2], abs=1e-9)
    assert np.allclose(e.covariance[:2, :2], pos[2])
    if m is GNSS:
        assert (e.vel_north_m_s, e.vel_east_m_s) == pytest.approx((3.0, -4.0))
        assert e.covariance[3, 3] == pytest.approx(0.09)
    else:
        assert (e.heading_rad, e.speed_m_s) == pytest.approx((0.3, 5.0))
    with pytest.raises(ValueError):
        est.initialise(replace(LOS, depression_rad=0.0))


# --- covariance health under random mixed measurements ---------------------------------

def _random_measurement(kind: int, t: float, rng: np.random.Generator, near: TargetEstimate,
                        offset_m: float, sigma: float) -> Measurement:
    """One measurement of ``kind`` of a point ``offset_m`` from the estimate ``near``, from
    a random observer or camera, with random noise levels (``sigma`` in (0, 1])."""
    n = near.north_m + offset_m * float(rng.standard_normal())
    e = near.east_m + offset_m * float(rng.standard_normal())
    on, oe = n + float(rng.uniform(-800.0, 800.0)), e + float(rng.uniform(-800.0, 800.0))
    dn, de = n - on, e - oe
    if kind == 0:
        return Detection(t, math.hypot(dn, de), math.atan2(de, dn), 100.0 * sigma,
                         0.1 * sigma, on, oe)
    if kind == 1:
        height = float(rng.uniform(5.0, 2000.0))
        return LineOfSight(t, math.atan2(de, dn), math.atan2(height, math.hypot(dn, de)),
                           0.1 * sigma, 0.1 * sigma, on, oe, height)
    if kind == 2:
        return PositionFix(t, n, e, 50.0 * sigma, 20.0 * sigma, float(rng.uniform(-0.95, 0.95)))
    vn = near.vel_north_m_s + float(rng.normal(0.0, 3.0))
    ve = near.vel_east_m_s + float(rng.normal(0.0, 3.0))
    return GnssFix(t, n, e, vn, ve, 30.0 * sigma, math.nan if kind == 4 else 3.0 * sigma)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(ESTIMATOR_NAMES), seed=st.integers(0, 2**31 - 1),
       steps=st.lists(st.tuples(st.floats(0.01, 5.0), st.integers(0, 4), st.floats(0.0, 100.0),
                                st.floats(1e-3, 1.0)), min_size=1, max_size=20),
       error_states=st.sampled_from([{}, {"los_bias_sigma_rad": math.radians(1.0)},
                                     {"los_bias_sigma_rad": math.radians(5.0)},
                                     {"gnss_error_sigma_m": 3.0, "gnss_error_tau_s": 20.0}]))
def test_covariances_stay_symmetric_positive_definite_under_mixed_kinds(
        name: str, seed: int, steps: list[tuple[float, int, float, float]],
        error_states: dict[str, float]) -> None:
    # With a sensor's error states too (every kind then goes through them).
    est = make_estimator(name, EstimatorConfig(**error_states))
    rng = np.random.default_rng(seed)
    state = est.initialise(START, speed_m_s=float(rng.uniform(0, 20)),
                           heading_rad=float(rng.uniform(-math.pi, math.pi)))
    t = START.t_s
    for dt, kind, offset_m, sigma in steps:
        t += dt
        near = est.estimate(est.predict(state, t))
        res = est.update(state, _random_measurement(kind, t, rng, near, offset_m, sigma))
        state = res.state if res.accepted else est.predict(state, t)
        assert_estimate_invariants(est.estimate(state))


def test_gnss_velocity_is_a_4_dof_update_and_nan_velocity_a_2_dof_one() -> None:
    """The same fix with and without its velocity: the velocity one is 4-dof and pulls the
    velocity estimate toward the reported one."""
    ckf, s = _started("ckf_cv")
    assert isinstance(s, CKFState)
    t = s.t_s + 0.1
    g = replace(GNSS, t_s=t, north_m=402.0, east_m=347.0, vel_north_m_s=4.0, vel_east_m_s=-5.0)
    with_vel = ckf.update(s, g)
    without = ckf.update(s, replace(g, vel_north_m_s=math.nan))
    assert with_vel.accepted and without.accepted
    v_prior = ckf.estimate(ckf.predict(s, t))
    v_with, v_without = ckf.estimate(with_vel.state), ckf.estimate(without.state)
    target = np.array([4.0, -5.0])

    def err(e: Any) -> float:
        return float(np.linalg.norm(np.array([e.vel_north_m_s, e.vel_east_m_s]) - target))

    assert err(v_with) < 0.5 * err(v_prior)
    assert err(v_with) < err(v_without)
    assert measurement_model(g).dof == 4
    assert measurement_model(replace(g, vel_north_m_s=math.nan)).dof == 2


def test_state_types_are_the_estimators_own() -> None:
    """The generic path keeps each estimator's own state type."""
    for est, cls in ((otsckf(), OTSCKFState), (cv_ckf(), CKFState), (imm(), IMMState)):
        # Not the default zero-speed prior: at v = 0 the polar state's cubature points
        # carry no cross-heading velocity spread, so a GNSS velocity would be gated.
        s: Any = est.initialise(START, speed_m_s=5.0, heading_rad=-0.9)
        for m in (LOS, FIX, GNSS):
            res = est.update(s, _at(m, s.t_s + 0.5))
            assert res.accepted
            assert isinstance(res.state, cls)
