"""Optimal two-stage cubature Kalman filter (OTSCKF), paper section 3, eqs. 14-15.

Frame: local NED; bias-free state ``xbar`` over ``[n, e, psi, v]``, bias
``b = omega`` (turn rate, clockwise positive) a random walk. The recursion is
Hsieh & Chen's optimal two-stage estimator (IEEE TAC 44(1), 1999) with the
terms the paper's eqs. 14-15 omit (``U``, the ``(Ubar - U) b`` input term and
the modified process noise ``Qbar``), statistically linearised by cubature
points exactly as ``docs/estimation.md`` ("Time update over `T`", "Measurement update") gives it:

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

The update is the first stage (:meth:`OTSCKF.first_stage`: predict, gate, first-stage
update), then the second (:meth:`FirstStage.bias_update`); :mod:`.otsckf_imm` puts its
own bias stage after the same first stage, and predicts with its own ``q_b``
(:meth:`OTSCKF.predict_with`).

Measurements: a range-bearing ``Detection`` takes the float fast path below
(2x2 blocks in closed form). Every other kind (:data:`companion.core.types.Measurement`)
takes :meth:`OTSCKF.update_generic`: the same recursion in numpy with ``m``
measurement dimensions, ``h`` and ``R`` from :mod:`.measurements` (``S = H U``
an ``m``-vector, ``Pzz``, ``C = Pzz + Pb S S^T`` and ``Kbar`` ``m``-wide, the
update's Tria ``4 x (2n + m)``); on a detection both give the same state to
round-off.

A camera's two line-of-sight biases (``EstimatorConfig.los_bias``, :mod:`.los_bias`)
or a GNSS receiver's two error states (``gnss_error``, :mod:`.gnss_error`, decaying
as a Gauss-Markov process) go in the first stage after ``[n, e, psi, v]`` (errors of
the measurement, not of the motion: ``B`` has no entry for them); the float paths are
for four states,
so a six-state filter predicts in numpy (:meth:`OTSCKF._predict_generic`, the same
recursion and Tria) and updates through :meth:`OTSCKF.update_generic`.

Form: square root (Arasaratnam & Haykin 2009, section V). The state carries the
lower-triangular factor ``Sbar`` of ``Pbar``; points are drawn from it without a
Cholesky factorisation, and every covariance update is a QR (``Tria``) of a
factor, so ``Pbar`` stays symmetric positive semi-definite by construction:

    Sbar-  = Tria([D / sqrt(2n), sqrt(Qbar)])        D: propagated deviations
             in one QR: the trailing block of Tria([[0, g_b], [D / sqrt(2n), G_x]]),
             [g_b; G_x] = [sqrt(Pb) [1; Ubar], sqrt(Q_[b,x])] being the factor of
             the joint [b, x] matrix whose Schur complement in the bias is Qbar
    Sbar   = Tria([Xc - Kbar Zc, Kbar sqrt(R)])     Xc, Zc: weighted deviations
             as an equal 4 x 6 Tria (the 4 x 10 input's point pairs rotated; ``_bias_free_update``)

Nor does it solve with ``Pbar``: the points are ``x +- sqrt(n) Sbar e_k``, so the
cross-covariance of the points with any deviations ``D`` is ``Sbar Delta / (2 sqrt n)``
(``Delta_k = D_k - D_(n+k)``, the plus point's deviation minus the minus point's),
and its transpose times ``Pbar^-1 v`` is ``Delta^T (Sbar^-1 v) / (2 sqrt n)``: one
forward substitution gives ``A V`` and ``H U``, the only products of ``A`` and ``H``
the recursion uses. The arithmetic itself runs on Python floats (see below).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from operator import mul, truediv

import numpy as np

from companion.core.arc import half_turn_and_chord
from companion.core.estimation.base import (
    Rejection,
    RejectionReason,
    UpdateResult,
    check_detection,
    check_predict_time,
    gate_threshold,
)
from companion.core.estimation.ckf import MeasurementStats, measurement_stats, widened
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.cubature import (
    cubature_offsets_from_factor,
    inverse_if_positive_definite,
    mean_and_deviations,
    solve_lower,
    tria,
)
from companion.core.estimation.los_bias import (
    LosBiasPrior,
    append_bias,
    bias_of,
    replace_bias,
)
from companion.core.estimation.measurements import check_measurement, initial_prior
from companion.core.estimation.models import (
    HEADING,
    SPEED,
    constant_turn,
    constant_turn_bias_jacobian_terms,
    turn_rate_noise,
)
from companion.core.geometry import FloatArray, circular_mean, wrap_angle, wrap_deviation
from companion.core.types import Detection, Measurement, TargetEstimate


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


def _wrapped_heading_bar(psi_bar: float, v_psi: float, b: float) -> float:
    """``xbar``'s heading shifted so that ``x = xbar + V b`` has its heading in (-pi, pi]."""
    psi = psi_bar + v_psi * b
    return psi_bar + (wrap_angle(psi) - psi)


