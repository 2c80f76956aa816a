"""Wind from the wind triangle, low-passed: ``w = v_ground - V_air (cos psi, sin psi)``.

Frame: local NED, m/s; heading from north, clockwise positive. Sans-io: every
sample carries its own time, nothing here reads a clock.
"""

from __future__ import annotations

import math


def wind_triangle(vel_north_m_s: float, vel_east_m_s: float, airspeed_m_s: float,
                  heading_rad: float) -> tuple[float, float]:
    """``(north, east)`` wind: ground velocity minus the air velocity along the heading."""
    return (vel_north_m_s - airspeed_m_s * math.cos(heading_rad),
            vel_east_m_s - airspeed_m_s * math.sin(heading_rad))


class WindFromTelemetry:
    """Wind triangle samples through a first-order low-pass of time constant ``time_constant_s``.

    One sample is noisy (airspeed and heading errors show as a wind that turns
    with the aircraft) but on an orbit those errors point all around the circle
    and average out. The estimate is ``ready`` once samples have covered one
    time constant; a gap longer than that starts the average again.
    """

    MIN_AIRSPEED_M_S = 5.0  # below this the aircraft is not flying on its wing

    def __init__(self, time_constant_s: float = 20.0) -> None:
        if not (math.isfinite(time_constant_s) and time_constant_s > 0.0):
            raise ValueError("time_constant_s must be finite and > 0")
        self.time_constant_s = time_constant_s
        self.north_m_s = 0.0
        self.east_m_s = 0.0
        self.covered_s = 0.0
        self.last_t_s = math.nan

    @property
    def ready(self) -> bool:
        return self.covered_s >= self.time_constant_s

    def sample(self, t_s: float, vel_north_m_s: float, vel_east_m_s: float,
               airspeed_m_s: float, yaw_rad: float) -> bool:
        """Take one triangle sample at ``t_s``; False (ignored) if it is not usable."""
        vals = (t_s, vel_north_m_s, vel_east_m_s, airspeed_m_s, yaw_rad)
        if not all(math.isfinite(v) for v in vals) or airspeed_m_s < self.MIN_AIRSPEED_M_S:
            return False
        wn, we = wind_triangle(vel_north_m_s, vel_east_m_s, airspeed_m_s, yaw_rad)
        if math.isnan(self.last_t_s):
            self.north_m_s, self.east_m_s, self.last_t_s = wn, we, t_s
            return True
        dt = t_s - self.last_t_s
        if dt <= 0.0:
            return False
        if dt > self.time_constant_s:  # a long gap: start again
            self.north_m_s, self.east_m_s, self.covered_s = wn, we, 0.0
        else:
            alpha = -math.expm1(-dt / self.time_constant_s)
            self.north_m_s += alpha * (wn - self.north_m_s)
            self.east_m_s += alpha * (we - self.east_m_s)
            self.covered_s += dt
        self.last_t_s = t_s
        return True
