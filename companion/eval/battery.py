"""The guidance scenario battery: seeded cases harder than the paper's.

Documented in docs/guidance.md, "Scenario battery"; run with
``companion eval guidance --scenario battery``.

Frame: local NED, ``north_m``/``east_m``; headings, bearings and wind
directions from north, clockwise positive; wind is the velocity of the air
over the ground (the direction it blows towards), as ``WindModel`` has it.

``battery_cases(n_cases, seed)`` draws case ``i`` (0-based) from one
``np.random.default_rng(seed)``, in this order, the draws of case ``i`` after
those of case ``i - 1`` (so the first ``k`` cases of a larger battery are the
battery of ``k`` cases):

1. airspeed ``Va``: 22 or 25 m/s, probability 1/2 each;
2. standoff radius ``R``: 200 or 300 m, probability 1/2 each;
3. target speed ``V_t``: uniform in [0, 0.6] ``Va``;
4. the target's maximum turn rate: uniform in [0, 0.1] rad/s;
5. the target script's seed: an integer uniform in [0, 2^32);
6. mean wind speed: uniform in [0, 0.3] ``Va``; its direction (towards):
   uniform in [-pi, pi);
7. gust sigma (per axis, ``WindModel``'s Gauss-Markov gusts, time constant 5 s):
   uniform in [0, 1.5] m/s;
8. own start: range from the target's start uniform in [400, 900] m, at a
   bearing (seen from the target) uniform in [-pi, pi); own heading uniform in
   [-pi, pi).

The orbit direction is not drawn: even cases fly ``cw``, odd ones ``ccw``.
The target starts at the origin and flies
``sim_bridge.world.target.battery_target(seed, duration, V_t, max turn rate)``:
a uniform initial heading, then straight legs alternating with constant
turns or S-turns (sine turn rate, period uniform in [20, 60] s), every leg
``max(5 s, Exponential(30 s))`` long and ``|turn rate| <= max`` throughout.
Every case lasts 300 s.

Feasibility (``case_feasibility``): the target truth is sampled every second
of the run; at each sample the effective wind is ``|w_mean - v_t(t)| + 2
gust_sigma`` and the target's normal acceleration ``V_t |omega_t(t)|``, and
``companion.core.guidance.feasibility.orbit_feasibility`` gives the peak
demand round the circle against 0.85 of ``g tan(bank limit)``. The case's
figure is the worst sample's: a case is *bank-limited* when at some time of
the run the bank limit cannot hold the circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from companion.core.guidance.feasibility import Feasibility, orbit_feasibility
from sim_bridge.world.target import ManoeuvringTarget, battery_target, sample
from sim_bridge.world.wind import WindModel

AIRSPEEDS_M_S = (22.0, 25.0)
RADII_M = (200.0, 300.0)
TARGET_SPEED_MAX_FRACTION = 0.6  # of the airspeed
MAX_TURN_RATE_MAX_RAD_S = 0.1
WIND_SPEED_MAX_FRACTION = 0.3  # of the airspeed
GUST_SIGMA_MAX_M_S = 1.5
START_RANGE_M = (400.0, 900.0)
DURATION_S = 300.0
FEASIBILITY_MARGIN = 0.85  # orbit_feasibility's default: the rest is for the feedback
FEASIBILITY_STEP_S = 1.0
GUST_SIGMAS_IN_WIND = 2.0  # gusts count as 2 sigma of extra effective wind

Direction = Literal["cw", "ccw"]


def _check_finite(**values: float) -> None:
    for name, v in values.items():
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")


@dataclass(frozen=True, slots=True)
class BatteryCase:
    """One battery case; the target starts at the origin.

    seed: the target script's seed (``battery_target``), an integer >= 0.
    target_speed_m_s: in [0, airspeed_m_s).
    max_turn_rate_rad_s: the target's largest |turn rate|, rad/s, >= 0.
    wind_north_m_s, wind_east_m_s: mean wind (towards), m/s, NED.
    gust_sigma_m_s: gust standard deviation per axis, m/s, >= 0.
    direction: orbit direction seen from above, "cw" or "ccw".
    airspeed_m_s: > 0. radius_m: standoff radius, m, > 0.
    own_north_m, own_east_m: own start, m, NED; own_heading_rad: from north, cw.
    duration_s: > 0.
    """

    label: str
    seed: int
    target_speed_m_s: float
    max_turn_rate_rad_s: float
    wind_north_m_s: float
    wind_east_m_s: float
    gust_sigma_m_s: float
    direction: Direction
    airspeed_m_s: float
    radius_m: float
    own_north_m: float
    own_east_m: float
    own_heading_rad: float
    duration_s: float = DURATION_S

    def __post_init__(self) -> None:
        _check_finite(target_speed_m_s=self.target_speed_m_s,
                      max_turn_rate_rad_s=self.max_turn_rate_rad_s,
                      wind_north_m_s=self.wind_north_m_s, wind_east_m_s=self.wind_east_m_s,
                      gust_sigma_m_s=self.gust_sigma_m_s, airspeed_m_s=self.airspeed_m_s,
                      radius_m=self.radius_m, own_north_m=self.own_north_m,
                      own_east_m=self.own_east_m, own_heading_rad=self.own_heading_rad,
                      duration_s=self.duration_s)
        if self.seed < 0:
            raise ValueError(f"seed {self.seed} must be >= 0")
        if not (self.airspeed_m_s > 0.0 and self.radius_m > 0.0 and self.duration_s > 0.0):
            raise ValueError("airspeed_m_s, radius_m and duration_s must be > 0")
        if not 0.0 <= self.target_speed_m_s < self.airspeed_m_s:
            raise ValueError(f"target_speed_m_s {self.target_speed_m_s} not in "
                             f"[0, airspeed {self.airspeed_m_s})")
        if self.max_turn_rate_rad_s < 0.0 or self.gust_sigma_m_s < 0.0:
            raise ValueError("max_turn_rate_rad_s and gust_sigma_m_s must be >= 0")
        if self.direction not in ("cw", "ccw"):
            raise ValueError(f"direction {self.direction!r} not 'cw' or 'ccw'")

    @property
    def wind_speed_m_s(self) -> float:
        return math.hypot(self.wind_north_m_s, self.wind_east_m_s)

    @property
    def start_range_m(self) -> float:
        """Own start's distance from the target's start (the origin), m."""
        return math.hypot(self.own_north_m, self.own_east_m)

    def target(self) -> ManoeuvringTarget:
        return battery_target(self.seed, self.duration_s, self.target_speed_m_s,
                              self.max_turn_rate_rad_s)

    def wind(self) -> WindModel:
        return WindModel(self.wind_north_m_s, self.wind_east_m_s, self.gust_sigma_m_s)


def _label(i: int, direction: str, airspeed_m_s: float, radius_m: float,
           target_speed_m_s: float, wind_m_s: float) -> str:
    return (f"b{i:02d} {direction} Va{airspeed_m_s:g} R{radius_m:g} Vt{target_speed_m_s:.1f} "
            f"w{wind_m_s:.1f}")


def battery_cases(n_cases: int = 24, seed: int = 0,
                  duration_s: float = DURATION_S) -> list[BatteryCase]:
    """The first ``n_cases`` cases of battery ``seed`` (distributions: the module docstring)."""
    if n_cases < 0:
        raise ValueError(f"n_cases {n_cases} must be >= 0")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n_cases):
        va = float(rng.choice(AIRSPEEDS_M_S))
        radius = float(rng.choice(RADII_M))
        vt = float(rng.uniform(0.0, TARGET_SPEED_MAX_FRACTION * va))
        max_rate = float(rng.uniform(0.0, MAX_TURN_RATE_MAX_RAD_S))
        target_seed = int(rng.integers(2**32))
        wind = float(rng.uniform(0.0, WIND_SPEED_MAX_FRACTION * va))
        wind_dir = float(rng.uniform(-math.pi, math.pi))
        gust = float(rng.uniform(0.0, GUST_SIGMA_MAX_M_S))
        start_range = float(rng.uniform(*START_RANGE_M))
        start_bearing = float(rng.uniform(-math.pi, math.pi))
        heading = float(rng.uniform(-math.pi, math.pi))
        direction: Direction = "cw" if i % 2 == 0 else "ccw"
        out.append(BatteryCase(
            label=_label(i, direction, va, radius, vt, wind), seed=target_seed,
            target_speed_m_s=vt, max_turn_rate_rad_s=max_rate,
            wind_north_m_s=wind * math.cos(wind_dir), wind_east_m_s=wind * math.sin(wind_dir),
            gust_sigma_m_s=gust, direction=direction, airspeed_m_s=va, radius_m=radius,
            own_north_m=start_range * math.cos(start_bearing),
            own_east_m=start_range * math.sin(start_bearing), own_heading_rad=heading,
            duration_s=duration_s))
    return out


def case_feasibility(case: BatteryCase, bank_limit_rad: float,
                     step_s: float = FEASIBILITY_STEP_S,
                     margin: float = FEASIBILITY_MARGIN) -> Feasibility:
    """The worst time of the run: the largest peak demand over the target truth sampled
    every ``step_s``, with the effective wind ``|w_mean - v_t| + 2 gust_sigma`` and the
    target acceleration ``V_t |omega_t|``; ``min_radius_m`` is the largest over the run
    (the smallest radius the usable demand holds at every sample).

    bank_limit_rad: the bank the aircraft may fly, rad; to account for an aircraft that
    turns at ``ratio g tan(bank) / V``, pass ``atan(ratio tan(limit))``.
    """
    if not 0.0 < bank_limit_rad < 0.5 * math.pi:
        raise ValueError(f"bank_limit_rad {bank_limit_rad} not in (0, pi/2)")
    wn, we = case.wind_north_m_s, case.wind_east_m_s
    extra = GUST_SIGMAS_IN_WIND * case.gust_sigma_m_s
    worst: Feasibility | None = None
    min_radius = 0.0
    for truth in sample(case.target(), step_s, case.duration_s):
        c = math.hypot(wn - truth.vel_north_m_s, we - truth.vel_east_m_s) + extra
        f = orbit_feasibility(case.airspeed_m_s, case.radius_m, c, bank_limit_rad,
                              truth.speed_m_s * abs(truth.turn_rate_rad_s), margin)
        min_radius = max(min_radius, f.min_radius_m)
        if worst is None or f.peak_accel_m_s2 > worst.peak_accel_m_s2:
            worst = f
    assert worst is not None  # sample() always gives the initial truth
    return Feasibility(worst.peak_accel_m_s2, worst.usable_accel_m_s2, min_radius)
