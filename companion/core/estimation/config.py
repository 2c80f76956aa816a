"""Estimator settings, with units and valid ranges (frozen, validated).

One process-noise setting serves every filter's common parts (position floor,
speed random walk, turn-rate random walk); the CV model's heading random walk
stands in for the turn rate it does not model. The defaults are the values
tuned once on a ``paper-5.1`` calibration seed set disjoint from the
evaluation's (README, "Estimation evaluation").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    """Process noise (continuous-time spectral densities), gate and IMM switching.

    - ``position_noise_m2_s`` >= 0: white-noise floor on north/east.
    - ``speed_noise_m2_s3`` > 0: speed random walk.
    - ``turn_rate_noise_rad2_s3`` > 0: turn-rate random walk ``q_b`` (bias models).
    - ``heading_noise_rad2_s`` > 0: heading random walk of the constant-velocity
      models (CV CKF, IMM's CV mode).
    - ``gate_probability`` in (0, 1): chi-square gate on the 2-dof NIS.
    - ``min_range_m`` >= 0: detections closer than this are SINGULAR.
    - ``imm_cv_sojourn_s``, ``imm_ct_sojourn_s`` > 0: mean time in each IMM mode
      (continuous-time Markov switching, so any prediction interval works).
    - ``imm_ct_turn_rate_noise_rad2_s3`` > 0: the IMM's coordinated-turn mode ``q_b``.
    - ``imm_cv_turn_rate_sigma_rad_s`` > 0: the turn-rate spread the CV mode keeps
      (its turn rate is pinned to zero; a small floor keeps the 5x5 covariance PD).
    """

    position_noise_m2_s: float = 0.01
    speed_noise_m2_s3: float = 0.05
    turn_rate_noise_rad2_s3: float = 1e-4
    heading_noise_rad2_s: float = 2e-3
    gate_probability: float = 0.999
    min_range_m: float = 1.0
    imm_cv_sojourn_s: float = 30.0
    imm_ct_sojourn_s: float = 30.0
    imm_ct_turn_rate_noise_rad2_s3: float = 1e-4
    imm_cv_turn_rate_sigma_rad_s: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if not math.isfinite(val):
                raise ValueError(f"{f.name} = {val} must be finite")
        if self.position_noise_m2_s < 0.0 or self.min_range_m < 0.0:
            raise ValueError("position_noise_m2_s and min_range_m must be >= 0")
        for name in ("speed_noise_m2_s3", "turn_rate_noise_rad2_s3", "heading_noise_rad2_s",
                     "imm_cv_sojourn_s", "imm_ct_sojourn_s", "imm_ct_turn_rate_noise_rad2_s3",
                     "imm_cv_turn_rate_sigma_rad_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if not 0.0 < self.gate_probability < 1.0:
            raise ValueError("gate_probability must be in (0, 1)")
