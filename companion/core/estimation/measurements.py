"""Measurement models: one small pure model per measurement kind, for every estimator.

Frame: local NED, angles from north clockwise; the target moves on a terrain
plane. Points are rows of target states ``[north_m, east_m, heading_rad,
speed_m_s, ...]`` (cubature points, ``k x n`` with ``n >= 4``); every ``h`` is
vectorised over them. For each kind (``docs/sensors.md``):

* ``Detection`` (range-bearing): ``h = (hypot(dn, de), atan2(de, dn))`` (paper
  eq. 12); 2 dof; the bearing (component 1) is an angle.
* ``LineOfSight`` (gimbal camera): ``h = (atan2(de, dn), atan2(H, hypot(dn, de)))``;
  2 dof; the azimuth (component 0) is an angle.
* ``PositionFix`` (geolocating camera): ``h = (n, e)``; 2 dof.
* ``GnssFix`` (cooperative target): ``h = (n, e, v cos psi, v sin psi)``, 4 dof;
  ``h = (n, e)``, 2 dof, when its velocity is unknown (NaN).

``dn, de`` are the target's offsets from the observer or camera, ``H`` the
camera's height above the terrain plane. The azimuth and the bearing are
angles: their means are circular and their residuals and deviations wrapped.
The depression needs neither: for any point it lies in ``(0, pi/2]``.

A camera's line of sight can carry a bias of its own (the gimbal's attitude
bias, constant over a flight): with ``los_bias=True`` a ``LineOfSight``'s ``h``
adds the points' last two components, ``[bias_azimuth_rad, bias_depression_rad]``,
to the geometric angles (the filters that estimate the bias carry it there,
``EstimatorConfig.los_bias_sigma_rad``). Likewise a GNSS receiver's correlated
error: with ``gnss_error=True`` a ``GnssFix``'s ``h`` adds the last two
components, ``[error_north_m, error_east_m]``, to the position. The other kinds
ignore those components.

:func:`check_measurement` validates a measurement with the typed rejections of
:mod:`companion.core.estimation.base`; :func:`measurement_model` gives what a
cubature update needs (``z``, ``R`` and its factor, ``h``, the angle components,
the degrees of freedom for the NIS gate); :func:`ground_position` is the target
position one measurement implies alone, with its covariance (track start and
plausibility); :func:`initial_prior` the filter's starting mean and covariance.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial

import numpy as np

from companion.core.estimation.base import (
    Rejection,
    RejectionReason,
    check_detection,
    check_prior,
    detection_prior,
)
from companion.core.estimation.models import range_bearing
from companion.core.geometry import FloatArray, wrap_angle
from companion.core.types import Detection, GnssFix, LineOfSight, Measurement, PositionFix

MIN_DEPRESSION_RAD = math.radians(1.0)
"""A line of sight at or below this is SINGULAR: near the horizon ``R = H / tan(theta)``
has ``dR/dtheta = H / sin^2(theta)`` beyond any use (3300 H per radian at 1 deg)."""
MAX_DEPRESSION_RAD = math.pi / 2
"""At the nadir the azimuth is undefined (SINGULAR at or beyond it)."""
MAX_PRIOR_HEADING_SIGMA_RAD = 1.0
"""Cap on the heading sigma a slow GNSS velocity implies (``sigma_v / v``): the default
prior's, since at ``pi / 2`` a 4-state filter's two heading points coincide
(see :func:`base.detection_prior`)."""


@dataclass(frozen=True, slots=True)
class MeasurementModel:
    """One measurement ready for a cubature update.

    ``z`` the measured vector, ``R`` its noise covariance and ``R_factor`` the
    lower-triangular factor of ``R``; ``h`` maps ``k x n`` points to ``k x dim``
    predictions; ``angles`` are the components whose means are circular and
    whose residuals are wrapped. The NIS gate has ``dof = dim`` degrees of freedom.
    """

    z: FloatArray
    R: FloatArray
    R_factor: FloatArray
    angles: tuple[int, ...]
    h: Callable[[FloatArray], FloatArray]

    @property
    def dim(self) -> int:
        return int(self.z.shape[0])

    @property
    def dof(self) -> int:
        return self.dim


# --- the models ------------------------------------------------------------------------


def line_of_sight(X: FloatArray, camera_north_m: float, camera_east_m: float,
                  camera_height_m: float) -> FloatArray:
    """Rows ``[azimuth_rad, depression_rad]`` of the ground points ``X[:, :2]`` from the camera.

    ``azimuth = atan2(de, dn)``, ``depression = atan2(H, hypot(dn, de))``.
    """
    dn = X[:, 0] - camera_north_m
    de = X[:, 1] - camera_east_m
    Z = np.empty((X.shape[0], 2))
    Z[:, 0] = np.arctan2(de, dn)
    Z[:, 1] = np.arctan2(camera_height_m, np.hypot(dn, de))
    return Z


def ground_point(X: FloatArray) -> FloatArray:
    """Rows ``[north_m, east_m]``: a position fix's ``h``."""
    return np.array(X[:, :2], dtype=np.float64)


