"""Wind: a constant mean plus optional seeded gusts (first-order Gauss-Markov).

Frame: local NED; wind is the velocity of the air over the ground (the
direction it blows towards), ``(north_m_s, east_m_s)``, as the fixed-wing model
adds it to the air velocity.

Gusts: each horizontal component is an independent Ornstein-Uhlenbeck process
(the first-order shaping filter of the Dryden spectrum with a fixed
correlation time; MIL-F-8785C's Dryden longitudinal filter is exactly this
form), stationary standard deviation ``gust_sigma_m_s`` and autocorrelation
``exp(-|tau| / gust_time_constant_s)``. It is stepped with its exact
discretisation, so the statistics do not depend on the step size:

    g_{k+1} = g_k exp(-dt/T) + sigma sqrt(1 - exp(-2 dt/T)) n_k,   n_k ~ N(0, 1)

Pure: the state is a value and the random numbers come from the caller's
seeded ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class WindModel:
    """Mean wind (m/s, NED) and gust statistics (sigma m/s >= 0, time constant s > 0)."""

    mean_north_m_s: float = 0.0
    mean_east_m_s: float = 0.0
    gust_sigma_m_s: float = 0.0
    gust_time_constant_s: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mean_north_m_s) and math.isfinite(self.mean_east_m_s)):
            raise ValueError("mean wind must be finite")
        if not (math.isfinite(self.gust_sigma_m_s) and self.gust_sigma_m_s >= 0.0):
            raise ValueError("gust_sigma_m_s must be finite and >= 0")
        if not (math.isfinite(self.gust_time_constant_s) and self.gust_time_constant_s > 0.0):
            raise ValueError("gust_time_constant_s must be finite and > 0")

    @property
    def mean_ne_m_s(self) -> tuple[float, float]:
        return (self.mean_north_m_s, self.mean_east_m_s)


@dataclass(frozen=True, slots=True)
class GustState:
    """Gust component of the wind (m/s, NED) at one instant."""

    north_m_s: float = 0.0
    east_m_s: float = 0.0


def initial_gust(model: WindModel, rng: np.random.Generator) -> GustState:
    """A draw from the stationary distribution (zero when gusts are off)."""
    if model.gust_sigma_m_s == 0.0:
        return GustState()
    n, e = rng.standard_normal(2)
    return GustState(model.gust_sigma_m_s * float(n), model.gust_sigma_m_s * float(e))


def step_gust(model: WindModel, gust: GustState, dt_s: float,
              rng: np.random.Generator) -> GustState:
    """Advance the gust by ``dt_s`` with the exact Ornstein-Uhlenbeck transition."""
    if not (math.isfinite(dt_s) and dt_s >= 0.0):
        raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
    if model.gust_sigma_m_s == 0.0:
        return GustState()
    decay = math.exp(-dt_s / model.gust_time_constant_s)
    spread = model.gust_sigma_m_s * math.sqrt(max(0.0, 1.0 - decay * decay))
    n, e = rng.standard_normal(2)
    return GustState(gust.north_m_s * decay + spread * float(n),
                     gust.east_m_s * decay + spread * float(e))


def wind_ne_m_s(model: WindModel, gust: GustState) -> tuple[float, float]:
    """Total wind: mean plus gust."""
    return (model.mean_north_m_s + gust.north_m_s, model.mean_east_m_s + gust.east_m_s)
