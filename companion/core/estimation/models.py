"""Target motion and range-bearing measurement models (paper section 2.2, eqs. 6-12).

Frame: local NED. Target state ``[north_m, east_m, heading_rad, speed_m_s]``
(heading from north, clockwise), turn rate ``omega`` (rad/s, clockwise
positive) either as the OTSCKF's random-walk bias or as a fifth state.
Continuous dynamics ``n' = v cos psi, e' = v sin psi, psi' = omega, v' = w_v``.

All functions are vectorised over rows (cubature points): ``X`` has shape
``(m, n)``. The constant-turn step is integrated exactly over ``dt_s``
(docs/estimation.md, "Time update over `T`") along
:func:`companion.core.arc.constant_turn_arc`, the chord
``dn = v T sinc(omega T / 2) cos(psi + omega T / 2)``: the exact expression
``(v / omega)(sin(psi + omega T) - sin psi)`` without a branch or a cancellation
at ``omega -> 0``.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from companion.core.arc import constant_turn_arc
from companion.core.geometry import FloatArray, wrap_angle


class MotionModel(Protocol):
    """A filter's motion: its state dimension, the step of ``k x dim`` points over
    ``dt_s`` and the process noise of that step."""

    @property
    def dim(self) -> int: ...

    def propagate(self, X: FloatArray, dt_s: float) -> FloatArray: ...

    def noise(self, dt_s: float) -> FloatArray: ...


HEADING = 2  # index of the heading in every state vector here
SPEED = 3  # index of the speed


def non_negative_speed(x: FloatArray, P: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Map ``(psi, v)`` with ``v < 0`` to the same motion ``(psi + pi, -v)``.

    The kinematics only see ``v (cos psi, sin psi)``, so a filter can drift to a
    negative speed with the heading reversed; this reparametrisation is exact
    (Jacobian ``diag(1, 1, 1, -1, ...)``: the speed row and column of ``P``
    change sign) and keeps the reported heading the direction of travel.
    Returns the inputs themselves when the speed is not negative.
    """
    if x[SPEED] >= 0.0:
        return x, P
    return reverse_speed(x, P)


def reverse_speed(x: FloatArray, P: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(psi, v) -> (psi + pi, -v)`` on copies of ``x`` and ``P`` (see above)."""
    x = x.copy()
    x[SPEED] = -x[SPEED]
    x[HEADING] = wrap_angle(float(x[HEADING]) + math.pi)
    P = P.copy()
    P[SPEED, :] *= -1.0
    P[:, SPEED] *= -1.0
    return x, P


def constant_turn(X: FloatArray, omega_rad_s: FloatArray | float, dt_s: float) -> FloatArray:
    """Propagate rows ``[n, e, psi, v, ...]`` over ``dt_s`` at turn rate ``omega`` (exact).

    ``omega_rad_s`` is one rate or one per row. Columns after the fourth are
    copied unchanged (the turn rate itself, for the augmented state). Heading is
    not wrapped here (callers wrap deviations). Row by row on floats: there are
    2n cubature points, where a numpy call costs as much as a row's arithmetic.
    """
    rows = X[:, :4].tolist()
    dt = float(dt_s)
    if np.ndim(omega_rad_s) == 0:
        w = float(omega_rad_s)
        moved = [constant_turn_arc(n, e, psi, v, w, dt) for n, e, psi, v in rows]
    else:
        omegas = np.asarray(omega_rad_s, dtype=np.float64).tolist()
        moved = [constant_turn_arc(n, e, psi, v, w, dt)
                 for (n, e, psi, v), w in zip(rows, omegas, strict=True)]
    Y = X.copy()
    if moved:
        Y[:, :3] = moved
    return Y


def constant_turn_bias_jacobian(x: FloatArray, omega_rad_s: float, dt_s: float) -> FloatArray:
    """``B = d f / d omega`` of :func:`constant_turn` at one state.

    docs/estimation.md, "Time update over `T`".

    Differentiating ``v T s(wT/2) [cos, sin](psi + wT/2)`` with ``s = sinc``:
    ``dn/dw = v T (T/2) [s'(h) cos(mid) - s(h) sin(mid)]``, similarly ``de/dw``;
    ``dpsi/dw = T``. Same values as the note's closed form, without its
    small-``wT`` branch for ``s`` (``s'`` keeps a series below 1e-4).
    """
    return np.array(constant_turn_bias_jacobian_terms(float(x[3]), float(x[2]), omega_rad_s,
                                                      dt_s))


def constant_turn_bias_jacobian_terms(speed_m_s: float, heading_rad: float, omega_rad_s: float,
                                      dt_s: float) -> tuple[float, float, float, float]:
    """The four entries of :func:`constant_turn_bias_jacobian`, as floats (no array)."""
    h = 0.5 * omega_rad_s * dt_s
    mid = heading_rad + h
    if abs(h) < 1e-4:
        s = 1.0 - h * h / 6.0
        ds = -h / 3.0 + h**3 / 30.0
    else:
        s = math.sin(h) / h
        ds = (math.cos(h) - s) / h
    k = speed_m_s * dt_s * 0.5 * dt_s
    c, sn = math.cos(mid), math.sin(mid)
    return k * (ds * c - s * sn), k * (ds * sn + s * c), dt_s, 0.0


def range_bearing(X: FloatArray, observer_north_m: float, observer_east_m: float) -> FloatArray:
    """Rows ``[range_m, bearing_rad]`` of the target positions in ``X[:, :2]`` (eq. 12).

    Horizontal range and NED bearing (from north, clockwise) seen from the observer.
    """
    dn = X[:, 0] - observer_north_m
    de = X[:, 1] - observer_east_m
    Z = np.empty((X.shape[0], 2))
    Z[:, 0] = np.hypot(dn, de)
    Z[:, 1] = np.arctan2(de, dn)
    return Z


def speed_heading_noise(dt_s: float, position_m2_s: float, heading_rad2_s: float,
                        speed_m2_s3: float) -> FloatArray:
    """Process noise of ``[n, e, psi, v]`` over ``dt_s``: independent random walks.

    Spectral densities: position ``position_m2_s`` (a small floor that keeps the
    covariance well conditioned), heading ``heading_rad2_s`` (the CV model's
    stand-in for unmodelled turns), speed ``speed_m2_s3``.
    """
    return np.diag([position_m2_s * dt_s, position_m2_s * dt_s, heading_rad2_s * dt_s,
                    speed_m2_s3 * dt_s])


def turn_rate_noise(dt_s: float, turn_rate_rad2_s3: float) -> tuple[float, float, float]:
    """Turn-rate random walk (spectral density ``q_b``) integrated into the heading.

    Returns ``(Q_psi_psi, Q_psi_b, Q_b)`` = ``q_b (T^3/3, T^2/2, T)``, the exact
    discretisation of white noise on ``omega`` with ``psi' = omega``: the heading
    part and the cross term ``Q_xb`` of Hsieh & Chen's model.
    """
    q = turn_rate_rad2_s3
    return q * dt_s**3 / 3.0, q * dt_s**2 / 2.0, q * dt_s