def position_velocity(X: FloatArray) -> FloatArray:
    """Rows ``[north_m, east_m, v cos psi, v sin psi]``: a GNSS fix's ``h``."""
    Z = np.empty((X.shape[0], 4))
    Z[:, :2] = X[:, :2]
    Z[:, 2] = X[:, 3] * np.cos(X[:, 2])
    Z[:, 3] = X[:, 3] * np.sin(X[:, 2])
    return Z


def gnss_has_velocity(m: GnssFix) -> bool:
    """False when the velocity or its sigma is NaN: a position-only fix."""
    return not any(map(math.isnan, (m.vel_north_m_s, m.vel_east_m_s, m.sigma_velocity_m_s)))


def biased_line_of_sight(X: FloatArray, camera_north_m: float, camera_east_m: float,
                         camera_height_m: float) -> FloatArray:
    """:func:`line_of_sight` plus the bias the points carry last: ``X[:, -2:]``."""
    Z = line_of_sight(X, camera_north_m, camera_east_m, camera_height_m)
    Z += X[:, -2:]
    return Z


def gnss_with_error(h: Callable[[FloatArray], FloatArray], X: FloatArray) -> FloatArray:
    """A GNSS fix's ``h`` plus the receiver's error the points carry last (its position
    components only)."""
    Z = h(X)
    Z[:, :2] += X[:, -2:]
    return Z


def measurement_model(m: Measurement, *, los_bias: bool = False,
                      gnss_error: bool = False) -> MeasurementModel:
    """``z``, ``R``, ``h`` and the angle components of a (valid) measurement; with
    ``los_bias`` a line of sight's ``h`` adds the bias states, with ``gnss_error`` a GNSS
    fix's its error states (module docstring)."""
    if isinstance(m, Detection):
        return _diagonal_model((m.range_m, m.bearing_rad), (m.sigma_range_m, m.sigma_bearing_rad),
                               (1,), partial(range_bearing, observer_north_m=m.observer_north_m,
                                             observer_east_m=m.observer_east_m))
    if isinstance(m, LineOfSight):
        return _diagonal_model((m.azimuth_rad, m.depression_rad),
                               (m.sigma_azimuth_rad, m.sigma_depression_rad), (0,),
                               partial(biased_line_of_sight if los_bias else line_of_sight,
                                       camera_north_m=m.camera_north_m,
                                       camera_east_m=m.camera_east_m,
                                       camera_height_m=m.camera_height_m))
    if isinstance(m, PositionFix):
        return _position_fix_model(m)
    if gnss_has_velocity(m):
        sp, sv = m.sigma_position_m, m.sigma_velocity_m_s
        return _diagonal_model((m.north_m, m.east_m, m.vel_north_m_s, m.vel_east_m_s),
                               (sp, sp, sv, sv), (), partial(gnss_with_error, position_velocity)
                               if gnss_error else position_velocity)
    return _diagonal_model((m.north_m, m.east_m), (m.sigma_position_m, m.sigma_position_m), (),
                           partial(gnss_with_error, ground_point) if gnss_error
                           else ground_point)


