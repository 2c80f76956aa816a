"""Optimal two-stage cubature Kalman filter (OTSCKF), paper section 3, eqs. 14-15.

Frame: local NED; bias-free state ``xbar`` over ``[n, e, psi, v]``, bias
``b = omega`` (turn rate, clockwise positive) a random walk. The recursion is
Hsieh & Chen's optimal two-stage estimator (IEEE TAC 44(1), 1999) with the
terms the paper's eqs. 14-15 omit (``U``, the ``(Ubar - U) b`` input term and
the modified process noise ``Qbar``), statistically linearised by cubature
points exactly as ``ESTIMATION.md`` ("Nonlinear recipe") gives it:

Time update over ``T``::

    x = xbar + V b; points from N(x, Pbar), propagated by f(., b):  m, P_f, C_xf
    A = C_xf^T Pbar^-1 ;  B = d f / d omega at (x, b) ;  Ubar = A V + B
    Pb- = Pb + Qb ;  U = (Ubar Pb + Q_xb) / Pb-
    Qbar = Qx + Pb Ubar Ubar^T - Pb- U U^T ;  Pbar- = P_f + Qbar
    xbar- = m - U b ;  V- = U

Measurement update (points redrawn from N(xbar- + U b, Pbar-))::

    H = Pxz^T Pbar-^-1 ;  S = H U ;  Kbar = Pxz Pzz^-1 ;  nu = wrap(y - z_hat)
    xbar = xbar- + Kbar (nu + S b) ;  Pbar = Pbar- - Kbar Pzz Kbar^T
    Kb = Pb- S^T (S Pb- S^T + Pzz)^-1 ;  b = b + Kb nu ;  Pb = (1 - Kb S) Pb-
    V = U - Kbar S

Output ``x = xbar + V b``, ``Px = Pbar + Pb V V^T``, ``Pxb = V Pb``. The bias is
scalar, so every bias "matrix" is a number.

Form: square root (Arasaratnam & Haykin 2009, section V). The state carries the
lower-triangular factor ``Sbar`` of ``Pbar``; points are drawn from it without a
Cholesky factorisation, and every covariance update is a QR (``Tria``) of a
factor, so ``Pbar`` stays symmetric positive semi-definite by construction:

    Sbar-  = Tria([D / sqrt(2n), sqrt(Qbar)])        D: propagated deviations
    sqrt(Qbar): the trailing block of Tria([sqrt(Pb) [1; Ubar], sqrt(Q_[b,x])]),
                Qbar being the Schur complement of the bias in that joint matrix
    Sbar   = Tria([Xc - Kbar Zc, Kbar sqrt(R)])     Xc, Zc: weighted deviations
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
    cubature_offsets_from_factor,
    inv_2x2,
    mean_and_deviations,
    symmetrise,
    tria,
)
from companion.core.estimation.models import (
    HEADING,
    SPEED,
    constant_turn,
    constant_turn_bias_jacobian,
    turn_rate_noise,
)
from companion.core.geometry import FloatArray, wrap_angle
from companion.core.types import Detection, TargetEstimate


@dataclass(frozen=True, slots=True)
class OTSCKFState:
    """Two-stage state at ``t_s``: ``x = xbar + V b``, ``Pbar = Sbar Sbar^T`` (never mutated)."""

    t_s: float
    xbar: FloatArray
    Sbar: FloatArray
    b: float
    Pb: float
    V: FloatArray

    @property
    def bias_free_covariance(self) -> FloatArray:
        """``Pbar = Sbar Sbar^T``."""
        return np.asarray(self.Sbar @ self.Sbar.T, dtype=np.float64)

    @property
    def mean(self) -> FloatArray:
        return np.asarray(self.xbar + self.V * self.b, dtype=np.float64)

    @property
    def covariance(self) -> FloatArray:
        P = self.bias_free_covariance + self.Pb * np.outer(self.V, self.V)
        return np.asarray(P, dtype=np.float64)


def _wrapped_heading(xbar: FloatArray, V: FloatArray, b: float) -> FloatArray:
    """Shift ``xbar``'s heading so that ``x = xbar + V b`` has its heading in (-pi, pi]."""
    psi = float(xbar[HEADING] + V[HEADING] * b)
    xbar[HEADING] += wrap_angle(psi) - psi
    return xbar