# The filter's arithmetic runs on Python floats: at n = 4 (8 points, 2x2 innovation
# blocks) a numpy call costs more than the work it does, and after the service has
# been idle each distinct numpy entry point also pays its cache misses. Only the QR
# (Tria) goes to LAPACK. Vectors are lists; per-point quantities are columns (one
# list over the points, in cubature_offsets_from_factor's order: plus, then minus).
_N = 4  # bias-free state dimension
_M = 2 * _N  # cubature points
_SQRT_N = math.sqrt(_N)
_SQRT_M = math.sqrt(_M)
_INV_SQRT_M = 1.0 / _SQRT_M
_HALF_INV_SQRT_N = 0.5 / _SQRT_N
# Component i of the cubature offsets +- sqrt(n) S e_k is _PM_SQRT_N * (S[i] + S[i]).
_PM_SQRT_N = [_SQRT_N] * _N + [-_SQRT_N] * _N
_SCALE_M = [_INV_SQRT_M] * _M
_PI = math.pi


def _dot(a: Iterable[float], b: Iterable[float]) -> float:
    total: float = sum(map(mul, a, b))
    return total


def _plus_minus(w: list[float]) -> list[float]:
    """``[w, -w]``: with it, ``_dot(d, [w, -w]) = Delta^T w`` for a deviation column ``d``.

    The points are ``x +- sqrt(n) Sbar e_k``, so a cross-covariance with them is
    ``Sbar Delta / (2 sqrt n)`` with ``Delta_k = D_k - D_(n+k)``; against ``Pbar^-1``
    it needs no solve with ``Pbar``, only ``Sbar^-1`` (``w = Sbar^-1 v``):
    ``C^T Pbar^-1 v = Delta^T w / (2 sqrt n)``.
    """
    return w + [-v for v in w]


def _wrapped_devs(angles: list[float], mean: float) -> list[float]:
    """Deviations from ``mean`` wrapped to [-pi, pi) (no wrap at all in the usual case), as
    :func:`cubature.mean_and_deviations` wraps them."""
    devs = [a - mean for a in angles]
    if min(devs) < -_PI or max(devs) >= _PI:
        return list(map(wrap_deviation, devs))
    return devs


def _propagated_moments(x: list[float], S: list[list[float]], h: float, chord_per_speed: float
                        ) -> tuple[list[float], list[list[float]]]:
    """The cubature points of ``N(x, S S^T)`` through :func:`models.constant_turn`.

    ``h = omega T / 2``; the chord is ``v chord_per_speed`` along ``psi + h``.
    Returns the mean (heading circular) and the deviation columns (heading
    wrapped). The offsets have zero mean, so positions and speeds are centred
    on ``x`` without summing points (and the speed, unchanged by the step, keeps
    its offsets as deviations). The turn adds ``2 h`` to every heading, so the
    circular mean is taken over the chord headings ``psi + h`` (whose sines and
    cosines the step needs anyway) and shifted by ``h``.
    """
    o_n, o_e, o_psi, o_v = [list(map(mul, _PM_SQRT_N, Si + Si)) for Si in S]
    x_n, x_e, x_psi, x_v = x
    mids = [x_psi + o + h for o in o_psi]
    cs = list(map(math.cos, mids))
    sn = list(map(math.sin, mids))
    chords = [(x_v + o) * chord_per_speed for o in o_v]
    dn = list(map(mul, chords, cs))
    de = list(map(mul, chords, sn))
    mdn, mde = sum(dn) / _M, sum(de) / _M
    mid_mean = math.atan2(sum(sn), sum(cs))
    D = [[o + d - mdn for o, d in zip(o_n, dn, strict=True)],
         [o + d - mde for o, d in zip(o_e, de, strict=True)],
         _wrapped_devs(mids, mid_mean), o_v]
    return [x_n + mdn, x_e + mde, mid_mean + h, x_v], D


def _range_bearing_moments(x: list[float], S: list[list[float]], d: Detection
                           ) -> tuple[float, float, float, float, float,
                                      list[float], list[float]] | None:
    """:func:`ckf.measurement_stats` for the points ``x +- sqrt(n) S e_k``, on floats.

    Returns the wrapped innovation ``(nu_r, nu_phi)``, ``Pzz`` (R included) as
    ``p_rr, p_rphi, p_phiphi`` and the range and (wrapped) bearing deviation
    columns; None when ``Pzz`` is not positive definite. The bearings' circular
    mean uses ``sin phi = de / r``, ``cos phi = dn / r`` instead of trigonometry.
    """
    dx_n, dx_e = x[0] - d.observer_north_m, x[1] - d.observer_east_m
    dn = [dx_n + k * s for k, s in zip(_PM_SQRT_N, S[0] + S[0], strict=True)]
    de = [dx_e + k * s for k, s in zip(_PM_SQRT_N, S[1] + S[1], strict=True)]
    rs = list(map(math.hypot, dn, de))
    phis = list(map(math.atan2, de, dn))
    if min(rs) > 0.0:
        phi_hat = math.atan2(sum(map(truediv, de, rs)), sum(map(truediv, dn, rs)))
    else:
        phi_hat = circular_mean(np.array(phis))  # a point on the observer: r = 0
    r_hat = sum(rs) / _M
    Dr = [r - r_hat for r in rs]
    Dphi = _wrapped_devs(phis, phi_hat)
    p_rr = _dot(Dr, Dr) / _M + d.sigma_range_m**2
    p_rphi = _dot(Dr, Dphi) / _M
    p_phiphi = _dot(Dphi, Dphi) / _M + d.sigma_bearing_rad**2
    det = p_rr * p_phiphi - p_rphi * p_rphi
    if not (math.isfinite(det) and det > 0.0 and p_rr > 0.0):
        return None
    return (d.range_m - r_hat, wrap_deviation(d.bearing_rad - phi_hat), p_rr, p_rphi, p_phiphi,
            Dr, Dphi)


