"""Lateral separation of UAVs orbiting one target: a look-ahead and a reactive rule.

Frame: local NED; lateral acceleration positive to the right. Both are pure
functions of own position and ground velocity, the peers' last reports
(:class:`~companion.core.coordination.phase.PeerReport`, timestamped) and the time.

- ``predictive_avoidance`` (the one the evaluation flies) looks
  ``avoid_horizon_s`` ahead along the peers' reported velocities and, when
  guidance's predicted path comes within the buffer, flies the constant turn
  that keeps the most distance.
- ``separation_avoidance`` (reactive, no velocities needed; the fallback for
  peers that report none) turns the UAV that has the nearest peer on its inner
  side outwards.

Both take over from guidance in proportion to how close it is (:class:`Avoidance`).
Stale, non-finite and own-id peer reports drop out as for the phase laws
(:func:`~companion.core.coordination.phase.fresh_peers`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from companion.core.coordination.phase import (
    GUARD_FACTOR,
    CoordinationGains,
    PeerReport,
    fresh_peers,
)

# predictive_avoidance: prediction step, number of constant-turn candidates from
# -limit to +limit, roll-in time constant (the autopilot's bank lag plus the
# command's bank-rate limit, ~0.5 s + 45 deg / 60 deg/s / 2), and the price in
# metres of predicted distance of a full-limit departure from guidance.
AVOID_STEP_S = 0.25
AVOID_CANDIDATES = 9
ROLL_IN_TAU_S = 0.7
DEVIATION_PENALTY_M = 5.0
# Peer velocities above this are absurd and treated as unknown, m/s.
MAX_PEER_SPEED_M_S = 150.0


@dataclass(frozen=True, slots=True)
class Avoidance:
    """Separation manoeuvre: a lateral acceleration and the weight it takes over with.

    Fly ``(1 - weight) * clamp(guidance) + lateral_accel_m_s2``: at weight 1 the
    avoidance turn replaces guidance (a saturated capture turn would otherwise
    swallow any added term).
    """

    lateral_accel_m_s2: float
    weight: float
    peer_id: int | None  # the nearest fresh peer, if any
    distance_m: float  # to it


_NO_AVOIDANCE = Avoidance(0.0, 0.0, None, math.inf)


def _can_avoid(min_separation_m: float, limit_m_s2: float, own: tuple[float, ...]) -> bool:
    """A minimum separation to keep, a finite acceleration limit and a finite own state."""
    return (min_separation_m > 0.0 and math.isfinite(limit_m_s2)
            and all(math.isfinite(v) for v in own))


def _takeover_weight(distance_m: float, buffer_m: float, min_separation_m: float) -> float:
    """Avoidance's weight: 0 from the buffer out, rising linearly to 1 at the minimum
    separation and closer (a step at the buffer when the two coincide)."""
    if buffer_m > min_separation_m:
        return min(max((buffer_m - distance_m) / (buffer_m - min_separation_m), 0.0), 1.0)
    return float(distance_m < buffer_m)


def separation_avoidance(own_north_m: float, own_east_m: float, own_vel_north_m_s: float,
                         own_vel_east_m_s: float, peers: Sequence[PeerReport], t_s: float,
                         gains: CoordinationGains, accel_limit_m_s2: float) -> Avoidance:
    """Turn outwards, away from the nearest peer when it is on the orbit's inner side.

    Acts on the nearest fresh peer inside ``GUARD_FACTOR * min_separation_m``, with
    a weight rising linearly to 1 at ``min_separation_m`` and closer, and only when
    that peer is on the inner side (right for a clockwise orbit): only one of a
    pair yields, so the two never swerve into each other, and turning out of the
    circle is what ICLGL recovers from quickly. Measured alternatives that did
    worse on paper-5.4: pushing both ways (a UAV parked tens of metres inside the
    circle, where eq. 21 recovers with tau ~ eps k R / V), an added term without
    the weight (a saturated capture turn swallows it), and a closest-point-of-
    approach rule (conflicting turns at N >= 5). Peer positions are the reported
    ones. Finite, |a| <= limit and weight in [0, 1] for any input.
    """
    d_min = gains.min_separation_m
    limit = abs(accel_limit_m_s2)
    if not _can_avoid(d_min, limit, (own_north_m, own_east_m, own_vel_north_m_s,
                                     own_vel_east_m_s)):
        return _NO_AVOIDANCE
    best, side, who = math.inf, 0.0, None
    for p in fresh_peers(-1, peers, t_s, gains.peer_timeout_s):
        if not (math.isfinite(p.north_m) and math.isfinite(p.east_m)):
            continue
        dn, de = p.north_m - own_north_m, p.east_m - own_east_m
        dist = math.hypot(dn, de)
        if dist < best:
            best, who = dist, p.uav_id
            side = own_vel_north_m_s * de - own_vel_east_m_s * dn  # > 0: peer on the right
    buffer = GUARD_FACTOR * d_min
    if not best < buffer or side * gains.direction_sign <= 0.0:
        return Avoidance(0.0, 0.0, who, best)
    weight = _takeover_weight(best, buffer, d_min)
    return Avoidance(-gains.direction_sign * limit * weight, weight, who, best)


def _clamped_accel(accel_m_s2: float, fallback_m_s2: float, limit_m_s2: float) -> float:
    """``accel_m_s2`` (``fallback_m_s2`` when it is not finite) clamped to +-limit."""
    a = accel_m_s2 if math.isfinite(accel_m_s2) else fallback_m_s2
    return min(max(a, -limit_m_s2), limit_m_s2)


def _prediction_times_s(horizon_s: float) -> np.ndarray:
    """The prediction's sample times: every ``AVOID_STEP_S`` up to the horizon, rounded up."""
    return _prediction_grid(horizon_s).times_s


