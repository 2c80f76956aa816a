"""Track initiation: a velocity prior from the first few measurements.

A single range-bearing detection fixes the target's position but says nothing
of its velocity; a filter started with "speed 0 +- 10 m/s, heading unknown"
can lock onto a wrong turn-rate hypothesis and gate every later detection
(measured: the OTSCKF on paper-5.3 did exactly that in closed loop). So the
service first collects ``init_window_s`` of detections, fits a constant
velocity by least squares to their positions (observer + r (cos phi, sin phi),
the inverse of the measurement of paper eq. 4), and starts the filter from the
first detection with that velocity as its prior, then replays the rest.

Any measurement kind: each gives its position through
:func:`measurements.ground_position` (a range-bearing detection the polar
inverse above, a line of sight the ray's terrain point, a position or GNSS fix
itself); one that fails validation is left out. The fit is unweighted, so a
window mixing accurate and poor kinds is only as good as its average.

Standard errors: each position has half its covariance's trace of variance per
axis (for a detection ``(sigma_r^2 + (r sigma_phi)^2) / 2``, the
range/cross-range ellipse averaged over its orientation); the slope's variance
is the mean of those over ``sum (t - t_mean)^2``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.core.estimation.measurements import ground_position
from companion.core.geometry import FloatArray
from companion.core.types import Detection, Measurement

MIN_SPEED_SIGMA_M_S = 1.0
MAX_HEADING_SIGMA_RAD = math.pi / 2


@dataclass(frozen=True, slots=True)
class VelocityPrior:
    speed_m_s: float
    heading_rad: float
    speed_sigma_m_s: float
    heading_sigma_rad: float


def velocity_prior(measurements: Sequence[Measurement]) -> VelocityPrior | None:
    """Least-squares constant-velocity fit to the measurements' ground positions (None if
    fewer than 3 are valid)."""
    fixes = [(m, p) for m in measurements if (p := ground_position(m)) is not None]
    if len(fixes) < 3:
        return None
    ts = [m.t_s for m, _ in fixes]
    ns = [p[0] for _, p in fixes]
    es = [p[1] for _, p in fixes]
    t_mean = sum(ts) / len(ts)
    stt = sum((t - t_mean) ** 2 for t in ts)
    if not stt > 0.0:
        return None
    n_mean, e_mean = sum(ns) / len(ns), sum(es) / len(es)
    vn = sum((t - t_mean) * (n - n_mean) for t, n in zip(ts, ns, strict=True)) / stt
    ve = sum((t - t_mean) * (e - e_mean) for t, e in zip(ts, es, strict=True)) / stt
    var_pos = sum(_axis_variance(m, cov) for m, (_, _, cov) in fixes) / len(fixes)
    sigma_v = max(math.sqrt(var_pos / stt), MIN_SPEED_SIGMA_M_S)
    speed = math.hypot(vn, ve)
    heading_sigma = min(MAX_HEADING_SIGMA_RAD, sigma_v / max(speed, 1e-3))
    if not all(math.isfinite(v) for v in (speed, vn, ve, sigma_v)):
        return None
    return VelocityPrior(speed, math.atan2(ve, vn), sigma_v, heading_sigma)


def _axis_variance(m: Measurement, cov: FloatArray) -> float:
    """Half the trace of a position's covariance: per-axis variance averaged over axes
    (a detection's in its closed form, the floats this module always computed)."""
    if isinstance(m, Detection):
        return 0.5 * (m.sigma_range_m**2 + (m.range_m * m.sigma_bearing_rad) ** 2)
    return 0.5 * float(cov[0, 0] + cov[1, 1])


def prior_kwargs(prior: VelocityPrior | None) -> dict[str, float]:
    """A fitted prior as an estimator's ``initialise`` keywords (none without a fit)."""
    if prior is None:
        return {}
    return {"speed_m_s": prior.speed_m_s, "heading_rad": prior.heading_rad,
            "speed_sigma_m_s": prior.speed_sigma_m_s,
            "heading_sigma_rad": prior.heading_sigma_rad}
