"""Posterior Cramer-Rao lower bound by Tichavsky's recursion (IEEE TSP 46(5), 1998).

Frame: local NED, state ``[n, e, psi, v, omega]`` (the augmented model of
``companion.core.estimation``: exact constant turn, random-walk speed and turn
rate with the estimators' own process noise ``Q``), range-bearing measurements
with ``R = diag(sigma_r^2, sigma_phi^2)`` from a known observer. For additive
Gaussian noise the recursion on the information matrix is::

    J_{k+1} = D22 - D21 (J_k + D11)^-1 D12
    D11 = E[F^T Q^-1 F],  D12 = -E[F^T] Q^-1,  D22 = Q^-1 + E[H^T R^-1 H]

with ``F``, ``H`` the Jacobians at the true state and expectations taken by
Monte Carlo: the average over the supplied true trajectories (and their
observer paths). ``J_0`` is the inverse of the filters' prior covariance. The
bound on the position error is ``sqrt(trace of the position block of J^-1)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from companion.core.arc import half_turn_and_chord
from companion.core.estimation.ckf import TurnRateStateModel
from companion.core.estimation.models import constant_turn_bias_jacobian
from companion.core.geometry import FloatArray


def motion_jacobian(x: FloatArray, dt_s: float) -> FloatArray:
    """Jacobian of the exact constant-turn step of ``[n, e, psi, v, omega]``."""
    psi, v, w = float(x[2]), float(x[3]), float(x[4])
    h, chord_per_speed = half_turn_and_chord(w, dt_s)
    mid = psi + h
    F = np.eye(5)
    chord = v * chord_per_speed
    F[0, 2] = -chord * math.sin(mid)
    F[1, 2] = chord * math.cos(mid)
    F[0, 3] = chord_per_speed * math.cos(mid)
    F[1, 3] = chord_per_speed * math.sin(mid)
    F[:4, 4] = constant_turn_bias_jacobian(x[:4], w, dt_s)
    return F


def measurement_jacobian(x: FloatArray, observer_north_m: float,
                         observer_east_m: float) -> FloatArray:
    """Jacobian of ``[range, bearing]`` with respect to ``[n, e, psi, v, omega]``."""
    dn = float(x[0]) - observer_north_m
    de = float(x[1]) - observer_east_m
    r2 = dn * dn + de * de
    r = math.sqrt(r2)
    H = np.zeros((2, 5))
    H[0, 0], H[0, 1] = dn / r, de / r
    H[1, 0], H[1, 1] = -de / r2, dn / r2
    return H


def pcrlb_position(truths: Sequence[FloatArray], observers: Sequence[FloatArray],
                   t_s: FloatArray, model: TurnRateStateModel, prior_cov: FloatArray,
                   sigma_range_m: float, sigma_bearing_rad: float) -> FloatArray:
    """Bound on the position RMSE at each time of ``t_s``.

    ``truths[i]`` is an ``(n, 5)`` array of one true trajectory at the times
    ``t_s`` (measurements at every time after the first; the first is the
    prior's time), ``observers[i]`` the ``(n, 2)`` observer positions.
    """
    if len(truths) != len(observers) or not truths:
        raise ValueError("need as many observer paths as true trajectories, at least one")
    n_steps = len(t_s)
    R_inv = np.diag([1.0 / sigma_range_m**2, 1.0 / sigma_bearing_rad**2])
    # J_0 from the prior plus the first measurement (the prior is the first detection's
    # polar-to-Cartesian spread, so the first measurement is already in it).
    J = np.linalg.inv(prior_cov)
    out = np.empty(n_steps)
    out[0] = math.sqrt(float(np.trace(np.linalg.inv(J)[:2, :2])))
    m = len(truths)
    for k in range(1, n_steps):
        dt = float(t_s[k] - t_s[k - 1])
        Q_inv = np.linalg.inv(model.noise(dt))
        D11 = np.zeros((5, 5))
        EF = np.zeros((5, 5))
        EHRH = np.zeros((5, 5))
        for truth, obs in zip(truths, observers, strict=True):
            F = motion_jacobian(truth[k - 1], dt)
            D11 += F.T @ Q_inv @ F
            EF += F
            H = measurement_jacobian(truth[k], float(obs[k, 0]), float(obs[k, 1]))
            EHRH += H.T @ R_inv @ H
        D11 /= m
        D12 = -(EF / m).T @ Q_inv
        D22 = Q_inv + EHRH / m
        J = D22 - D12.T @ np.linalg.solve(J + D11, D12)
        J = 0.5 * (J + J.T)
        out[k] = math.sqrt(float(np.trace(np.linalg.inv(J)[:2, :2])))
    return out

