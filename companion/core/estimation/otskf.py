"""Linear optimal two-stage Kalman filter (Hsieh & Chen, IEEE TAC 44(1), 1999).

The exact reference for the OTSCKF's two-stage structure (docs/estimation.md,
"The linear two-stage filter (`otskf.py`)"): system ``x' = A x + B b + w_x``, ``b' = b + w_b`` with
``cov(w_x, w_b) = [[Qx, Qxb], [Qxb^T, Qb]]``, measurement ``y = H x + D b + v``,
``cov(v) = R``. It equals the augmented-state Kalman filter exactly (to
round-off) for any ``Qb`` and ``Qxb``; the paper's eqs. 14-15 without ``U``,
the ``(Ubar - U) b`` input and ``Qbar`` are Friedland's filter, exact only for
a constant bias. General dimensions; no angles (a linear model has none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.core.estimation.cubature import symmetrise
from companion.core.geometry import FloatArray


@dataclass(frozen=True, slots=True)
class LinearOTSKFState:
    """Two-stage state: ``x = xbar + V b``."""

    xbar: FloatArray
    Pbar: FloatArray
    b: FloatArray
    Pb: FloatArray
    V: FloatArray

    def output(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(x, Px, b, Pb, Pxb)`` of the equivalent augmented filter."""
        x = self.xbar + self.V @ self.b
        Px = self.Pbar + self.V @ self.Pb @ self.V.T
        return x, symmetrise(Px), self.b, self.Pb, self.V @ self.Pb


@dataclass(frozen=True, slots=True)
class LinearOTSKF:
    """The time-invariant linear system and its two-stage filter."""

    A: FloatArray
    B: FloatArray
    H: FloatArray
    D: FloatArray
    Qx: FloatArray
    Qb: FloatArray
    Qxb: FloatArray
    R: FloatArray

    def initialise(self, x0: FloatArray, Px0: FloatArray, b0: FloatArray, Pb0: FloatArray,
                   Pxb0: FloatArray) -> LinearOTSKFState:
        """``V0 = Pxb0 Pb0^-1``, ``xbar0 = x0 - V0 b0``, ``Pbar0 = Px0 - V0 Pb0 V0^T``."""
        V0 = np.asarray(np.linalg.solve(Pb0.T, Pxb0.T).T, dtype=np.float64)
        return LinearOTSKFState(x0 - V0 @ b0, symmetrise(Px0 - V0 @ Pb0 @ V0.T), b0.copy(),
                                Pb0.copy(), V0)

    def predict(self, s: LinearOTSKFState) -> LinearOTSKFState:
        """Time update: ``Ubar = A V + B``, ``U = (Ubar Pb + Qxb) Pb-^-1``, input and Qbar."""
        Ubar = self.A @ s.V + self.B
        Pb_pred = s.Pb + self.Qb
        U = np.asarray(np.linalg.solve(Pb_pred.T, (Ubar @ s.Pb + self.Qxb).T).T, dtype=np.float64)
        xbar = self.A @ s.xbar + (Ubar - U) @ s.b
        Qbar = self.Qx + Ubar @ s.Pb @ Ubar.T - U @ Pb_pred @ U.T
        Pbar = symmetrise(self.A @ s.Pbar @ self.A.T + Qbar)
        return LinearOTSKFState(xbar, Pbar, s.b.copy(), symmetrise(Pb_pred), U)

    def update(self, s: LinearOTSKFState, y: FloatArray) -> LinearOTSKFState:
        """Measurement update; ``s`` is a predicted state (its ``V`` is ``U``)."""
        U = s.V
        S = self.H @ U + self.D
        rbar = y - self.H @ s.xbar
        Cbar = self.H @ s.Pbar @ self.H.T + self.R
        Kbar = np.linalg.solve(Cbar.T, (s.Pbar @ self.H.T).T).T
        xbar = s.xbar + Kbar @ rbar
        n = s.Pbar.shape[0]
        Pbar = symmetrise((np.eye(n) - Kbar @ self.H) @ s.Pbar)
        Cb = S @ s.Pb @ S.T + Cbar
        Kb = np.linalg.solve(Cb.T, (s.Pb @ S.T).T).T
        b = s.b + Kb @ (rbar - S @ s.b)
        Pb = symmetrise((np.eye(s.b.shape[0]) - Kb @ S) @ s.Pb)
        return LinearOTSKFState(xbar, Pbar, b, Pb, U - Kbar @ S)
