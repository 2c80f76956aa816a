"""A camera's line-of-sight bias as two constant states every filter can carry.

A gimbal's attitude bias (mounting, its IMU's, the vehicle's heading) is
constant over a flight and of the order of a degree; at 100 m of height and
200 m of ground range, 1 deg of depression is about 9 m of range. On an orbit
it turns with the aircraft, so a filter that treats it as white noise follows
an apparent target circling the true one, and the orbit about that estimate
sits off by the whole error. Carried as states ``[bias_azimuth_rad,
bias_depression_rad]`` after the filter's own (``EstimatorConfig.los_bias_sigma_rad``
above 0), the bias is told apart from the target's motion by that motion's
model: the apparent circle is locked to the aircraft's phase, which no target
model explains (docs/estimation.md, "Line-of-sight bias (a camera's gimbal)").

Here: the motion-model wrapper that carries them (identity dynamics, an
optional random walk), the prior they start with (or the one a restarted track
keeps from the track before), and the first measurement's prior widened by them
(the position a biased sight implies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from companion.core.estimation.gnss_error import GnssErrorModel
from companion.core.estimation.models import MotionModel
from companion.core.geometry import FloatArray
from companion.core.types import LineOfSight, Measurement

LOS_BIAS_DIM = 2
"""``[bias_azimuth_rad, bias_depression_rad]``, the last two components of a state."""

LosBiasPrior = tuple[FloatArray, FloatArray]
"""The biases' mean ``(2,)`` and covariance ``(2, 2)``: what a restarted track keeps of the
one before (the gimbal is the same gimbal)."""


@dataclass(frozen=True, slots=True)
class LosBiasedModel:
    """``inner``'s state followed by the two line-of-sight biases (a random walk of
    ``noise_rad2_s`` each; constant at 0)."""

    inner: MotionModel
    noise_rad2_s: float = 0.0

    @property
    def dim(self) -> int:
        return self.inner.dim + LOS_BIAS_DIM

    @property
    def base_dim(self) -> int:
        return self.inner.dim

    def propagate(self, X: FloatArray, dt_s: float) -> FloatArray:
        Y = X.copy()
        Y[:, :self.inner.dim] = self.inner.propagate(X[:, :self.inner.dim], dt_s)
        return Y

    def noise(self, dt_s: float) -> FloatArray:
        n = self.inner.dim
        Q = np.zeros((n + LOS_BIAS_DIM, n + LOS_BIAS_DIM))
        Q[:n, :n] = self.inner.noise(dt_s)
        Q[n, n] = Q[n + 1, n + 1] = self.noise_rad2_s * dt_s
        return Q


def base_dim(model: MotionModel) -> int:
    """The motion's own dimension: without the error states a :class:`LosBiasedModel` or a
    :class:`~companion.core.estimation.gnss_error.GnssErrorModel` adds."""
    return model.base_dim if isinstance(model, LosBiasedModel | GnssErrorModel) else model.dim


def append_bias(x: FloatArray, P: FloatArray, sigma_rad: float) -> tuple[FloatArray, FloatArray]:
    """``x`` and ``P`` with the two biases appended: zero mean, ``sigma_rad`` each,
    independent of the rest."""
    n = x.shape[0]
    xa = np.zeros(n + LOS_BIAS_DIM)
    xa[:n] = x
    Pa = np.zeros((n + LOS_BIAS_DIM, n + LOS_BIAS_DIM))
    Pa[:n, :n] = P
    Pa[n, n] = Pa[n + 1, n + 1] = sigma_rad**2
    return xa, Pa


def replace_bias(x: FloatArray, P: FloatArray, prior: LosBiasPrior
                 ) -> tuple[FloatArray, FloatArray]:
    """Copies of ``x`` and ``P`` with the biases' mean and covariance ``prior`` and no
    correlation with the rest."""
    xa, Pa = x.copy(), P.copy()
    xa[-LOS_BIAS_DIM:] = prior[0]
    Pa[-LOS_BIAS_DIM:, :] = 0.0
    Pa[:, -LOS_BIAS_DIM:] = 0.0
    Pa[-LOS_BIAS_DIM:, -LOS_BIAS_DIM:] = prior[1]
    return xa, Pa


def bias_of(x: FloatArray, P: FloatArray) -> LosBiasPrior:
    """The biases' mean and covariance: the last two components of ``x`` and ``P``."""
    return np.array(x[-LOS_BIAS_DIM:]), np.array(P[-LOS_BIAS_DIM:, -LOS_BIAS_DIM:])


def widened_for_prior(m: Measurement, sigma_rad: float) -> Measurement:
    """The first measurement as the prior's position sees it: a line of sight's sigmas
    widened by the bias (``hypot``); any other kind, or ``sigma_rad = 0``, as it is.

    The position it implies then covers the bias the states start uncertain about
    (their correlation is left out: the prior is the wider for it).
    """
    if sigma_rad <= 0.0 or not isinstance(m, LineOfSight):
        return m
    return replace(m, sigma_azimuth_rad=math.hypot(m.sigma_azimuth_rad, sigma_rad),
                   sigma_depression_rad=math.hypot(m.sigma_depression_rad, sigma_rad))
