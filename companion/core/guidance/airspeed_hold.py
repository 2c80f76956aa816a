"""Airspeed hold through thrust, for PX4 OFFBOARD attitude / body-rate control.

PX4 in OFFBOARD attitude (or rate) control takes thrust from the set-point and
ignores DO_CHANGE_SPEED, so the companion owns the airspeed there: thrust =
trim + PI on the airspeed error (m/s), clamped to [thrust_min, thrust_max],
slewed at most ``rate_limit_1_s`` per second. Anti-windup by conditional
integration: the integrator only moves when the output is not saturated in the
error's direction (clamp or slew), so it never winds up against a limit.

Sans-io: ``update(t_s, airspeed_cmd_m_s, airspeed_m_s)`` takes time as an
argument and keeps only its integrator, last output and last time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class AirspeedHoldGains:
    """Gains and limits (thrust is normalised 0..1)."""

    trim_thrust: float = 0.6  # thrust at trim airspeed (PX4 FW_THR_TRIM), [0, 1]
    kp_per_m_s: float = 0.05  # thrust per m/s of airspeed error, >= 0
    ki_per_m: float = 0.02  # thrust per m/s*s of integrated error, >= 0
    thrust_min: float = 0.05  # [0, thrust_max)
    thrust_max: float = 1.0  # (thrust_min, 1]
    rate_limit_1_s: float = 0.5  # largest thrust change per second, > 0
    max_dt_s: float = 0.5  # a longer gap restarts from the last output (no big step)

    def __post_init__(self) -> None:
        vals = (self.trim_thrust, self.kp_per_m_s, self.ki_per_m, self.thrust_min,
                self.thrust_max, self.rate_limit_1_s, self.max_dt_s)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("airspeed hold gains must be finite")
        if not 0.0 <= self.thrust_min < self.thrust_max <= 1.0:
            raise ValueError("need 0 <= thrust_min < thrust_max <= 1")
        if not self.thrust_min <= self.trim_thrust <= self.thrust_max:
            raise ValueError("trim_thrust must be within [thrust_min, thrust_max]")
        if self.kp_per_m_s < 0.0 or self.ki_per_m < 0.0:
            raise ValueError("kp_per_m_s and ki_per_m must be >= 0")
        if self.rate_limit_1_s <= 0.0 or self.max_dt_s <= 0.0:
            raise ValueError("rate_limit_1_s and max_dt_s must be > 0")


class AirspeedHold:
    """PI airspeed hold on thrust with clamp, slew limit and conditional integration."""

    def __init__(self, gains: AirspeedHoldGains) -> None:
        self.gains = gains
        self.integral = 0.0  # thrust contributed by the integrator
        self.thrust = gains.trim_thrust
        self.last_t_s = math.nan

    def reset(self, thrust: float | None = None) -> None:
        """Commands stopped: start again from ``thrust`` (default trim) next time."""
        self.integral = 0.0
        self.thrust = self.gains.trim_thrust if thrust is None else thrust
        self.last_t_s = math.nan

    def update(self, t_s: float, airspeed_cmd_m_s: float, airspeed_m_s: float) -> float:
        """Thrust for now; a non-finite input holds the last output (never NaN out)."""
        g = self.gains
        if not (math.isfinite(t_s) and math.isfinite(airspeed_cmd_m_s)
                and math.isfinite(airspeed_m_s)):
            return self.thrust
        dt = t_s - self.last_t_s if math.isfinite(self.last_t_s) else 0.0
        if not 0.0 <= dt <= g.max_dt_s:
            dt = 0.0
        self.last_t_s = t_s
        err = airspeed_cmd_m_s - airspeed_m_s
        step = g.rate_limit_1_s * dt  # 0 on the first call and at the same time again
        # What the output would be with the integral moved, and where it may go now.
        trial = self.integral + g.ki_per_m * err * dt
        raw = g.trim_thrust + g.kp_per_m_s * err + trial
        lo = max(g.thrust_min, min(self.thrust - step, g.thrust_max))
        hi = min(g.thrust_max, max(self.thrust + step, g.thrust_min))
        out = min(max(raw, lo), hi)
        pushing_up, pushing_down = raw > hi and err > 0.0, raw < lo and err < 0.0
        if not (pushing_up or pushing_down):
            self.integral = trial
        # The integrator alone never holds more than the thrust range.
        span = g.thrust_max - g.thrust_min
        self.integral = min(max(self.integral, -span), span)
        self.thrust = out
        return out


__all__ = ["AirspeedHold", "AirspeedHoldGains"]