def _tria_2x(a: list[float], b: list[float], sigma_a: float, sigma_b: float
             ) -> tuple[float, float, float]:
    """``(c_00, c_10, c_11)`` of ``C = Tria([[a, sigma_a, 0], [b, 0, sigma_b]])`` (2 rows).

    The Cholesky factor of that matrix's 2x2 Gram, whose ``c_11^2 = g_bb - c_10^2``
    is at least ``sigma_b^2`` by Cauchy-Schwarz (no cancellation to fear).
    """
    g_aa = _dot(a, a) + sigma_a * sigma_a
    c_00 = math.sqrt(g_aa)
    c_10 = _dot(a, b) / c_00
    return c_00, c_10, math.sqrt(max(_dot(b, b) + sigma_b * sigma_b - c_10 * c_10, 0.0))


def _gated(state: OTSCKFState, nis: float, gate: float, probability: float, dof: int = 2
           ) -> UpdateResult[OTSCKFState]:
    """The rejection of a measurement whose NIS is beyond the gate."""
    return UpdateResult(state, False, Rejection(
        RejectionReason.GATED,
        f"NIS {nis:.1f} beyond the {probability:.3%} gate {gate:.1f} ({dof} dof)"), nis)


def _bias_free_update(xbar: list[float], U: list[float], S: list[list[float]],
                      moments: tuple[float, float, float, float, float, list[float], list[float]],
                      del_r: list[float], del_p: list[float], s_r: float, s_p: float, b: float,
                      d: Detection) -> tuple[list[float], FloatArray]:
    """The first stage's update: ``xbar += Kbar (nu + S b)`` (in place), ``V = U - Kbar S``
    and the new ``Sbar``, with ``Kbar = Pxz Pzz^-1``; returns ``(V, Sbar)``.

    ``Sbar = Tria([Xc - Kbar Zc, Kbar sqrt(R)])``, ``Xc = offs^T / sqrt(2n) = [Sbar, -Sbar] /
    sqrt2``, ``Zc = Dz^T / sqrt(2n)``. Tria ignores an orthogonal map of the columns: rotating
    each pair (k, n + k) by 45 degrees makes it ``Tria([-Kbar Sigma, Sbar - Kbar Delta,
    Kbar sqrt(R)])`` with ``Sigma_k = (Dz_k + Dz_(n+k)) / (2 sqrt n)`` and ``Delta_k`` the
    half difference (``del_r``, ``del_p``; see ``update``), and the two ``Kbar`` blocks merge
    into ``Kbar C``, ``C = Tria([Sigma, sqrt(R)])`` (2 x 2, closed form): a 4 x 6 Tria.
    """
    nu_r, nu_p, p_rr, p_rp, p_pp, Dr, Dp = moments
    det_p = p_rr * p_pp - p_rp * p_rp
    i_rr, i_rp, i_pp = p_pp / det_p, -p_rp / det_p, p_rr / det_p
    r_r, r_p = nu_r + s_r * b, nu_p + s_p * b
    c_00, c_10, c_11 = _tria_2x(
        [(p + q) * _HALF_INV_SQRT_N for p, q in zip(Dr[:_N], Dr[_N:], strict=True)],
        [(p + q) * _HALF_INV_SQRT_N for p, q in zip(Dp[:_N], Dp[_N:], strict=True)],
        d.sigma_range_m, d.sigma_bearing_rad)
    V: list[float] = []
    rows: list[list[float]] = []
    for i, Si in enumerate(S):
        x_r, x_p = sum(map(mul, Si, del_r)), sum(map(mul, Si, del_p))  # row i of Pxz
        k_r, k_p = x_r * i_rr + x_p * i_rp, x_r * i_rp + x_p * i_pp  # row i of Kbar
        xbar[i] += k_r * r_r + k_p * r_p
        V.append(U[i] - k_r * s_r - k_p * s_p)
        row = [a - k_r * e - k_p * f for a, e, f in zip(Si, del_r, del_p, strict=True)]
        row += (k_r * c_00 + k_p * c_10, k_p * c_11)
        rows.append(row)
    return V, tria(np.array(rows))


def _bias_update(b: float, Pb: float, nu_r: float, nu_p: float, s_r: float, s_p: float,
                 c_rr: float, c_rp: float, c_pp: float, det_c: float) -> tuple[float, float]:
    """The second stage's update: ``Kb = Pb- S^T C^-1``, ``b + Kb nu``, ``(1 - Kb S) Pb-``,
    ``C = S Pb- S^T + Pzz`` (``c_rr, c_rp, c_pp``, determinant ``det_c``)."""
    kb_r = Pb * (s_r * c_pp - s_p * c_rp) / det_c
    kb_p = Pb * (s_p * c_rr - s_r * c_rp) / det_c
    return b + kb_r * nu_r + kb_p * nu_p, (1.0 - (kb_r * s_r + kb_p * s_p)) * Pb


