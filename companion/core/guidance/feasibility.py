"""Can the bank limit hold the standoff circle? Peak demand and the smallest radius that can.

In the frame moving with a constant-velocity target, the aircraft flies at
airspeed ``Va`` in an effective wind ``c = w - v_t`` (docs/guidance.md, "Bank
feasibility"). Holding a circle of radius ``R`` in that frame, with ``t`` the
tangent at a point of the circle, the relative ground speed there is
``Vg = c.t + sqrt(Va^2 - (c x t)^2)`` and the air heading is crabbed by
``cos(crab) = sqrt(Va^2 - (c x t)^2) / Va``; the lateral acceleration that turns
the air velocity so is ``a = Vg^2 / (R cos(crab))``. Its peak round the circle
is where ``t`` runs with ``c`` (crab 0): ``(Va + |c|)^2 / R``. A target turning
at ``omega_t`` adds its own normal acceleration ``V_t |omega_t|`` in the worst
phase. With ``|c| >= Va`` no circle is possible at any radius (the effective
wind carries the aircraft away on the upwind side).

``margin`` keeps part of the bank limit for the feedback that corrects errors:
a circle that needs the whole limit at its peak is held only on paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.core.geometry import GRAVITY_M_S2


def orbit_peak_accel_m_s2(airspeed_m_s: float, radius_m: float,
                          effective_wind_m_s: float, target_accel_m_s2: float = 0.0) -> float:
    """Peak lateral acceleration round the circle; inf when ``|c| >= Va``.

    effective_wind_m_s: ``|w - v_t|``, the wind in the target's frame.
    target_accel_m_s2: the target's normal acceleration ``V_t |omega_t|``.
    """
    c = abs(effective_wind_m_s)
    if not (c < airspeed_m_s and radius_m > 0.0):
        return math.inf
    return (airspeed_m_s + c) ** 2 / radius_m + abs(target_accel_m_s2)


def accel_round_circle_m_s2(airspeed_m_s: float, radius_m: float, effective_wind_m_s: float,
                            angle_from_wind_rad: float) -> float:
    """The demand at the point whose tangent is ``angle_from_wind_rad`` from ``c``."""
    c = abs(effective_wind_m_s)
    c_along = c * math.cos(angle_from_wind_rad)
    c_across = c * math.sin(angle_from_wind_rad)
    root_sq = airspeed_m_s * airspeed_m_s - c_across * c_across
    if root_sq <= 0.0:
        return math.inf
    root = math.sqrt(root_sq)
    vg = c_along + root
    if vg <= 0.0:
        return math.inf
    return vg * vg * airspeed_m_s / (radius_m * root)


@dataclass(frozen=True, slots=True)
class Feasibility:
    """What the bank limit allows for one (airspeed, radius, effective wind, target turn)."""

    peak_accel_m_s2: float  # demand at the circle's downwind point (inf: none possible)
    usable_accel_m_s2: float  # margin * g tan(bank limit)
    min_radius_m: float  # the smallest radius the usable demand holds (inf: none)

    @property
    def feasible(self) -> bool:
        return self.peak_accel_m_s2 <= self.usable_accel_m_s2


def orbit_feasibility(airspeed_m_s: float, radius_m: float, effective_wind_m_s: float,
                      bank_limit_rad: float, target_accel_m_s2: float = 0.0,
                      margin: float = 0.85) -> Feasibility:
    """Peak demand against ``margin`` of the bank limit, and the radius that fits."""
    if not 0.0 < margin <= 1.0:
        raise ValueError(f"margin {margin} must be in (0, 1]")
    usable = margin * GRAVITY_M_S2 * math.tan(bank_limit_rad)
    peak = orbit_peak_accel_m_s2(airspeed_m_s, radius_m, effective_wind_m_s, target_accel_m_s2)
    c = abs(effective_wind_m_s)
    room = usable - abs(target_accel_m_s2)
    fits = c < airspeed_m_s and room > 0.0
    min_radius = (airspeed_m_s + c) ** 2 / room if fits else math.inf
    return Feasibility(peak, usable, min_radius)
