"""Local NED <-> WGS-84 about the scenario's origin (which is also home).

``alt_m`` in the simulation is height above the origin's tangent plane;
MAVLink's AMSL altitudes are the WGS-84 heights of the tangent-plane point
(``origin.alt_m + alt_m`` at the origin itself). Degrees exist only here and in
the message builders.

The conversion runs for every position message the emulator sends, so it goes
through one PROJ pipeline (tangent plane -> ECEF -> geodetic, exact) built
once per origin: a few microseconds a call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pyproj

_INVERSE = pyproj.enums.TransformDirection.INVERSE


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """Origin of the local NED frame (and home): latitude/longitude in degrees, AMSL metres."""

    lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich), a well-known test site
    lon_deg: float = 8.545594
    alt_m: float = 488.0
    _enu: pyproj.Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m)):
            raise ValueError("origin must be finite")
        if not -90.0 <= self.lat_deg <= 90.0 or not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError("origin latitude/longitude out of range")
        object.__setattr__(self, "_enu", pyproj.Transformer.from_pipeline(
            "+proj=pipeline +step +inv +proj=topocentric +ellps=WGS84 "
            f"+lat_0={self.lat_deg!r} +lon_0={self.lon_deg!r} +h_0={self.alt_m!r} "
            "+step +inv +proj=cart +ellps=WGS84"))

    def to_geodetic(self, north_m: float, east_m: float,
                    alt_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of a local point at height ``alt_m`` above the origin."""
        lon, lat, alt = self._enu.transform(east_m, north_m, alt_m)
        return float(lat), float(lon), float(alt)

    def to_local(self, lat_deg: float, lon_deg: float,
                 alt_amsl_m: float) -> tuple[float, float, float]:
        """(north_m, east_m, alt_m above origin) of a geodetic point."""
        e, n, u = self._enu.transform(lon_deg, lat_deg, alt_amsl_m, direction=_INVERSE)
        return float(n), float(e), float(u)
