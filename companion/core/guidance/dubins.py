"""Shortest time to reach the standoff circle tangentially at the bank limit.

The physical reference for convergence times (docs/guidance.md, "Dubins capture bound"): a
point-mass aircraft at constant speed V with a minimum turn radius
``rho = V^2 / (g tan(phi_max))`` and instantaneous bank. The candidate paths are
turn-then-straight (Dubins CS): turn right or left at rho through any angle,
then fly straight along a line that is tangent to the circle of radius R in the
orbit's sense (centre on the right for a clockwise orbit), ending at the
tangent point. The answer is the minimum over both turn directions and all
tangent solutions.

Moving target: the target is taken to keep its initial velocity; the straight
leg is then a straight line in the target-relative frame with relative velocity
``V h - v_t``, and it must be tangent to the circle in that frame. For a static
target this is the classical CS bound. Not considered: turn-turn (CC) paths,
which can be shorter when starting within a few turn radii of the circle, so
near the circle this is an upper estimate of the true minimum; far from it (as
in the paper's scenarios) CS is the optimal family. Frame: NED, headings from
north clockwise.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from companion.core.geometry import GRAVITY_M_S2

_GRID = 4096


def min_turn_radius_m(speed_m_s: float, bank_limit_rad: float) -> float:
    """Coordinated-turn radius at the bank limit, V^2 / (g tan(phi_max))."""
    return speed_m_s * speed_m_s / (GRAVITY_M_S2 * math.tan(bank_limit_rad))


def dubins_time_to_circle_s(
    own_ne_m: tuple[float, float],
    heading_rad: float,
    speed_m_s: float,
    bank_limit_rad: float,
    target_ne_m: tuple[float, float],
    radius_m: float,
    sign: float = 1.0,
    target_vel_ne_m_s: tuple[float, float] = (0.0, 0.0),
) -> float:
    """Minimum CS time (s) to fly tangentially onto the circle; NaN if none exists.

    ``sign`` +1 for a clockwise orbit, -1 for counter-clockwise.
    """
    if not (speed_m_s > math.hypot(*target_vel_ne_m_s) and radius_m > 0.0):
        return math.nan
    rho = min_turn_radius_m(speed_m_s, bank_limit_rad)
    rate = speed_m_s / rho
    # Two full turns: enough for a slow target, for which the geometry repeats slowly.
    theta = np.linspace(0.0, 4.0 * math.pi, 2 * _GRID)
    best = math.inf
    for turn in (1.0, -1.0):
        def miss_and_time(th: float | np.ndarray, turn: float = turn
                          ) -> tuple[np.ndarray, np.ndarray]:
            th = np.asarray(th, dtype=np.float64)
            t1 = th / rate
            psi = heading_rad + turn * th
            pn = own_ne_m[0] + turn * rho * (np.sin(psi) - math.sin(heading_rad))
            pe = own_ne_m[1] + turn * rho * (math.cos(heading_rad) - np.cos(psi))
            qn = pn - (target_ne_m[0] + target_vel_ne_m_s[0] * t1)
            qe = pe - (target_ne_m[1] + target_vel_ne_m_s[1] * t1)
            wn = speed_m_s * np.cos(psi) - target_vel_ne_m_s[0]
            we = speed_m_s * np.sin(psi) - target_vel_ne_m_s[1]
            w = np.hypot(wn, we)
            # Signed distance of the centre from the relative line (right positive).
            side = (-qn * -we + -qe * wn) / w
            along = -(qn * wn + qe * we) / w
            return side - sign * radius_m, t1 + along / w
        miss, _ = miss_and_time(theta)
        for i in np.flatnonzero(np.signbit(miss[:-1]) != np.signbit(miss[1:])):
            root = brentq(lambda x: float(miss_and_time(x)[0]), theta[i], theta[i + 1],
                          xtol=1e-12)
            _, total = miss_and_time(root)
            t1 = root / rate
            if float(total) >= t1 - 1e-9:  # the tangent point lies ahead
                best = min(best, float(total))
        if abs(float(miss[0])) < 1e-9 and float(miss_and_time(0.0)[1]) >= 0.0:
            best = min(best, float(miss_and_time(0.0)[1]))
    return best if math.isfinite(best) else math.nan