def _reverse_speed(xbar: list[float], V: list[float], Sbar: FloatArray) -> None:
    """:func:`models.non_negative_speed`'s reparametrisation on both stages, in place:
    ``x = xbar + V b`` maps linearly, so ``xbar``, ``V`` and ``Sbar``'s speed row map alike."""
    xbar[SPEED] = -xbar[SPEED]
    xbar[HEADING] += math.pi
    V[SPEED] = -V[SPEED]
    Sbar[SPEED, :] *= -1.0


def _singular(state: OTSCKFState) -> UpdateResult[OTSCKFState]:
    return UpdateResult(state, False, Rejection(
        RejectionReason.SINGULAR,
        "predicted covariance or innovation covariance not positive definite"), math.nan)


def _bias_sensitivity(prior: OTSCKFState, ms: MeasurementStats) -> FloatArray | None:
    """``S = H U = Pxz^T Pbar^-1 U = Delta^T Sbar^-1 U`` (an ``m``-vector); None unless finite.

    ``Pxz = Sbar Delta`` for the points ``x +- sqrt(n) Sbar e_k`` (see :func:`_plus_minus`).
    """
    n = prior.xbar.shape[0]
    delta = (ms.z_dev[:n] - ms.z_dev[n:]) * (0.5 / math.sqrt(n))
    s = np.asarray(delta.T @ np.array(solve_lower(prior.Sbar.tolist(), prior.V.tolist())),
                   dtype=np.float64)
    return s if bool(np.isfinite(s).all()) else None


def _generic_bias_free_update(prior: OTSCKFState, offs: FloatArray, ms: MeasurementStats,
                              s: FloatArray) -> tuple[list[float], list[float], FloatArray]:
    """First stage: ``Kbar = Pxz Pzz^-1``, ``xbar = xbar- + Kbar (nu + S b)``,
    ``V = U - Kbar S`` and ``Sbar = Tria([Xc - Kbar Zc, Kbar sqrt(R)])`` with
    ``Xc = offs^T / sqrt(2n)``, ``Zc = Dz^T / sqrt(2n)`` (its Gram is
    ``Pbar- - Kbar Pzz Kbar^T``). Returns ``(xbar, V, Sbar)``, the vectors as lists.
    """
    K = ms.Pxz @ ms.Pzz_inv
    xbar = prior.xbar + K @ (ms.innovation + s * prior.b)
    V = prior.V - K @ s
    A = np.hstack(((offs.T - K @ ms.z_dev.T) / math.sqrt(offs.shape[0]),
                   K @ ms.model.R_factor))
    return xbar.tolist(), V.tolist(), tria(A)


def _two_stage_state(t_s: float, xbar: list[float], Sbar: FloatArray, b: float, Pb: float,
                     V: list[float]) -> OTSCKFState:
    """The updated state, its speed made non-negative and its heading wrapped (in place)."""
    if xbar[SPEED] + V[SPEED] * b < 0.0:
        _reverse_speed(xbar, V, Sbar)
    xbar[HEADING] = _wrapped_heading_bar(xbar[HEADING], V[HEADING], b)
    return OTSCKFState(t_s, np.array(xbar), Sbar, b, Pb, np.array(V))


def bias_stage_update(b: float, Pb: float, nu: Sequence[float] | FloatArray,
                      s: Sequence[float] | FloatArray, pzz: Sequence[float] | FloatArray
                      ) -> tuple[float, float, float]:
    """The second stage's update from prior ``(b, Pb)``: ``C = Pzz + Pb S S^T``,
    ``Kb = Pb S^T C^-1``, ``(b + Kb nu, (1 - Kb S) Pb, ln N(nu; 0, C))`` without the
    ``(2 pi)^m`` factor. ``pzz`` is ``(p_rr, p_rphi, p_phiphi)`` on the range-bearing
    path (``nu``, ``s`` pairs), an ``m x m`` matrix otherwise."""
    if isinstance(pzz, tuple):
        nu_r, nu_p = nu
        s_r, s_p = s
        p_rr, p_rp, p_pp = pzz
        c_rr, c_rp, c_pp = p_rr + Pb * s_r * s_r, p_rp + Pb * s_r * s_p, p_pp + Pb * s_p * s_p
        det_c = c_rr * c_pp - c_rp * c_rp
        nis = (nu_r * nu_r * c_pp - 2.0 * nu_r * nu_p * c_rp + nu_p * nu_p * c_rr) / det_c
        b_new, Pb_new = _bias_update(b, Pb, nu_r, nu_p, s_r, s_p, c_rr, c_rp, c_pp, det_c)
        return b_new, Pb_new, -0.5 * (nis + math.log(det_c))
    s_a, nu_a = np.asarray(s), np.asarray(nu)
    C = np.asarray(pzz) + Pb * np.outer(s_a, s_a)
    C_inv = np.linalg.inv(C)
    Kb = Pb * (C_inv @ s_a)
    return (b + float(Kb @ nu_a), (1.0 - float(Kb @ s_a)) * Pb,
            -0.5 * (float(nu_a @ C_inv @ nu_a) + float(np.linalg.slogdet(C)[1])))


