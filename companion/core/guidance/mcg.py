"""Moving-circle guidance (MCG): this project's standoff law for fast targets in wind.

Frame: local NED, angles from north clockwise, lateral acceleration positive to
the right; ``sign`` +1 for a clockwise orbit. Derivation and limits:
docs/guidance.md, "MCG (moving-circle guidance)".

1. **A path in the target's frame.** With ``p`` the position relative to the
   target, ``r = |p|``, ``e_r = p / r`` and ``e_t`` the orbit's tangent
   (``e_r`` turned by ``sign * 90 deg``), the wanted relative velocity runs along
   ``u = cos(g) e_t - sin(g) e_r``: ``g > 0`` closes in. Near the circle
   ``g = atan((d + I) / L)`` (``d = r - R_c``, ``I`` the integral term below,
   ``L`` the approach length); farther out ``g`` is capped at
   ``acos((R_c - I) / r)``, the tangent line to the circle the integral aims at,
   so a far aircraft flies the straight leg of the minimum-time (Dubins) path
   and turns onto the circle, not into it. Inside, ``g`` is floored at
   ``-max_outward_rad``. Both corners are rounded (a soft minimum), and both
   terms vanish together at ``r = R_c - I``: a corner in ``g`` is a step in the
   feed-forward.
2. **Wind and target motion, exactly.** The ground velocity that moves along
   ``u`` relative to the target at the present airspeed is ``v_t + s u`` with
   ``|v_t + s u - w| = Va`` (the larger root ``s``); the air heading that flies it,
   ``psi_d``, is the course of ``s u + v_t - w``. When no ``s > 0`` exists
   (``|w - v_t| >= Va``: the target, or the wind, outruns the aircraft), the
   heading whose relative velocity comes closest to ``u`` (the edge of the cone
   the airspeed can reach) is flown instead, and the output says so.
3. **Feed-forward, then feedback, on the ground course.** The path's ground
   course ``chi_d`` (of ``v_t + s u``) changes along the motion at ``chi_d'``,
   a central difference of the same map along ``v - v_t`` (and, optionally, the
   target's acceleration ``omega_t x v_t``). The course loop asks for
   ``chi' = k (chi_d - chi) + chi_d'`` with ``chi`` the measured ground course;
   since ``chi' = Va psi' cos(crab) / Vg``, the lateral acceleration is
   ``a = Vg (k wrap(chi_d - chi) + chi_d') / cos(psi_d - chi_d)``. On the circle
   ``chi_d'`` is the turn the orbit needs at each point, with the ground speed
   varying in wind, which ICLGL (eq. 21) leaves out. Closing on the course, not
   the yaw, keeps sideslip and yaw oscillation out of the loop (below 1 m/s of
   ground speed the air heading is used instead).
4. **No steady offset.** An aircraft that turns less than ``g tan(bank) / V``
   implies, or a wind estimate that is off, leaves a steady heading error and
   so a steady ``d``. ``I`` integrates it, ``I' = d / T_i``, bounded at
   ``integral_limit_m``, only within ``integral_band_m`` of the circle and only
   while the demand is inside the bank limit (conditional integration: no
   wind-up); outside the band it decays with ``T_i``.
5. **Bank feasibility.** When the peak demand round the circle,
   ``(Va + |w - v_t|)^2 / R + V_t |omega_t|``, exceeds ``bank_margin`` of the bank
   limit (:mod:`companion.core.guidance.feasibility`), the output says so
   (``limited``) and ``degrade`` chooses: ``"saturate"`` keeps ``R`` and flies
   the limit through the arc that needs more; ``"radius"`` flies the smallest
   circle that fits, ``R_c >= R``, moved towards at ``radius_rate_m_s`` (so the
   estimate's noise does not make it jitter), reported as ``radius_cmd_m``.
6. **The target flown about** follows the given estimate with short time
   constants, moved between steps along its own motion (:func:`follow_target`),
   so the jitter of a filter's updates is low-passed before the heading loop.

State carried between steps (:class:`McgMemory`): ``I``, ``R_c`` and the target
flown about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from companion.core.geometry import GRAVITY_M_S2, wrap_angle
from companion.core.guidance.feasibility import orbit_feasibility
from companion.core.guidance.kinematics import (
    OrbitDirection,
    OwnKinematics,
    TargetKinematics,
    orbit_sign,
)

Degrade = Literal["saturate", "radius"]

# Central-difference step of chi_d', s of relative motion (as LVFG's).
_RATE_STEP_S = 0.05
# Rounding of the path angle's corners (where the near-circle law meets the tangent
# line, and at the outward floor), rad.
_BLEND_RAD = 0.05
# The turn-ratio estimate: its prior's weight (rad^2/s^2 * s: about 1.3 s of a 0.125 rad/s
# orbit), and where it takes evidence.
_RATIO_PRIOR = 0.02
_RATIO_MAX_STEP_S = 0.5
_RATIO_MIN_GROUNDSPEED_M_S = 5.0
_RATIO_MIN_TURN_RAD_S = 0.03
# Below this ground speed the course is noise: the loop closes on the air heading.
_MIN_GROUNDSPEED_M_S = 1.0
# Floor of cos(crab) (a crab beyond ~73 deg is a wind close to the airspeed).
_MIN_CRAB_COS = 0.3


@dataclass(frozen=True, slots=True)
class McgGains:
    """MCG gains (module docstring).

    radius_m: wanted standoff radius R, m, > 0.
    direction: "cw" or "ccw".
    approach_length_m: L of ``g = atan(d / L)``, m, > 0: the distance over which
        the path bends onto the circle (smaller is stiffer and noisier).
    course_gain_1_s: k of the course loop, 1/s, > 0.
    integral_time_s: T_i of the radial integral, s, > 0 (inf: no integral).
    integral_limit_m: |I| bound, m, >= 0.
    integral_band_m: |d| within which I integrates, m, > 0.
    max_outward_rad: the steepest outward path inside the circle, in (0, pi/2].
    bank_margin: the fraction of the bank limit the circle may need at its
        peak, the rest left to the feedback, in (0, 1].
    radius_rate_m_s: how fast the flown radius follows the feasible one, m/s, > 0.
    degrade: what a circle beyond the bank limit gets: "saturate" keeps the
        wanted radius and flies the limit through the arc that needs more (an
        outward excursion there, reported as ``limited``); "radius" flies the
        smallest circle that fits all round (a steady, larger standoff).
    target_position_time_constant_s, target_velocity_time_constant_s: the time
        constants with which the target the law flies about follows the estimate
        given (0: it is flown as given), s, >= 0.
    target_reset_m: a given target this far from the followed one's prediction
        (a new track) is taken at once, m, > 0.
    target_accel_feedforward: also differentiate psi_d along the target's
        acceleration omega_t x v_t (off by default: an estimated turn rate is
        noisy enough to cost more than it brings, measured on paper-5.3).
    turn_ratio_time_s: the memory of the achieved-turn-per-bank estimate, s (0: not
        estimated, the command assumes the coordinated turn).
    turn_ratio_min, turn_ratio_max: its bounds.
    min_range_fraction: floor of r / R in (0, 1).
    """

    radius_m: float = 200.0
    direction: OrbitDirection = "cw"
    approach_length_m: float = 45.0
    course_gain_1_s: float = 1.0
    integral_time_s: float = 30.0
    integral_limit_m: float = 20.0
    integral_band_m: float = 20.0
    max_outward_rad: float = math.radians(60.0)
    bank_margin: float = 0.9
    radius_rate_m_s: float = 5.0
    degrade: Degrade = "saturate"
    target_position_time_constant_s: float = 0.3
    target_velocity_time_constant_s: float = 0.6
    target_reset_m: float = 50.0
    target_accel_feedforward: bool = False
    turn_ratio_time_s: float = 20.0
    turn_ratio_min: float = 0.5
    turn_ratio_max: float = 1.5
    min_range_fraction: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("radius_m", "approach_length_m", "course_gain_1_s", "integral_band_m",
                     "radius_rate_m_s", "target_reset_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} {v} must be finite and > 0")
        if not self.integral_time_s > 0.0:
            raise ValueError(f"integral_time_s {self.integral_time_s} must be > 0 (inf: off)")
        if not (math.isfinite(self.integral_limit_m) and self.integral_limit_m >= 0.0):
            raise ValueError(f"integral_limit_m {self.integral_limit_m} must be finite, >= 0")
        if not 0.0 < self.turn_ratio_min <= 1.0 <= self.turn_ratio_max <= 3.0:
            raise ValueError("need 0 < turn_ratio_min <= 1 <= turn_ratio_max <= 3")
        for name in ("target_position_time_constant_s", "target_velocity_time_constant_s",
                     "turn_ratio_time_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} {v} must be finite and >= 0")
        if not 0.0 < self.max_outward_rad <= 0.5 * math.pi:
            raise ValueError("max_outward_rad must be in (0, pi/2]")
        if not 0.0 < self.bank_margin <= 1.0:
            raise ValueError("bank_margin must be in (0, 1]")
        if not 0.0 < self.min_range_fraction < 1.0:
            raise ValueError("min_range_fraction must be in (0, 1)")
        orbit_sign(self.direction)
        if self.degrade not in ("saturate", "radius"):
            raise ValueError(f"degrade {self.degrade!r} must be 'saturate' or 'radius'")


@dataclass(frozen=True, slots=True)
class McgMemory:
    """What one MCG step hands to the next: the integral (m), the flown radius (m) and
    the target flown about (None: not yet; it starts at the given one)."""

    integral_m: float = 0.0
    radius_cmd_m: float = math.nan  # NaN: not flown yet (starts at the feasible radius)
    target: TargetKinematics | None = None
    limited: bool = False  # the last step's circle needed more than bank_margin of the limit
    turn: TurnRatio = field(default_factory=lambda: TurnRatio())


@dataclass(frozen=True, slots=True)
class TurnRatio:
    """The achieved turn per bank, ``eta`` in ``chi' = eta g tan(bank) cos(crab) / Vg``,
    by exponentially forgotten least squares of the measured course rate on the one
    the bank flown implies (docs/guidance.md, "MCG (moving-circle guidance)", 4).

    ``xy`` and ``xx`` are the forgotten sums of (implied * measured) and implied^2
    (rad^2/s^2 * s); ``course_rad`` and ``roll_rad`` the last step's (NaN: none).
    """

    xy: float = 0.0
    xx: float = 0.0
    course_rad: float = math.nan
    roll_rad: float = math.nan

    def ratio(self, gains: McgGains) -> float:
        """The estimate, pulled towards 1 by a prior worth ``_RATIO_PRIOR`` and bounded."""
        if gains.turn_ratio_time_s <= 0.0:
            return 1.0
        eta = (self.xy + _RATIO_PRIOR) / (self.xx + _RATIO_PRIOR)
        return min(max(eta, gains.turn_ratio_min), gains.turn_ratio_max)

    def update(self, own: OwnKinematics, roll_rad: float, wind: tuple[float, float],
               dt_s: float, gains: McgGains) -> TurnRatio:
        """One step's evidence: the course turned since the last step against the turn
        the mean bank over it implies; only while turning, at speed, over a short step."""
        course = own.course_rad
        if not (math.isfinite(roll_rad) and abs(roll_rad) < 1.4):
            return TurnRatio(self.xy, self.xx, course, math.nan)
        xy, xx = self.xy, self.xx
        vg = own.groundspeed_m_s
        if (gains.turn_ratio_time_s > 0.0 and math.isfinite(self.course_rad)
                and math.isfinite(self.roll_rad) and math.isfinite(dt_s)
                and 0.0 < dt_s <= _RATIO_MAX_STEP_S and vg >= _RATIO_MIN_GROUNDSPEED_M_S):
            crab_cos = max(math.cos(own.air_heading_rad(wind) - course), _MIN_CRAB_COS)
            implied = (GRAVITY_M_S2 * math.tan(0.5 * (roll_rad + self.roll_rad)) * crab_cos
                       / vg)
            if abs(implied) >= _RATIO_MIN_TURN_RAD_S:
                measured = wrap_angle(course - self.course_rad) / dt_s
                forget = math.exp(-dt_s / gains.turn_ratio_time_s)
                xy = forget * xy + implied * measured * dt_s
                xx = forget * xx + implied * implied * dt_s
        return TurnRatio(xy, xx, course, roll_rad)


def follow_target(previous: TargetKinematics | None, given: TargetKinematics, dt_s: float,
                  gains: McgGains) -> TargetKinematics:
    """The target the law flies about: ``previous`` moved ``dt_s`` along its own motion
    (position by its velocity, velocity turned at the given turn rate), then pulled
    towards ``given`` with the gains' time constants.

    A constant-velocity or steadily turning target is followed without lag; the
    jitter a filter's updates put on its estimate is low-passed before it reaches
    the heading loop (docs/guidance.md, "MCG (moving-circle guidance)", 6).
    """
    if previous is None or not (math.isfinite(dt_s) and dt_s > 0.0):
        return given if previous is None else previous
    w = given.turn_rate_rad_s
    cw, sw = math.cos(w * dt_s), math.sin(w * dt_s)
    vn0, ve0 = previous.vel_north_m_s, previous.vel_east_m_s
    # Turning clockwise (w > 0) rotates (vn, ve) towards east.
    vn, ve = vn0 * cw - ve0 * sw, vn0 * sw + ve0 * cw
    n = previous.north_m + 0.5 * (vn0 + vn) * dt_s
    e = previous.east_m + 0.5 * (ve0 + ve) * dt_s
    if math.hypot(given.north_m - n, given.east_m - e) > gains.target_reset_m:
        return given
    tp, tv = gains.target_position_time_constant_s, gains.target_velocity_time_constant_s
    kp = 1.0 - math.exp(-dt_s / tp) if tp > 0.0 else 1.0
    kv = 1.0 - math.exp(-dt_s / tv) if tv > 0.0 else 1.0
    return TargetKinematics(n + kp * (given.north_m - n), e + kp * (given.east_m - e),
                            vn + kv * (given.vel_north_m_s - vn),
                            ve + kv * (given.vel_east_m_s - ve), w)


@dataclass(frozen=True, slots=True)
class McgOutput:
    """MCG result before limits."""

    lateral_accel_m_s2: float
    range_m: float
    radial_error_m: float  # r - R, against the wanted radius
    radius_cmd_m: float  # R_c, the radius flown (> R when the bank limit needs it)
    limited: bool  # the wanted circle needs more than bank_margin of the bank limit
    outrun: bool  # |w - v_t| >= Va: no heading makes the wanted relative motion
    heading_cmd_rad: float  # psi_d, the air heading that flies the path
    course_cmd_rad: float  # chi_d, the ground course of the path
    course_cmd_rate_rad_s: float
    integral_m: float
    memory: McgMemory
    turn_ratio: float = 1.0  # the achieved turn per bank estimated (the command divided by it)


def _soft_min(a: float, b: float, scale: float) -> float:
    """min(a, b) with the corner rounded over ``scale`` (within 0.7 scale of the min,
    and smooth: a corner in g would be a step in its rate, the feed-forward)."""
    if scale <= 0.0:
        return min(a, b)
    return min(a, b) - scale * math.log1p(math.exp(-abs(a - b) / scale))


def _path_angle_rad(r: float, d_eff: float, radius_m: float, gains: McgGains) -> float:
    """g: the angle of the wanted relative velocity inward from the tangent."""
    g = math.atan(d_eff / gains.approach_length_m)
    # The integral moves the circle aimed at to R - I (so d_eff = r - (R - I)); the
    # tangent line is to that circle, so both vanish together and g has no corner there.
    aimed_m = max(radius_m - (d_eff - (r - radius_m)), 0.5 * radius_m)
    if r > aimed_m:  # the tangent line: straight onto the circle
        # The rounding fades out towards the circle, where both are 0 (so g is
        # continuous across r = R - I, where this branch begins).
        scale = _BLEND_RAD * min(1.0, (r - aimed_m) / gains.approach_length_m)
        g = _soft_min(g, math.acos(aimed_m / r), scale)
    return -_soft_min(-g, gains.max_outward_rad, _BLEND_RAD)


def _heading_cmd(rel_n: float, rel_e: float, v_t: tuple[float, float],
                 wind: tuple[float, float], va: float, radius_m: float, integral_m: float,
                 sign: float, gains: McgGains) -> tuple[float, float, bool]:
    """(psi_d, chi_d, outrun) at a relative position for a target velocity: the air
    heading and the ground course that fly the path (module docstring 1-2)."""
    r = math.hypot(rel_n, rel_e)
    lam = math.atan2(rel_e, rel_n)
    g = _path_angle_rad(r, r - radius_m + integral_m, radius_m, gains)
    # u = cos g e_t - sin g e_r; e_r = (cos lam, sin lam); e_t = sign * (-sin lam, cos lam).
    cl, sl = math.cos(lam), math.sin(lam)
    cg, sg = math.cos(g), math.sin(g)
    un = -sign * sl * cg - cl * sg
    ue = sign * cl * cg - sl * sg
    # Relative velocity s u = v_a - c_eff with c_eff = w - v_t; |v_a| = va.
    cn, ce = wind[0] - v_t[0], wind[1] - v_t[1]
    uc = un * cn + ue * ce
    disc = uc * uc - (cn * cn + ce * ce) + va * va
    if disc >= 0.0:
        s = uc + math.sqrt(disc)
        if s > 0.0:
            return (math.atan2(s * ue - ce, s * un - cn),
                    math.atan2(s * ue + v_t[1], s * un + v_t[0]), False)
    # Outrun: the relative velocities the airspeed reaches form a cone about c_eff of
    # half-angle asin(va / |c_eff|); fly its edge nearest u.
    c = math.hypot(cn, ce)
    half = math.asin(min(va / c, 1.0)) if c > 0.0 else math.pi
    side = 1.0 if (cn * ue - ce * un) >= 0.0 else -1.0  # u left or right of c_eff
    beta = math.atan2(ce, cn) + side * half
    mag = math.sqrt(max(c * c - va * va, 0.0))
    rn, re = mag * math.cos(beta), mag * math.sin(beta)
    return math.atan2(re - ce, rn - cn), math.atan2(re + v_t[1], rn + v_t[0]), True


def _target_radius_m(target: TargetKinematics, wind: tuple[float, float], va: float,
                     bank_limit_rad: float, gains: McgGains) -> tuple[float, bool]:
    """The smallest feasible radius not below R, and whether R itself is limited."""
    c = math.hypot(wind[0] - target.vel_north_m_s, wind[1] - target.vel_east_m_s)
    f = orbit_feasibility(va, gains.radius_m, c, bank_limit_rad,
                          target.speed_m_s * abs(target.turn_rate_rad_s), gains.bank_margin)
    if f.feasible:
        return gains.radius_m, False
    if gains.degrade == "saturate":
        return gains.radius_m, True
    # No radius fits (outrun, or the target's own turn takes the margin): keep R.
    return (f.min_radius_m if math.isfinite(f.min_radius_m) else gains.radius_m), True


def mcg(own: OwnKinematics, target: TargetKinematics, wind_ne_m_s: tuple[float, float],
        gains: McgGains, bank_limit_rad: float, dt_s: float,
        memory: McgMemory | None = None, roll_rad: float = math.nan) -> McgOutput:
    """One MCG step: lateral acceleration (m/s^2, + right) and the memory for the next.

    ``bank_limit_rad`` is the command's bank limit (feasibility, anti-windup);
    ``dt_s`` the time since the previous step (non-finite or <= 0: the memory holds);
    ``roll_rad`` the bank flown now (the turn-ratio estimate; NaN: none taken).
    The acceleration returned is the one to *command*: the wanted one divided by
    the estimated turn ratio.
    """
    memory = memory if memory is not None else McgMemory()
    target = follow_target(memory.target, target, dt_s, gains)
    sign = orbit_sign(gains.direction)
    va = max(own.airspeed_m_s, 1.0)
    wind = (float(wind_ne_m_s[0]), float(wind_ne_m_s[1]))
    step_ok = math.isfinite(dt_s) and dt_s > 0.0
    turn = memory.turn.update(own, roll_rad, wind, dt_s, gains)
    eta = turn.ratio(gains)
    # The bank limit as the turn it gives: atan(eta tan(limit)) of a coordinated turn.
    turn_limit_rad = math.atan(eta * math.tan(bank_limit_rad))
    # The flown radius, rate-limited towards the feasible one.
    wanted_r, limited = _target_radius_m(target, wind, va, turn_limit_rad, gains)
    r_cmd = memory.radius_cmd_m
    if not math.isfinite(r_cmd):
        r_cmd = wanted_r
    elif step_ok:
        step = gains.radius_rate_m_s * dt_s
        r_cmd = min(max(wanted_r, r_cmd - step), r_cmd + step)
    rel_n = own.north_m - target.north_m
    rel_e = own.east_m - target.east_m
    r = math.hypot(rel_n, rel_e)
    floor_m = gains.min_range_fraction * gains.radius_m
    if r < floor_m:  # undefined at the centre: on the floor circle along the bearing
        lam = math.atan2(rel_e, rel_n)
        rel_n, rel_e = floor_m * math.cos(lam), floor_m * math.sin(lam)
    integral = memory.integral_m
    v_t = (target.vel_north_m_s, target.vel_east_m_s)
    psi_d, chi_d, outrun = _heading_cmd(rel_n, rel_e, v_t, wind, va, r_cmd, integral, sign,
                                        gains)
    # psi_d' along the relative motion and the target's acceleration.
    h = _RATE_STEP_S
    vrn, vre = own.vel_north_m_s - v_t[0], own.vel_east_m_s - v_t[1]
    an, ae = target.normal_accel_ne_m_s2() if gains.target_accel_feedforward else (0.0, 0.0)
    _, ahead, _ = _heading_cmd(rel_n + vrn * h, rel_e + vre * h, (v_t[0] + an * h, v_t[1] + ae * h),
                            wind, va, r_cmd, integral, sign, gains)
    _, behind, _ = _heading_cmd(rel_n - vrn * h, rel_e - vre * h,
                             (v_t[0] - an * h, v_t[1] - ae * h), wind, va, r_cmd, integral,
                             sign, gains)
    chi_d_rate = wrap_angle(ahead - behind) / (2.0 * h)
    vg = own.groundspeed_m_s
    # The course loop: chi' = Va psi' cos(psi - chi) / Vg, so the lateral acceleration
    # (Va psi') that turns the course at chi_d' + k (chi_d - chi) is that times
    # Vg / cos(crab), the crab taken where the law wants to be (psi_d - chi_d).
    chi_rate_wanted = gains.course_gain_1_s * wrap_angle(chi_d - own.course_rad) + chi_d_rate
    crab_cos = max(math.cos(psi_d - chi_d), _MIN_CRAB_COS)
    if vg >= _MIN_GROUNDSPEED_M_S:
        accel = vg * chi_rate_wanted / crab_cos
    else:  # no course to speak of: the air heading instead
        psi = own.air_heading_rad(wind)
        accel = va * (gains.course_gain_1_s * wrap_angle(psi_d - psi) + chi_d_rate)
    accel /= eta  # what to command so that the aircraft turns as wanted
    # The integral, after the command it shaped (conditional integration).
    d = r - r_cmd
    if step_ok and math.isfinite(gains.integral_time_s):
        inside_limit = abs(accel) < GRAVITY_M_S2 * math.tan(bank_limit_rad)
        if abs(d) < gains.integral_band_m:
            if inside_limit:
                integral += d * dt_s / gains.integral_time_s
        else:
            integral *= math.exp(-dt_s / gains.integral_time_s)
        integral = min(max(integral, -gains.integral_limit_m), gains.integral_limit_m)
    return McgOutput(
        lateral_accel_m_s2=accel,
        range_m=r,
        radial_error_m=r - gains.radius_m,
        radius_cmd_m=r_cmd,
        limited=limited,
        outrun=outrun,
        heading_cmd_rad=psi_d,
        course_cmd_rad=chi_d,
        course_cmd_rate_rad_s=chi_d_rate,
        integral_m=integral,
        memory=McgMemory(integral, r_cmd, target, limited, turn),
        turn_ratio=eta,
    )