@dataclass(frozen=True, slots=True)
class OTSCKF:
    """The OTSCKF (``otsckf``); see the module docstring for the recursion."""

    config: EstimatorConfig
    name: str = "otsckf"

    def initialise(self, detection: Detection, *, speed_m_s: float = 0.0,
                   heading_rad: float = 0.0, speed_sigma_m_s: float = 10.0,
                   heading_sigma_rad: float = 1.0, turn_rate_rad_s: float = 0.0,
                   turn_rate_sigma_rad_s: float = 0.05) -> OTSCKFState:
        """From a first detection (:func:`detection_prior`) and a turn-rate prior.

        Prior cross-covariance ``P_xb0 = 0``, so ``V0 = 0``, ``xbar0 = x0``,
        ``Pbar0 = Px0`` (ESTIMATION.md, "Initialise").
        """
        check_initial(detection, self.config.min_range_m, speed_m_s=speed_m_s,
                      heading_rad=heading_rad, speed_sigma_m_s=speed_sigma_m_s,
                      heading_sigma_rad=heading_sigma_rad, turn_rate_rad_s=turn_rate_rad_s,
                      turn_rate_sigma_rad_s=turn_rate_sigma_rad_s)
        x, P = detection_prior(detection, speed_m_s=speed_m_s, heading_rad=heading_rad,
                               speed_sigma_m_s=speed_sigma_m_s,
                               heading_sigma_rad=heading_sigma_rad)
        return OTSCKFState(detection.t_s, x, np.asarray(np.linalg.cholesky(P)), turn_rate_rad_s,
                           turn_rate_sigma_rad_s**2, np.zeros(4))

    def predict(self, state: OTSCKFState, t_s: float) -> OTSCKFState:
        dt = check_predict_time(state.t_s, t_s)
        if dt == 0.0:
            return state
        c = self.config
        b, Pb, V = state.b, state.Pb, state.V
        x = state.xbar + V * b
        offs = cubature_offsets_from_factor(state.Sbar)
        Y = constant_turn(x + offs, b, dt)
        m, D = mean_and_deviations(Y, HEADING)
        n_pts = offs.shape[0]
        C_xf = offs.T @ D / n_pts
        # Statistical linearisation A = C_xf^T Pbar^-1, by two triangular solves' worth of
        # one small dense solve (numpy beats scipy's triangular solver at 4x4).
        A = np.linalg.solve(state.bias_free_covariance, C_xf).T
        Ubar = A @ V + constant_turn_bias_jacobian(x, b, dt)
        q_pp, q_pb, q_bb = turn_rate_noise(dt, c.turn_rate_noise_rad2_s3)
        Pb_pred = Pb + q_bb
        U = Ubar * (Pb / Pb_pred)
        U[HEADING] += q_pb / Pb_pred
        # Joint factor over [b, x]: sqrt(Pb) [1; Ubar] and the process noise's factor
        # (the (b, psi) block q_b [[T, T^2/2], [T^2/2, T^3/3]] in closed form).
        G = np.zeros((5, 6))
        G[0, 0] = math.sqrt(Pb)
        G[1:, 0] = math.sqrt(Pb) * Ubar
        l_bb = math.sqrt(q_bb)
        G[0, 1] = l_bb
        G[1 + HEADING, 1] = q_pb / l_bb
        G[1 + HEADING, 2] = math.sqrt(max(q_pp - (q_pb / l_bb) ** 2, 0.0))
        sq_pos = math.sqrt(c.position_noise_m2_s * dt)
        G[1, 3] = sq_pos
        G[2, 4] = sq_pos
        G[1 + SPEED, 5] = math.sqrt(c.speed_noise_m2_s3 * dt)
        sqrt_Qbar = tria(G)[1:, 1:]
        Sbar = tria(np.hstack((D.T / math.sqrt(n_pts), sqrt_Qbar)))
        xbar = _wrapped_heading(m - U * b, U, b)
        return OTSCKFState(t_s, xbar, Sbar, b, Pb_pred, U)

    def update(self, state: OTSCKFState, detection: Detection) -> UpdateResult[OTSCKFState]:
        c = self.config
        rej = check_detection(detection, state.t_s, c.min_range_m)
        if rej is not None:
            return UpdateResult(state, False, rej, math.nan)
        try:
            prior = self.predict(state, detection.t_s)
            offs = cubature_offsets_from_factor(prior.Sbar)
            ms = measurement_stats(prior.mean, None, detection, offsets=offs)
            H = None if ms is None else np.linalg.solve(prior.bias_free_covariance, ms.Pxz).T
        except np.linalg.LinAlgError:
            ms = H = None
        if ms is None or H is None or not np.all(np.isfinite(H)):
            return UpdateResult(state, False, Rejection(
                RejectionReason.SINGULAR,
                "predicted covariance or innovation covariance not positive definite"),
                math.nan)
        U, b, Pb = prior.V, prior.b, prior.Pb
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
        n_pts = offs.shape[0]
        Xc = offs.T / math.sqrt(n_pts)
        Zc = ms.z_dev.T / math.sqrt(n_pts)
        sqrt_R = np.diag([detection.sigma_range_m, detection.sigma_bearing_rad])
        Sbar = tria(np.hstack((Xc - Kbar @ Zc, Kbar @ sqrt_R)))
        Kb = Pb * (S @ C_inv)
        b_new = b + float(Kb @ nu)
        Pb_new = (1.0 - float(Kb @ S)) * Pb
        V = U - Kbar @ S
        if xbar[SPEED] + V[SPEED] * b_new < 0.0:
            # The reparametrisation of models.non_negative_speed, on both stages:
            # x = xbar + V b maps linearly, so xbar, V and Sbar's speed row map alike.
            xbar = xbar.copy()
            xbar[SPEED] = -xbar[SPEED]
            xbar[HEADING] += math.pi
            V = V.copy()
            V[SPEED] = -V[SPEED]
            Sbar = Sbar.copy()
            Sbar[SPEED, :] *= -1.0
        xbar = _wrapped_heading(xbar, V, b_new)
        return UpdateResult(OTSCKFState(detection.t_s, xbar, Sbar, b_new, Pb_new, V), True,
                            None, nis)

    def estimate(self, state: OTSCKFState) -> TargetEstimate:
        return TargetEstimate(state.t_s, state.mean, symmetrise(state.covariance), state.b,
                              state.Pb)


def otsckf(config: EstimatorConfig | None = None) -> OTSCKF:
    return OTSCKF(config or EstimatorConfig())
