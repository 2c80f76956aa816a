"""Inputs shared by the standoff laws: own and target kinematics, relative geometry.

Frame: local NED, ``north_m``/``east_m``; course, heading and bearing from north,
clockwise positive, wrapped to (-pi, pi]; lateral acceleration positive to the
right (a clockwise turn seen from above). See docs/guidance.md, "Conventions".

The laws see only these small value types, so the service (telemetry +
estimator) and the offline evaluation (simulator truth) feed them the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from companion.core.arc import constant_turn_arc
from companion.core.geometry import wrap_angle
from companion.core.types import TargetEstimate, VehicleState

OrbitDirection = Literal["cw", "ccw"]

_MIN_SPEED_M_S = 1e-6


def orbit_sign(direction: OrbitDirection) -> float:
    """+1 for a clockwise orbit (positive lateral acceleration), -1 for counter-clockwise."""
    if direction == "cw":
        return 1.0
    if direction == "ccw":
        return -1.0
    raise ValueError(f"orbit direction must be 'cw' or 'ccw', got {direction!r}")


def _finite(name: str, *values: float) -> None:
    if not all(map(math.isfinite, values)):
        raise ValueError(f"{name} must be finite")


@dataclass(frozen=True, slots=True)
class OwnKinematics:
    """Own aircraft: position, ground velocity and airspeed (m, m/s).

    ``heading_rad`` is the air-relative heading; NaN means "not known", in which
    case the laws derive it from the ground velocity minus the wind estimate.
    ``airspeed_rate_m_s2`` is the airspeed's rate of change (0 when holding speed).
    """

    north_m: float
    east_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    airspeed_m_s: float
    heading_rad: float = math.nan
    airspeed_rate_m_s2: float = 0.0

    def __post_init__(self) -> None:
        _finite("OwnKinematics", self.north_m, self.east_m, self.vel_north_m_s,
                self.vel_east_m_s, self.airspeed_m_s, self.airspeed_rate_m_s2)
        if self.airspeed_m_s < 0.0:
            raise ValueError(f"airspeed_m_s {self.airspeed_m_s} must be >= 0")

    @property
    def groundspeed_m_s(self) -> float:
        return math.hypot(self.vel_north_m_s, self.vel_east_m_s)

    @property
    def course_rad(self) -> float:
        return math.atan2(self.vel_east_m_s, self.vel_north_m_s)

    def air_heading_rad(self, wind_ne_m_s: tuple[float, float]) -> float:
        """Air-relative heading: the given one, else the course of (ground velocity - wind)."""
        if math.isfinite(self.heading_rad):
            return wrap_angle(self.heading_rad)
        va_n = self.vel_north_m_s - wind_ne_m_s[0]
        va_e = self.vel_east_m_s - wind_ne_m_s[1]
        if math.hypot(va_n, va_e) < _MIN_SPEED_M_S:
            return self.course_rad
        return math.atan2(va_e, va_n)


@dataclass(frozen=True, slots=True)
class TargetKinematics:
    """Target position, ground velocity and turn rate (positive clockwise)."""

    north_m: float
    east_m: float
    vel_north_m_s: float = 0.0
    vel_east_m_s: float = 0.0
    turn_rate_rad_s: float = 0.0

    def __post_init__(self) -> None:
        _finite("TargetKinematics", self.north_m, self.east_m, self.vel_north_m_s,
                self.vel_east_m_s, self.turn_rate_rad_s)

    @property
    def speed_m_s(self) -> float:
        return math.hypot(self.vel_north_m_s, self.vel_east_m_s)

    @property
    def course_rad(self) -> float:
        return math.atan2(self.vel_east_m_s, self.vel_north_m_s)

    def normal_accel_ne_m_s2(self) -> tuple[float, float]:
        """The target's centripetal acceleration V_t * omega_t along the right normal of v_t."""
        # d/dt (V cos psi, V sin psi) at constant V = V omega (-sin psi, cos psi).
        return (-self.turn_rate_rad_s * self.vel_east_m_s,
                self.turn_rate_rad_s * self.vel_north_m_s)


