"""Third-degree spherical-radial cubature rule (Arasaratnam & Haykin 2009, eqs. 31-38).

``n`` states give ``2 n`` points ``x +- sqrt(n) L e_i`` with ``P = L L^T`` and
equal weights ``1 / (2 n)``; identical to a UKF with alpha = 1, beta = 0,
kappa = 0 (docs/estimation.md, "The cubature rule"). Means of angle components are
circular, covariances are centred sums of wrapped deviations, and every
covariance is symmetrised (docs/estimation.md, "Measurement model: range and bearing").

These helpers sit on the hot path of every filter step: at 4x4 and 5x5 the
call overhead decides, so they use ``np.linalg`` (cheaper to call than
``scipy.linalg``) and, for the square-root filter's QR, LAPACK's ``dgeqrf``
directly; they allocate as little as they can.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from companion.core.geometry import FloatArray, circular_mean, wrap_deviations


def cubature_offsets(P: FloatArray) -> FloatArray:
    """Rows ``+- sqrt(n) L e_i`` (shape ``(2n, n)``); raises ``LinAlgError`` unless P is PD."""
    return cubature_offsets_from_factor(np.asarray(np.linalg.cholesky(P), dtype=np.float64))


def cubature_offsets_from_factor(S: FloatArray) -> FloatArray:
    """Rows ``+- sqrt(n) S e_i`` for a square-root factor ``S`` (``P = S S^T``)."""
    St = math.sqrt(S.shape[0]) * S.T
    return np.concatenate((St, -St))


def tria(A: FloatArray, lead: int = 0) -> FloatArray:
    """Square lower-triangular ``S`` with ``S S^T = A A^T`` (QR of ``A^T``; Arasaratnam &
    Haykin's ``Tria``). ``A`` is ``n x k`` with ``k >= n``.

    With ``lead = j``, only the trailing ``(n - j) x (n - j)`` block of ``S``: the
    factor of the Schur complement of ``A A^T``'s leading ``j x j`` block.

    LAPACK's ``dgeqrf`` directly (``numpy.linalg.qr`` costs about 25x more at
    these sizes, in Python-level checks and its own ``triu``), and ``R``'s
    reflectors are cleared by slice assignment rather than a mask (no ufunc:
    after idle, each distinct numpy entry point costs its own cache misses).
    """
    n = A.shape[0]
    qr, _tau, _work, info = lapack.dgeqrf(A.T)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgeqrf failed (info {info})")
    S: FloatArray = qr[lead:n, lead:n].T.copy()  # R^T; dgeqrf left reflectors above the diagonal
    for i in range(n - lead - 1):
        S[i, i + 1:] = 0.0
    return S


def solve_lower(L: list[list[float]], v: list[float]) -> list[float]:
    """``w`` with ``L w = v`` for a lower-triangular ``L`` (rows as lists): forward substitution.

    On plain floats: for a 4x4 factor this is a tenth of ``numpy.linalg.solve``'s
    call overhead. Raises ``LinAlgError`` when a diagonal entry is zero.
    """
    w: list[float] = []
    for i, row in enumerate(L):
        d = row[i]
        if d == 0.0:
            raise np.linalg.LinAlgError("singular triangular factor")
        acc = v[i]
        for j in range(i):
            acc -= row[j] * w[j]
        w.append(acc / d)
    return w


def mean_and_deviations(Y: FloatArray, angle_col: int | None) -> tuple[FloatArray, FloatArray]:
    """Equal-weight mean of rows and the centred deviations (angle column circular, wrapped)."""
    # Sum over rows, then divide: what ndarray.mean does, without its Python-level wrapper.
    mean = Y.sum(axis=0) / Y.shape[0]
    if angle_col is not None:
        mean[angle_col] = circular_mean(Y[:, angle_col])
    D = Y - mean
    if angle_col is not None:
        D[:, angle_col] = wrap_deviations(D[:, angle_col])
    return mean, D


def mean_and_deviations_of(Y: FloatArray, angle_cols: tuple[int, ...]
                           ) -> tuple[FloatArray, FloatArray]:
    """:func:`mean_and_deviations` with any number of angle columns (same floats for one)."""
    if len(angle_cols) <= 1:
        return mean_and_deviations(Y, angle_cols[0] if angle_cols else None)
    mean = Y.sum(axis=0) / Y.shape[0]
    for c in angle_cols:
        mean[c] = circular_mean(Y[:, c])
    D = Y - mean
    for c in angle_cols:
        D[:, c] = wrap_deviations(D[:, c])
    return mean, D


def inverse_if_positive_definite(M: FloatArray) -> FloatArray | None:
    """Inverse of a symmetric matrix, or None unless it is positive definite.

    2x2 in closed form (``det > 0`` and ``M[0, 0] > 0``); larger through a
    Cholesky factorisation (which fails unless PD) and its triangular inverse.
    """
    if M.shape[0] == 2:
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        if not (math.isfinite(det) and det > 0.0 and M[0, 0] > 0.0):
            return None
        return inv_2x2(M)
    if not bool(np.isfinite(M).all()):
        return None
    try:
        L_inv = np.linalg.inv(np.linalg.cholesky(M))
    except np.linalg.LinAlgError:
        return None
    return np.asarray(L_inv.T @ L_inv, dtype=np.float64)


def symmetrise(P: FloatArray) -> FloatArray:
    return 0.5 * (P + P.T)


def inv_2x2(M: FloatArray) -> FloatArray:
    """Inverse of a 2x2 matrix in closed form (the innovation covariance)."""
    a, b, c, d = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
    det = a * d - b * c
    return np.array([[d, -b], [-c, a]], dtype=np.float64) / float(det)
