"""A GNSS receiver's correlated position error as two states every filter can carry.

A cooperative target's GNSS position error is not white: multipath and the
atmosphere make it wander over tens of seconds to minutes (the emulator's
receiver: 3 m per axis, of it a Gauss-Markov part with a 30 s time constant).
Taken as white at 5-10 Hz the filters average it away that many times over and
believe the result (ANEES about 100 on paper-5.1). Carried as states
``[error_north_m, error_east_m]`` after the filter's own
(``EstimatorConfig.gnss_error_sigma_m`` above 0), a first-order Gauss-Markov
process ``e' = a e + w``, ``a = exp(-dt / tau)``, ``var(w) = sigma^2 (1 - a^2)``,
it is told apart from the target's motion by the fixes' velocity: a position
that moves unlike the measured velocity is the error moving
(docs/estimation.md, "GNSS error states (a cooperative target)").

Here: the motion-model wrapper that carries them and the first fix's prior
widened by them. The states and their prior are laid out as the line-of-sight
biases are (:mod:`.los_bias`: the last two components, independent at the
start).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from companion.core.estimation.models import MotionModel
from companion.core.geometry import FloatArray
from companion.core.types import GnssFix, Measurement

GNSS_ERROR_DIM = 2
"""``[error_north_m, error_east_m]``, the last two components of a state."""


@dataclass(frozen=True, slots=True)
class GnssErrorModel:
    """``inner``'s state followed by the GNSS error: Gauss-Markov, stationary
    ``sigma_m`` per axis, time constant ``tau_s``."""

    inner: MotionModel
    sigma_m: float
    tau_s: float

    @property
    def dim(self) -> int:
        return self.inner.dim + GNSS_ERROR_DIM

    @property
    def base_dim(self) -> int:
        return self.inner.dim

    def decay(self, dt_s: float) -> float:
        """``a = exp(-dt / tau)``: what is left of the error after ``dt_s``."""
        return math.exp(-dt_s / self.tau_s)

    def propagate(self, X: FloatArray, dt_s: float) -> FloatArray:
        n = self.inner.dim
        Y = X.copy()
        Y[:, :n] = self.inner.propagate(X[:, :n], dt_s)
        Y[:, n:] *= self.decay(dt_s)
        return Y

    def noise(self, dt_s: float) -> FloatArray:
        n = self.inner.dim
        Q = np.zeros((n + GNSS_ERROR_DIM, n + GNSS_ERROR_DIM))
        Q[:n, :n] = self.inner.noise(dt_s)
        a = self.decay(dt_s)
        Q[n, n] = Q[n + 1, n + 1] = self.sigma_m**2 * (1.0 - a * a)
        return Q


def gnss_error_sigma(sigma_m: float, white_sigma_m: float) -> float:
    """The correlated part of a GNSS error of total ``sigma_m`` with ``white_sigma_m`` of
    white noise: ``sqrt(sigma^2 - white^2)`` (0 when the white part is all of it)."""
    return math.sqrt(max(sigma_m * sigma_m - white_sigma_m * white_sigma_m, 0.0))


def gnss_widened_for_prior(m: Measurement, sigma_m: float) -> Measurement:
    """The first measurement as the prior's position sees it: a GNSS fix's position
    sigma widened by the correlated error (``hypot``); any other kind as it is."""
    if sigma_m <= 0.0 or not isinstance(m, GnssFix):
        return m
    return replace(m, sigma_position_m=math.hypot(m.sigma_position_m, sigma_m))
