"""Estimator settings, with units and valid ranges (frozen, validated).

One process-noise setting serves every filter's common parts (position floor,
speed random walk, turn-rate random walk); the CV model's heading random walk
stands in for the turn rate it does not model.

The defaults were tuned once, on ``paper-5.1`` with calibration seed 1000
(6 runs; the evaluation uses seed 1), by the textbook consistency rule: on a
grid, the value whose ANEES is nearest the state dimension 4 among those with
a position RMSE within 2 % of the grid's best. The speed random walk was set
first to 0.05 m^2/s^3 so that the same setting also serves the paper-5.3
weave, whose speed varies between 8 and 15 m/s (0.01, better on the
constant-speed paper-5.1, let the closed-loop orbit error reach 49 m there).
The IMM's own parameters (CV-mode heading noise, sojourn times) were tuned
for its smallest RMSE with the same common parts. README, "Estimation
evaluation", lists the grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from companion.core.estimation.gnss_error import gnss_error_sigma


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    """Process noise (continuous-time spectral densities), gate and IMM switching.

    - ``position_noise_m2_s`` >= 0: white-noise floor on north/east.
    - ``speed_noise_m2_s3`` > 0: speed random walk.
    - ``turn_rate_noise_rad2_s3`` > 0: turn-rate random walk ``q_b`` (bias models).
    - ``heading_noise_rad2_s`` > 0: heading random walk of the CV CKF (large: it is
      the only way that model can follow a turn).
    - ``gate_probability`` in (0, 1): chi-square gate on the NIS (the measurement kind's
      degrees of freedom: 2, or 4 for a GNSS fix with velocity).
    - ``min_range_m`` >= 0: detections closer than this are SINGULAR.
    - ``imm_cv_sojourn_s``, ``imm_ct_sojourn_s`` > 0: mean time in each IMM mode
      (continuous-time Markov switching, so any prediction interval works).
    - ``imm_cv_heading_noise_rad2_s`` > 0: heading random walk of the IMM's CV mode
      (small: the IMM's CT mode, not heading noise, absorbs the turns).
    - ``imm_ct_turn_rate_noise_rad2_s3`` > 0: the IMM's coordinated-turn mode ``q_b``.
    - ``imm_cv_turn_rate_sigma_rad_s`` > 0: the turn-rate spread the CV mode keeps
      (its turn rate is pinned to zero; a small floor keeps the 5x5 covariance PD).
    - ``mm_steady_turn_rate_noise_rad2_s3``, ``mm_manoeuvre_turn_rate_noise_rad2_s3`` > 0:
      the turn-rate bias's random walk in the two modes of ``otsckf_imm``
      (:mod:`.otsckf_imm`): a turn held (straight, or a constant turn) and a turn changing.
    - ``mm_steady_sojourn_s``, ``mm_manoeuvre_sojourn_s`` > 0: mean time in each of them.
    - ``los_bias_sigma_rad`` >= 0: prior sigma of a camera's line-of-sight bias
      (azimuth and depression, the gimbal's attitude bias). Above 0 every filter
      carries the two biases as constant states of its own (the last two of its
      state; the OTSCKF's first stage) and estimates them from the
      ``LineOfSight`` measurements; 0 (the default) leaves them out, and the
      ``LineOfSight``'s own sigmas must then cover the bias.
    - ``los_bias_noise_rad2_s`` >= 0: random walk of those biases (0: constant).
    - ``gnss_error_sigma_m`` >= 0: stationary sigma per axis of a GNSS receiver's
      correlated position error (a first-order Gauss-Markov process of time constant
      ``gnss_error_tau_s`` > 0). Above 0 every filter carries it as two states
      ``[error_north_m, error_east_m]`` after its own, which a ``GnssFix``'s ``h``
      adds to the position (:mod:`.gnss_error`); the fix's own sigma is then the
      white part only. Not with the line-of-sight biases (one sensor's error
      states per track).
    """

    position_noise_m2_s: float = 0.01
    speed_noise_m2_s3: float = 0.05
    turn_rate_noise_rad2_s3: float = 5e-4
    heading_noise_rad2_s: float = 0.14
    gate_probability: float = 0.999
    min_range_m: float = 1.0
    imm_cv_sojourn_s: float = 100.0
    imm_ct_sojourn_s: float = 30.0
    imm_cv_heading_noise_rad2_s: float = 1e-4
    imm_ct_turn_rate_noise_rad2_s3: float = 5e-4
    imm_cv_turn_rate_sigma_rad_s: float = 1e-3
    mm_straight_sojourn_s: float = 60.0
    mm_steady_turn_rate_noise_rad2_s3: float = 1e-6
    mm_manoeuvre_turn_rate_noise_rad2_s3: float = 5e-4
    mm_steady_sojourn_s: float = 60.0
    mm_manoeuvre_sojourn_s: float = 20.0
    los_bias_sigma_rad: float = 0.0
    los_bias_noise_rad2_s: float = 0.0
    gnss_error_sigma_m: float = 0.0
    gnss_error_tau_s: float = 60.0

    def __post_init__(self) -> None:
        for f in fields(self):
            val = getattr(self, f.name)
            if not math.isfinite(val):
                raise ValueError(f"{f.name} = {val} must be finite")
        for name in ("position_noise_m2_s", "min_range_m", "los_bias_sigma_rad",
                     "los_bias_noise_rad2_s", "gnss_error_sigma_m"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0")
        for name in ("speed_noise_m2_s3", "turn_rate_noise_rad2_s3", "heading_noise_rad2_s",
                     "imm_cv_sojourn_s", "imm_ct_sojourn_s", "imm_ct_turn_rate_noise_rad2_s3",
                     "imm_cv_heading_noise_rad2_s",
                     "imm_cv_turn_rate_sigma_rad_s", "gnss_error_tau_s",
                     "mm_steady_turn_rate_noise_rad2_s3", "mm_manoeuvre_turn_rate_noise_rad2_s3",
                     "mm_steady_sojourn_s", "mm_manoeuvre_sojourn_s", "mm_straight_sojourn_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if not 0.0 < self.gate_probability < 1.0:
            raise ValueError("gate_probability must be in (0, 1)")
        if self.los_bias_sigma_rad >= 0.5 * math.pi:
            raise ValueError("los_bias_sigma_rad must be below pi / 2")
        if self.los_bias and self.gnss_error:
            raise ValueError("los_bias_sigma_rad and gnss_error_sigma_m: one sensor's error "
                             "states per track, not both")

    @property
    def los_bias(self) -> bool:
        """Whether the filters carry the line-of-sight bias states."""
        return self.los_bias_sigma_rad > 0.0

    @property
    def gnss_error(self) -> bool:
        """Whether the filters carry the GNSS error states."""
        return self.gnss_error_sigma_m > 0.0

    @property
    def error_states(self) -> bool:
        """Whether the filters carry two sensor error states after their own."""
        return self.los_bias or self.gnss_error

    @property
    def error_prior_sigma(self) -> float:
        """Those states' prior sigma each (rad or m; 0 without them)."""
        return self.los_bias_sigma_rad if self.los_bias else self.gnss_error_sigma_m


def sensor_error_config(config: EstimatorConfig | None, kind: str, *, sights_bias_sigma_rad: float,
                        geo_as_sight: bool, gnss_sigma_m: float, gnss_white_sigma_m: float,
                        gnss_error_tau_s: float) -> EstimatorConfig | None:
    """``config`` with the error states of a sensor ``kind`` (the service's and the
    evaluation's one rule): a cooperative target's GNSS error states when
    ``gnss_error_tau_s`` is above 0 (``sqrt(gnss_sigma^2 - white^2)`` of it correlated),
    the line-of-sight biases for sights (a camera, or a geolocation taken as sights) when
    ``sights_bias_sigma_rad`` is above 0; else ``config`` itself (None stays None: the
    defaults)."""
    if kind == "cooperative" and gnss_error_tau_s > 0.0:
        return replace(config or EstimatorConfig(), gnss_error_tau_s=gnss_error_tau_s,
                       gnss_error_sigma_m=gnss_error_sigma(gnss_sigma_m, gnss_white_sigma_m))
    sights = kind == "camera" or (kind == "geo" and geo_as_sight)
    if sights and sights_bias_sigma_rad > 0.0:
        return replace(config or EstimatorConfig(), los_bias_sigma_rad=sights_bias_sigma_rad)
    return config
