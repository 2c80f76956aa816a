"""Shared test data: the paper-5.1 target seen from an observer orbiting it (seeded)."""

from __future__ import annotations

import math

from companion.core.types import Detection
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import TargetTruth, paper_5_1_target, sample


def orbit_detections(seed: int, duration_s: float, t_start_s: float = 0.0,
                     rate_hz: float = 10.0) -> list[tuple[TargetTruth, Detection]]:
    """Truth and detection pairs; the observer circles the true target at 200 m, 25 m/s."""
    sensor = RangeBearingSensor(seed=seed, rate_hz=rate_hz, t0_s=t_start_s)
    out = []
    for tr in sample(paper_5_1_target(), 1.0 / rate_hz, t_start_s + duration_s):
        if tr.t_s < t_start_s - 1e-9:
            continue
        phase = 0.125 * tr.t_s
        on = tr.north_m + 200.0 * math.cos(phase)
        oe = tr.east_m + 200.0 * math.sin(phase)
        d = sensor.measure(tr.t_s, on, oe, tr)
        assert d is not None
        out.append((tr, Detection(d.t_s, d.range_m, d.bearing_rad, d.sigma_range_m,
                                  d.sigma_bearing_rad, d.observer_north_m, d.observer_east_m)))
    return out
