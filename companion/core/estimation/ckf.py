"""Cubature Kalman filters: the augmented-state CKF (turn rate in the state) and the CV CKF.

Frame: local NED, mean ``[n, e, psi, v]`` (+ ``omega`` for the augmented model).
Arasaratnam & Haykin's CKF (paper section 3, eqs. 4-13) in covariance form:
points are redrawn from the predicted covariance for the update, sums are
centred, the heading is averaged circularly and its deviations wrapped, the
angle components of a measurement (bearing, azimuth) are averaged circularly
and their innovation and deviations wrapped, covariances are symmetrised.
Every measurement kind goes through its model's ``h`` (:mod:`.measurements`):
``z_hat = mean h(X_i)``, ``Pzz = sum w (Z_i - z_hat)(Z_i - z_hat)^T + R``,
``Pxz = sum w (X_i - x)(Z_i - z_hat)^T``, ``K = Pxz Pzz^-1``.

* ``ckf_aug``: state ``[n, e, psi, v, omega]``, exact constant-turn step,
  turn rate a random walk (``q_b``); the OTSCKF's oracle (docs/estimation.md,
  "Peers behind the same interface").
* ``ckf_cv``: state ``[n, e, psi, v]``, straight-line step, heading random walk:
  the no-bias filter the paper improves on.

With ``EstimatorConfig.los_bias`` either state is followed by the camera's two
line-of-sight biases (:mod:`.los_bias`), which a ``LineOfSight``'s ``h`` adds; with
``gnss_error`` by a GNSS receiver's two error states (:mod:`.gnss_error`), which a
``GnssFix``'s ``h`` adds to the position.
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
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.cubature import (
    cubature_offsets,
    inverse_if_positive_definite,
    mean_and_deviations,
    mean_and_deviations_of,
    symmetrise,
)
from companion.core.estimation.gnss_error import GnssErrorModel, gnss_widened_for_prior
from companion.core.estimation.los_bias import (
    LosBiasedModel,
    LosBiasPrior,
    append_bias,
    base_dim,
    bias_of,
    replace_bias,
    widened_for_prior,
)
from companion.core.estimation.measurements import (
    MeasurementModel,
    check_measurement,
    initial_prior,
    measurement_model,
)
from companion.core.estimation.models import (
    HEADING,
    MotionModel,
    constant_turn,
    non_negative_speed,
    speed_heading_noise,
    turn_rate_noise,
)
from companion.core.geometry import FloatArray, wrap_angle, wrap_deviation
from companion.core.types import Measurement, TargetEstimate


@dataclass(frozen=True, slots=True)
class CKFState:
    """Mean ``x`` and covariance ``P`` at ``t_s`` (never mutated)."""

    t_s: float
    x: FloatArray
    P: FloatArray


@dataclass(frozen=True, slots=True)
class TurnRateStateModel:
    """``[n, e, psi, v, omega]``: exact constant turn, ``omega`` a random walk (``q_b``)."""

    position_noise_m2_s: float
    speed_noise_m2_s3: float
    turn_rate_noise_rad2_s3: float

    @property
    def dim(self) -> int:
        return 5

    def propagate(self, X: FloatArray, dt_s: float) -> FloatArray:
        return constant_turn(X, X[:, 4], dt_s)

    def noise(self, dt_s: float) -> FloatArray:
        Q = np.zeros((5, 5))
        Q[:4, :4] = speed_heading_noise(dt_s, self.position_noise_m2_s, 0.0,
                                        self.speed_noise_m2_s3)
        q_pp, q_pb, q_bb = turn_rate_noise(dt_s, self.turn_rate_noise_rad2_s3)
        Q[2, 2] += q_pp
        Q[2, 4] = Q[4, 2] = q_pb
        Q[4, 4] = q_bb
        return Q


@dataclass(frozen=True, slots=True)
class ConstantVelocityModel:
    """``[n, e, psi, v]``: straight line, heading and speed random walks."""

    position_noise_m2_s: float
    speed_noise_m2_s3: float
    heading_noise_rad2_s: float

    @property
    def dim(self) -> int:
        return 4

    def propagate(self, X: FloatArray, dt_s: float) -> FloatArray:
        return constant_turn(X, 0.0, dt_s)

    def noise(self, dt_s: float) -> FloatArray:
        return speed_heading_noise(dt_s, self.position_noise_m2_s, self.heading_noise_rad2_s,
                                   self.speed_noise_m2_s3)


@dataclass(frozen=True, slots=True)
class PinnedTurnRateCVModel:
    """``[n, e, psi, v, omega]`` with ``omega`` pinned to 0: the IMM's CV mode.

    The turn rate is reset to zero with spread ``turn_rate_sigma_rad_s`` each
    step so both IMM modes share one state space and mixing is exact.
    """

    position_noise_m2_s: float
    speed_noise_m2_s3: float
    heading_noise_rad2_s: float
    turn_rate_sigma_rad_s: float

    @property
    def dim(self) -> int:
        return 5

    def propagate(self, X: FloatArray, dt_s: float) -> FloatArray:
        Y = constant_turn(X, 0.0, dt_s)
        Y[:, 4] = 0.0
        return Y

    def noise(self, dt_s: float) -> FloatArray:
        Q = np.zeros((5, 5))
        Q[:4, :4] = speed_heading_noise(dt_s, self.position_noise_m2_s,
                                        self.heading_noise_rad2_s, self.speed_noise_m2_s3)
        Q[4, 4] = self.turn_rate_sigma_rad_s**2
        return Q


def ckf_predict(x: FloatArray, P: FloatArray, model: MotionModel,
                dt_s: float) -> tuple[FloatArray, FloatArray]:
    """Cubature time update (Arasaratnam & Haykin eqs. 31-35): mean, covariance + Q."""
    Y = model.propagate(x + cubature_offsets(P), dt_s)
    m, D = mean_and_deviations(Y, HEADING)
    m[HEADING] = wrap_angle(float(m[HEADING]))
    return m, symmetrise(D.T @ D / D.shape[0] + model.noise(dt_s))


@dataclass(frozen=True, slots=True)
class MeasurementStats:
    """Predicted measurement statistics of a state for one measurement."""

    innovation: FloatArray  # y - z_hat, angle components wrapped
    Pzz: FloatArray  # includes R
    Pzz_inv: FloatArray
    Pxz: FloatArray
    nis: float
    z_dev: FloatArray  # (k, dim) deviations of the predicted measurement points (angles wrapped)
    model: MeasurementModel

    @property
    def dof(self) -> int:
        """Degrees of freedom of the NIS (the measurement's dimension)."""
        return self.model.dof


def measurement_stats(x: FloatArray, P: FloatArray | None, measurement: Measurement,
                      offsets: FloatArray | None = None, *, los_bias: bool = False,
                      gnss_error: bool = False) -> MeasurementStats | None:
    """Cubature measurement prediction (eqs. 36-38) through the measurement's ``h``;
    None when Pzz is not PD.

    Points are ``x + offsets``; ``offsets`` default to the cubature offsets of ``P``
    (a square-root filter passes its own, from its factor).
    """
    if offsets is None:
        if P is None:
            raise ValueError("need P or offsets")
        offsets = cubature_offsets(P)
    offs = offsets
    model = measurement_model(measurement, los_bias=los_bias, gnss_error=gnss_error)
    z_hat, Dz = mean_and_deviations_of(model.h(x + offs), model.angles)
    k = offs.shape[0]
    Pzz = symmetrise(Dz.T @ Dz / k + model.R)
    Pzz_inv = inverse_if_positive_definite(Pzz)
    if Pzz_inv is None:
        return None
    nu = model.z - z_hat
    for i in model.angles:
        nu[i] = wrap_deviation(float(nu[i]))
    return MeasurementStats(nu, Pzz, Pzz_inv, offs.T @ Dz / k, float(nu @ Pzz_inv @ nu), Dz,
                            model)


def _rejected(state: CKFState, reason: RejectionReason, message: str,
              nis: float = math.nan) -> UpdateResult[CKFState]:
    return UpdateResult(state, False, Rejection(reason, message), nis)


@dataclass(frozen=True, slots=True)
class CubatureKalmanFilter:
    """A CKF over a motion model; ``ckf_aug`` and ``ckf_cv`` are two instances. With a
    sensor's error states in the config the model is a :class:`LosBiasedModel` (the two
    line-of-sight biases after the motion's state) or a :class:`GnssErrorModel`."""

    name: str
    model: (TurnRateStateModel | ConstantVelocityModel | PinnedTurnRateCVModel | LosBiasedModel
            | GnssErrorModel)
    config: EstimatorConfig

    def initialise(self, measurement: Measurement, *, speed_m_s: float = 0.0,
                   heading_rad: float = 0.0, speed_sigma_m_s: float = 10.0,
                   heading_sigma_rad: float = 1.0, turn_rate_rad_s: float = 0.0,
                   turn_rate_sigma_rad_s: float = 0.05) -> CKFState:
        """State from a first measurement (:func:`measurements.initial_prior`); turn-rate
        prior if modelled."""
        c = self.config
        x4, P4 = initial_prior(widened(measurement, c), c.min_range_m, speed_m_s=speed_m_s,
                               heading_rad=heading_rad, speed_sigma_m_s=speed_sigma_m_s,
                               heading_sigma_rad=heading_sigma_rad,
                               turn_rate_rad_s=turn_rate_rad_s,
                               turn_rate_sigma_rad_s=turn_rate_sigma_rad_s)
        x, P = x4, P4
        if base_dim(self.model) == 5:
            x = np.append(x4, turn_rate_rad_s)
            P = np.zeros((5, 5))
            P[:4, :4] = P4
            P[4, 4] = turn_rate_sigma_rad_s**2
        if c.error_states:
            x, P = append_bias(x, P, c.error_prior_sigma)
        return CKFState(measurement.t_s, x, P)

    def los_bias(self, state: CKFState) -> LosBiasPrior | None:
        """The line-of-sight biases' mean and covariance (None without them)."""
        return bias_of(state.x, state.P) if self.config.los_bias else None

    def with_los_bias(self, state: CKFState, prior: LosBiasPrior) -> CKFState:
        """A state fresh from :meth:`initialise` with its biases set to ``prior``."""
        x, P = replace_bias(state.x, state.P, prior)
        return CKFState(state.t_s, x, P)

    def predict(self, state: CKFState, t_s: float) -> CKFState:
        dt = check_predict_time(state.t_s, t_s)
        if dt == 0.0:
            return state
        x, P = ckf_predict(state.x, state.P, self.model, dt)
        return CKFState(t_s, x, P)

    def update(self, state: CKFState, measurement: Measurement) -> UpdateResult[CKFState]:
        rej = check_measurement(measurement, state.t_s, self.config.min_range_m)
        if rej is not None:
            return UpdateResult(state, False, rej, math.nan)
        prior = self.predict(state, measurement.t_s)
        try:
            ms = measurement_stats(prior.x, prior.P, measurement,
                                   los_bias=self.config.los_bias,
                                   gnss_error=self.config.gnss_error)
        except np.linalg.LinAlgError:
            ms = None
        if ms is None:
            return _rejected(state, RejectionReason.SINGULAR,
                             "predicted covariance or innovation covariance not positive definite")
        gate = gate_threshold(self.config.gate_probability, ms.dof)
        if ms.nis > gate:
            return _rejected(state, RejectionReason.GATED,
                             f"NIS {ms.nis:.1f} beyond the {self.config.gate_probability:.3%} "
                             f"gate {gate:.1f} ({ms.dof} dof)", ms.nis)
        K = ms.Pxz @ ms.Pzz_inv
        x = prior.x + K @ ms.innovation
        x[HEADING] = wrap_angle(float(x[HEADING]))
        x, P = non_negative_speed(x, symmetrise(prior.P - K @ ms.Pzz @ K.T))
        return UpdateResult(CKFState(measurement.t_s, x, P), True, None, ms.nis)

    def estimate(self, state: CKFState) -> TargetEstimate:
        if base_dim(self.model) == 5:
            return TargetEstimate(state.t_s, state.x[:4].copy(), state.P[:4, :4].copy(),
                                  float(state.x[4]), float(state.P[4, 4]))
        return TargetEstimate(state.t_s, state.x[:4].copy(), state.P[:4, :4].copy(), 0.0, 0.0)


def augmented_ckf(config: EstimatorConfig | None = None) -> CubatureKalmanFilter:
    c = config or EstimatorConfig()
    return CubatureKalmanFilter("ckf_aug", with_error_states(TurnRateStateModel(
        c.position_noise_m2_s, c.speed_noise_m2_s3, c.turn_rate_noise_rad2_s3), c), c)


def cv_ckf(config: EstimatorConfig | None = None) -> CubatureKalmanFilter:
    c = config or EstimatorConfig()
    return CubatureKalmanFilter("ckf_cv", with_error_states(ConstantVelocityModel(
        c.position_noise_m2_s, c.speed_noise_m2_s3, c.heading_noise_rad2_s), c), c)


def widened(m: Measurement, config: EstimatorConfig) -> Measurement:
    """The first measurement as a prior sees it: widened by the error states' prior
    (:func:`.los_bias.widened_for_prior`, :func:`.gnss_error.gnss_widened_for_prior`)."""
    if config.los_bias:
        return widened_for_prior(m, config.los_bias_sigma_rad)
    return gnss_widened_for_prior(m, config.gnss_error_sigma_m)


def with_error_states(model: MotionModel, config: EstimatorConfig
                      ) -> TurnRateStateModel | ConstantVelocityModel | PinnedTurnRateCVModel \
        | LosBiasedModel | GnssErrorModel:
    """``model`` with the sensor's error states (the line-of-sight biases or the GNSS
    error) when the config has them, else itself."""
    if config.los_bias:
        return LosBiasedModel(model, config.los_bias_noise_rad2_s)
    if config.gnss_error:
        return GnssErrorModel(model, config.gnss_error_sigma_m, config.gnss_error_tau_s)
    assert isinstance(model, TurnRateStateModel | ConstantVelocityModel | PinnedTurnRateCVModel)
    return model