@dataclass(frozen=True, slots=True)
class _PredictionGrid:
    """What the look-ahead's time grid fixes for every tick: the sample times, the step,
    the midpoint times and the roll-in lag at them (``_candidate_paths``)."""

    times_s: np.ndarray
    dt_s: float
    mid_s: np.ndarray
    lag_s: np.ndarray


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@lru_cache(maxsize=8)
def _prediction_grid(horizon_s: float) -> _PredictionGrid:
    """The grid for one horizon, built once (the gains are frozen; a tick reuses it)."""
    times = np.arange(1, math.ceil(horizon_s / AVOID_STEP_S) + 1) * AVOID_STEP_S
    dt = float(times[1] - times[0]) if times.size > 1 else float(times[0])
    tm = times - 0.5 * dt
    lag = ROLL_IN_TAU_S * (1.0 - np.exp(-tm / ROLL_IN_TAU_S))
    return _PredictionGrid(_read_only(times), dt, _read_only(tm), _read_only(lag))


def _screening_range_m(buffer_m: float, gains: CoordinationGains) -> float:
    """Beyond this no two aircraft can close to the buffer within the horizon (plus the
    oldest report's age)."""
    return buffer_m + 2.0 * MAX_PEER_SPEED_M_S * (gains.avoid_horizon_s + gains.peer_timeout_s)


def _has_plausible_velocity(p: PeerReport) -> bool:
    """A finite reported velocity no faster than ``MAX_PEER_SPEED_M_S``."""
    vn, ve = p.vel_north_m_s, p.vel_east_m_s
    return math.isfinite(vn) and math.isfinite(ve) and math.hypot(vn, ve) <= MAX_PEER_SPEED_M_S


def _peers_in_range(own_id: int, own_north_m: float, own_east_m: float,
                    peers: Sequence[PeerReport], t_s: float, gains: CoordinationGains,
                    buffer_m: float) -> tuple[list[PeerReport], list[PeerReport]]:
    """Fresh peers with a finite position within :func:`_screening_range_m` of own: those
    with a plausible velocity, and the others."""
    screen_m = _screening_range_m(buffer_m, gains)
    moving: list[PeerReport] = []
    no_velocity: list[PeerReport] = []
    for p in fresh_peers(own_id, peers, t_s, gains.peer_timeout_s):
        dn, de = p.north_m - own_north_m, p.east_m - own_east_m
        if not (math.isfinite(dn) and math.isfinite(de) and math.hypot(dn, de) < screen_m):
            continue
        if _has_plausible_velocity(p):
            moving.append(p)
        else:
            no_velocity.append(p)
    return moving, no_velocity