def _diagonal_model(z: tuple[float, ...], sigmas: tuple[float, ...], angles: tuple[int, ...],
                    h: Callable[[FloatArray], FloatArray]) -> MeasurementModel:
    """Independent components: ``R = diag(sigma^2)``, factor ``diag(sigma)``."""
    return MeasurementModel(np.array(z), np.diag([s**2 for s in sigmas]), np.diag(sigmas),
                            angles, h)


def _position_fix_model(m: PositionFix) -> MeasurementModel:
    """``R = [[sn^2, rho sn se], [rho sn se, se^2]]``, factor ``[[sn, 0], [rho se, se sqrt(1 -
    rho^2)]]``."""
    sn, se, rho = m.sigma_north_m, m.sigma_east_m, m.correlation
    R = np.array([[sn * sn, rho * sn * se], [rho * sn * se, se * se]])
    L = np.array([[sn, 0.0], [rho * se, se * math.sqrt(1.0 - rho * rho)]])
    return MeasurementModel(np.array([m.north_m, m.east_m]), R, L, (), ground_point)


# --- validation ------------------------------------------------------------------------


def check_measurement(m: Measurement, t_s: float, min_range_m: float) -> Rejection | None:
    """Validate ``m`` against an estimate at ``t_s`` (see :mod:`base` for the reasons).

    A ``Detection`` by :func:`base.check_detection` (unchanged); the other kinds
    check sigmas (BAD_SIGMA), then the other fields (NON_FINITE), then the time
    (OUT_OF_ORDER), then the geometry (SINGULAR).
    """
    if isinstance(m, Detection):
        return check_detection(m, t_s, min_range_m)
    if isinstance(m, LineOfSight):
        return _check_line_of_sight(m, t_s, min_range_m)
    if isinstance(m, PositionFix):
        return _check_position_fix(m, t_s)
    return _check_gnss_fix(m, t_s)


def _bad_sigma(named: Iterable[tuple[str, float]]) -> Rejection | None:
    for name, val in named:
        if not (math.isfinite(val) and val > 0.0):
            return Rejection(RejectionReason.BAD_SIGMA, f"{name} = {val} must be finite and > 0")
    return None


def _non_finite(named: Iterable[tuple[str, float]]) -> Rejection | None:
    for name, val in named:
        if not math.isfinite(val):
            return Rejection(RejectionReason.NON_FINITE, f"{name} = {val} is not finite")
    return None


def _out_of_order(m_t_s: float, t_s: float) -> Rejection | None:
    if m_t_s < t_s:
        return Rejection(RejectionReason.OUT_OF_ORDER,
                         f"measurement at t = {m_t_s} s is older than the estimate ({t_s} s)")
    return None


def _check_line_of_sight(m: LineOfSight, t_s: float, min_range_m: float) -> Rejection | None:
    """Sigmas, finiteness, order; SINGULAR for a camera not above the terrain, a ray within
    ``MIN_DEPRESSION_RAD`` of the horizon or at/after the nadir, or a ground range
    ``H / tan(theta)`` below ``min_range_m`` (the azimuth's overflight)."""
    rej = (_bad_sigma((("sigma_azimuth_rad", m.sigma_azimuth_rad),
                       ("sigma_depression_rad", m.sigma_depression_rad)))
           or _non_finite((("t_s", m.t_s), ("azimuth_rad", m.azimuth_rad),
                           ("depression_rad", m.depression_rad),
                           ("camera_north_m", m.camera_north_m),
                           ("camera_east_m", m.camera_east_m),
                           ("camera_height_m", m.camera_height_m)))
           or _out_of_order(m.t_s, t_s))
    if rej is not None:
        return rej
    if not m.camera_height_m > 0.0:
        return Rejection(RejectionReason.SINGULAR,
                         f"camera_height_m = {m.camera_height_m}: the camera is not above the "
                         "terrain")
    if not MIN_DEPRESSION_RAD < m.depression_rad < MAX_DEPRESSION_RAD:
        return Rejection(RejectionReason.SINGULAR,
                         f"depression_rad = {m.depression_rad} outside ({MIN_DEPRESSION_RAD:.4f}, "
                         "pi/2): the ray meets the terrain too far or the azimuth is undefined")
    ground_range_m = m.camera_height_m / math.tan(m.depression_rad)
    if ground_range_m < min_range_m:
        return Rejection(RejectionReason.SINGULAR,
                         f"ground range {ground_range_m:.2f} m < {min_range_m}: azimuth undefined")
    return None


