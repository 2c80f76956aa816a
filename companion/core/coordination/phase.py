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
  ``min_separation_m`` and ahead in phase. Lateral separation is
  :mod:`companion.core.coordination.separation`'s.

Peers: a report older than ``peer_timeout_s`` is stale and drops out; a fresh
one is extrapolated to now with its reported phase rate (message delay).
Non-finite peer reports are ignored. Peers reporting our own id are ignored.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.core.geometry import TWO_PI, wrap_angle, wrap_two_pi

# The separation guards (this airspeed guard and separation.separation_avoidance)
# act from this multiple of the minimum separation, so that the airspeed loop's
# lag and the turn have time to work before the minimum.
GUARD_FACTOR = 2.0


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
        return all(map(math.isfinite, (self.t_s, self.phase_rad, self.phase_rate_rad_s)))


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