@dataclass(frozen=True, slots=True)
class BiasScalars:
    """A measurement's information on the bias, as four numbers.

    With ``Pzz`` the first stage's innovation covariance, ``nu`` the innovation at the
    prior's bias and ``S = H U``: ``g = S^T Pzz^-1 S``, ``h = S^T Pzz^-1 nu``,
    ``r = nu^T Pzz^-1 nu``, ``log_det_pzz = ln det Pzz``. Then for a bias prior
    ``N(b0, P)`` whose mean lies ``d`` below the prior's (``nu_d = nu + S d``),
    Sherman-Morrison gives the second stage in scalars (:meth:`update`).
    """

    g: float
    h: float
    r: float
    log_det_pzz: float

    def update(self, b0: float, P: float, d: float) -> tuple[float, float, float]:
        """``(b, P, ln N(nu_d; 0, Pzz + P S S^T))`` after the update from ``N(b0, P)``,
        the ``(2 pi)^m`` factor left out: ``den = 1 + P g``, ``b = b0 + P (h + g d) /
        den``, ``P / den``, NIS ``r + 2 d h + d^2 g - P (h + g d)^2 / den``."""
        den = 1.0 + P * self.g
        k = self.h + self.g * d
        nis = self.r + d * (2.0 * self.h + d * self.g) - P * k * k / den
        return b0 + P * k / den, P / den, -0.5 * (nis + self.log_det_pzz + math.log(den))


@dataclass(frozen=True, slots=True)
class FirstStage:
    """A measurement through the first stage: what the second stage needs and the state
    it completes (:meth:`OTSCKF.first_stage`).

    ``nu``: the innovation at ``x = xbar- + U b`` (wrapped); ``s``: ``S = H U``;
    ``pzz``: the first stage's innovation covariance (R included), as
    :func:`bias_stage_update` takes them; ``nis``: on the full state's ``C``.
    """

    t_s: float
    prior: OTSCKFState
    xbar: list[float]
    V: list[float]
    Sbar: FloatArray
    nu: Sequence[float] | FloatArray
    s: Sequence[float] | FloatArray
    pzz: Sequence[float] | FloatArray
    nis: float

    def bias_update(self, b: float, Pb: float) -> tuple[float, float]:
        """The second stage from prior ``(b, Pb)`` (the OTSCKF's: the prior's own)."""
        b_new, Pb_new, _ = bias_stage_update(b, Pb, self.nu, self.s, self.pzz)
        return b_new, Pb_new

    def bias_scalars(self) -> BiasScalars:
        """What any second stage needs of this update, as numbers (:class:`BiasScalars`)."""
        if isinstance(self.pzz, tuple):
            nu_r, nu_p = self.nu
            s_r, s_p = self.s
            p_rr, p_rp, p_pp = self.pzz
            det = p_rr * p_pp - p_rp * p_rp
            # e = Pzz^-1 nu and a = Pzz^-1 S, in closed form.
            e_r, e_p = (p_pp * nu_r - p_rp * nu_p) / det, (p_rr * nu_p - p_rp * nu_r) / det
            a_r, a_p = (p_pp * s_r - p_rp * s_p) / det, (p_rr * s_p - p_rp * s_r) / det
            return BiasScalars(s_r * a_r + s_p * a_p, s_r * e_r + s_p * e_p,
                               nu_r * e_r + nu_p * e_p, math.log(det))
        pzz, s_a, nu_a = np.asarray(self.pzz), np.asarray(self.s), np.asarray(self.nu)
        inv = np.linalg.inv(pzz)
        a = inv @ s_a
        return BiasScalars(float(s_a @ a), float(a @ nu_a), float(nu_a @ inv @ nu_a),
                           float(np.linalg.slogdet(pzz)[1]))

    def state(self, b: float, Pb: float) -> OTSCKFState:
        """The updated state with the second stage's ``(b, Pb)`` (once per stage: it takes
        over this stage's arrays)."""
        return _two_stage_state(self.t_s, self.xbar, self.Sbar, b, Pb, self.V)


def _completed(stage: FirstStage | UpdateResult[OTSCKFState]) -> UpdateResult[OTSCKFState]:
    """The OTSCKF's second stage on its own prior bias, or the first stage's rejection."""
    if isinstance(stage, UpdateResult):
        return stage
    b_new, Pb_new = stage.bias_update(stage.prior.b, stage.prior.Pb)
    return UpdateResult(stage.state(b_new, Pb_new), True, None, stage.nis)