def _check_position_fix(m: PositionFix, t_s: float) -> Rejection | None:
    """Sigmas and a correlation in (-1, 1) (BAD_SIGMA: R must be positive definite)."""
    rej = _bad_sigma((("sigma_north_m", m.sigma_north_m), ("sigma_east_m", m.sigma_east_m)))
    if rej is None and not abs(m.correlation) < 1.0:  # NaN fails too
        rej = Rejection(RejectionReason.BAD_SIGMA,
                        f"correlation = {m.correlation} must be in (-1, 1)")
    return (rej or _non_finite((("t_s", m.t_s), ("north_m", m.north_m), ("east_m", m.east_m)))
            or _out_of_order(m.t_s, t_s))


def _check_gnss_fix(m: GnssFix, t_s: float) -> Rejection | None:
    """The velocity fields only when the velocity is known (:func:`gnss_has_velocity`)."""
    sigmas = [("sigma_position_m", m.sigma_position_m)]
    values = [("t_s", m.t_s), ("north_m", m.north_m), ("east_m", m.east_m)]
    if gnss_has_velocity(m):
        sigmas.append(("sigma_velocity_m_s", m.sigma_velocity_m_s))
        values += [("vel_north_m_s", m.vel_north_m_s), ("vel_east_m_s", m.vel_east_m_s)]
    return _bad_sigma(sigmas) or _non_finite(values) or _out_of_order(m.t_s, t_s)


# --- what one measurement implies alone -------------------------------------------------


def ground_position(m: Measurement, *, min_range_m: float = 1.0
                    ) -> tuple[float, float, FloatArray] | None:
    """``(north_m, east_m, cov)``: the target position ``m`` implies alone, ``cov`` 2x2.

    None when ``m`` fails :func:`check_measurement` (any time; ``min_range_m`` as the
    estimators' ``EstimatorConfig.min_range_m``).

    * ``Detection``: ``observer + r (cos phi, sin phi)``, ``cov = J R J^T``,
      ``J = d(n, e)/d(r, phi)`` (as :func:`base.detection_prior`).
    * ``LineOfSight``: the ray meets the terrain plane at ground range
      ``rho = H / tan(theta)``: ``camera + rho (cos a, sin a)``; ``cov = J R J^T``
      with ``J = d(n, e)/d(a, theta) = [[-rho sin a, rho' cos a], [rho cos a, rho' sin a]]``,
      ``rho' = -H / sin^2(theta)`` (first order; a terrain height error ``dz`` adds
      ``dz / tan(theta)`` of range, not modelled here).
    * ``PositionFix``: its position and ``R``; ``GnssFix``: its position,
      ``sigma_position_m^2 I``.
    """
    if check_measurement(m, -math.inf, min_range_m) is not None:
        return None
    if isinstance(m, Detection):
        return _polar_ground_position(m.observer_north_m, m.observer_east_m, m.range_m,
                                      m.bearing_rad, np.array([[1.0, 0.0], [0.0, m.range_m]]),
                                      (m.sigma_range_m, m.sigma_bearing_rad))
    if isinstance(m, LineOfSight):
        return _line_of_sight_ground_position(m)
    if isinstance(m, PositionFix):
        return m.north_m, m.east_m, _position_fix_model(m).R
    return m.north_m, m.east_m, np.eye(2) * m.sigma_position_m**2


