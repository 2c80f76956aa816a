"""Angles, frames and geodesy.

Frame: local tangent plane NED around an origin; ``north_m``, ``east_m`` and
``down_m`` (altitude is ``-down_m``). Angles are radians; course/heading/bearing
from north, clockwise positive, wrapped to (-pi, pi].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pymap3d

FloatArray = npt.NDArray[np.float64]

TWO_PI = 2.0 * math.pi
GRAVITY_M_S2 = 9.80665


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.fmod(angle_rad + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi


def wrap_angles(angle_rad: Any) -> FloatArray:
    """Vectorised :func:`wrap_angle` for numpy arrays, to (-pi, pi]."""
    a = np.asarray(angle_rad, dtype=np.float64)
    wrapped = np.mod(a + math.pi, TWO_PI)
    wrapped = np.where(wrapped <= 0.0, wrapped + TWO_PI, wrapped)
    return np.asarray(wrapped - math.pi, dtype=np.float64)


def wrap_two_pi(angle_rad: float) -> float:
    """Wrap an angle to [0, 2 pi)."""
    wrapped = math.fmod(angle_rad, TWO_PI)
    return wrapped + TWO_PI if wrapped < 0.0 else wrapped


def bearing_rad(d_north_m: float, d_east_m: float) -> float:
    """Bearing of the vector (d_north, d_east) from north, clockwise positive."""
    return math.atan2(d_east_m, d_north_m)


def circular_mean(angles_rad: FloatArray, weights: FloatArray) -> float:
    """Weighted circular mean of angles (radians)."""
    s = float(np.dot(weights, np.sin(angles_rad)))
    c = float(np.dot(weights, np.cos(angles_rad)))
    return math.atan2(s, c)


@dataclass(frozen=True, slots=True)
class GeodeticOrigin:
    """Origin of a local NED frame: WGS-84 latitude/longitude (rad) and height (m)."""

    lat_rad: float
    lon_rad: float
    alt_m: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_rad, self.lon_rad, self.alt_m)):
            raise ValueError("origin must be finite")
        if abs(self.lat_rad) > math.pi / 2:
            raise ValueError(f"lat_rad {self.lat_rad} outside [-pi/2, pi/2]")

    def to_ned(self, lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
        """Geodetic point to (north_m, east_m, down_m) about this origin."""
        n, e, d = pymap3d.geodetic2ned(
            lat_rad, lon_rad, alt_m, self.lat_rad, self.lon_rad, self.alt_m, deg=False
        )
        return float(n), float(e), float(d)

    def to_geodetic(
        self, north_m: float, east_m: float, down_m: float
    ) -> tuple[float, float, float]:
        """Local (north_m, east_m, down_m) to geodetic (lat_rad, lon_rad, alt_m)."""
        lat, lon, alt = pymap3d.ned2geodetic(
            north_m, east_m, down_m, self.lat_rad, self.lon_rad, self.alt_m, deg=False
        )
        return float(lat), float(lon), float(alt)
