"""Test oracle: the OTSCKF in covariance form (the production filter is square-root).

The same recursion (docs/estimation.md, "Time update over `T`", "Measurement
update") with ``Pbar`` itself in the state, a Cholesky factorisation per cubature draw and explicit
``Pbar- = P_f + Qbar``, ``Pbar = Pbar- - Kbar Pzz Kbar^T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.core.estimation.base import (
    Rejection,
    RejectionReason,
    UpdateResult,
    check_detection,
    check_initial,
    check_predict_time,
    detection_prior,
    gate_threshold,
)
from companion.core.estimation.ckf import measurement_stats
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.cubature import (
    cubature_offsets,
    inv_2x2,
    mean_and_deviations,
    symmetrise,
)
from companion.core.estimation.models import (
    HEADING,
    SPEED,
    constant_turn,
    constant_turn_bias_jacobian,
    reverse_speed,
    turn_rate_noise,
)
from companion.core.estimation.otsckf import _wrapped_heading_bar
from companion.core.geometry import FloatArray
from companion.core.types import Detection, TargetEstimate


def _wrapped_heading(xbar: FloatArray, V: FloatArray, b: float) -> FloatArray:
    """The production filter's heading wrap (:func:`_wrapped_heading_bar`) on arrays, in place."""
    xbar[HEADING] = _wrapped_heading_bar(float(xbar[HEADING]), float(V[HEADING]), b)
    return xbar