@dataclass(frozen=True, slots=True)
class OTSCKF:
    """The OTSCKF (``otsckf``); see the module docstring for the recursion."""

    config: EstimatorConfig
    name: str = "otsckf"

    def initialise(self, measurement: Measurement, *, speed_m_s: float = 0.0,
                   heading_rad: float = 0.0, speed_sigma_m_s: float = 10.0,
                   heading_sigma_rad: float = 1.0, turn_rate_rad_s: float = 0.0,
                   turn_rate_sigma_rad_s: float = 0.05) -> OTSCKFState:
        """From a first measurement (:func:`measurements.initial_prior`) and a turn-rate prior.

        Prior cross-covariance ``P_xb0 = 0``, so ``V0 = 0``, ``xbar0 = x0``,
        ``Pbar0 = Px0`` (docs/estimation.md, "Initialisation"). With ``config.los_bias``
        the first stage carries the two line-of-sight biases after ``[n, e, psi, v]``.
        """
        c = self.config
        x, P = initial_prior(widened(measurement, c), c.min_range_m, speed_m_s=speed_m_s,
                             heading_rad=heading_rad, speed_sigma_m_s=speed_sigma_m_s,
                             heading_sigma_rad=heading_sigma_rad,
                             turn_rate_rad_s=turn_rate_rad_s,
                             turn_rate_sigma_rad_s=turn_rate_sigma_rad_s)
        if c.error_states:
            x, P = append_bias(x, P, c.error_prior_sigma)
        return OTSCKFState(measurement.t_s, x, np.asarray(np.linalg.cholesky(P)),
                           turn_rate_rad_s, turn_rate_sigma_rad_s**2, np.zeros(x.shape[0]))

    def los_bias(self, state: OTSCKFState) -> LosBiasPrior | None:
        """The line-of-sight biases' mean and covariance (the first stage's last two;
        None without them)."""
        return bias_of(state.mean, state.covariance) if self.config.los_bias else None

    def with_los_bias(self, state: OTSCKFState, prior: LosBiasPrior) -> OTSCKFState:
        """A state fresh from :meth:`initialise` (``V = 0``, so ``xbar = x``) with its
        biases set to ``prior``."""
        xbar, Pbar = replace_bias(state.xbar, state.bias_free_covariance, prior)
        return OTSCKFState(state.t_s, xbar, np.asarray(np.linalg.cholesky(Pbar)), state.b,
                           state.Pb, state.V.copy())

    def predict(self, state: OTSCKFState, t_s: float) -> OTSCKFState:
        return self.predict_with(state, t_s, self.config.turn_rate_noise_rad2_s3)

    def predict_with(self, state: OTSCKFState, t_s: float, turn_rate_noise_rad2_s3: float
                     ) -> OTSCKFState:
        """:meth:`predict` with the bias's random walk ``turn_rate_noise_rad2_s3`` instead
        of the config's (:mod:`.otsckf_imm` predicts with its modes' mixture)."""
        dt = check_predict_time(state.t_s, t_s)
        if dt == 0.0:
            return state
        if state.xbar.shape[0] != _N:
            return self._predict_generic(state, t_s, dt, turn_rate_noise_rad2_s3)
        c = self.config
        b, Pb = state.b, state.Pb
        S = state.Sbar.tolist()
        V = state.V.tolist()
        x = [xi + vi * b for xi, vi in zip(state.xbar.tolist(), V, strict=True)]
        h, chord_per_speed = half_turn_and_chord(b, dt)
        m, D = _propagated_moments(x, S, h, chord_per_speed)
        # Ubar = A V + B with A = C_xf^T Pbar^-1 (see _plus_minus).
        w = _plus_minus(solve_lower(S, V))
        B = constant_turn_bias_jacobian_terms(x[SPEED], x[HEADING], b, dt)
        Ubar = [bi + _HALF_INV_SQRT_N * _dot(Di, w) for bi, Di in zip(B, D, strict=True)]
        q_pp, q_pb, q_bb = turn_rate_noise(dt, turn_rate_noise_rad2_s3)
        Pb_pred = Pb + q_bb
        gain = Pb / Pb_pred
        U = [u * gain for u in Ubar]
        U[HEADING] += q_pb / Pb_pred
        # One QR for Sbar- = Tria([D / sqrt(2n), sqrt(Qbar)]): Qbar is the Schur complement
        # of the bias in the joint covariance of [b, x], whose factor is
        # [[0, sqrt(Pb), l_bb, 0], [D / sqrt(2n), sqrt(Pb) Ubar, l_xb, sqrt(Qx - l_xb l_xb^T)]]
        # (the (b, psi) noise block q_b [[T, T^2/2], [T^2/2, T^3/3]] factored in closed
        # form), so Sbar- is the trailing block of that factor's Tria.
        sq_pb = math.sqrt(Pb)
        l_bb = math.sqrt(q_bb)
        l_pb = q_pb / l_bb
        sq_pos = math.sqrt(c.position_noise_m2_s * dt)
        noise = ((0.0, 0.0, sq_pos, 0.0, 0.0), (0.0, 0.0, 0.0, sq_pos, 0.0),
                 (l_pb, math.sqrt(max(q_pp - l_pb * l_pb, 0.0)), 0.0, 0.0, 0.0),
                 (0.0, 0.0, 0.0, 0.0, math.sqrt(c.speed_noise_m2_s3 * dt)))
        joint = [0.0] * _M
        joint += (sq_pb, l_bb, 0.0, 0.0, 0.0, 0.0)
        for Di, ui, qi in zip(D, Ubar, noise, strict=True):
            joint += map(mul, Di, _SCALE_M)
            joint.append(sq_pb * ui)
            joint += qi
        Sbar = tria(np.array(joint).reshape(_N + 1, _M + 6), lead=1)
        xbar = [mi - ui * b for mi, ui in zip(m, U, strict=True)]
        xbar[HEADING] = _wrapped_heading_bar(xbar[HEADING], U[HEADING], b)
        return OTSCKFState(t_s, np.array(xbar), Sbar, b, Pb_pred, np.array(U))

    def _predict_generic(self, state: OTSCKFState, t_s: float, dt: float,
                         turn_rate_noise_rad2_s3: float) -> OTSCKFState:
        """:meth:`predict` in numpy for a first stage beyond ``[n, e, psi, v]`` (a
        sensor's error states after it: the line-of-sight biases unchanged by the step,
        a random walk of ``los_bias_noise_rad2_s``; the GNSS error decayed by ``exp(-dt /
        tau)`` with the Gauss-Markov noise). The same recursion and the same one Tria of
        the joint ``[b, x]`` factor; the fast path gives this at ``n = 4`` to round-off.
        """
        c = self.config
        n = state.xbar.shape[0]
        b, Pb = state.b, state.Pb
        x = state.xbar + state.V * b
        offs = cubature_offsets_from_factor(state.Sbar)
        Y = x + offs
        Y[:, :4] = constant_turn(Y[:, :4], b, dt)
        decay = math.exp(-dt / c.gnss_error_tau_s) if c.gnss_error else 1.0
        Y[:, 4:] *= decay  # the GNSS error is Gauss-Markov; the line-of-sight biases stay
        m, D = mean_and_deviations(Y, HEADING)
        m[HEADING] = wrap_angle(float(m[HEADING]))
        w = np.array(solve_lower(state.Sbar.tolist(), state.V.tolist()))
        B = np.zeros(n)
        B[:4] = constant_turn_bias_jacobian_terms(float(x[SPEED]), float(x[HEADING]), b, dt)
        Ubar = B + (D.T @ np.concatenate((w, -w))) * (0.5 / math.sqrt(n))
        q_pp, q_pb, q_bb = turn_rate_noise(dt, turn_rate_noise_rad2_s3)
        Pb_pred = Pb + q_bb
        U = Ubar * (Pb / Pb_pred)
        U[HEADING] += q_pb / Pb_pred
        sq_pb = math.sqrt(Pb)
        l_bb = math.sqrt(q_bb)
        l_xb = np.zeros(n)
        l_xb[HEADING] = q_pb / l_bb
        q_diag = np.full(n, c.los_bias_noise_rad2_s * dt if c.los_bias
                         else c.gnss_error_sigma_m**2 * (1.0 - decay * decay))
        q_diag[:4] = (c.position_noise_m2_s * dt, c.position_noise_m2_s * dt,
                      max(q_pp - l_xb[HEADING] ** 2, 0.0), c.speed_noise_m2_s3 * dt)
        joint = np.zeros((n + 1, 3 * n + 2))
        joint[0, 2 * n] = sq_pb
        joint[0, 2 * n + 1] = l_bb
        joint[1:, :2 * n] = D.T / math.sqrt(2 * n)
        joint[1:, 2 * n] = sq_pb * Ubar
        joint[1:, 2 * n + 1] = l_xb
        joint[1:, 2 * n + 2:] = np.diag(np.sqrt(q_diag))
        Sbar = tria(joint, lead=1)
        xbar = m - U * b
        xbar[HEADING] = _wrapped_heading_bar(float(xbar[HEADING]), float(U[HEADING]), b)
        return OTSCKFState(t_s, xbar, Sbar, b, Pb_pred, U)

    def update(self, state: OTSCKFState, measurement: Measurement
               ) -> UpdateResult[OTSCKFState]:
        """A range-bearing detection on the float fast path, any other kind (and any
        measurement with the line-of-sight biases in the state) on the generic."""
        return _completed(self.first_stage(state, measurement,
                                           self.config.turn_rate_noise_rad2_s3))

    def update_generic(self, state: OTSCKFState, measurement: Measurement
                       ) -> UpdateResult[OTSCKFState]:
        """:meth:`update` on the numpy path whatever the measurement (on a detection it
        gives the fast path's state to round-off)."""
        return _completed(self._first_stage_generic(state, measurement,
                                                    self.config.turn_rate_noise_rad2_s3))

    def first_stage(self, state: OTSCKFState, measurement: Measurement,
                    turn_rate_noise_rad2_s3: float
                    ) -> FirstStage | UpdateResult[OTSCKFState]:
        """Predict to the measurement (with that bias random walk), gate it on the full
        state's innovation, and update the first stage; the second stage is the caller's
        (:meth:`FirstStage.bias_update`). A rejection is returned as the update's result."""
        if isinstance(measurement, Detection) and state.xbar.shape[0] == _N:
            return self._first_stage_range_bearing(state, measurement, turn_rate_noise_rad2_s3)
        return self._first_stage_generic(state, measurement, turn_rate_noise_rad2_s3)

    def _first_stage_range_bearing(self, state: OTSCKFState, detection: Detection,
                                   turn_rate_noise_rad2_s3: float
                                   ) -> FirstStage | UpdateResult[OTSCKFState]:
        c = self.config
        rej = check_detection(detection, state.t_s, c.min_range_m)
        if rej is not None:
            return UpdateResult(state, False, rej, math.nan)
        try:
            prior = self.predict_with(state, detection.t_s, turn_rate_noise_rad2_s3)
            S = prior.Sbar.tolist()
            U = prior.V.tolist()
            b, Pb = prior.b, prior.Pb
            xbar = prior.xbar.tolist()
            moments = _range_bearing_moments(
                [xi + ui * b for xi, ui in zip(xbar, U, strict=True)], S, detection)
            w = solve_lower(S, U)
        except np.linalg.LinAlgError:
            return _singular(state)
        if moments is None:
            return _singular(state)
        nu_r, nu_p, p_rr, p_rp, p_pp, Dr, Dp = moments
        # Pxz = Sbar Delta^T and S = H U = Delta Sbar^-1 U, with the columns
        # Delta_k = (Dz_k - Dz_(n+k)) / (2 sqrt n) (see _plus_minus).
        del_r = [(p - q) * _HALF_INV_SQRT_N for p, q in zip(Dr[:_N], Dr[_N:], strict=True)]
        del_p = [(p - q) * _HALF_INV_SQRT_N for p, q in zip(Dp[:_N], Dp[_N:], strict=True)]
        s_r, s_p = _dot(del_r, w), _dot(del_p, w)
        # The innovation covariance of the full (augmented) state, for the gate and Kb.
        c_rr, c_rp, c_pp = p_rr + Pb * s_r * s_r, p_rp + Pb * s_r * s_p, p_pp + Pb * s_p * s_p
        det_c = c_rr * c_pp - c_rp * c_rp
        if not (math.isfinite(s_r) and math.isfinite(s_p) and det_c > 0.0):
            return _singular(state)
        nis = (nu_r * nu_r * c_pp - 2.0 * nu_r * nu_p * c_rp + nu_p * nu_p * c_rr) / det_c
        gate = gate_threshold(c.gate_probability)
        if nis > gate:
            return _gated(state, nis, gate, c.gate_probability)
        V, Sbar = _bias_free_update(xbar, U, S, moments, del_r, del_p, s_r, s_p, b, detection)
        return FirstStage(detection.t_s, prior, xbar, V, Sbar, (nu_r, nu_p), (s_r, s_p),
                          (p_rr, p_rp, p_pp), nis)

    def _first_stage_generic(self, state: OTSCKFState, measurement: Measurement,
                             turn_rate_noise_rad2_s3: float
                             ) -> FirstStage | UpdateResult[OTSCKFState]:
        """The two-stage update for any measurement kind (module docstring), in numpy.

        ``H U = Delta^T Sbar^-1 U`` with ``Delta = (Dz_+ - Dz_-) / (2 sqrt n)`` (as on
        the fast path); ``Kb = Pb S^T C^-1``, ``b += Kb nu``, ``Pb = (1 - Kb S) Pb-``.
        """
        c = self.config
        rej = check_measurement(measurement, state.t_s, c.min_range_m)
        if rej is not None:
            return UpdateResult(state, False, rej, math.nan)
        try:
            prior = self.predict_with(state, measurement.t_s, turn_rate_noise_rad2_s3)
            offs = cubature_offsets_from_factor(prior.Sbar)
            ms = measurement_stats(prior.mean, None, measurement, offsets=offs,
                                   los_bias=c.los_bias, gnss_error=c.gnss_error)
            s = None if ms is None else _bias_sensitivity(prior, ms)
        except np.linalg.LinAlgError:
            return _singular(state)
        if ms is None or s is None:
            return _singular(state)
        C_inv = inverse_if_positive_definite(ms.Pzz + prior.Pb * np.outer(s, s))
        if C_inv is None:
            return _singular(state)
        nu = ms.innovation
        nis = float(nu @ C_inv @ nu)
        gate = gate_threshold(c.gate_probability, ms.dof)
        if nis > gate:
            return _gated(state, nis, gate, c.gate_probability, ms.dof)
        xbar, V, Sbar = _generic_bias_free_update(prior, offs, ms, s)
        return FirstStage(measurement.t_s, prior, xbar, V, Sbar, nu, s, ms.Pzz, nis)

    def estimate(self, state: OTSCKFState) -> TargetEstimate:
        """``x = xbar + V b``, ``Px = Sbar Sbar^T + Pb V V^T`` (symmetric by construction).

        On floats like predict and update: the service asks for it after every
        accepted detection.
        """
        if state.xbar.shape[0] != _N:  # the line-of-sight biases follow [n, e, psi, v]
            return TargetEstimate(state.t_s, state.mean[:_N], state.covariance[:_N, :_N],
                                  state.b, state.Pb)
        S = state.Sbar.tolist()
        V = state.V.tolist()
        b, Pb = state.b, state.Pb
        P = [[0.0] * _N for _ in range(_N)]
        for i, (Si, vi) in enumerate(zip(S, V, strict=True)):
            pb_vi = Pb * vi
            for j in range(i + 1):
                P[i][j] = P[j][i] = _dot(Si, S[j]) + pb_vi * V[j]
        return TargetEstimate(state.t_s, np.array([xi + vi * b for xi, vi in zip(
            state.xbar.tolist(), V, strict=True)]), np.array(P), b, Pb)


def otsckf(config: EstimatorConfig | None = None) -> OTSCKF:
    return OTSCKF(config or EstimatorConfig())
