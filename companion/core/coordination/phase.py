"""Phase separation of N UAVs orbiting one target (paper section 4.4, eqs. 33-37).

Frame: local NED. The phase of a UAV is its bearing seen from the target,
``atan2(e_uav - e_t, n_uav - n_t)`` (from north, clockwise; the paper measures
from east, which only shifts every phase by the same constant). Internally the
laws work on the *orbit phase* ``phi = sign * phase`` (sign +1 for a clockwise
orbit), which advances at about V / R for either orbit direction; desired
spacing 2 pi / N_alive.

Two laws, both pure functions of own phase, own id, the peers' last reports
(timestamped) and the time:

- ``paper``: eqs. 35/37 generalised from 3 to N as a chain over the UAV ids.
  The middle id is the reference (the paper's UAV 2); every other UAV holds
  ``(i - j) * 2 pi / N`` from its neighbour j towards the reference, through an
  extra lateral acceleration ``V0 * k_phase * e`` added to ICLGL (eq. 37: a =
  v0 theta'), e the wrapped phase error. The paper notes this oscillates: its
  phase control fights ICLGL's radius control.
- ``improved``: ring consensus through airspeed. The ring is ordered by the
  current orbit phase (no fixed slots, so any survivors re-space at once), and
  each UAV wants the target-relative speed
  ``V_r = V0 + k_speed * R * (gap_ahead - gap_behind) / 2``, flown as the
  airspeed that gives it along the circle's tangent (target velocity and wind
  known), clamped to the airspeed limits. On the circle phi' = V_r / R, so the
  gaps obey a discrete diffusion ``g_k' = k/2 (g_{k+1} - 2 g_k + g_{k-1})``,
  which converges to equal gaps (the ring Laplacian's null space) without
  touching the radius loop (ICLGL holds R at any speed). A separation guard
  sets the minimum airspeed while the nearest peer is closer than twice
  ``min_separation_m`` and ahead in phase. Lateral separation:
  ``predictive_avoidance`` (the one the evaluation flies) looks ``avoid_horizon_s``
  ahead along the peers' reported velocities and, when guidance's predicted path
  comes within the buffer, flies the constant turn that keeps the most distance;
  ``separation_avoidance`` (reactive, no velocities needed; the fallback for
  peers that report none) turns the UAV that has the nearest peer on its inner
  side outwards. Both take over from guidance in proportion to how close it is.

Peers: a report older than ``peer_timeout_s`` is stale and drops out; a fresh
one is extrapolated to now with its reported phase rate (message delay).
Non-finite peer reports are ignored. Peers reporting our own id are ignored.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from companion.core.geometry import TWO_PI, wrap_angle, wrap_two_pi

# The separation guards act from this multiple of the minimum separation, so
# that the airspeed loop's lag and the turn have time to work before the minimum.
GUARD_FACTOR = 2.0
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
class PeerReport:
    """A peer's last broadcast: id, time stamp, phase (bearing from the target), rate.

    Position and ground velocity (local NED) are optional: the separation
    functions use what is there (``predictive_avoidance`` needs the velocity to
    look ahead; without it a peer is handled by ``separation_avoidance``).
    """

    uav_id: int
    t_s: float
    phase_rad: float
    phase_rate_rad_s: float = 0.0
    north_m: float = math.nan
    east_m: float = math.nan
    vel_north_m_s: float = math.nan  # ground velocity; NaN when the link does not carry it
    vel_east_m_s: float = math.nan

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.t_s, self.phase_rad, self.phase_rate_rad_s))


@dataclass(frozen=True, slots=True)
class CoordinationGains:
    """Gains and limits of both laws.

    radius_m: standoff radius, m, > 0.
    nominal_airspeed_m_s: V0, m/s, within [airspeed_min, airspeed_max].
    airspeed_min_m_s, airspeed_max_m_s: limits of the improved law's command.
    k_speed_1_s: improved law, airspeed gain per rad of gap imbalance per m of R, 1/s, >= 0.
    k_phase_1_s: paper law, k2 = k3 of eq. 35, 1/s, >= 0.
    peer_timeout_s: reports older than this are stale, s, > 0.
    min_separation_m: separation guard distance, m, >= 0.
    airspeed_lead_s: improved law, the airspeed is computed for the phase this far
        ahead (the autopilot's airspeed-loop time constant), s, >= 0.
    direction_sign: +1 clockwise orbit, -1 counter-clockwise.
    avoid_horizon_s: look-ahead of ``predictive_avoidance``, s, in [0.5, 30].
    avoid_buffer_factor: ``predictive_avoidance`` acts on a predicted distance
        under this multiple of ``min_separation_m``, >= 1. Measured on paper-5.4:
        2.0 kept a UAV of eight out of the ring for good (the ring's neighbours
        sit ~77 m from a UAV entering its gap), 1.4 came to 52.9 m.
    """

    radius_m: float = 200.0
    nominal_airspeed_m_s: float = 25.0
    airspeed_min_m_s: float = 16.0
    airspeed_max_m_s: float = 34.0
    k_speed_1_s: float = 0.05
    k_phase_1_s: float = 0.05
    peer_timeout_s: float = 3.0
    min_separation_m: float = 50.0
    airspeed_lead_s: float = 3.0
    direction_sign: float = 1.0
    avoid_horizon_s: float = 6.0
    avoid_buffer_factor: float = 1.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError("radius_m must be finite and > 0")
        if not 0.0 < self.airspeed_min_m_s <= self.nominal_airspeed_m_s <= self.airspeed_max_m_s:
            raise ValueError("need 0 < airspeed_min <= nominal_airspeed <= airspeed_max")
        if not math.isfinite(self.airspeed_max_m_s):
            raise ValueError("airspeed_max_m_s must be finite")
        for name in ("k_speed_1_s", "k_phase_1_s", "min_separation_m", "airspeed_lead_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0")
        if not (math.isfinite(self.peer_timeout_s) and self.peer_timeout_s > 0.0):
            raise ValueError("peer_timeout_s must be finite and > 0")
        if self.direction_sign not in (1.0, -1.0):
            raise ValueError("direction_sign must be +1 or -1")
        if not 0.5 <= self.avoid_horizon_s <= 30.0:
            raise ValueError("avoid_horizon_s must be in [0.5, 30]")
        if not (math.isfinite(self.avoid_buffer_factor) and self.avoid_buffer_factor >= 1.0):
            raise ValueError("avoid_buffer_factor must be finite and >= 1")


@dataclass(frozen=True, slots=True)
class PaperPhaseOutput:
    """Paper law: the extra lateral acceleration to add to ICLGL (eq. 37)."""

    lateral_accel_m_s2: float
    phase_error_rad: float
    neighbour_id: int | None
    alive: int  # UAVs counted, own included


@dataclass(frozen=True, slots=True)
class ImprovedPhaseOutput:
    """Improved law: the airspeed command and the ring gaps it came from."""

    airspeed_m_s: float
    gap_ahead_rad: float
    gap_behind_rad: float
    alive: int
    separation_guard: bool


def phase_rad(own_north_m: float, own_east_m: float, target_north_m: float,
              target_east_m: float) -> float:
    """Bearing of the UAV seen from the target (the phase)."""
    return math.atan2(own_east_m - target_east_m, own_north_m - target_north_m)


def phase_rate_rad_s(rel_north_m: float, rel_east_m: float, rel_vel_north_m_s: float,
                     rel_vel_east_m_s: float) -> float:
    """Rate of the phase from the UAV's position and velocity relative to the target
    (paper eq. 17), the range floored at 1 m so that it stays finite over the target."""
    return (rel_north_m * rel_vel_east_m_s - rel_east_m * rel_vel_north_m_s) \
        / max(rel_north_m * rel_north_m + rel_east_m * rel_east_m, 1.0)


def fresh_peers(own_id: int, peers: Sequence[PeerReport], t_s: float,
                timeout_s: float) -> list[PeerReport]:
    """Finite, not stale (age in [0, timeout]) reports of other UAVs, the latest per id."""
    latest: dict[int, PeerReport] = {}
    for p in peers:
        if p.uav_id == own_id or not p.is_finite():
            continue
        age = t_s - p.t_s
        if not 0.0 <= age <= timeout_s:
            continue  # stale, or from the future (clock trouble): not to be trusted
        if p.uav_id not in latest or p.t_s > latest[p.uav_id].t_s:
            latest[p.uav_id] = p
    return [latest[k] for k in sorted(latest)]


def _orbit_phase_now(p: PeerReport, t_s: float, sign: float, max_rate_rad_s: float) -> float:
    # Extrapolate over the message delay; an absurd rate is clamped to what an
    # aircraft at the airspeed limit on the circle could do.
    rate = min(max(p.phase_rate_rad_s, -max_rate_rad_s), max_rate_rad_s)
    return wrap_angle(sign * (p.phase_rad + rate * (t_s - p.t_s)))


def ring_gaps(own_orbit_phase_rad: float, peer_orbit_phases_rad: Sequence[float]
              ) -> tuple[float, float]:
    """Gaps (rad, in (0, 2 pi]) to the nearest peer ahead and behind in orbit phase.

    Alone, both gaps are 2 pi. A peer at exactly our phase counts as ahead with
    a zero gap (so two coincident UAVs split apart rather than tie).
    """
    if not peer_orbit_phases_rad:
        return TWO_PI, TWO_PI
    ahead = min(wrap_two_pi(p - own_orbit_phase_rad) for p in peer_orbit_phases_rad)
    behind = min(wrap_two_pi(own_orbit_phase_rad - p) for p in peer_orbit_phases_rad)
    behind = behind if behind > 0.0 else TWO_PI
    return ahead, behind


def airspeed_for_relative_speed(rel_speed_m_s: float, phase: float, sign: float,
                                target_vel_ne_m_s: tuple[float, float],
                                wind_ne_m_s: tuple[float, float]) -> float:
    """Airspeed that gives relative speed ``rel_speed_m_s`` along the orbit's tangent.

    On the circle at bearing lam from the target, the tangent of a clockwise
    orbit is (-sin lam, cos lam) (mirrored for ccw); the ground velocity is
    ``V_r t + v_t`` and the air velocity that minus the wind.
    """
    tn, te = -sign * math.sin(phase), sign * math.cos(phase)
    return math.hypot(rel_speed_m_s * tn + target_vel_ne_m_s[0] - wind_ne_m_s[0],
                      rel_speed_m_s * te + target_vel_ne_m_s[1] - wind_ne_m_s[1])


def improved_airspeed(own_id: int, own_phase_rad: float, peers: Sequence[PeerReport], t_s: float,
                      gains: CoordinationGains, own_north_m: float = math.nan,
                      own_east_m: float = math.nan,
                      target_vel_ne_m_s: tuple[float, float] = (0.0, 0.0),
                      wind_ne_m_s: tuple[float, float] = (0.0, 0.0)) -> ImprovedPhaseOutput:
    """Ring consensus of the target-relative phase rate, flown through airspeed.

    Desired phase rate ``V0 / R + k (gap_ahead - gap_behind) / 2``; on the circle
    that is a relative speed ``R`` times it, turned into an airspeed with the
    target's velocity and the wind (a moving target makes the relative speed
    vary around the orbit at constant airspeed, which alone would unbalance the
    ring). Always within the airspeed limits, for any input.
    """
    s = gains.direction_sign
    max_rate = gains.airspeed_max_m_s / gains.radius_m * 4.0
    alive = fresh_peers(own_id, peers, t_s, gains.peer_timeout_s)
    finite_own = math.isfinite(own_phase_rad)
    own_phi = wrap_angle(s * own_phase_rad) if finite_own else 0.0
    phis = [_orbit_phase_now(p, t_s, s, max_rate) for p in alive]
    ahead, behind = ring_gaps(own_phi, phis)
    rel_speed = gains.nominal_airspeed_m_s + gains.k_speed_1_s * gains.radius_m * 0.5 * (
        ahead - behind)
    v = rel_speed
    vt_ok = all(math.isfinite(x) for x in (*target_vel_ne_m_s, *wind_ne_m_s))
    if finite_own and vt_ok:
        # Lead the airspeed loop's lag: ask now for the airspeed needed where we
        # will be when it has responded.
        lead = s * rel_speed / gains.radius_m * gains.airspeed_lead_s
        v = airspeed_for_relative_speed(max(rel_speed, 0.0), own_phase_rad + lead, s,
                                        target_vel_ne_m_s, wind_ne_m_s)
    guard = False
    if gains.min_separation_m > 0.0 and math.isfinite(own_north_m) and math.isfinite(own_east_m):
        # The guard acts from twice the minimum so that the slow-down has time to
        # open the gap (the airspeed loop lags); the nearest peer decides, and only
        # the follower (that peer ahead in phase) yields, so the pair do not both
        # brake. Speeding the leader up as well was measured to close in faster.
        nearest = math.inf
        for p, phi in zip(alive, phis, strict=True):
            if not (math.isfinite(p.north_m) and math.isfinite(p.east_m)):
                continue
            dist = math.hypot(p.north_m - own_north_m, p.east_m - own_east_m)
            if dist < GUARD_FACTOR * gains.min_separation_m and dist < nearest:
                nearest = dist
                guard = True
                ahead_of_us = wrap_two_pi(phi - own_phi) < math.pi
                v = gains.airspeed_min_m_s if ahead_of_us else v
    if not math.isfinite(v):
        v = gains.nominal_airspeed_m_s
    v = min(max(v, gains.airspeed_min_m_s), gains.airspeed_max_m_s)
    return ImprovedPhaseOutput(v, ahead, behind, len(alive) + 1, guard)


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
    none = Avoidance(0.0, 0.0, None, math.inf)
    d_min = gains.min_separation_m
    limit = abs(accel_limit_m_s2)
    own = (own_north_m, own_east_m, own_vel_north_m_s, own_vel_east_m_s)
    if not (d_min > 0.0 and math.isfinite(limit) and all(math.isfinite(v) for v in own)):
        return none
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
    weight = min(max((buffer - best) / (buffer - d_min), 0.0), 1.0)
    return Avoidance(-gains.direction_sign * limit * weight, weight, who, best)


def paper_phase_accel(own_id: int, own_phase_rad: float, peers: Sequence[PeerReport],
                      t_s: float, gains: CoordinationGains) -> PaperPhaseOutput:
    """Eqs. 35/37 as a chain over ids (see the module docstring); add the result to ICLGL."""
    s = gains.direction_sign
    max_rate = gains.airspeed_max_m_s / gains.radius_m * 4.0
    alive = fresh_peers(own_id, peers, t_s, gains.peer_timeout_s)
    ids = sorted([own_id, *(p.uav_id for p in alive)])
    n = len(ids)
    if n < 2 or not math.isfinite(own_phase_rad):
        return PaperPhaseOutput(0.0, 0.0, None, n)
    spacing = TWO_PI / n
    pos = ids.index(own_id)
    ref = (n - 1) // 2  # the paper's UAV 2 of 3: the middle of the chain
    if pos == ref:
        return PaperPhaseOutput(0.0, 0.0, None, n)
    nbr_pos = pos + 1 if pos < ref else pos - 1
    nbr = next(p for p in alive if p.uav_id == ids[nbr_pos])
    own_phi = wrap_angle(s * own_phase_rad)
    nbr_phi = _orbit_phase_now(nbr, t_s, s, max_rate)
    # Desired: phi_own = phi_nbr + (pos - nbr_pos) * spacing; error > 0 means "lagging".
    err = wrap_angle(nbr_phi + (pos - nbr_pos) * spacing - own_phi)
    # More phase rate needs a tighter turn: positive a for a cw orbit (the mirror for ccw).
    a = s * gains.nominal_airspeed_m_s * gains.k_phase_1_s * err
    return PaperPhaseOutput(a, err, ids[nbr_pos], n)


def ring_phase_errors_rad(orbit_phases_rad: Sequence[float]) -> list[float]:
    """Gap minus 2 pi / N for each adjacent pair of the ring sorted by phase (evaluation)."""
    n = len(orbit_phases_rad)
    if n < 2:
        return []
    ordered = sorted(wrap_two_pi(p) for p in orbit_phases_rad)
    gaps = [ordered[(i + 1) % n] - ordered[i] for i in range(n)]
    gaps[-1] += TWO_PI
    return [g - TWO_PI / n for g in gaps]



def _candidate_paths(speed_m_s: float, course_rad: float, accels_m_s2: np.ndarray,
                     accel_now_m_s2: float, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Own displacement (candidates x times) at constant speed under each lateral accel.

    The acceleration reaches its candidate value through a first-order lag
    (``ROLL_IN_TAU_S``) from ``accel_now_m_s2``: the heading is integrated in
    closed form, ``psi(t) = psi0 + (a t + (a_now - a) tau (1 - exp(-t / tau))) / V``,
    the position with midpoint steps.
    """
    dt = float(times_s[1] - times_s[0]) if times_s.size > 1 else float(times_s[0])
    tm = times_s - 0.5 * dt
    lag = ROLL_IN_TAU_S * (1.0 - np.exp(-tm / ROLL_IN_TAU_S))
    a = accels_m_s2[:, None]
    psi = course_rad + (a * tm[None, :] + (accel_now_m_s2 - a) * lag[None, :]) / speed_m_s
    return (np.cumsum(speed_m_s * np.cos(psi) * dt, axis=1),
            np.cumsum(speed_m_s * np.sin(psi) * dt, axis=1))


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
    go to the reactive
    :func:`separation_avoidance`; the stronger of the two wins.

    Finite, ``|a| <= limit`` and weight in [0, 1] for any input; absurd peers
    (far, non-finite, from the future, stale) drop out. Measured on paper-5.4
    (README "Coordination"): 50 m held for N = 3..8 with and without 0.5 s delay
    and 20 % loss, where the reactive rule alone came to 35 m for N >= 5.
    """
    none = Avoidance(0.0, 0.0, None, math.inf)
    d_min = gains.min_separation_m
    limit = abs(accel_limit_m_s2)
    own = (own_north_m, own_east_m, own_vel_north_m_s, own_vel_east_m_s)
    if not (d_min > 0.0 and math.isfinite(limit) and all(math.isfinite(v) for v in own)):
        return none
    speed = math.hypot(own_vel_north_m_s, own_vel_east_m_s)
    if not 1.0 <= speed <= MAX_PEER_SPEED_M_S:
        return none  # not flying, or a velocity no aircraft has: nothing to predict with
    a_g = guidance_accel_m_s2 if math.isfinite(guidance_accel_m_s2) else 0.0
    a_g = min(max(a_g, -limit), limit)
    a_now = own_accel_m_s2 if math.isfinite(own_accel_m_s2) else a_g
    a_now = min(max(a_now, -limit), limit)
    horizon = gains.avoid_horizon_s
    times = np.arange(1, math.ceil(horizon / AVOID_STEP_S) + 1) * AVOID_STEP_S
    buffer = gains.avoid_buffer_factor * d_min
    # Beyond this no two aircraft can close to the buffer within the horizon.
    screen_m = buffer + 2.0 * MAX_PEER_SPEED_M_S * (horizon + gains.peer_timeout_s)
    rel_n: list[np.ndarray] = []
    rel_e: list[np.ndarray] = []
    ids: list[int] = []
    no_velocity: list[PeerReport] = []
    for p in fresh_peers(own_id, peers, t_s, gains.peer_timeout_s):
        dn, de = p.north_m - own_north_m, p.east_m - own_east_m
        if not (math.isfinite(dn) and math.isfinite(de) and math.hypot(dn, de) < screen_m):
            continue
        vn, ve = p.vel_north_m_s, p.vel_east_m_s
        if not (math.isfinite(vn) and math.isfinite(ve)
                and math.hypot(vn, ve) <= MAX_PEER_SPEED_M_S):
            no_velocity.append(p)
            continue
        age = t_s - p.t_s
        rel_n.append(dn + vn * (age + times))
        rel_e.append(de + ve * (age + times))
        ids.append(p.uav_id)
    reactive = (separation_avoidance(own_north_m, own_east_m, own_vel_north_m_s,
                                     own_vel_east_m_s, no_velocity, t_s, gains, limit)
                if no_velocity else none)
    if not ids:
        return reactive
    pn, pe = np.array(rel_n), np.array(rel_e)
    accels = np.concatenate(([a_g], np.linspace(-limit, limit, AVOID_CANDIDATES)))
    on, oe = _candidate_paths(speed, math.atan2(own_vel_east_m_s, own_vel_north_m_s),
                              accels, a_now, times)
    dist = np.hypot(on[:, None, :] - pn[None, :, :], oe[:, None, :] - pe[None, :, :])
    closest = dist.min(axis=(1, 2))
    d_g = float(closest[0])
    who = ids[int(np.argmin(dist[0].min(axis=1)))]
    weight = min(max((buffer - d_g) / (buffer - d_min), 0.0), 1.0) if buffer > d_min \
        else float(d_g < buffer)
    if weight <= reactive.weight:
        return reactive if reactive.weight > 0.0 else Avoidance(0.0, 0.0, who, d_g)
    if limit == 0.0:
        return Avoidance(0.0, weight, who, d_g)  # no turn allowed: nothing to choose from
    score = np.minimum(closest, buffer) - DEVIATION_PENALTY_M * np.abs(accels - a_g) / limit
    best = float(accels[int(np.argmax(score))])
    return Avoidance(best * weight, weight, who, d_g)
