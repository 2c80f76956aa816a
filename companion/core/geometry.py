"""Angles, frames and geodesy.

Frame: local tangent plane NED around an origin; ``north_m``, ``east_m`` and
``down_m`` (altitude is ``-down_m``). Angles are radians; course/heading/bearing
from north, clockwise positive, wrapped to (-pi, pi].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pyproj

FloatArray = npt.NDArray[np.float64]

TWO_PI = 2.0 * math.pi
GRAVITY_M_S2 = 9.80665
_INVERSE = pyproj.enums.TransformDirection.INVERSE
_NED_MEMO_SIZE = 64


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]; one already there is returned as it is."""
    if -math.pi < angle_rad <= math.pi:
        return angle_rad
    wrapped = math.fmod(angle_rad + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi


def wrap_deviation(angle_rad: float) -> float:
    """Wrap an angle difference to [-pi, pi): :func:`wrap_angle`'s mirror image, the
    convention of :func:`wrap_deviations` (a deviation of exactly pi is -pi)."""
    if -math.pi <= angle_rad < math.pi:
        return angle_rad
    return -wrap_angle(-angle_rad)


def wrap_angles(angle_rad: Any) -> FloatArray:
    """Vectorised :func:`wrap_angle` for numpy arrays, to (-pi, pi]."""
    wrapped = wrap_deviations(angle_rad)
    return np.asarray(np.where(wrapped <= -math.pi, wrapped + TWO_PI, wrapped), dtype=np.float64)


def wrap_deviations(angle_rad: Any) -> FloatArray:
    """Vectorised wrap to [-pi, pi), for angle differences whose side at exactly pi does
    not matter: a third of :func:`wrap_angles`' cost (no fix-up of -pi), for the
    cubature filters' deviations on every step."""
    return np.asarray(np.mod(np.add(angle_rad, math.pi), TWO_PI) - math.pi, dtype=np.float64)


def wrap_two_pi(angle_rad: float) -> float:
    """Wrap an angle to [0, 2 pi)."""
    wrapped = math.fmod(angle_rad, TWO_PI)
    return wrapped + TWO_PI if wrapped < 0.0 else wrapped


def bearing_rad(d_north_m: float, d_east_m: float) -> float:
    """Bearing of the vector (d_north, d_east) from north, clockwise positive."""
    return math.atan2(d_east_m, d_north_m)


def circular_mean(angles_rad: FloatArray, weights: FloatArray | None = None) -> float:
    """Circular mean ``atan2(sum w sin, sum w cos)`` of angles (radians); equal weights
    when ``weights`` is None."""
    if weights is None:
        return math.atan2(float(np.sin(angles_rad).sum()), float(np.cos(angles_rad).sum()))
    s = float(np.dot(weights, np.sin(angles_rad)))
    c = float(np.dot(weights, np.cos(angles_rad)))
    return math.atan2(s, c)


@dataclass(frozen=True, slots=True)
class GeodeticOrigin:
    """Origin of a local NED frame: WGS-84 latitude/longitude (rad) and height (m).

    The frame is the tangent plane at the origin (PROJ's ``topocentric``, exact:
    a rotation and shift of ECEF), converted through one PROJ pipeline built
    once per origin, so a conversion costs a few microseconds (it runs for
    every position the swarm publishes and receives).
    """

    lat_rad: float
    lon_rad: float
    alt_m: float
    _enu: pyproj.Transformer = field(init=False, repr=False, compare=False)
    # The last conversions to NED: a peer's position is converted on every tick and
    # changes only when its next report arrives (a few times per second).
    _ned_memo: dict[tuple[float, float, float], tuple[float, float, float]] = field(
        init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_rad, self.lon_rad, self.alt_m)):
            raise ValueError("origin must be finite")
        if abs(self.lat_rad) > math.pi / 2:
            raise ValueError(f"lat_rad {self.lat_rad} outside [-pi/2, pi/2]")
        object.__setattr__(self, "_enu", tangent_plane(
            math.degrees(self.lat_rad), math.degrees(self.lon_rad), self.alt_m))
        object.__setattr__(self, "_ned_memo", {})

    def to_ned(self, lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
        """Geodetic point to (north_m, east_m, down_m) about this origin."""
        key = (lat_rad, lon_rad, alt_m)
        memo = self._ned_memo
        ned = memo.get(key)
        if ned is None:
            e, n, u = self._enu.transform(lon_rad, lat_rad, alt_m, radians=True,
                                          direction=_INVERSE)
            ned = (float(n), float(e), -float(u))
            if len(memo) >= _NED_MEMO_SIZE:
                memo.clear()
            memo[key] = ned
        return ned

    def to_geodetic(
        self, north_m: float, east_m: float, down_m: float
    ) -> tuple[float, float, float]:
        """Local (north_m, east_m, down_m) to geodetic (lat_rad, lon_rad, alt_m)."""
        lon, lat, alt = self._enu.transform(east_m, north_m, -down_m, radians=True)
        return float(lat), float(lon), float(alt)


def tangent_plane(lat_deg: float, lon_deg: float, alt_m: float) -> pyproj.Transformer:
    """PROJ pipeline: local east/north/up metres about the origin -> WGS-84 lon, lat, height."""
    return pyproj.Transformer.from_pipeline(
        "+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 "
        f"+lat_0={lat_deg!r} +lon_0={lon_deg!r} +h_0={alt_m!r} +step +inv +proj=cart +ellps=WGS84")
