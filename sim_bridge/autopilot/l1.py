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

:class:`LoiterSpec` is the circle an autopilot mode flies (centre, radius,
direction, altitude above home).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.angles import wrap_angle
from sim_bridge.dynamics.fixed_wing import GRAVITY_M_S2

_NU_INDECISION_RAD = 0.9 * math.pi


@dataclass(frozen=True, slots=True)
class LoiterSpec:
    """A loiter circle: centre (NED), radius, direction (+1 CW, -1 CCW), altitude above home."""

    centre_north_m: float
    centre_east_m: float
    radius_m: float
    direction: int
    alt_m: float

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ValueError("direction must be +1 (CW) or -1 (CCW)")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m must be > 0, got {self.radius_m}")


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
    gs_n, gs_e = vel_north_m_s, vel_east_m_s
    a_n, a_e = north_m - centre_north_m, east_m - centre_east_m
    dist = math.hypot(a_n, a_e)
    u_n, u_e = _radial_unit(a_n, a_e, dist, gs_n, gs_e, heading_rad)
    xtrack_vel_cap = u_n * gs_e - u_e * gs_n  # across the radial line
    ltrack_vel_cap = -(gs_n * u_n + gs_e * u_e)  # radially inbound
    bearing_to_centre = math.atan2(-u_e, -u_n)
    nu = _prevent_indecision(math.atan2(xtrack_vel_cap, ltrack_vel_cap), last_nu_rad,
                             bearing_to_centre, heading_rad)
    lat_cap = _capture_accel(nu, max(math.hypot(gs_n, gs_e), 1.0), period_s, damping)
    xtrack_err_circ = dist - radius_m
    lat_circ = _circle_accel(xtrack_err_circ, xtrack_vel_cap, ltrack_vel_cap, radius_m,
                             direction, period_s, damping)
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


def _radial_unit(a_n: float, a_e: float, dist: float, gs_n: float, gs_e: float,
                 heading_rad: float) -> tuple[float, float]:
    """Unit vector from the centre out to the aircraft.

    At the centre itself there is no radial line: the ground velocity stands in
    for it, and the heading when there is no ground velocity either.
    """
    if dist > 0.1:
        return a_n / dist, a_e / dist
    if math.hypot(gs_n, gs_e) < 0.1:
        return math.cos(heading_rad), math.sin(heading_rad)
    gsl = math.hypot(gs_n, gs_e)
    return gs_n / gsl, gs_e / gsl


def _prevent_indecision(nu_rad: float, last_nu_rad: float, bearing_to_centre_rad: float,
                        heading_rad: float) -> float:
    """ArduPilot's ``_prevent_indecision``: flying away from the centre, with the capture
    angle near +-180 deg, keep the last turn direction instead of flipping it."""
    if (abs(nu_rad) > _NU_INDECISION_RAD and abs(last_nu_rad) > _NU_INDECISION_RAD
            and abs(wrap_angle(bearing_to_centre_rad - heading_rad)) > math.radians(120.0)
            and nu_rad * last_nu_rad < 0.0):
        return last_nu_rad
    return nu_rad


def _capture_accel(nu_rad: float, ground_speed_m_s: float, period_s: float,
                   damping: float) -> float:
    """The capture phase: the L1 law towards the centre, ``K_L1 = 4 zeta^2``."""
    k_l1 = 4.0 * damping * damping
    l1_dist = damping * period_s * ground_speed_m_s / math.pi
    nu_used = min(max(nu_rad, -math.pi / 2), math.pi / 2)
    return k_l1 * ground_speed_m_s * ground_speed_m_s / l1_dist * math.sin(nu_used)


def _circle_accel(xtrack_err_m: float, xtrack_vel_cap_m_s: float, ltrack_vel_cap_m_s: float,
                  radius_m: float, direction: int, period_s: float, damping: float) -> float:
    """The circle phase: PD on radial error and radial speed plus the centripetal term."""
    omega = 2.0 * math.pi / period_s
    kx = omega * omega
    kv = 2.0 * damping * omega
    xtrack_vel_circ = -ltrack_vel_cap_m_s
    lat_pd = xtrack_err_m * kx + xtrack_vel_circ * kv
    vel_tangent = xtrack_vel_cap_m_s * direction
    if ltrack_vel_cap_m_s < 0.0 and vel_tangent < 0.0:
        # Flying the wrong way round: keep the PD term from turning further the wrong way.
        lat_pd = max(lat_pd, 0.0)
    lat_ctr = vel_tangent * vel_tangent / max(0.5 * radius_m, radius_m + xtrack_err_m, 1e-3)
    return direction * (lat_pd + lat_ctr)


def heading_hold_accel(course_rad: float, desired_course_rad: float, speed_m_s: float,
                       time_constant_s: float = 2.0) -> float:
    """Lateral acceleration turning the course towards ``desired_course_rad`` (first order)."""
    return speed_m_s * wrap_angle(desired_course_rad - course_rad) / time_constant_s


