"""Lyapunov vector-field guidance (LVFG), Frew, Lawrence & Morris, JGCD 31(2), 2008.

Frame: local NED, angles from north clockwise, lateral acceleration positive to
the right. With (n, e) the position relative to the target and rd = R, the
clockwise field is (docs/guidance.md, "LVFG (Lyapunov vector field)")

    f = -V0 / (r (r^2 + rd^2)) [n (r^2 - rd^2) + 2 r rd e,  e (r^2 - rd^2) - 2 r rd n]

with |f| = V0; the counter-clockwise field negates the 2 r rd terms. Moving
target and wind (Frew et al. sec. III.B): the desired ground velocity is
``u = alpha f_hat + v_t`` with alpha such that |u - w| = Va, i.e.
``alpha = -f_hat.c + sqrt((f_hat.c)^2 - |c|^2 + Va^2)``, c = v_t - w, and the
heading command is the course of ``u - w``. A heading-rate loop closes it:
``omega = -k_psi wrap(psi - psi_d) + psi_d'``, ``a = Va omega``; psi_d' is the
rate of the command along the present relative motion (a central difference of
the field, the field being smooth away from r = 0).

Guards: r floored at ``min_range_fraction * R`` (the field is undefined at the
centre); a negative discriminant (|c| > Va, the target or wind outruns the
aircraft) gives alpha from a zero square root, i.e. the best the airspeed can do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.core.geometry import wrap_angle
from companion.core.guidance.kinematics import (
    OrbitDirection,
    OwnKinematics,
    TargetKinematics,
    orbit_sign,
    relative_motion,
)

# Central-difference step of the field rate, s of relative motion: small against
# R / V (about 8 s here), large against float round-off.
_RATE_STEP_S = 0.05


@dataclass(frozen=True, slots=True)
class LvfgGains:
    """LVFG gains.

    radius_m: standoff radius rd, m, > 0.
    heading_gain_1_s: k_psi of the heading-rate loop, 1/s, > 0.
    direction: "cw" or "ccw".
    min_range_fraction: floor of r / R in (0, 1).
    """

    radius_m: float = 200.0
    heading_gain_1_s: float = 1.0
    direction: OrbitDirection = "cw"
    min_range_fraction: float = 1e-3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m {self.radius_m} must be finite and > 0")
        if not (math.isfinite(self.heading_gain_1_s) and self.heading_gain_1_s > 0.0):
            raise ValueError("heading_gain_1_s must be finite and > 0")
        orbit_sign(self.direction)
        if not 0.0 < self.min_range_fraction < 1.0:
            raise ValueError("min_range_fraction must be in (0, 1)")


@dataclass(frozen=True, slots=True)
class LvfgOutput:
    """LVFG result before limits."""

    lateral_accel_m_s2: float
    range_m: float
    radial_error_m: float
    heading_cmd_rad: float
    heading_cmd_rate_rad_s: float
    heading_rate_cmd_rad_s: float


def lvfg_field_unit(rel_north_m: float, rel_east_m: float, radius_m: float,
                    sign: float) -> tuple[float, float]:
    """Unit Lyapunov vector field f / V0 at the relative position (sign +1 = cw)."""
    # The field is singular at the centre only; callers floor r, this floor only
    # keeps the arithmetic finite for the difference points around it.
    r = max(math.hypot(rel_north_m, rel_east_m), 1e-9)
    r2, rd2 = r * r, radius_m * radius_m
    scale = -1.0 / (r * (r2 + rd2))
    fn = scale * (rel_north_m * (r2 - rd2) + sign * 2.0 * r * radius_m * rel_east_m)
    fe = scale * (rel_east_m * (r2 - rd2) - sign * 2.0 * r * radius_m * rel_north_m)
    return fn, fe


def lvfg_heading_cmd(rel_north_m: float, rel_east_m: float, target: TargetKinematics,
                     wind_ne_m_s: tuple[float, float], airspeed_m_s: float,
                     radius_m: float, sign: float) -> float:
    """Air heading that makes the ground velocity alpha f_hat + v_t with |u - w| = Va."""
    fn, fe = lvfg_field_unit(rel_north_m, rel_east_m, radius_m, sign)
    cn = target.vel_north_m_s - wind_ne_m_s[0]
    ce = target.vel_east_m_s - wind_ne_m_s[1]
    fc = fn * cn + fe * ce
    disc = fc * fc - (cn * cn + ce * ce) + airspeed_m_s * airspeed_m_s
    alpha = -fc + math.sqrt(max(disc, 0.0))
    return math.atan2(alpha * fe + ce, alpha * fn + cn)


def lvfg(own: OwnKinematics, target: TargetKinematics, wind_ne_m_s: tuple[float, float],
         gains: LvfgGains) -> LvfgOutput:
    """LVFG heading command, closed by the heading-rate loop, as a lateral acceleration."""
    sign = orbit_sign(gains.direction)
    rel = relative_motion(own, target)
    floor_m = gains.min_range_fraction * gains.radius_m
    dn = own.north_m - target.north_m
    de = own.east_m - target.east_m
    if rel.range_m < floor_m:
        # Undefined at the centre: evaluate on the floor circle along the bearing.
        lam = rel.bearing_from_target_rad
        dn, de = floor_m * math.cos(lam), floor_m * math.sin(lam)
    va = own.airspeed_m_s
    psi_d = lvfg_heading_cmd(dn, de, target, wind_ne_m_s, va, gains.radius_m, sign)
    h = _RATE_STEP_S
    vrn, vre = rel.rel_vel_north_m_s, rel.rel_vel_east_m_s
    ahead = lvfg_heading_cmd(dn + vrn * h, de + vre * h, target, wind_ne_m_s, va,
                             gains.radius_m, sign)
    behind = lvfg_heading_cmd(dn - vrn * h, de - vre * h, target, wind_ne_m_s, va,
                              gains.radius_m, sign)
    psi_d_rate = wrap_angle(ahead - behind) / (2.0 * h)
    psi = own.air_heading_rad(wind_ne_m_s)
    omega = -gains.heading_gain_1_s * wrap_angle(psi - psi_d) + psi_d_rate
    return LvfgOutput(
        lateral_accel_m_s2=va * omega,
        range_m=rel.range_m,
        radial_error_m=rel.range_m - gains.radius_m,
        heading_cmd_rad=psi_d,
        heading_cmd_rate_rad_s=psi_d_rate,
        heading_rate_cmd_rad_s=omega,
    )
