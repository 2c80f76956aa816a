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

Other measurement kinds (``LineOfSight``, ``PositionFix``, ``GnssFix``;
:func:`pcrlb_position_from_information`): the information of one measurement
is ``H^T R^-1 H`` with ``R`` the measurement's own (stated) covariance and
``H`` the Jacobian of its kind's ``h`` (``measurement_model(m).h``) at the
true state, by central finite differences (:func:`numerical_jacobian`;
angle components' differences wrapped), so one function serves every kind.
The range-bearing bound keeps its analytic :func:`measurement_jacobian`. Either
way the bound is that of the sensor's WHITE-noise model with the stated ``R``:
errors that are not white and not in ``R`` (a GNSS receiver's Gauss-Markov
drift) are not in it, so a filter's error may sit above the bound for that
reason alone.

A camera's constant gimbal bias is in it when the filters estimate it
(``los_bias_sigma_rad``): the state then carries the two line-of-sight biases
after ``omega`` (:mod:`companion.core.estimation.los_bias`), constant, with the
filters' prior, and a sight's ``H`` has the identity in their columns. The
recursion needs ``Q^-1``, so a constant is given a random walk of
``BIAS_NOISE_FLOOR_RAD2_S`` (1e-14 rad^2/s: 2e-6 rad over 400 s), far below
anything a run can tell. That is the bound for a filter that knows the bias is
constant and must learn it, the floor for the filters that do.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from companion.core.arc import half_turn_and_chord
from companion.core.estimation.ckf import TurnRateStateModel
from companion.core.estimation.measurements import measurement_model
from companion.core.estimation.models import constant_turn_bias_jacobian
from companion.core.geometry import FloatArray, wrap_deviations
from companion.core.types import Measurement

STATE_DIM = 5
BIAS_NOISE_FLOOR_RAD2_S = 1e-14


def motion_jacobian(x: FloatArray, dt_s: float) -> FloatArray:
    """Jacobian of the exact constant-turn step of ``[n, e, psi, v, omega, ...]`` (any
    components after ``omega``, the line-of-sight biases, constant: the identity)."""
    psi, v, w = float(x[2]), float(x[3]), float(x[4])
    h, chord_per_speed = half_turn_and_chord(w, dt_s)
    mid = psi + h
    F = np.eye(x.shape[0])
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


def numerical_jacobian(h: Callable[[FloatArray], FloatArray], x: FloatArray,
                       angles: Sequence[int] = ()) -> FloatArray:
    """Central finite-difference Jacobian of the vectorised ``h`` at the state ``x``.

    Step ``1e-6 max(1, |x_j|)`` per state component; the ``angles`` components'
    differences are wrapped to [-pi, pi) (an azimuth near +-pi).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    step = 1e-6 * np.maximum(1.0, np.abs(x))
    X = np.tile(x, (2 * n, 1))
    X[np.arange(n), np.arange(n)] += step
    X[n + np.arange(n), np.arange(n)] -= step
    Z = h(X)
    dZ = Z[:n] - Z[n:]
    for i in angles:
        dZ[:, i] = wrap_deviations(dZ[:, i])
    return np.asarray((dZ / (2.0 * step)[:, None]).T, dtype=np.float64)


def measurement_information(m: Measurement, x: FloatArray, *,
                            los_bias: bool = False) -> FloatArray:
    """``H^T R^-1 H`` of one measurement at the true state ``x`` (``[n, e, psi, v, omega]``,
    then the two line-of-sight biases with ``los_bias``).

    ``R`` is the measurement's own; ``H`` the finite-difference Jacobian of its
    kind's ``h`` (:func:`numerical_jacobian`).
    """
    model = measurement_model(m, los_bias=los_bias)
    H = numerical_jacobian(model.h, x, model.angles)
    return np.asarray(H.T @ np.linalg.solve(model.R, H), dtype=np.float64)


def pcrlb_position(truths: Sequence[FloatArray], observers: Sequence[FloatArray],
                   t_s: FloatArray, model: TurnRateStateModel, prior_cov: FloatArray,
                   sigma_range_m: float, sigma_bearing_rad: float) -> FloatArray:
    """Bound on the position RMSE at each time of ``t_s``, range-bearing measurements.

    ``truths[i]`` is an ``(n, 5)`` array of one true trajectory at the times
    ``t_s`` (measurements at every time after the first; the first is the
    prior's time), ``observers[i]`` the ``(n, 2)`` observer positions.
    """
    if len(truths) != len(observers) or not truths:
        raise ValueError("need as many observer paths as true trajectories, at least one")
    R_inv = np.diag([1.0 / sigma_range_m**2, 1.0 / sigma_bearing_rad**2])
    informations = []
    for truth, obs in zip(truths, observers, strict=True):
        info = np.zeros((len(t_s), STATE_DIM, STATE_DIM))
        for k in range(1, len(t_s)):
            H = measurement_jacobian(truth[k], float(obs[k, 0]), float(obs[k, 1]))
            info[k] = H.T @ R_inv @ H
        informations.append(info)
    return pcrlb_position_from_information(truths, informations, t_s, model, prior_cov)


def pcrlb_position_from_information(truths: Sequence[FloatArray],
                                    informations: Sequence[FloatArray], t_s: FloatArray,
                                    model: TurnRateStateModel, prior_cov: FloatArray
                                    ) -> FloatArray:
    """Bound on the position RMSE at each time of ``t_s``, any measurement kind.

    ``informations[i]`` is an ``(n, d, d)`` array: at each time the measurement
    information ``H^T R^-1 H`` along ``truths[i]`` (zero where there was no
    measurement; row 0, the prior's time, is not used). See the module docstring.
    ``d`` is 5, or 7 with the line-of-sight biases (``prior_cov`` is then 7 x 7 and
    ``truths[i]`` carries them, or zeros, in its last two columns).
    """
    if len(truths) != len(informations) or not truths:
        raise ValueError("need as many information sequences as true trajectories, "
                         "at least one")
    n_steps = len(t_s)
    # J_0 from the prior plus the first measurement (the prior is the first detection's
    # polar-to-Cartesian spread, so the first measurement is already in it).
    J = np.linalg.inv(prior_cov)
    out = np.empty(n_steps)
    out[0] = math.sqrt(float(np.trace(np.linalg.inv(J)[:2, :2])))
    m = len(truths)
    d = prior_cov.shape[0]
    for k in range(1, n_steps):
        dt = float(t_s[k] - t_s[k - 1])
        Q = np.zeros((d, d))
        Q[:STATE_DIM, :STATE_DIM] = model.noise(dt)
        for i in range(STATE_DIM, d):
            Q[i, i] = BIAS_NOISE_FLOOR_RAD2_S * dt
        Q_inv = np.linalg.inv(Q)
        D11 = np.zeros((d, d))
        EF = np.zeros((d, d))
        EHRH = np.zeros((d, d))
        for truth, info in zip(truths, informations, strict=True):
            F = motion_jacobian(truth[k - 1], dt)
            D11 += F.T @ Q_inv @ F
            EF += F
            EHRH += info[k]
        D11 /= m
        D12 = -(EF / m).T @ Q_inv
        D22 = Q_inv + EHRH / m
        J = D22 - D12.T @ np.linalg.solve(J + D11, D12)
        J = 0.5 * (J + J.T)
        out[k] = math.sqrt(float(np.trace(np.linalg.inv(J)[:2, :2])))
    return out