def bank_from_accel(lateral_accel_m_s2: float) -> float:
    """Coordinated-turn bank for a lateral acceleration (positive right)."""
    return math.atan(lateral_accel_m_s2 / GRAVITY_M_S2)


@dataclass(frozen=True, slots=True)
class WaypointOutput:
    """One evaluation of the waypoint (track-following) law."""

    lateral_accel_m_s2: float
    nu_rad: float  # kept by the caller for the indecision guard
    nav_bearing_rad: float  # the bearing the law steers towards
    crosstrack_m: float  # right of the track A->B positive
    distance_to_b_m: float
    l1_distance_m: float  # L1 = zeta * period * V / pi (ArduPilot's ``turn_distance`` uses it)


def l1_waypoint(
    north_m: float,
    east_m: float,
    vel_north_m_s: float,
    vel_east_m_s: float,
    heading_rad: float,
    a_north_m: float,
    a_east_m: float,
    b_north_m: float,
    b_east_m: float,
    period_s: float = 17.0,
    damping: float = 0.75,
    last_nu_rad: float = 0.0,
) -> WaypointOutput:
    """ArduPilot's ``AP_L1_Control::update_waypoint``: track the line A->B (lateral accel).

    Three regions, as there: far behind A (flying away from the leg) the law
    heads for A; more than three seconds of flight past B it heads for B;
    otherwise ``nu = nu1 + nu2`` with ``sin(nu1) = xtrack / L1`` (clamped to
    +-45 deg) and ``nu2`` the angle of the ground velocity to the track. The
    crosstrack integrator (NAVL1_XTRACK_I, 0 by default) is not modelled.
    """
    gs_n, gs_e = vel_north_m_s, vel_east_m_s
    ground_speed = max(math.hypot(gs_n, gs_e), 0.1)
    k_l1 = 4.0 * damping * damping
    l1_dist = damping * period_s * ground_speed / math.pi
    ab_n, ab_e = b_north_m - a_north_m, b_east_m - a_east_m
    ab_len = math.hypot(ab_n, ab_e)
    if ab_len < 1e-6:  # A on B: the track is the line from here to B
        ab_n, ab_e = b_north_m - north_m, b_east_m - east_m
        ab_len = math.hypot(ab_n, ab_e)
        if ab_len < 1e-6:
            ab_n, ab_e, ab_len = math.cos(heading_rad), math.sin(heading_rad), 1.0
    ab_n, ab_e = ab_n / ab_len, ab_e / ab_len
    seg_len = math.hypot(b_north_m - a_north_m, b_east_m - a_east_m)
    ax_n, ax_e = north_m - a_north_m, east_m - a_east_m
    crosstrack = ax_n * ab_e - ax_e * ab_n
    wp_a_dist = math.hypot(ax_n, ax_e)
    along = ax_n * ab_n + ax_e * ab_e
    if wp_a_dist > l1_dist and along / max(wp_a_dist, 1.0) < -0.7071:
        nu, bearing = _towards(ax_n, ax_e, gs_n, gs_e)
    elif along > seg_len + ground_speed * 3.0:
        nu, bearing = _towards(north_m - b_north_m, east_m - b_east_m, gs_n, gs_e)
    else:
        nu2 = math.atan2(gs_n * ab_e - gs_e * ab_n, gs_n * ab_n + gs_e * ab_e)
        nu1 = math.asin(min(max(crosstrack / max(l1_dist, 0.1), -0.7071), 0.7071))
        nu = nu1 + nu2
        bearing = math.atan2(ab_e, ab_n) + nu1
    nu = _prevent_indecision(nu, last_nu_rad, bearing, heading_rad)
    nu_used = min(max(nu, -math.pi / 2), math.pi / 2)
    return WaypointOutput(
        lateral_accel_m_s2=k_l1 * ground_speed * ground_speed / l1_dist * math.sin(nu_used),
        nu_rad=nu,
        nav_bearing_rad=wrap_angle(bearing),
        crosstrack_m=crosstrack,
        distance_to_b_m=math.hypot(north_m - b_north_m, east_m - b_east_m),
        l1_distance_m=l1_dist,
    )


def _towards(from_n: float, from_e: float, gs_n: float, gs_e: float) -> tuple[float, float]:
    """(nu, bearing) of flying straight at a point ``from`` metres behind the aircraft."""
    d = max(math.hypot(from_n, from_e), 1e-6)
    u_n, u_e = -from_n / d, -from_e / d
    return math.atan2(gs_n * u_e - gs_e * u_n, gs_n * u_n + gs_e * u_e), math.atan2(u_e, u_n)


def past_finish_line(north_m: float, east_m: float, a_north_m: float, a_east_m: float,
                     b_north_m: float, b_east_m: float) -> bool:
    """ArduPilot's ``Location::past_interval_finish_line``: beyond the line through B
    perpendicular to A->B."""
    ab_n, ab_e = b_north_m - a_north_m, b_east_m - a_east_m
    return (north_m - b_north_m) * ab_n + (east_m - b_east_m) * ab_e >= 0.0 and (
        ab_n != 0.0 or ab_e != 0.0)
