"""Interacting multiple model filter: constant velocity + coordinated turn (``imm``).

Frame: local NED. Both modes share the state ``[n, e, psi, v, omega]`` so mixing
is exact: the CV mode pins ``omega`` to zero (with a small spread), the CT mode
is the augmented CKF's turn-rate random walk. Each mode is a cubature filter
(:mod:`companion.core.estimation.ckf`). Mode switching is a continuous-time
Markov chain with mean sojourn times ``imm_cv_sojourn_s``/``imm_ct_sojourn_s``,
so the transition matrix is exact for any prediction interval
(Blom & Bar-Shalom, IEEE TAC 33(8), 1988; Bar-Shalom, Li & Kirubarajan,
*Estimation with Applications to Tracking and Navigation*, section 11.6).

``predict`` mixes and then predicts each mode; ``update`` updates each mode
with any measurement kind (:func:`ckf.measurement_stats`) and re-weights by the
Gaussian likelihoods ``N(nu; 0, Pzz)`` (in logs, so no underflow; the
``(2 pi)^dim`` factor is common to both modes and dropped). The gate, with the
measurement's degrees of freedom, is applied to the smallest mode NIS. Heading
deviations are wrapped when mixing and combining. With a sensor's error states in the
config (the camera's line-of-sight biases, :mod:`.los_bias`, or a GNSS receiver's
error, :mod:`.gnss_error`) both modes carry them after ``omega``: the state is the
modes' common one, so they mix as the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.core.estimation.base import (
    Rejection,
    RejectionReason,
    UpdateResult,
    check_predict_time,
    gate_threshold,
)
from companion.core.estimation.ckf import (
    PinnedTurnRateCVModel,
    TurnRateStateModel,
    ckf_predict,
    measurement_stats,
    widened,
    with_error_states,
)
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.cubature import symmetrise
from companion.core.estimation.los_bias import (
    LosBiasPrior,
    append_bias,
    bias_of,
    replace_bias,
)
from companion.core.estimation.measurements import check_measurement, initial_prior
from companion.core.estimation.models import HEADING, MotionModel, non_negative_speed
from companion.core.geometry import FloatArray, wrap_angle, wrap_deviations
from companion.core.types import Measurement, TargetEstimate


@dataclass(frozen=True, slots=True)
class IMMState:
    """Per-mode means ``(2, n)``, covariances ``(2, n, n)`` (n = 5, 7 with a sensor's two
    error states) and probabilities ``(2,)``."""

    t_s: float
    means: FloatArray
    covs: FloatArray
    probs: FloatArray


def _combine(means: FloatArray, covs: FloatArray,
             w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Moment-matched Gaussian of a mixture, heading deviations wrapped about mode 0's."""
    ref = means[int(np.argmax(w))]
    dev = means - ref
    dev[:, HEADING] = wrap_deviations(dev[:, HEADING])
    mean_dev = w @ dev
    x = ref + mean_dev
    d = dev - mean_dev
    P = np.einsum("i,ijk->jk", w, covs) + (d.T * w) @ d
    x[HEADING] = wrap_angle(float(x[HEADING]))
    return x, symmetrise(P)


def markov_transition(sojourn_0_s: float, sojourn_1_s: float, dt_s: float
                      ) -> tuple[tuple[float, float], tuple[float, float]]:
    """``Pi[i][j] = P(mode j at t + dt | mode i at t)`` of a two-state continuous-time
    Markov chain whose mean sojourn times are ``sojourn_0_s`` and ``sojourn_1_s`` (exact
    for any ``dt_s``)."""
    a = 1.0 / sojourn_0_s
    c = 1.0 / sojourn_1_s
    e = math.exp(-(a + c) * dt_s)
    return (((c + a * e) / (a + c), a * (1.0 - e) / (a + c)),
            (c * (1.0 - e) / (a + c), (a + c * e) / (a + c)))


def stationary_probabilities(sojourn_0_s: float, sojourn_1_s: float) -> tuple[float, float]:
    """The chain's stationary mode probabilities (each mode's share of the time)."""
    return (sojourn_0_s / (sojourn_0_s + sojourn_1_s),
            sojourn_1_s / (sojourn_0_s + sojourn_1_s))


def _log_det(M: FloatArray) -> float:
    """``ln det M`` of a positive definite matrix (2x2 in closed form)."""
    if M.shape[0] == 2:
        return math.log(float(M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]))
    return float(np.linalg.slogdet(M)[1])


