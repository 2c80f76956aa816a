"""ArduPlane's L1 loiter (``AP_L1_Control::update_loiter``), re-centred on the target.

The reference-point guidance of Park, Deyst & How (AIAA 2004-4900) as ArduPilot
flies it: an L1 "capture" law towards the centre while outside the circle, and
a PD-plus-centripetal "circle" law, with a seamless switch where the two
commands cross. Re-centring the loiter on the target's current position each
tick is what an ArduPlane user gets without this project: it uses the
aircraft's ground velocity, not the velocity relative to the target, which is
why it cannot hold the radius around a moving target.

Frame: local NED (x = north, y = east, as ArduPilot's NE vectors), ``a % b`` is
the 2-D cross product ``a_n b_e - a_e b_n``; positive lateral acceleration turns
right; ``direction`` "cw" is ArduPilot's loiter_direction = +1.

Faithful details kept: groundspeed floored at 1 m/s, L1 distance
``damping * period * V / pi``, the unit vector fallback near the centre, Nu
limited to +-pi/2, the PD clamp when flying the wrong way, the centripetal
term's radius floor ``max(R/2, r)``, and ``_prevent_indecision`` (which needs
the previous Nu: it is an input here and an output of the call). Left out: the
EAS2TAS radius scaling (1 at low altitude; LIM_BANK defaults to 0) and the
reached-target bookkeeping (reporting only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from companion.core.geometry import wrap_angle
from companion.core.guidance.kinematics import (
    OrbitDirection,
    OwnKinematics,
    TargetKinematics,
    orbit_sign,
)

_NU_INDECISION_RAD = 0.9 * math.pi
_INDECISION_BEARING_RAD = math.radians(120.0)


@dataclass(frozen=True, slots=True)
class L1LoiterGains:
    """NAVL1_* parameters (ArduPlane metadata ranges) and the loiter circle.

    radius_m: loiter radius, m, > 0.
    period_s: NAVL1_PERIOD, s, in [1, 60] (default 17).
    damping: NAVL1_DAMPING, in [0.6, 1.0] (default 0.75).
    direction: "cw" (loiter_direction +1) or "ccw" (-1).
    """

    radius_m: float = 200.0
    period_s: float = 17.0
    damping: float = 0.75
    direction: OrbitDirection = "cw"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m {self.radius_m} must be finite and > 0")
        if not 1.0 <= self.period_s <= 60.0:
            raise ValueError(f"period_s {self.period_s} not in [1, 60]")
        if not 0.6 <= self.damping <= 1.0:
            raise ValueError(f"damping {self.damping} not in [0.6, 1.0]")
        orbit_sign(self.direction)


@dataclass(frozen=True, slots=True)
class L1Output:
    """L1 loiter result before limits; feed ``nu_rad`` back as ``last_nu_rad``."""

    lateral_accel_m_s2: float
    range_m: float
    radial_error_m: float
    nu_rad: float
    l1_distance_m: float
    mode: Literal["capture", "circle"]


def _cross(an: float, ae: float, bn: float, be: float) -> float:
    return an * be - ae * bn


def _prevent_indecision(nu: float, last_nu: float, target_bearing: float, yaw: float) -> float:
    """Keep the previous turn sign when pointing away from the centre and Nu flips."""
    if (abs(nu) > _NU_INDECISION_RAD and abs(last_nu) > _NU_INDECISION_RAD
            and abs(wrap_angle(target_bearing - yaw)) > _INDECISION_BEARING_RAD
            and nu * last_nu < 0.0):
        return last_nu
    return nu


def l1_loiter(own: OwnKinematics, target: TargetKinematics, wind_ne_m_s: tuple[float, float],
              gains: L1LoiterGains, last_nu_rad: float = 0.0) -> L1Output:
    """``update_loiter`` about the target's current position (capture + circle PD)."""
    loiter_dir = orbit_sign(gains.direction)
    omega = 2.0 * math.pi / gains.period_s
    kx = omega * omega
    kv = 2.0 * gains.damping * omega
    k_l1 = 4.0 * gains.damping * gains.damping
    vn, ve = own.vel_north_m_s, own.vel_east_m_s
    speed = math.hypot(vn, ve)
    ground_speed = max(speed, 1.0)
    l1_dist = gains.damping * gains.period_s * ground_speed / math.pi
    yaw = own.air_heading_rad(wind_ne_m_s)

    an = own.north_m - target.north_m
    ae = own.east_m - target.east_m
    a_len = math.hypot(an, ae)
    if a_len > 0.1:
        un, ue = an / a_len, ae / a_len
    elif speed < 0.1:
        un, ue = math.cos(yaw), math.sin(yaw)
    else:
        un, ue = vn / speed, ve / speed
    target_bearing = math.atan2(-ae, -an)

    xtrack_vel_cap = _cross(un, ue, vn, ve)
    ltrack_vel_cap = -(vn * un + ve * ue)
    nu = _prevent_indecision(math.atan2(xtrack_vel_cap, ltrack_vel_cap), last_nu_rad,
                             target_bearing, yaw)
    nu_limited = min(max(nu, -0.5 * math.pi), 0.5 * math.pi)
    lat_acc_cap = k_l1 * ground_speed * ground_speed / l1_dist * math.sin(nu_limited)

    xtrack_vel_circ = -ltrack_vel_cap
    xtrack_err_circ = a_len - gains.radius_m
    lat_acc_pd = xtrack_err_circ * kx + xtrack_vel_circ * kv
    vel_tangent = xtrack_vel_cap * loiter_dir
    if ltrack_vel_cap < 0.0 and vel_tangent < 0.0:
        lat_acc_pd = max(lat_acc_pd, 0.0)
    lat_acc_ctr = vel_tangent * vel_tangent / max(0.5 * gains.radius_m,
                                                  gains.radius_m + xtrack_err_circ)
    lat_acc_circ = loiter_dir * (lat_acc_pd + lat_acc_ctr)

    capture = xtrack_err_circ > 0.0 and loiter_dir * lat_acc_cap < loiter_dir * lat_acc_circ
    return L1Output(
        lateral_accel_m_s2=lat_acc_cap if capture else lat_acc_circ,
        range_m=a_len,
        radial_error_m=xtrack_err_circ,
        nu_rad=nu,
        l1_distance_m=l1_dist,
        mode="capture" if capture else "circle",
    )
