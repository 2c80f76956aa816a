"""The autopilot's own loiter: ArduPilot's L1 ``update_loiter``, re-written as a pure function.

Frame: local NED, ``north_m``/``east_m``; lateral acceleration positive to the
right (clockwise turn), as bank is positive right-wing-down. ``direction`` is +1
for a clockwise loiter and -1 for counter-clockwise (ArduPilot's
``loiter_direction``).

This is what an ArduPlane (or an L1-era PX4) flies in LOITER, RTL, the GUIDED
fallback after an attitude-target timeout, and PX4 Hold: a capture phase
(L1 law towards the centre, ``K_L1 = 4 zeta^2``) switching to a circle phase
(PD on radial error and radial speed plus the centripetal term), with
``L1 = zeta * period * V / pi`` (Park, Deyst & How 2004; ArduPilot
``AP_L1_Control.cpp``). The emulator keeps it separate from companion's own
L1/RPG implementation: ``sim_bridge`` never imports ``companion``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.angles import wrap_angle

GRAVITY_M_S2 = 9.80665
_NU_INDECISION_RAD = 0.9 * math.pi


@dataclass(frozen=True, slots=True)
class LoiterOutput:
    """One evaluation of the loiter law."""

    lateral_accel_m_s2: float
    nu_rad: float  # capture angle, kept by the caller for the indecision guard
    nav_bearing_rad: float  # bearing from the aircraft towards the centre
    crosstrack_m: float  # distance outside the circle (negative inside)
    distance_to_centre_m: float
    circling: bool  # False while in the capture phase


def l1_loiter(
    north_m: float,
    east_m: float,
    vel_north_m_s: float,
    vel_east_m_s: float,
    heading_rad: float,
    centre_north_m: float,
    centre_east_m: float,
    radius_m: float,
    direction: int,
    period_s: float = 17.0,
    damping: float = 0.75,
    last_nu_rad: float = 0.0,
) -> LoiterOutput:
    """ArduPilot's ``AP_L1_Control::update_loiter`` (lateral acceleration demand)."""
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction}")
    radius_m = abs(radius_m)
    omega = 2.0 * math.pi / period_s
    kx = omega * omega
    kv = 2.0 * damping * omega
    k_l1 = 4.0 * damping * damping
    gs_n, gs_e = vel_north_m_s, vel_east_m_s
    ground_speed = max(math.hypot(gs_n, gs_e), 1.0)
    l1_dist = damping * period_s * ground_speed / math.pi

    a_n, a_e = north_m - centre_north_m, east_m - centre_east_m
    dist = math.hypot(a_n, a_e)
    if dist > 0.1:
        u_n, u_e = a_n / dist, a_e / dist
    elif math.hypot(gs_n, gs_e) < 0.1:
        u_n, u_e = math.cos(heading_rad), math.sin(heading_rad)
    else:
        gsl = math.hypot(gs_n, gs_e)
        u_n, u_e = gs_n / gsl, gs_e / gsl

    xtrack_vel_cap = u_n * gs_e - u_e * gs_n  # across the radial line
    ltrack_vel_cap = -(gs_n * u_n + gs_e * u_e)  # radially inbound
    nu = math.atan2(xtrack_vel_cap, ltrack_vel_cap)
    # _prevent_indecision: flying away from the centre, do not flip the turn direction.
    bearing_to_centre = math.atan2(-u_e, -u_n)
    if (abs(nu) > _NU_INDECISION_RAD and abs(last_nu_rad) > _NU_INDECISION_RAD
            and abs(wrap_angle(bearing_to_centre - heading_rad)) > math.radians(120.0)
            and nu * last_nu_rad < 0.0):
        nu = last_nu_rad
    nu_used = min(max(nu, -math.pi / 2), math.pi / 2)
    lat_cap = k_l1 * ground_speed * ground_speed / l1_dist * math.sin(nu_used)

    xtrack_vel_circ = -ltrack_vel_cap
    xtrack_err_circ = dist - radius_m
    lat_pd = xtrack_err_circ * kx + xtrack_vel_circ * kv
    vel_tangent = xtrack_vel_cap * direction
    if ltrack_vel_cap < 0.0 and vel_tangent < 0.0:
        lat_pd = max(lat_pd, 0.0)
    lat_ctr = vel_tangent * vel_tangent / max(0.5 * radius_m, radius_m + xtrack_err_circ, 1e-3)
    lat_circ = direction * (lat_pd + lat_ctr)

    if xtrack_err_circ > 0.0 and direction * lat_cap < direction * lat_circ:
        lat, circling = lat_cap, False
    else:
        lat, circling = lat_circ, True
    return LoiterOutput(
        lateral_accel_m_s2=lat,
        nu_rad=nu,
        nav_bearing_rad=bearing_to_centre,
        crosstrack_m=xtrack_err_circ,
        distance_to_centre_m=dist,
        circling=circling,
    )


def heading_hold_accel(course_rad: float, desired_course_rad: float, speed_m_s: float,
                       time_constant_s: float = 2.0) -> float:
    """Lateral acceleration turning the course towards ``desired_course_rad`` (first order)."""
    return speed_m_s * wrap_angle(desired_course_rad - course_rad) / time_constant_s


def bank_from_accel(lateral_accel_m_s2: float) -> float:
    """Coordinated-turn bank for a lateral acceleration (positive right)."""
    return math.atan(lateral_accel_m_s2 / GRAVITY_M_S2)