def _polar_ground_position(n0: float, e0: float, rho: float, az: float, G: FloatArray,
                           sigmas: tuple[float, float]) -> tuple[float, float, FloatArray]:
    """``(n0, e0) + rho (cos az, sin az)`` and ``J diag(sigmas^2) J^T``, ``J = Rot(az) G``.

    ``G`` is the Jacobian of (along-range, across-range) in the two measured
    quantities whose sigmas are ``sigmas``. For a detection
    ``J = [[c, -r s], [s, r c]]``, the floats of :func:`base.detection_prior`.
    """
    c, s = math.cos(az), math.sin(az)
    J = np.array([[c, -s], [s, c]]) @ G
    R = np.diag([sigmas[0] ** 2, sigmas[1] ** 2])
    return n0 + rho * c, e0 + rho * s, J @ R @ J.T


def _line_of_sight_ground_position(m: LineOfSight) -> tuple[float, float, FloatArray]:
    """The ray's terrain point: along-range ``d rho / d theta = -H / sin^2(theta)``, across
    ``rho`` per radian of azimuth."""
    theta = m.depression_rad
    rho = m.camera_height_m / math.tan(theta)
    drho = -m.camera_height_m / math.sin(theta) ** 2
    G = np.array([[0.0, drho], [rho, 0.0]])  # d(along, across) / d(az, theta)
    return _polar_ground_position(m.camera_north_m, m.camera_east_m, rho, m.azimuth_rad, G,
                                  (m.sigma_azimuth_rad, m.sigma_depression_rad))


def initial_prior(m: Measurement, min_range_m: float, *, speed_m_s: float, heading_rad: float,
                  speed_sigma_m_s: float, heading_sigma_rad: float, turn_rate_rad_s: float,
                  turn_rate_sigma_rad_s: float) -> tuple[FloatArray, FloatArray]:
    """Mean and covariance of ``[n, e, psi, v]`` to start a filter from ``m``.

    Raises ``ValueError`` for an invalid measurement or prior. A ``Detection``
    goes through :func:`base.detection_prior` unchanged. Otherwise the position
    is :func:`ground_position`'s; the velocity a ``GnssFix``'s own when known
    (``v = hypot(vn, ve)``, ``psi = atan2(ve, vn)``; isotropic component errors
    give ``sigma_v`` and ``sigma_psi = sigma_v / v``, capped at
    ``MAX_PRIOR_HEADING_SIGMA_RAD``; it replaces the given prior), else the
    given prior, independent of the position.
    """
    check_prior(speed_m_s=speed_m_s, heading_rad=heading_rad, speed_sigma_m_s=speed_sigma_m_s,
                heading_sigma_rad=heading_sigma_rad, turn_rate_rad_s=turn_rate_rad_s,
                turn_rate_sigma_rad_s=turn_rate_sigma_rad_s)
    rej = check_measurement(m, -math.inf, min_range_m)
    if rej is not None:
        raise ValueError(f"cannot initialise from this measurement: {rej.message}")
    if isinstance(m, Detection):
        return detection_prior(m, speed_m_s=speed_m_s, heading_rad=heading_rad,
                               speed_sigma_m_s=speed_sigma_m_s,
                               heading_sigma_rad=heading_sigma_rad)
    if isinstance(m, GnssFix) and gnss_has_velocity(m):
        speed_m_s = math.hypot(m.vel_north_m_s, m.vel_east_m_s)
        heading_rad = math.atan2(m.vel_east_m_s, m.vel_north_m_s)
        speed_sigma_m_s = m.sigma_velocity_m_s
        heading_sigma_rad = min(MAX_PRIOR_HEADING_SIGMA_RAD,
                                m.sigma_velocity_m_s / max(speed_m_s, 1e-9))
    pos = ground_position(m, min_range_m=min_range_m)
    assert pos is not None  # checked above
    n, e, P_ne = pos
    P = np.zeros((4, 4))
    P[:2, :2] = P_ne
    P[2, 2] = heading_sigma_rad**2
    P[3, 3] = speed_sigma_m_s**2
    return np.array([n, e, wrap_angle(heading_rad), speed_m_s]), P