def _peer_tracks(moving: list[PeerReport], own_north_m: float, own_east_m: float, t_s: float,
                 times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Peer positions relative to own now at ``t_s + times_s`` (peers x times, north and
    east): straight along each reported velocity from its report, so over the delay too."""
    return (np.array([p.north_m - own_north_m + p.vel_north_m_s * (t_s - p.t_s + times_s)
                      for p in moving]),
            np.array([p.east_m - own_east_m + p.vel_east_m_s * (t_s - p.t_s + times_s)
                      for p in moving]))


@lru_cache(maxsize=8)
def _turn_candidates(limit_m_s2: float) -> np.ndarray:
    """``AVOID_CANDIDATES`` constant turns from -limit to +limit (one limit per vehicle)."""
    return _read_only(np.linspace(-limit_m_s2, limit_m_s2, AVOID_CANDIDATES))


def _candidate_accels(guidance_accel_m_s2: float, limit_m_s2: float) -> np.ndarray:
    """Guidance's acceleration first, then ``AVOID_CANDIDATES`` turns from -limit to +limit."""
    out = np.empty(AVOID_CANDIDATES + 1)
    out[0] = guidance_accel_m_s2
    out[1:] = _turn_candidates(limit_m_s2)
    return out


def _candidate_paths(speed_m_s: float, course_rad: float, accels_m_s2: np.ndarray,
                     accel_now_m_s2: float, times_s: np.ndarray | _PredictionGrid
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Own displacement (candidates x times) at constant speed under each lateral accel.

    The acceleration reaches its candidate value through a first-order lag
    (``ROLL_IN_TAU_S``) from ``accel_now_m_s2``: the heading is integrated in
    closed form, ``psi(t) = psi0 + (a t + (a_now - a) tau (1 - exp(-t / tau))) / V``,
    the position with midpoint steps. ``times_s`` is the sample times or their
    precomputed :class:`_PredictionGrid`.
    """
    if isinstance(times_s, _PredictionGrid):
        dt, tm, lag = times_s.dt_s, times_s.mid_s, times_s.lag_s
    else:
        dt = float(times_s[1] - times_s[0]) if times_s.size > 1 else float(times_s[0])
        tm = times_s - 0.5 * dt
        lag = ROLL_IN_TAU_S * (1.0 - np.exp(-tm / ROLL_IN_TAU_S))
    a = accels_m_s2[:, None]
    psi = course_rad + (a * tm[None, :] + (accel_now_m_s2 - a) * lag[None, :]) / speed_m_s
    return (np.cumsum(speed_m_s * np.cos(psi) * dt, axis=1),
            np.cumsum(speed_m_s * np.sin(psi) * dt, axis=1))


def _guidance_closest_m(speed_m_s: float, course_rad: float, accel_m_s2: float,
                        accel_now_m_s2: float, grid: _PredictionGrid, peer_n: np.ndarray,
                        peer_e: np.ndarray) -> np.ndarray:
    """Closest predicted distance (per peer) of guidance's own path alone.

    Element for element the arithmetic of :func:`_candidate_paths` and
    :func:`_closest_approaches` on one candidate (so the same numbers as their
    first row), on a scalar acceleration: this is what every tick computes, the
    other candidates only when guidance comes too close.
    """
    dt = grid.dt_s
    psi = course_rad + (accel_m_s2 * grid.mid_s + (accel_now_m_s2 - accel_m_s2) * grid.lag_s
                        ) / speed_m_s
    own_n = (speed_m_s * np.cos(psi) * dt).cumsum()
    own_e = (speed_m_s * np.sin(psi) * dt).cumsum()
    return np.asarray(np.hypot(own_n - peer_n, own_e - peer_e).min(axis=1))


def _closest_approaches(own_n: np.ndarray, own_e: np.ndarray, peer_n: np.ndarray,
                        peer_e: np.ndarray) -> np.ndarray:
    """Closest predicted distance (candidates x peers) of each own path to each peer's."""
    dist = np.hypot(own_n[:, None, :] - peer_n[None, :, :], own_e[:, None, :] - peer_e[None, :, :])
    return np.asarray(dist.min(axis=2))


def _best_candidate_accel(accels_m_s2: np.ndarray, closest_m: np.ndarray,
                          guidance_accel_m_s2: float, buffer_m: float,
                          limit_m_s2: float) -> float:
    """The candidate with the largest ``min(d, B) - DEVIATION_PENALTY_M |a - a_g| / limit``:
    clear of the buffer for the least departure from guidance."""
    score = (np.minimum(closest_m, buffer_m)
             - DEVIATION_PENALTY_M * np.abs(accels_m_s2 - guidance_accel_m_s2) / limit_m_s2)
    return float(accels_m_s2[int(np.argmax(score))])


def predictive_avoidance(own_id: int, own_north_m: float, own_east_m: float,
                         own_vel_north_m_s: float, own_vel_east_m_s: float,
                         guidance_accel_m_s2: float, peers: Sequence[PeerReport], t_s: float,
                         gains: CoordinationGains, accel_limit_m_s2: float,
                         own_accel_m_s2: float = math.nan) -> Avoidance:
    """Look-ahead separation: keep guidance unless its predicted path comes too close.

    Each fresh peer with a reported velocity is extrapolated at that velocity
    from its report (over the message delay) across ``avoid_horizon_s``. Own
    path is predicted for the guidance acceleration held constant and for
    ``AVOID_CANDIDATES`` constant turns from -limit to +limit, each rolled into
    from the current acceleration. If guidance's predicted closest approach d_g
    is under the buffer ``B = avoid_buffer_factor * min_separation_m``, the
    candidate with the largest ``min(d, B) - DEVIATION_PENALTY_M |a - a_g| /
    limit`` is flown with the weight ``(B - d_g) / (B - d_min)`` clamped to
    [0, 1] (fly ``(1 - w) clamp(guidance) + lateral_accel_m_s2``, as for
    :class:`Avoidance`). Every UAV does this for every peer (reciprocal, a
    sampled velocity-obstacle test in the spirit of collision-cone avoidance):
    peers are predicted straight although they turn too (the prediction is
    wrong in detail), and every tick predicts again from the newest reports,
    which is what keeps it right enough. Peers without a (plausible) velocity
    go to the reactive :func:`separation_avoidance`; the stronger of the two wins.

    Finite, ``|a| <= limit`` and weight in [0, 1] for any input; absurd peers
    (far, non-finite, from the future, stale) drop out. Measured on paper-5.4
    (README "Coordination"): 50 m held for N = 3..8 with and without 0.5 s delay
    and 20 % loss, where the reactive rule alone came to 35 m for N >= 5.
    """
    d_min = gains.min_separation_m
    limit = abs(accel_limit_m_s2)
    own = (own_north_m, own_east_m, own_vel_north_m_s, own_vel_east_m_s)
    speed = math.hypot(own_vel_north_m_s, own_vel_east_m_s)
    if not (_can_avoid(d_min, limit, own) and 1.0 <= speed <= MAX_PEER_SPEED_M_S):
        return _NO_AVOIDANCE  # not flying, or a velocity no aircraft has: nothing to predict
    a_g = _clamped_accel(guidance_accel_m_s2, 0.0, limit)
    grid = _prediction_grid(gains.avoid_horizon_s)
    buffer = gains.avoid_buffer_factor * d_min
    moving, no_velocity = _peers_in_range(own_id, own_north_m, own_east_m, peers, t_s, gains,
                                          buffer)
    reactive = (separation_avoidance(*own, no_velocity, t_s, gains, limit) if no_velocity
                else _NO_AVOIDANCE)
    if not moving:
        return reactive
    pn, pe = _peer_tracks(moving, own_north_m, own_east_m, t_s, grid.times_s)
    course = math.atan2(own_vel_east_m_s, own_vel_north_m_s)
    a_now = _clamped_accel(own_accel_m_s2, a_g, limit)
    # Guidance's own path first: mostly it stays clear and the other candidates are not
    # needed (row by row, the same numbers as the candidates' first row).
    approach_g = _guidance_closest_m(speed, course, a_g, a_now, grid, pn, pe)
    d_g = float(approach_g.min())
    who = moving[int(approach_g.argmin())].uav_id
    weight = _takeover_weight(d_g, buffer, d_min)
    if weight <= reactive.weight:
        return reactive if reactive.weight > 0.0 else Avoidance(0.0, 0.0, who, d_g)
    if limit == 0.0:
        return Avoidance(0.0, weight, who, d_g)  # no turn allowed: nothing to choose from
    accels = _candidate_accels(a_g, limit)
    on, oe = _candidate_paths(speed, course, accels, a_now, grid)
    closest = _closest_approaches(on, oe, pn, pe).min(axis=1)
    return Avoidance(_best_candidate_accel(accels, closest, a_g, buffer, limit) * weight, weight,
                     who, d_g)
