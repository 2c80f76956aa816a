"""Small frozen value types that cross layer boundaries.

Units are in the field names; frame is local NED (see ``companion.core``).
Time ``t_s`` is monotonic seconds from one injected clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from companion.core.geometry import FloatArray

_all_true = np.logical_and.reduce


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Own-aircraft state as the service sees it (from telemetry)."""

    t_s: float
    north_m: float
    east_m: float
    alt_m: float
    course_rad: float
    groundspeed_m_s: float
    airspeed_m_s: float
    roll_rad: float
    heading_rad: float = math.nan
    vel_north_m_s: float = math.nan
    vel_east_m_s: float = math.nan
    mode: str = ""
    armed: bool = False

    @property
    def ground_velocity_ne_m_s(self) -> tuple[float, float]:
        """Ground velocity (north, east): the reported one, else from course and groundspeed."""
        vn, ve = self.vel_north_m_s, self.vel_east_m_s
        if math.isfinite(vn) and math.isfinite(ve):
            return vn, ve
        return (self.groundspeed_m_s * math.cos(self.course_rad),
                self.groundspeed_m_s * math.sin(self.course_rad))

    def is_finite(self) -> bool:
        return all(map(math.isfinite, (self.t_s, self.north_m, self.east_m, self.alt_m,
                                       self.course_rad, self.groundspeed_m_s,
                                       self.airspeed_m_s, self.roll_rad)))


@dataclass(frozen=True, slots=True)
class Detection:
    """A range-bearing detection of the target from an observer.

    ``bearing_rad`` is the NED bearing of the target from the observer (from
    north, clockwise). The observer position is the one at ``t_s``.
    """

    t_s: float
    range_m: float
    bearing_rad: float
    sigma_range_m: float
    sigma_bearing_rad: float
    observer_north_m: float
    observer_east_m: float
    sensor_id: int = 0


@dataclass(frozen=True, slots=True)
class LineOfSight:
    """A gimbal camera's line of sight to the target: two angles, no range.

    ``azimuth_rad`` is the NED azimuth of the ray (from north, clockwise),
    ``depression_rad`` its angle below the horizontal (> 0 looking down). The
    camera is at ``(camera_north_m, camera_east_m)``, ``camera_height_m`` (> 0)
    above the terrain plane the target moves on, at the image time ``t_s``.
    """

    t_s: float
    azimuth_rad: float
    depression_rad: float
    sigma_azimuth_rad: float
    sigma_depression_rad: float
    camera_north_m: float
    camera_east_m: float
    camera_height_m: float
    sensor_id: int = 0


@dataclass(frozen=True, slots=True)
class PositionFix:
    """A target position from a geolocating camera, with its stated covariance.

    ``correlation`` in (-1, 1) is that of the north and east errors.
    """

    t_s: float
    north_m: float
    east_m: float
    sigma_north_m: float
    sigma_east_m: float
    correlation: float = 0.0
    sensor_id: int = 0


@dataclass(frozen=True, slots=True)
class GnssFix:
    """A cooperative target's own GNSS position and ground velocity (NED).

    ``sigma_position_m`` per horizontal axis, ``sigma_velocity_m_s`` per velocity
    component. The velocity may be unknown: NaN velocity fields (or a NaN
    ``sigma_velocity_m_s``) make it a position-only fix.
    """

    t_s: float
    north_m: float
    east_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    sigma_position_m: float
    sigma_velocity_m_s: float
    sensor_id: int = 0


Measurement: TypeAlias = Detection | LineOfSight | PositionFix | GnssFix
"""Every measurement kind an estimator takes (``Detection`` is the range-bearing kind)."""


@dataclass(frozen=True, slots=True)
class TargetEstimate:
    """Target estimate handed to guidance: mean ``[north, east, heading, speed]``.

    ``covariance`` is the 4x4 covariance of the mean; ``turn_rate_rad_s`` is the
    estimated turn rate (the OTSCKF bias) and ``turn_rate_var`` its variance.
    """

    t_s: float
    mean: FloatArray
    covariance: FloatArray
    turn_rate_rad_s: float = 0.0
    turn_rate_var: float = 0.0

    @property
    def north_m(self) -> float:
        return float(self.mean[0])

    @property
    def east_m(self) -> float:
        return float(self.mean[1])

    @property
    def heading_rad(self) -> float:
        return float(self.mean[2])

    @property
    def speed_m_s(self) -> float:
        return float(self.mean[3])

    @property
    def vel_north_m_s(self) -> float:
        return float(self.mean[3] * math.cos(self.mean[2]))

    @property
    def vel_east_m_s(self) -> float:
        return float(self.mean[3] * math.sin(self.mean[2]))

    def is_finite(self) -> bool:
        # logical_and.reduce is what np.all and ndarray.all reduce with, without their
        # Python-level wrappers (this runs several times per tick).
        return bool(
            _all_true(np.isfinite(self.mean), axis=None)
            and _all_true(np.isfinite(self.covariance), axis=None)
            and math.isfinite(self.turn_rate_rad_s)
        )


@dataclass(frozen=True, slots=True)
class GuidanceCommand:
    """Output of a guidance law after limits."""

    t_s: float
    lateral_accel_m_s2: float
    bank_rad: float
    turn_rate_rad_s: float
    airspeed_m_s: float | None = None

    def is_finite(self) -> bool:
        if self.airspeed_m_s is not None and not math.isfinite(self.airspeed_m_s):
            return False
        return all(map(math.isfinite, (self.t_s, self.lateral_accel_m_s2, self.bank_rad,
                                       self.turn_rate_rad_s)))
