"""Range-bearing target-detection sensor (the paper's sensor, section 2.2 / 5.1).

Frame: local NED. ``range_m`` is the HORIZONTAL range from the observer to the
target; ``bearing_rad`` is the NED bearing of the target from the observer
(from north, clockwise, wrapped to (-pi, pi]). Noise is Gaussian and white,
``sigma_range_m`` on range and ``sigma_bearing_rad`` on bearing, drawn from the
sensor's own seeded ``numpy.random.Generator``.

Timing: detections are due on the grid ``t0 + k / rate_hz``; ``measure`` is
called with any time and returns a detection only when a grid point has been
reached since the last one (so a fixed-step simulation and an emulator with
arbitrary steps produce the same schedule when their times hit the grid).
A detection is also dropped with probability ``dropout_probability`` and when
the true range exceeds ``max_range_m``. The emulator encodes a detection as
MAVLink TARGET_RELATIVE in LOCAL_OFFSET_NED with ``x = r cos(phi)``,
``y = r sin(phi)`` and ``pos_std = (sigma_range_m, sigma_bearing_rad * r, .)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.angles import wrap_angle
from sim_bridge.world.target import TargetTruth

# Grid points are hit by accumulated floating-point time; accept this much early.
_TIME_SLACK_S = 1e-9


@dataclass(frozen=True, slots=True)
class SensorDetection:
    """One noisy detection, with the observer position it was taken from."""

    t_s: float
    range_m: float
    bearing_rad: float
    sigma_range_m: float
    sigma_bearing_rad: float
    observer_north_m: float
    observer_east_m: float
    sensor_id: int = 0

    @property
    def rel_north_m(self) -> float:
        """North offset of the target from the observer (``r cos(phi)``)."""
        return self.range_m * math.cos(self.bearing_rad)

    @property
    def rel_east_m(self) -> float:
        """East offset of the target from the observer (``r sin(phi)``)."""
        return self.range_m * math.sin(self.bearing_rad)


@dataclass(slots=True)
class RangeBearingSensor:
    """Seeded range-bearing sensor; stateful only in its schedule and its RNG.

    ``rate_hz`` > 0; ``sigma_range_m`` and ``sigma_bearing_rad`` >= 0 (zero gives
    noise-free detections, reported with the stated sigma); ``max_range_m`` > 0
    (``inf`` for unlimited); ``dropout_probability`` in [0, 1).
    """

    sigma_range_m: float = 20.0
    sigma_bearing_rad: float = 0.01
    rate_hz: float = 10.0
    max_range_m: float = math.inf
    dropout_probability: float = 0.0
    seed: int = 0
    t0_s: float = 0.0
    sensor_id: int = 0
    rng: np.random.Generator = field(init=False, repr=False)
    _next_index: int = field(init=False, default=0, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma_range_m) and self.sigma_range_m >= 0.0):
            raise ValueError("sigma_range_m must be finite and >= 0")
        if not (math.isfinite(self.sigma_bearing_rad) and self.sigma_bearing_rad >= 0.0):
            raise ValueError("sigma_bearing_rad must be finite and >= 0")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError("rate_hz must be finite and > 0")
        if not self.max_range_m > 0.0:
            raise ValueError("max_range_m must be > 0")
        if not 0.0 <= self.dropout_probability < 1.0:
            raise ValueError("dropout_probability must be in [0, 1)")
        self.rng = np.random.default_rng(self.seed)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def next_due_s(self) -> float:
        """Time of the next scheduled detection."""
        return self.t0_s + self._next_index / self.rate_hz

    def is_due(self, t_s: float) -> bool:
        return t_s + _TIME_SLACK_S >= self.next_due_s()

    def measure(self, t_s: float, observer_north_m: float, observer_east_m: float,
                target: TargetTruth) -> SensorDetection | None:
        """Detection at ``t_s`` if one is due (and not dropped or out of range), else None.

        ``target`` must be the truth at ``t_s``. Missed grid points (a caller
        stepping slower than ``rate_hz``) are skipped, not queued: one call gives
        at most one detection, stamped ``t_s``.
        """
        if not self.is_due(t_s):
            return None
        # Skip to the first grid point after t_s so a slow caller does not get bursts.
        self._next_index = math.floor((t_s + _TIME_SLACK_S - self.t0_s) * self.rate_hz) + 1
        # Draw every random number on every due call, dropped or not, so one
        # seed gives the same noise sequence whatever the dropout and range limit.
        drop_u = float(self.rng.random())
        noise_r, noise_b = self.rng.standard_normal(2)
        dn = target.north_m - observer_north_m
        de = target.east_m - observer_east_m
        true_range_m = math.hypot(dn, de)
        if drop_u < self.dropout_probability or true_range_m > self.max_range_m:
            return None
        # A range sensor never reports a negative range: reflect at zero (matters
        # only within a few sigma of overflight).
        range_m = abs(true_range_m + self.sigma_range_m * float(noise_r))
        bearing = wrap_angle(math.atan2(de, dn) + self.sigma_bearing_rad * float(noise_b))
        return SensorDetection(t_s, range_m, bearing, self.sigma_range_m,
                               self.sigma_bearing_rad, observer_north_m, observer_east_m,
                               self.sensor_id)
