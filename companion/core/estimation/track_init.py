"""Track initiation: a velocity prior from the first few detections.

A single range-bearing detection fixes the target's position but says nothing
of its velocity; a filter started with "speed 0 +- 10 m/s, heading unknown"
can lock onto a wrong turn-rate hypothesis and gate every later detection
(measured: the OTSCKF on paper-5.3 did exactly that in closed loop). So the
service first collects ``init_window_s`` of detections, fits a constant
velocity by least squares to their positions (observer + r (cos phi, sin phi),
the inverse of the measurement of paper eq. 4), and starts the filter from the
first detection with that velocity as its prior, then replays the rest.

Standard errors: each position has about ``(sigma_r^2 + (r sigma_phi)^2) / 2``
of variance per axis (the range/cross-range ellipse averaged over its
orientation), so the slope's variance is that over ``sum (t - t_mean)^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.core.types import Detection

MIN_SPEED_SIGMA_M_S = 1.0
MAX_HEADING_SIGMA_RAD = math.pi / 2


@dataclass(frozen=True, slots=True)
class VelocityPrior:
    speed_m_s: float
    heading_rad: float
    speed_sigma_m_s: float
    heading_sigma_rad: float


def velocity_prior(detections: list[Detection]) -> VelocityPrior | None:
    """Least-squares constant-velocity fit to the detections' positions (None if < 3)."""
    if len(detections) < 3:
        return None
    ts = [d.t_s for d in detections]
    ns = [d.observer_north_m + d.range_m * math.cos(d.bearing_rad) for d in detections]
    es = [d.observer_east_m + d.range_m * math.sin(d.bearing_rad) for d in detections]
    t_mean = sum(ts) / len(ts)
    stt = sum((t - t_mean) ** 2 for t in ts)
    if not stt > 0.0:
        return None
    n_mean, e_mean = sum(ns) / len(ns), sum(es) / len(es)
    vn = sum((t - t_mean) * (n - n_mean) for t, n in zip(ts, ns, strict=True)) / stt
    ve = sum((t - t_mean) * (e - e_mean) for t, e in zip(ts, es, strict=True)) / stt
    var_pos = sum(0.5 * (d.sigma_range_m**2 + (d.range_m * d.sigma_bearing_rad) ** 2)
                  for d in detections) / len(detections)
    sigma_v = max(math.sqrt(var_pos / stt), MIN_SPEED_SIGMA_M_S)
    speed = math.hypot(vn, ve)
    heading_sigma = min(MAX_HEADING_SIGMA_RAD, sigma_v / max(speed, 1e-3))
    if not all(math.isfinite(v) for v in (speed, vn, ve, sigma_v)):
        return None
    return VelocityPrior(speed, math.atan2(ve, vn), sigma_v, heading_sigma)