@dataclass(frozen=True, slots=True)
class CovOTSCKFState:
    """Two-stage state at ``t_s``: ``x = xbar + V b`` (never mutated)."""

    t_s: float
    xbar: FloatArray
    Pbar: FloatArray
    b: float
    Pb: float
    V: FloatArray

    @property
    def mean(self) -> FloatArray:
        return np.asarray(self.xbar + self.V * self.b, dtype=np.float64)

    @property
    def covariance(self) -> FloatArray:
        return np.asarray(self.Pbar + self.Pb * np.outer(self.V, self.V), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class CovarianceOTSCKF:
    """The covariance-form recursion of docs/estimation.md, step for step (test oracle)."""

    config: EstimatorConfig
    name: str = "otsckf_cov"

    def initialise(self, detection: Detection, *, speed_m_s: float = 0.0,
                   heading_rad: float = 0.0, speed_sigma_m_s: float = 10.0,
                   heading_sigma_rad: float = math.pi / 2, turn_rate_rad_s: float = 0.0,
                   turn_rate_sigma_rad_s: float = 0.05) -> CovOTSCKFState:
        """From a first detection (:func:`detection_prior`) and a turn-rate prior.

        Prior cross-covariance ``P_xb0 = 0``, so ``V0 = 0``, ``xbar0 = x0``,
        ``Pbar0 = Px0`` (docs/estimation.md, "Initialisation").
        """
        check_initial(detection, self.config.min_range_m, speed_m_s=speed_m_s,
                      heading_rad=heading_rad, speed_sigma_m_s=speed_sigma_m_s,
                      heading_sigma_rad=heading_sigma_rad, turn_rate_rad_s=turn_rate_rad_s,
                      turn_rate_sigma_rad_s=turn_rate_sigma_rad_s)
        x, P = detection_prior(detection, speed_m_s=speed_m_s, heading_rad=heading_rad,
                               speed_sigma_m_s=speed_sigma_m_s,
                               heading_sigma_rad=heading_sigma_rad)
        return CovOTSCKFState(detection.t_s, x, P, turn_rate_rad_s, turn_rate_sigma_rad_s**2,
                           np.zeros(4))

    def predict(self, state: CovOTSCKFState, t_s: float) -> CovOTSCKFState:
        dt = check_predict_time(state.t_s, t_s)
        if dt == 0.0:
            return state
        c = self.config
        b, Pb, V = state.b, state.Pb, state.V
        x = state.xbar + V * b
        offs = cubature_offsets(state.Pbar)
        Y = constant_turn(x + offs, b, dt)
        m, D = mean_and_deviations(Y, HEADING)
        n_pts = offs.shape[0]
        P_f = D.T @ D / n_pts
        C_xf = offs.T @ D / n_pts
        A = np.linalg.solve(state.Pbar, C_xf).T  # statistical linearisation, C_xf^T Pbar^-1
        Ubar = A @ V + constant_turn_bias_jacobian(x, b, dt)
        q_pp, q_pb, q_bb = turn_rate_noise(dt, c.turn_rate_noise_rad2_s3)
        Pb_pred = Pb + q_bb
        U = Ubar * (Pb / Pb_pred)
        U[HEADING] += q_pb / Pb_pred
        Qbar = Pb * np.outer(Ubar, Ubar) - Pb_pred * np.outer(U, U)
        q_pos = c.position_noise_m2_s * dt
        Qbar[0, 0] += q_pos
        Qbar[1, 1] += q_pos
        Qbar[2, 2] += q_pp
        Qbar[3, 3] += c.speed_noise_m2_s3 * dt
        Pbar = symmetrise(P_f + Qbar)
        xbar = _wrapped_heading(m - U * b, U, b)
        return CovOTSCKFState(t_s, xbar, Pbar, b, Pb_pred, U)

    def update(self, state: CovOTSCKFState,
               detection: Detection) -> UpdateResult[CovOTSCKFState]:
        c = self.config
        rej = check_detection(detection, state.t_s, c.min_range_m)
        if rej is not None:
            return UpdateResult(state, False, rej, math.nan)
        try:
            prior = self.predict(state, detection.t_s)
            ms = measurement_stats(prior.mean, prior.Pbar, detection)
        except np.linalg.LinAlgError:
            ms = None
        if ms is None:
            return UpdateResult(state, False, Rejection(
                RejectionReason.SINGULAR,
                "predicted covariance or innovation covariance not positive definite"),
                math.nan)
        U, b, Pb = prior.V, prior.b, prior.Pb
        H = np.linalg.solve(prior.Pbar, ms.Pxz).T  # Pxz^T Pbar^-1
        S = H @ U
        # The innovation covariance of the full (augmented) state, for the gate and Kb.
        C = ms.Pzz + Pb * np.outer(S, S)
        C_inv = inv_2x2(C)
        nu = ms.innovation
        nis = float(nu @ C_inv @ nu)
        gate = gate_threshold(c.gate_probability)
        if nis > gate:
            return UpdateResult(state, False, Rejection(
                RejectionReason.GATED,
                f"NIS {nis:.1f} beyond the {c.gate_probability:.3%} gate {gate:.1f}"), nis)
        Kbar = ms.Pxz @ ms.Pzz_inv
        xbar = prior.xbar + Kbar @ (nu + S * b)
        Pbar = symmetrise(prior.Pbar - Kbar @ ms.Pzz @ Kbar.T)
        Kb = Pb * (S @ C_inv)
        b_new = b + float(Kb @ nu)
        Pb_new = (1.0 - float(Kb @ S)) * Pb
        V = U - Kbar @ S
        if xbar[SPEED] + V[SPEED] * b_new < 0.0:
            # Same reparametrisation as models.non_negative_speed, applied to the two
            # stages: x = xbar + V b maps linearly, so xbar, V and Pbar map alike.
            xbar, Pbar = reverse_speed(xbar, Pbar)
            V = V.copy()
            V[SPEED] = -V[SPEED]
        xbar = _wrapped_heading(xbar, V, b_new)
        return UpdateResult(CovOTSCKFState(detection.t_s, xbar, Pbar, b_new, Pb_new, V), True,
                            None, nis)

    def estimate(self, state: CovOTSCKFState) -> TargetEstimate:
        return TargetEstimate(state.t_s, state.mean, symmetrise(state.covariance), state.b,
                              state.Pb)
