"""Improved Coordinated Lateral Guidance Law (ICLGL), paper section 4, eqs. 16-21.

Frame: local NED, angles from north clockwise; lateral acceleration ``a`` is
positive to the right. The law as printed (eq. 21) orbits clockwise in this
frame; the counter-clockwise orbit is its mirror image (negate chi and a).

Moving target (eqs. 17-18, docs/guidance.md, "ICLGL"): the same law runs on the relative
motion (v_r = v - v_t, chi_r from the course psi_r of v_r), giving a_r; the
normal component of dv_r/dt is ``a cos(psi - psi_r)`` (psi the air heading,
which equals the course without wind), hence ``a = a_r / cos(psi - psi_r)``.
The paper prints psi^t in that denominator; the derivation gives psi_r. When
the airspeed changes (a coordination law flying speed), its acceleration V'
along the heading adds ``V' sin(psi - psi_r)`` normal to v_r, subtracted from
the numerator as well (zero at constant airspeed). A
turning target adds its own normal acceleration ``V_t omega_t``; optionally it
is fed forward (the paper does not): ``a = (a_r + V_t omega_t cos(psi_t - psi_r)) /
cos(psi - psi_r)``.

Inside the circle (d < 0) eq. 21 has no distance stiffness on the tangent
(its d term is ``-k (V/R)^2 d sin chi``, zero at chi = 0): linearised, d obeys
``d'' + eps k (V/r) d' + (V/R)^2 d = 0``, heavily overdamped, with a slow time
constant of about ``eps k R / V`` (80 s at R = 200 m, V = 25 m/s, eps k = 10),
against the stiff ``(2k + 1) (V/R)^2`` outside. Measured consequences: slow
recovery from inside, and an inward bias when the target estimate is noisy
(the kink at d = 0 rectifies the noise). ``inside="symmetric"`` adds the
mirror of the outside term over the forward half,
``+2 k (V/R)^2 d (1 - sin chi) max(cos chi, 0)`` (zero flying straight out, as
the outside one is zero flying straight in; zero for |chi| >= pi/2, where the
paper's law turns the UAV round; continuous in d and chi), which gives the
inside the outside's stiffness (2k + 1)(V/R)^2. It is this project's variant,
not the paper's, and the paper's Lyapunov proof does not cover it: an option,
measured, with the paper's law the default.

Guards (all documented limits of the geometry, not tuning):
- r -> 0: the bearing from the target is undefined and R/r diverges; r is
  floored at ``min_range_fraction * R`` inside the law.
- V_r -> 0: a_r ~ V_r^2 -> 0; psi_r = atan2(0, 0) = 0 is harmless.
- cos(psi - psi_r) -> 0 or < 0 (target or wind faster than the aircraft): the
  relative velocity can no longer be turned by own lateral acceleration; the
  denominator is floored at ``min_cos_correction`` (sign of a_r kept) and the
  command limiter bounds the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from companion.core.guidance.kinematics import (
    OrbitDirection,
    OwnKinematics,
    TargetKinematics,
    orbit_sign,
    relative_motion,
    side_bearing_rad,
)

InsideBranch = Literal["paper", "symmetric"]


@dataclass(frozen=True, slots=True)
class IclglGains:
    """ICLGL gains (paper eq. 21).

    radius_m: standoff radius R, m, > 0.
    eps: side-bearing gain epsilon, > 0 (paper: 0.5, 1.0, 1.5).
    k: gain k, > 0 (paper: 10); Lemma 1-2 need eps * k > 1.
    direction: "cw" or "ccw" orbit.
    turn_feedforward: subtract the target's normal acceleration V_t omega_t.
    min_cos_correction: floor of cos(psi - psi_r) in (0, 1].
    min_range_fraction: floor of r / R in (0, 1).
    inside: "paper" (eq. 21) or "symmetric" (the d < 0 distance term mirrored
        from the d >= 0 one; not in the paper, no proof, measured only).
    """

    radius_m: float = 200.0
    eps: float = 1.0
    k: float = 10.0
    direction: OrbitDirection = "cw"
    turn_feedforward: bool = False
    min_cos_correction: float = 0.2
    min_range_fraction: float = 1e-3
    inside: InsideBranch = "paper"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m {self.radius_m} must be finite and > 0")
        if self.inside not in ("paper", "symmetric"):
            raise ValueError(f"inside {self.inside!r} must be 'paper' or 'symmetric'")
        if not (math.isfinite(self.eps) and self.eps > 0.0):
            raise ValueError(f"eps {self.eps} must be finite and > 0")
        if not (math.isfinite(self.k) and self.k > 0.0):
            raise ValueError(f"k {self.k} must be finite and > 0")
        if not self.eps * self.k > 1.0:
            raise ValueError(f"eps * k = {self.eps * self.k} must be > 1 (paper Lemma 1)")
        orbit_sign(self.direction)
        if not 0.0 < self.min_cos_correction <= 1.0:
            raise ValueError("min_cos_correction must be in (0, 1]")
        if not 0.0 < self.min_range_fraction < 1.0:
            raise ValueError("min_range_fraction must be in (0, 1)")


@dataclass(frozen=True, slots=True)
class IclglOutput:
    """ICLGL result before limits."""

    lateral_accel_m_s2: float
    range_m: float
    radial_error_m: float  # d = r - R
    side_bearing_rad: float  # chi_r, in the orbit's own (mirrored for ccw) sense
    rel_speed_m_s: float
    rel_course_rad: float
    relative_accel_m_s2: float  # a_r, the law on the relative motion (signed as a)
    cos_correction: float  # cos(psi - psi_r) after its floor


def iclgl_accel_cw(speed_m_s: float, chi_rad: float, range_m: float, radius_m: float,
                   eps: float, k: float, inside: InsideBranch = "paper") -> float:
    """Eq. 21 for a clockwise orbit: lateral acceleration (m/s^2) from (V, chi, r).

    ``inside="symmetric"`` adds to the d < 0 branch the mirror of the d >= 0
    distance term over the forward half, ``2 k (V/R)^2 d (1 - sin chi) max(cos chi, 0)``
    (not the paper's; see the module docstring).
    """
    d = range_m - radius_m
    v_over_r = speed_m_s / radius_m
    # Products, not ** (which raises OverflowError on floats instead of giving inf).
    v_over_r_sq = v_over_r * v_over_r
    s = math.sin(chi_rad)
    if d >= 0.0:
        return speed_m_s * v_over_r * (1.0 + eps * k * s) + 2.0 * k * v_over_r_sq * d * (1.0 + s)
    paper = speed_m_s * v_over_r * (1.0 + eps * k * (radius_m / range_m) * s) \
        - k * v_over_r_sq * d * s
    if inside == "symmetric":
        # Only over the forward half (|chi| < pi/2, going the right way round):
        # flying the wrong way the paper's law is left alone, so its escape from
        # |chi| > pi/2 (Lemma 1) is untouched; a mirrored term acting there too
        # was measured to lock a UAV into a tight wrong-way circle near the target.
        return paper + 2.0 * k * v_over_r_sq * d * (1.0 - s) * max(math.cos(chi_rad), 0.0)
    return paper


def iclgl(own: OwnKinematics, target: TargetKinematics, wind_ne_m_s: tuple[float, float],
          gains: IclglGains) -> IclglOutput:
    """ICLGL on the motion relative to the target (eqs. 17-18 with psi_r; static if v_t = 0)."""
    sign = orbit_sign(gains.direction)
    rel = relative_motion(own, target)
    range_m = max(rel.range_m, gains.min_range_fraction * gains.radius_m)
    psi_r = rel.rel_course_rad
    v_r = rel.rel_speed_m_s
    chi_r = side_bearing_rad(rel.bearing_from_target_rad, psi_r, sign)
    a_r = sign * iclgl_accel_cw(v_r, chi_r, range_m, gains.radius_m, gains.eps, gains.k,
                                gains.inside)
    numerator = a_r
    if gains.turn_feedforward:
        # The target's own normal acceleration, projected on the right normal of v_r.
        an, ae = target.normal_accel_ne_m_s2()
        numerator += -an * math.sin(psi_r) + ae * math.cos(psi_r)
    psi = own.air_heading_rad(wind_ne_m_s)
    # An airspeed change accelerates along the heading, which has a component
    # V' sin(psi - psi_r) normal to v_r: take it out too (zero at constant speed).
    numerator -= own.airspeed_rate_m_s2 * math.sin(psi - psi_r)
    cos_c = max(math.cos(psi - psi_r), gains.min_cos_correction)
    return IclglOutput(
        lateral_accel_m_s2=numerator / cos_c,
        range_m=rel.range_m,
        radial_error_m=rel.range_m - gains.radius_m,
        side_bearing_rad=chi_r,
        rel_speed_m_s=v_r,
        rel_course_rad=psi_r,
        relative_accel_m_s2=a_r,
        cos_correction=cos_c,
    )
