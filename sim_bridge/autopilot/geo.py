"""Local NED <-> WGS-84 about the scenario's origin (which is also home).

``alt_m`` in the simulation is height above the origin; MAVLink's AMSL
altitudes are ``origin.alt_m + alt_m``. Degrees exist only here and in the
message builders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """Origin of the local NED frame (and home): latitude/longitude in degrees, AMSL metres."""

    lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich), a well-known test site
    lon_deg: float = 8.545594
    alt_m: float = 488.0

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m)):
            raise ValueError("origin must be finite")
        if not -90.0 <= self.lat_deg <= 90.0 or not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError("origin latitude/longitude out of range")

    def to_geodetic(self, north_m: float, east_m: float,
                    alt_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of a local point at height ``alt_m`` above the origin."""
        lat, lon, alt = pymap3d.ned2geodetic(
            north_m, east_m, -alt_m, self.lat_deg, self.lon_deg, self.alt_m, deg=True
        )
        return float(lat), float(lon), float(alt)

    def to_local(self, lat_deg: float, lon_deg: float,
                 alt_amsl_m: float) -> tuple[float, float, float]:
        """(north_m, east_m, alt_m above origin) of a geodetic point."""
        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt_amsl_m, self.lat_deg, self.lon_deg, self.alt_m, deg=True
        )
        return float(n), float(e), float(-d)