@dataclass(frozen=True, slots=True)
class IMM:
    """Two-mode IMM over cubature filters; mode 0 CV, mode 1 CT."""

    config: EstimatorConfig
    name: str = "imm"

    @property
    def models(self) -> tuple[MotionModel, MotionModel]:
        c = self.config
        return (with_error_states(PinnedTurnRateCVModel(c.position_noise_m2_s, c.speed_noise_m2_s3,
                                                        c.imm_cv_heading_noise_rad2_s,
                                                        c.imm_cv_turn_rate_sigma_rad_s), c),
                with_error_states(TurnRateStateModel(c.position_noise_m2_s, c.speed_noise_m2_s3,
                                                     c.imm_ct_turn_rate_noise_rad2_s3), c))

    def transition(self, dt_s: float) -> FloatArray:
        """``Pi[i, j] = P(mode j at t + dt | mode i at t)`` of the two-state Markov chain."""
        return np.array(markov_transition(self.config.imm_cv_sojourn_s,
                                          self.config.imm_ct_sojourn_s, dt_s))

    def initialise(self, measurement: Measurement, *, speed_m_s: float = 0.0,
                   heading_rad: float = 0.0, speed_sigma_m_s: float = 10.0,
                   heading_sigma_rad: float = 1.0, turn_rate_rad_s: float = 0.0,
                   turn_rate_sigma_rad_s: float = 0.05) -> IMMState:
        """Both modes from :func:`measurements.initial_prior`; mode probabilities at the
        chain's stationary distribution; CV mode's turn rate pinned at zero."""
        cfg = self.config
        x4, P4 = initial_prior(widened(measurement, cfg), cfg.min_range_m, speed_m_s=speed_m_s,
                               heading_rad=heading_rad, speed_sigma_m_s=speed_sigma_m_s,
                               heading_sigma_rad=heading_sigma_rad,
                               turn_rate_rad_s=turn_rate_rad_s,
                               turn_rate_sigma_rad_s=turn_rate_sigma_rad_s)
        means = np.zeros((2, 5))
        covs = np.zeros((2, 5, 5))
        means[:, :4] = x4
        means[1, 4] = turn_rate_rad_s
        covs[:, :4, :4] = P4
        covs[0, 4, 4] = self.config.imm_cv_turn_rate_sigma_rad_s**2
        covs[1, 4, 4] = turn_rate_sigma_rad_s**2
        if cfg.error_states:
            pairs = [append_bias(means[j], covs[j], cfg.error_prior_sigma) for j in range(2)]
            means = np.array([p[0] for p in pairs])
            covs = np.array([p[1] for p in pairs])
        return IMMState(measurement.t_s, means, covs, np.array(stationary_probabilities(
            self.config.imm_cv_sojourn_s, self.config.imm_ct_sojourn_s)))

    def los_bias(self, state: IMMState) -> LosBiasPrior | None:
        """The line-of-sight biases' mean and covariance over the modes (None without)."""
        if not self.config.los_bias:
            return None
        return bias_of(*_combine(state.means, state.covs, state.probs))

    def with_los_bias(self, state: IMMState, prior: LosBiasPrior) -> IMMState:
        """A state fresh from :meth:`initialise` with both modes' biases set to ``prior``."""
        pairs = [replace_bias(state.means[j], state.covs[j], prior) for j in range(2)]
        return IMMState(state.t_s, np.array([p[0] for p in pairs]),
                        np.array([p[1] for p in pairs]), state.probs.copy())

    def predict(self, state: IMMState, t_s: float) -> IMMState:
        dt = check_predict_time(state.t_s, t_s)
        if dt == 0.0:
            return state
        Pi = self.transition(dt)
        joint = state.probs[:, None] * Pi  # [i, j] = mu_i Pi_ij
        c = joint.sum(axis=0)
        means = np.empty_like(state.means)
        covs = np.empty_like(state.covs)
        for j, model in enumerate(self.models):
            x0, P0 = _combine(state.means, state.covs, joint[:, j] / c[j])
            means[j], covs[j] = ckf_predict(x0, P0, model, dt)
        return IMMState(t_s, means, covs, c)

    def update(self, state: IMMState, measurement: Measurement) -> UpdateResult[IMMState]:
        cfg = self.config
        rej = check_measurement(measurement, state.t_s, cfg.min_range_m)
        if rej is not None:
            return UpdateResult(state, False, rej, math.nan)
        try:
            prior = self.predict(state, measurement.t_s)
            stats = [measurement_stats(prior.means[j], prior.covs[j], measurement,
                                       los_bias=cfg.los_bias, gnss_error=cfg.gnss_error)
                     for j in range(2)]
        except np.linalg.LinAlgError:
            stats = [None, None]
        if any(s is None for s in stats):
            return UpdateResult(state, False, Rejection(
                RejectionReason.SINGULAR,
                "a mode's covariance or innovation covariance is not positive definite"),
                math.nan)
        ms = [s for s in stats if s is not None]
        nis = min(s.nis for s in ms)
        gate = gate_threshold(cfg.gate_probability, ms[0].dof)
        if nis > gate:
            return UpdateResult(state, False, Rejection(
                RejectionReason.GATED,
                f"NIS {nis:.1f} beyond the {cfg.gate_probability:.3%} gate {gate:.1f} "
                f"({ms[0].dof} dof)"), nis)
        means = np.empty_like(prior.means)
        covs = np.empty_like(prior.covs)
        log_w = np.empty(2)
        for j, s in enumerate(ms):
            K = s.Pxz @ s.Pzz_inv
            means[j] = prior.means[j] + K @ s.innovation
            means[j, HEADING] = wrap_angle(float(means[j, HEADING]))
            means[j], covs[j] = non_negative_speed(means[j],
                                                   symmetrise(prior.covs[j] - K @ s.Pzz @ K.T))
            log_w[j] = (math.log(max(prior.probs[j], 1e-300)) - 0.5 * s.nis
                        - 0.5 * _log_det(s.Pzz))
        log_w -= log_w.max()
        probs = np.exp(log_w)
        probs /= probs.sum()
        # Keep both modes alive: a probability of exactly 0 never recovers.
        probs = np.clip(probs, 1e-12, 1.0)
        probs /= probs.sum()
        return UpdateResult(IMMState(measurement.t_s, means, covs, probs), True, None, nis)

    def estimate(self, state: IMMState) -> TargetEstimate:
        x, P = _combine(state.means, state.covs, state.probs)
        return TargetEstimate(state.t_s, x[:4].copy(), P[:4, :4].copy(), float(x[4]),
                              float(P[4, 4]))


def imm(config: EstimatorConfig | None = None) -> IMM:
    return IMM(config or EstimatorConfig())
