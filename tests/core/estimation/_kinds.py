"""Shared test data for every measurement kind: the paper-5.1 target seen from an observer
orbiting it at 200 m radius, 25 m/s (as :mod:`._scenario`), seeded.

Each generator returns ``(truth, measurement)`` pairs at ``rate_hz``; the noise
is white Gaussian with the sigma the measurement states.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np

from companion.core.types import GnssFix, LineOfSight, Measurement, PositionFix
from sim_bridge.world.target import TargetTruth, paper_5_1_target, sample

ORBIT_RADIUS_M = 200.0
ORBIT_RATE_RAD_S = 0.125  # 25 m/s on 200 m
CAMERA_SIGMA_RAD = math.radians(1.0)


def orbit(duration_s: float, t_start_s: float, rate_hz: float
          ) -> Iterator[tuple[TargetTruth, float, float]]:
    """Truth and the observer's (north, east), the observer circling the true target."""
    for tr in sample(paper_5_1_target(), 1.0 / rate_hz, t_start_s + duration_s):
        if tr.t_s < t_start_s - 1e-9:
            continue
        phase = ORBIT_RATE_RAD_S * tr.t_s
        yield (tr, tr.north_m + ORBIT_RADIUS_M * math.cos(phase),
               tr.east_m + ORBIT_RADIUS_M * math.sin(phase))


def camera_lines_of_sight(seed: int, height_m: float, duration_s: float,
                          t_start_s: float = 0.0, rate_hz: float = 10.0,
                          sigma_rad: float = CAMERA_SIGMA_RAD
                          ) -> list[tuple[TargetTruth, Measurement]]:
    """A gimbal camera on the observer, ``height_m`` above the terrain: azimuth, depression."""
    rng = np.random.default_rng(seed)
    out: list[tuple[TargetTruth, Measurement]] = []
    for tr, on, oe in orbit(duration_s, t_start_s, rate_hz):
        dn, de = tr.north_m - on, tr.east_m - oe
        az = math.atan2(de, dn) + sigma_rad * float(rng.standard_normal())
        dep = math.atan2(height_m, math.hypot(dn, de)) + sigma_rad * float(rng.standard_normal())
        out.append((tr, LineOfSight(tr.t_s, math.remainder(az, 2 * math.pi), dep, sigma_rad,
                                    sigma_rad, on, oe, height_m)))
    return out


def position_fixes(seed: int, duration_s: float, t_start_s: float = 0.0,
                   rate_hz: float = 10.0, sigma_m: float = 10.0, correlation: float = 0.3
                   ) -> list[tuple[TargetTruth, Measurement]]:
    """A geolocating camera's target positions, correlated north/east errors."""
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(sigma_m**2 * np.array([[1.0, correlation], [correlation, 1.0]]))
    out: list[tuple[TargetTruth, Measurement]] = []
    for tr, _, _ in orbit(duration_s, t_start_s, rate_hz):
        err = L @ rng.standard_normal(2)
        out.append((tr, PositionFix(tr.t_s, tr.north_m + float(err[0]),
                                    tr.east_m + float(err[1]), sigma_m, sigma_m, correlation)))
    return out


def gnss_fixes(seed: int, duration_s: float, t_start_s: float = 0.0, rate_hz: float = 10.0,
               sigma_position_m: float = 3.0, sigma_velocity_m_s: float = 0.3,
               with_velocity: bool = True) -> list[tuple[TargetTruth, Measurement]]:
    """A cooperative target's GNSS position and velocity (NaN velocity when not reported)."""
    rng = np.random.default_rng(seed)
    out: list[tuple[TargetTruth, Measurement]] = []
    for tr, _, _ in orbit(duration_s, t_start_s, rate_hz):
        p = sigma_position_m * rng.standard_normal(2)
        v = sigma_velocity_m_s * rng.standard_normal(2)
        vn, ve = ((tr.vel_north_m_s + float(v[0]), tr.vel_east_m_s + float(v[1]))
                  if with_velocity else (math.nan, math.nan))
        out.append((tr, GnssFix(tr.t_s, tr.north_m + float(p[0]), tr.east_m + float(p[1]), vn,
                                ve, sigma_position_m, sigma_velocity_m_s)))
    return out


KINDS: dict[str, Callable[[int, float, float], list[tuple[TargetTruth, Measurement]]]] = {
    "camera_100m": lambda seed, d, t0: camera_lines_of_sight(seed, 100.0, d, t0),
    "camera_1000m": lambda seed, d, t0: camera_lines_of_sight(seed, 1000.0, d, t0),
    "geolocated_10m": lambda seed, d, t0: position_fixes(seed, d, t0),
    "gnss_3m": lambda seed, d, t0: gnss_fixes(seed, d, t0),
}
"""Scenario kinds by name: ``(seed, duration_s, t_start_s) -> (truth, measurement) pairs``."""
