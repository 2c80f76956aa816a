"""The OTSCKF with interacting bias modes (``otsckf_imm``).

The OTSCKF's turn-rate bias is one random walk, so one ``q_b`` must serve a
target that holds its turn for a minute and one that changes it in a second:
small, and the bias lags every change of turn; large, and the estimate wanders
on every straight. Here the second stage is an interacting multiple model
(Blom & Bar-Shalom, IEEE TAC 33(8), 1988) over the bias alone, three modes
(:func:`config_modes`): *straight* (the bias pinned at zero), *turn held*
(``mm_steady_turn_rate_noise_rad2_s3``, whatever the turn, straight included)
and *turn changing* (``mm_manoeuvre_turn_rate_noise_rad2_s3``), switching as a
continuous-time Markov chain (the ``mm_*_sojourn_s``).

The first stage is shared. Given the bias, the state's law does not depend on
which mode produced the bias (``x = xbar + V b`` with ``Pbar`` the covariance of
``x`` given ``b``), except through the bias's own noise in the time update: the
first stage is predicted with the modes' mixture of random walks, whose
spectral density is ``sum_j mu_j q_j`` (the variance a mixture of the modes'
walks adds), on the modes' combined bias ``(b, Pb)``. So the filter costs one
OTSCKF plus a few scalar operations per mode:

Time update over ``T``::

    Pi = the chain's transition over T;  mu-_j = sum_i Pi_ij mu_i
    b0_j, P0_j = the mixture over i of (b_i, P_i) with weights Pi_ij mu_i / mu-_j
                 (a pinned mode: 0 and its own sigma^2)
    first stage: OTSCKF time update with q = sum_j mu-_j q_j on the modes' combined
                 (b, Pb) (the same xbar, Sbar, V: mixing changes b's law, not x | b)
    P-_j = P0_j + q_j T

Measurement update, from the first stage's innovation ``nu`` (at the combined
``b``), ``S = H U`` and ``Pzz`` (:meth:`OTSCKF.first_stage`)::

    nu_j = nu + S (b - b0_j)                 the innovation were the bias b0_j
    C_j = Pzz + P-_j S S^T ;  Kb_j = P-_j S^T C_j^-1
    b_j = b0_j + Kb_j nu_j ;  P_j = (1 - Kb_j S) P-_j
    mu_j ~ mu-_j N(nu_j; 0, C_j)
    (b, Pb) = the modes' moment-matched mixture

each in scalars from four numbers of the first stage (:class:`BiasScalars`,
Sherman-Morrison).

The gate is the OTSCKF's, on the combined bias. ``docs/estimation.md``,
"OTSCKF with interacting bias modes", gives the reasoning and the figures.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

from companion.core.estimation.base import UpdateResult
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.imm import markov_transition
from companion.core.estimation.los_bias import LosBiasPrior
from companion.core.estimation.otsckf import (
    OTSCKF,
    FirstStage,
    OTSCKFState,
)
from companion.core.types import Measurement, TargetEstimate

# A mode's probability never falls below this: one at exactly 0 never recovers.
MIN_MODE_PROBABILITY = 1e-9
MIN_Q = 1e-12  # the first stage's least bias random walk, rad^2/s^3 (0 has no factor)


@dataclass(frozen=True, slots=True)
class BiasMode:
    """One mode of the bias: a random walk of ``q`` (rad^2/s^3), or pinned at
    ``N(0, pinned_sigma^2)`` (straight: no turn) when ``pinned_sigma`` is above 0;
    mean time in the mode ``sojourn_s``."""

    q: float
    sojourn_s: float
    pinned_sigma: float = 0.0


def config_modes(c: EstimatorConfig) -> tuple[BiasMode, BiasMode, BiasMode]:
    """Straight (pinned at zero, the IMM's CV mode's spread), a turn held, a turn
    changing."""
    return (BiasMode(0.0, c.mm_straight_sojourn_s, c.imm_cv_turn_rate_sigma_rad_s),
            BiasMode(c.mm_steady_turn_rate_noise_rad2_s3, c.mm_steady_sojourn_s),
            BiasMode(c.mm_manoeuvre_turn_rate_noise_rad2_s3, c.mm_manoeuvre_sojourn_s))


@dataclass(frozen=True, slots=True)
class OTSCKFIMMState:
    """The shared first stage with the modes' combined bias, and each mode's bias
    ``(b_j, P_j)`` and probability."""

    two_stage: OTSCKFState
    mode_b: tuple[float, ...]
    mode_var: tuple[float, ...]
    probs: tuple[float, ...]

    @property
    def t_s(self) -> float:
        return self.two_stage.t_s


def _mixture(w: Sequence[float], b: Sequence[float], P: Sequence[float], total: float = 1.0
             ) -> tuple[float, float]:
    """Mean and variance of the scalar mixture ``sum_i w_i N(b_i, P_i) / total``."""
    m = 0.0
    for wi, bi in zip(w, b, strict=True):
        m += wi * bi
    m /= total
    var = 0.0
    for wi, bi, Pi in zip(w, b, P, strict=True):
        d = bi - m
        var += wi * (Pi + d * d)
    return m, var / total


def transition(modes: Sequence[BiasMode], dt_s: float) -> tuple[tuple[float, ...], ...]:
    """``Pi[i][j] = P(mode j at t + dt | mode i at t)``: a continuous-time chain leaving
    mode i at rate ``1 / sojourn_i`` for any other mode alike (exact for two modes)."""
    return _transition(tuple(m.sojourn_s for m in modes), dt_s)


TAYLOR_MAX_EXIT = 0.01  # largest exit rate x interval up to which the series is cut at T^3


def _matmul(a: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    k = len(a)
    return [[sum(a[i][m] * b[m][j] for m in range(k)) for j in range(k)] for i in range(k)]


@lru_cache(maxsize=8)
def _generator_powers(sojourns_s: tuple[float, ...]) -> tuple[list[list[float]], ...]:
    """``G``, ``G^2``, ``G^3`` of the chain (``G_ii = -1 / sojourn_i``, the rest shared)."""
    k = len(sojourns_s)
    G = [[-1.0 / s if i == j else 1.0 / (s * (k - 1)) for j in range(k)]
         for i, s in enumerate(sojourns_s)]
    G2 = _matmul(G, G)
    return G, G2, _matmul(G2, G)


@lru_cache(maxsize=64)
def _transition(sojourns_s: tuple[float, ...], dt_s: float) -> tuple[tuple[float, ...], ...]:
    """``exp(G dt)`` on floats (the service predicts over intervals of every length, which
    the cache does not hold): for ``L dt <= TAYLOR_MAX_EXIT`` (``L`` the largest exit
    rate) the series to ``dt^3``; beyond, by uniformisation, ``sum_k Poisson(k; L dt)
    M^k`` with ``M = I + G / L`` (every term non-negative: no cancellation), summed until
    the Poisson tail is below 1e-13."""
    k = len(sojourns_s)
    if k == 2:
        return markov_transition(sojourns_s[0], sojourns_s[1], dt_s)
    rates = [1.0 / s for s in sojourns_s]
    top = max(rates)
    lt = top * dt_s
    if lt <= TAYLOR_MAX_EXIT:
        # I + G T + (G T)^2 / 2 + (G T)^3 / 6: beyond, (L T)^4 / 24 < 5e-10.
        G1, G2, G3 = _generator_powers(sojourns_s)
        h2, h3 = dt_s * dt_s / 2.0, dt_s * dt_s * dt_s / 6.0
        return tuple(tuple((1.0 if i == j else 0.0) + G1[i][j] * dt_s + G2[i][j] * h2
                           + G3[i][j] * h3 for j in range(k)) for i in range(k))
    M = [[1.0 - r / top if i == j else r / (top * (k - 1)) for j in range(k)]
         for i, r in enumerate(rates)]
    weight = math.exp(-lt)
    power = [[1.0 if i == j else 0.0 for j in range(k)] for i in range(k)]
    out = [[weight * v for v in row] for row in power]
    tail = 1.0 - weight
    n = 0
    while tail > 1e-13 and n < 10_000:
        n += 1
        power = _matmul(power, M)
        weight *= lt / n
        tail -= weight
        for i in range(k):
            for j in range(k):
                out[i][j] += weight * power[i][j]
    return tuple(tuple(row) for row in out)


@dataclass(frozen=True, slots=True)
class OTSCKFIMM:
    """The OTSCKF whose bias stage is an IMM (see the module docstring)."""

    config: EstimatorConfig
    name: str = "otsckf_imm"
    modes: tuple[BiasMode, ...] = ()  # () = the config's three (:func:`config_modes`)
    core: OTSCKF = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "core", OTSCKF(self.config))
        if not self.modes:
            object.__setattr__(self, "modes", config_modes(self.config))
        if len(self.modes) < 2 or any(not (m.q >= 0.0 and m.sojourn_s > 0.0
                                           and m.pinned_sigma >= 0.0) for m in self.modes):
            raise ValueError("otsckf_imm needs two modes or more, each with q >= 0, "
                             "sojourn_s > 0 and pinned_sigma >= 0")

    def initialise(self, measurement: Measurement, *, speed_m_s: float = 0.0,
                   heading_rad: float = 0.0, speed_sigma_m_s: float = 10.0,
                   heading_sigma_rad: float = 1.0, turn_rate_rad_s: float = 0.0,
                   turn_rate_sigma_rad_s: float = 0.05) -> OTSCKFIMMState:
        """The OTSCKF's start (:meth:`OTSCKF.initialise`); every mode on its bias prior
        (a pinned one at its own), at the chain's stationary probabilities."""
        two = self.core.initialise(measurement, speed_m_s=speed_m_s, heading_rad=heading_rad,
                                   speed_sigma_m_s=speed_sigma_m_s,
                                   heading_sigma_rad=heading_sigma_rad,
                                   turn_rate_rad_s=turn_rate_rad_s,
                                   turn_rate_sigma_rad_s=turn_rate_sigma_rad_s)
        modes = self.modes
        total = sum(m.sojourn_s for m in modes)
        return OTSCKFIMMState(two, tuple(0.0 if m.pinned_sigma else two.b for m in modes),
                              tuple(m.pinned_sigma**2 if m.pinned_sigma else two.Pb
                                    for m in modes),
                              tuple(m.sojourn_s / total for m in modes))

    def los_bias(self, state: OTSCKFIMMState) -> LosBiasPrior | None:
        return self.core.los_bias(state.two_stage)

    def with_los_bias(self, state: OTSCKFIMMState, prior: LosBiasPrior) -> OTSCKFIMMState:
        return OTSCKFIMMState(self.core.with_los_bias(state.two_stage, prior), state.mode_b,
                              state.mode_var, state.probs)

    def _mixed(self, state: OTSCKFIMMState, dt_s: float
               ) -> tuple[list[float], list[float], list[float], OTSCKFState, float]:
        """Over ``dt_s``: the predicted probabilities, each mode's predicted bias, the
        first stage on their combined bias before the step's noise, and the mixture's
        random walk ``sum_j mu-_j q_j``."""
        modes = self.modes
        mu = state.probs
        if dt_s <= 0.0:
            return list(mu), list(state.mode_b), list(state.mode_var), state.two_stage, 0.0
        pi = transition(modes, dt_s)
        pred: list[float] = []
        b0: list[float] = []
        P0: list[float] = []
        q_mix = 0.0
        for j, mode in enumerate(modes):
            joint = [row[j] * p for row, p in zip(pi, mu, strict=True)]
            total = sum(joint)
            pred.append(total)
            q_mix += total * mode.q
            if mode.pinned_sigma:
                b0.append(0.0)
                P0.append(mode.pinned_sigma * mode.pinned_sigma)
            else:
                m, P = _mixture(joint, state.mode_b, state.mode_var, total)
                b0.append(m)
                P0.append(P)
        b, Pb = _mixture(pred, b0, P0)
        t = state.two_stage
        # The first stage is x given b: the mixing changes b's law, not that.
        two = OTSCKFState(t.t_s, t.xbar, t.Sbar, b, Pb, t.V)
        return pred, b0, [P + m.q * dt_s for P, m in zip(P0, modes, strict=True)], two, \
            max(q_mix, MIN_Q)

    def predict(self, state: OTSCKFIMMState, t_s: float) -> OTSCKFIMMState:
        dt = t_s - state.t_s
        mu, b0, P_pred, two, q_mix = self._mixed(state, dt)
        two = self.core.predict_with(two, t_s, q_mix)  # checks t_s
        if dt == 0.0:
            return state
        return OTSCKFIMMState(two, tuple(b0), tuple(P_pred), tuple(mu))

    def update(self, state: OTSCKFIMMState, measurement: Measurement
               ) -> UpdateResult[OTSCKFIMMState]:
        dt = measurement.t_s - state.t_s
        mu, b0, P_pred, two, q_mix = self._mixed(state, dt)
        stage = self.core.first_stage(two, measurement, q_mix)
        if isinstance(stage, UpdateResult):
            return UpdateResult(state, False, stage.rejection, stage.nis)
        return UpdateResult(self._bias_modes(stage, mu, b0, P_pred), True, None, stage.nis)

    def _bias_modes(self, stage: FirstStage, mu: Sequence[float], b0: Sequence[float],
                    P_pred: Sequence[float]) -> OTSCKFIMMState:
        """Each mode's bias update from the shared first stage, the new probabilities and
        the combined bias (module docstring), in scalars (:class:`BiasScalars`)."""
        info = stage.bias_scalars()
        b_all = stage.prior.b
        post_b: list[float] = []
        post_P: list[float] = []
        log_w: list[float] = []
        for p, b, P in zip(mu, b0, P_pred, strict=True):
            b_j, P_j, log_l = info.update(b, P, b_all - b)
            post_b.append(b_j)
            post_P.append(P_j)
            log_w.append(math.log(max(p, MIN_MODE_PROBABILITY)) + log_l)
        top = max(log_w)
        w = [math.exp(v - top) for v in log_w]
        total = sum(w)
        w = [max(v / total, MIN_MODE_PROBABILITY) for v in w]
        total = sum(w)
        probs = tuple(v / total for v in w)
        b, Pb = _mixture(probs, post_b, post_P)
        return OTSCKFIMMState(stage.state(b, Pb), tuple(post_b), tuple(post_P), probs)

    def estimate(self, state: OTSCKFIMMState) -> TargetEstimate:
        """The OTSCKF's estimate on the modes' combined bias."""
        return self.core.estimate(state.two_stage)


def otsckf_imm(config: EstimatorConfig | None = None) -> OTSCKFIMM:
    return OTSCKFIMM(config or EstimatorConfig())


__all__ = ["OTSCKFIMM", "OTSCKFIMMState", "otsckf_imm"]