def own_from_vehicle_state(state: VehicleState) -> OwnKinematics:
    """Telemetry to the laws' input; ground velocity from course/groundspeed if absent."""
    vn, ve = state.ground_velocity_ne_m_s
    return OwnKinematics(state.north_m, state.east_m, vn, ve, state.airspeed_m_s,
                         state.heading_rad)


def target_from_estimate(estimate: TargetEstimate) -> TargetKinematics:
    """Estimator output ``[north, east, heading, speed]`` + bias to the laws' input."""
    # The mean read once as floats (TargetEstimate's properties index numpy per call);
    # the same products as ``TargetEstimate.vel_north_m_s`` / ``vel_east_m_s``.
    north, east, heading, speed = np.asarray(estimate.mean)[:4].tolist()
    return TargetKinematics(north, east, speed * math.cos(heading), speed * math.sin(heading),
                            estimate.turn_rate_rad_s)


@dataclass(frozen=True, slots=True)
class RelativeMotion:
    """Own motion relative to the target (paper Fig. 3, eq. 17)."""

    range_m: float
    bearing_from_target_rad: float  # lam: bearing of the UAV seen from the target
    rel_vel_north_m_s: float
    rel_vel_east_m_s: float

    @property
    def rel_speed_m_s(self) -> float:
        return math.hypot(self.rel_vel_north_m_s, self.rel_vel_east_m_s)

    @property
    def rel_course_rad(self) -> float:
        return math.atan2(self.rel_vel_east_m_s, self.rel_vel_north_m_s)


def relative_motion(own: OwnKinematics, target: TargetKinematics) -> RelativeMotion:
    """Range, bearing from the target, and relative ground velocity v_r = v - v_t."""
    dn = own.north_m - target.north_m
    de = own.east_m - target.east_m
    return RelativeMotion(math.hypot(dn, de), math.atan2(de, dn),
                          own.vel_north_m_s - target.vel_north_m_s,
                          own.vel_east_m_s - target.vel_east_m_s)


def side_bearing_rad(bearing_from_target_rad: float, course_rad: float, sign: float) -> float:
    """Side-bearing angle chi (paper eq. 16): 0 flying the tangent, < 0 closing in.

    Clockwise (``sign`` = +1): chi = wrap(lam + pi/2 - psi). The counter-clockwise
    orbit is the mirror image (east negated), which negates lam and psi.
    """
    return wrap_angle(sign * (bearing_from_target_rad - course_rad) + 0.5 * math.pi)


def extrapolate_target(target: TargetKinematics, dt_s: float) -> TargetKinematics:
    """The target ``dt_s`` later on a constant-speed, constant-turn-rate arc (paper eq. 2).

    This is the mean motion of the estimator's model without its covariance, so a
    guidance loop faster than the detections can move the last estimate to "now"
    without running the filter's prediction every tick.
    """
    v = target.speed_m_s
    w = target.turn_rate_rad_s
    north, east, psi1 = constant_turn_arc(target.north_m, target.east_m, target.course_rad, v, w,
                                          dt_s)
    return TargetKinematics(north, east, v * math.cos(psi1), v * math.sin(psi1), w)


def extrapolate_estimate(estimate: TargetEstimate, t_s: float) -> TargetEstimate:
    """The estimate's mean moved to ``t_s`` along :func:`extrapolate_target`, the
    covariance kept (not predicted); an earlier ``t_s`` leaves the mean where it is."""
    k = extrapolate_target(target_from_estimate(estimate), max(t_s - estimate.t_s, 0.0))
    heading = k.course_rad if k.speed_m_s > 0.0 else estimate.heading_rad
    return TargetEstimate(t_s, np.array([k.north_m, k.east_m, heading, k.speed_m_s]),
                          estimate.covariance, estimate.turn_rate_rad_s, estimate.turn_rate_var)
