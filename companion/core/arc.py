"""The constant-turn arc: motion at constant speed and turn rate (paper eq. 2).

Frame: local NED; heading from north, clockwise positive; turn rate ``omega``
clockwise positive. Over ``T`` from heading ``psi`` at speed ``v`` the exact
displacement ``(v / omega) (sin(psi + omega T) - sin psi, cos psi - cos(psi + omega T))``
is the chord ``v T sinc(h)`` along the mid heading ``psi + h``, ``h = omega T / 2``:
the same numbers without a branch and without cancellation as ``omega -> 0``.

The estimators' models, guidance's target extrapolation and the vehicle
tracker's own-state extrapolation all move along this one arc.
"""

from __future__ import annotations

import math


def half_turn_and_chord(turn_rate_rad_s: float, dt_s: float) -> tuple[float, float]:
    """``(h, k)``: half the heading change ``h = omega T / 2`` and the chord per unit
    speed ``k = T sin(h) / h`` (``T`` at ``h = 0``)."""
    h = 0.5 * turn_rate_rad_s * dt_s
    return h, dt_s * (math.sin(h) / h if h != 0.0 else 1.0)


def constant_turn_arc(north_m: float, east_m: float, heading_rad: float, speed_m_s: float,
                      turn_rate_rad_s: float, dt_s: float) -> tuple[float, float, float]:
    """``(north_m, east_m, heading_rad)`` after ``dt_s`` on the arc (heading not wrapped).

    Any ``dt_s`` sign: a negative one goes back along the same arc.
    """
    h, chord_per_speed = half_turn_and_chord(turn_rate_rad_s, dt_s)
    chord = speed_m_s * chord_per_speed
    mid = heading_rad + h
    return north_m + chord * math.cos(mid), east_m + chord * math.sin(mid), heading_rad + 2.0 * h
