"""Fusing target estimates shared between UAVs: covariance intersection.

Two companions tracking the same target from their own detections produce
estimates whose errors are correlated in ways neither knows (common process
noise, past exchanges). Adding information as if independent would make the
fused covariance over-confident; covariance intersection (Julier & Uhlmann,
1997) is consistent for any cross-correlation:

    P^-1 = w Pa^-1 + (1 - w) Pb^-1,   P^-1 x = w Pa^-1 xa + (1 - w) Pb^-1 xb,

with w in [0, 1] chosen to minimise trace(P). State ``[north, east, heading,
speed]`` (NED, rad, m/s); angle components are aligned to the first estimate
before fusing and wrapped after.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.optimize
from scipy.linalg import lapack

from companion.core.estimation.cubature import cubature_offsets, mean_and_deviations, symmetrise
from companion.core.estimation.models import HEADING, constant_turn
from companion.core.geometry import FloatArray, wrap_angle
from companion.core.types import TargetEstimate

_EYES: dict[int, FloatArray] = {}
# The ufunc reductions np.all / np.sum run, called without their Python-level wrappers.
_all_true = np.logical_and.reduce
_sum = np.add.reduce


def _identity(n: int) -> FloatArray:
    """A shared read-only identity (``dpotrs`` copies its right-hand side)."""
    eye = _EYES.get(n)
    if eye is None:
        eye = _EYES[n] = np.eye(n)
        eye.flags.writeable = False
    return eye


def _spd_inverse(p: FloatArray) -> FloatArray:
    """Inverse of the symmetric part of ``p`` by Cholesky.

    The LAPACK calls ``scipy.linalg.cho_factor`` / ``cho_solve`` make (``dpotrf``,
    ``dpotrs``), called directly: the same numbers, without their per-call
    validation, which cost ten times the factorisation at 4x4 on every fusion.
    Raises ``ValueError`` (not finite) and ``LinAlgError`` (not PD) as they do.
    """
    sym = 0.5 * (p + p.T)
    if not _all_true(np.isfinite(sym), axis=None):
        raise ValueError("array must not contain infs or NaNs")
    c, info = lapack.dpotrf(sym, lower=1, clean=0)
    if info > 0:
        raise np.linalg.LinAlgError(f"{info}-th leading minor of the array is not positive "
                                    "definite")
    if info < 0:
        raise ValueError(f"illegal value in argument {-info} of dpotrf")
    inv, info = lapack.dpotrs(c, _identity(p.shape[0]), lower=1)
    if info != 0:
        raise ValueError(f"illegal value in argument {-info} of dpotrs")
    return np.asarray(inv, dtype=np.float64)


def _generalised_eigh(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``scipy.linalg.eigh(a, b)``: its default driver (``dsygvd``, lower), called directly."""
    if not (_all_true(np.isfinite(a), axis=None) and _all_true(np.isfinite(b), axis=None)):
        raise ValueError("array must not contain infs or NaNs")
    lam, v, info = lapack.dsygvd(a, b, itype=1, jobz="V", uplo="L")
    if info != 0:
        raise np.linalg.LinAlgError(f"dsygvd failed (info {info})")
    return lam, v


def covariance_intersection(
    x_a: FloatArray,
    p_a: FloatArray,
    x_b: FloatArray,
    p_b: FloatArray,
    angle_indices: Sequence[int] = (2,),
) -> tuple[FloatArray, FloatArray, float]:
    """Fuse two estimates of one state; returns ``(x, P, w)`` with w the weight of ``a``."""
    x_a = np.asarray(x_a, dtype=np.float64)
    x_b = np.array(x_b, dtype=np.float64)
    for i in angle_indices:
        x_b[i] = x_a[i] + wrap_angle(float(x_b[i] - x_a[i]))
    ia, ib = _spd_inverse(np.asarray(p_a, dtype=np.float64)), _spd_inverse(
        np.asarray(p_b, dtype=np.float64))
    # One generalised eigenproblem diagonalises both informations (V' ia V = I,
    # V' ib V = diag(lam)), so trace(P(w)) = sum_i |v_i|^2 / (w + (1 - w) lam_i),
    # convex in w: its minimum is where the derivative changes sign, found on floats.
    lam, v = _generalised_eigh(ib, ia)
    terms = [(c * (li - 1.0), li)
             for c, li in zip(_sum(v * v, axis=0).tolist(), lam.tolist(), strict=True)]

    def slope(w: float) -> float:
        return float(sum([cl / (w + (1.0 - w) * li) ** 2 for cl, li in terms]))

    s0 = slope(0.0)
    if s0 >= 0.0:
        w = 0.0
    else:
        s1 = slope(1.0)
        w = 1.0 if s1 <= 0.0 else float(scipy.optimize.brentq(slope, 0.0, 1.0, xtol=1e-12))
    p = (v / (w + (1.0 - w) * lam)) @ v.T
    x = p @ (w * ia @ x_a + (1.0 - w) * ib @ x_b)
    for i in angle_indices:
        x[i] = wrap_angle(float(x[i]))
    return x, 0.5 * (p + p.T), w


def fuse_all(
    estimates: Sequence[tuple[FloatArray, FloatArray]], angle_indices: Sequence[int] = (2,)
) -> tuple[FloatArray, FloatArray]:
    """Sequential covariance intersection of several estimates (own estimate first)."""
    if not estimates:
        raise ValueError("nothing to fuse")
    x, p = (np.asarray(estimates[0][0], dtype=np.float64),
            np.asarray(estimates[0][1], dtype=np.float64))
    for x_b, p_b in estimates[1:]:
        x, p, _ = covariance_intersection(x, p, x_b, p_b, angle_indices)
    return x, p


def predict_estimate(est: TargetEstimate, t_s: float, position_noise_m2_s: float = 1.0,
                     heading_noise_rad2_s: float = 1e-3, speed_noise_m2_s3: float = 0.1
                     ) -> TargetEstimate:
    """A shared estimate carried to ``t_s`` along its own turn rate (cubature transform).

    Used to align a peer's estimate, made a message delay ago, with ours before
    fusing; the added white noise (per second of prediction) covers the unknown
    manoeuvre over that short span. ``t_s`` earlier than the estimate is an error.
    """
    dt = t_s - est.t_s
    if not dt >= 0.0:
        raise ValueError(f"cannot predict an estimate back in time ({est.t_s} -> {t_s})")
    if dt == 0.0:
        return est
    x = np.asarray(est.mean, dtype=np.float64)
    p = symmetrise(np.asarray(est.covariance, dtype=np.float64))
    offs = cubature_offsets(p)
    m, d = mean_and_deviations(constant_turn(x + offs, est.turn_rate_rad_s, dt), HEADING)
    p_f = d.T @ d / offs.shape[0]
    v = float(x[3])
    # The turn rate's own uncertainty spreads the heading and the cross-track position.
    p_f[HEADING, HEADING] += est.turn_rate_var * dt * dt + heading_noise_rad2_s * dt
    cross = est.turn_rate_var * (v * dt * dt / 2.0) ** 2
    p_f[0, 0] += position_noise_m2_s * dt + cross
    p_f[1, 1] += position_noise_m2_s * dt + cross
    p_f[3, 3] += speed_noise_m2_s3 * dt
    m[HEADING] = wrap_angle(float(m[HEADING]))
    return TargetEstimate(t_s, m, symmetrise(p_f), est.turn_rate_rad_s,
                          est.turn_rate_var)
