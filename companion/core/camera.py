"""Gimbal-camera geometry: from an image point and a gimbal attitude to a NED line of sight.

Pure functions, no I/O; the MAVLink adapter (``companion.adapters.mavlink.sensors``)
and the offline evaluation (``companion.eval.estimation``) both turn camera
frames into :class:`~companion.core.types.LineOfSight` with them.

Frames (SI and radians):

- Local NED, angles from north clockwise.
- Camera frame: x along the optical axis, y right, z down (the gimbal's
  forward-right-down; image rows go down).
- Image point: normalised, (0, 0) top left to (1, 1) bottom right. A pinhole
  camera (principal point at the centre, no distortion) with fields of view
  ``hfov``, ``vfov`` maps it to the ray ``(1, (u - 0.5) 2 tan(hfov / 2),
  (v - 0.5) 2 tan(vfov / 2))`` (:func:`camera_ray`).
- Attitude: roll, pitch, yaw with the camera-to-NED rotation
  ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (aerospace ZYX, :func:`rotate_to_ned`).
  A gimbal reports roll and pitch from the horizon and its yaw either from the
  vehicle's heading (MAVLink's gimbal "vehicle frame": add the heading) or
  from north (earth frame). Quaternions are Hamilton ``(w, x, y, z)``, rotating
  camera-frame vectors into the reference frame (:func:`quaternion_to_euler`,
  :func:`slerp`).
- The ray in NED gives the azimuth (from north, clockwise) and the depression
  (below the horizontal, > 0 looking down) of the line of sight
  (:func:`azimuth_depression`).
"""

from __future__ import annotations

import math

Quaternion = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


def slerp(a: Quaternion, b: Quaternion, w: float) -> Quaternion:
    """The unit quaternion ``w`` of the way from ``a`` to ``b`` (shortest arc)."""
    dot = sum(x * y for x, y in zip(a, b, strict=True))
    if dot < 0.0:
        b, dot = (-b[0], -b[1], -b[2], -b[3]), -dot
    if dot > 0.9995:  # nearly equal: the chord, renormalised
        q = tuple(x + w * (y - x) for x, y in zip(a, b, strict=True))
    else:
        theta = math.acos(dot)
        sa, sb = math.sin((1.0 - w) * theta), math.sin(w * theta)
        q = tuple((sa * x + sb * y) / math.sin(theta) for x, y in zip(a, b, strict=True))
    norm = math.sqrt(sum(x * x for x in q))
    return q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm


def quaternion_to_euler(q: Quaternion) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a unit quaternion (w, x, y, z), the 3-2-1 (yaw, pitch, roll) order."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def camera_ray(u: float, v: float, hfov_rad: float, vfov_rad: float) -> Vec3:
    """The pinhole ray of a normalised image point in the camera frame (x fwd, y right, z down)."""
    return (1.0, (u - 0.5) * 2.0 * math.tan(0.5 * hfov_rad),
            (v - 0.5) * 2.0 * math.tan(0.5 * vfov_rad))


def rotate_to_ned(ray: Vec3, roll_rad: float, pitch_rad: float, yaw_rad: float) -> Vec3:
    """A camera-frame vector in NED, for the camera attitude (roll, pitch, yaw) in NED."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    x, y, z = ray
    # R = Rz(yaw) Ry(pitch) Rx(roll), body to NED.
    n = cy * cp * x + (cy * sp * sr - sy * cr) * y + (cy * sp * cr + sy * sr) * z
    e = sy * cp * x + (sy * sp * sr + cy * cr) * y + (sy * sp * cr - cy * sr) * z
    d = -sp * x + cp * sr * y + cp * cr * z
    return n, e, d


def azimuth_depression(ned: Vec3) -> tuple[float, float]:
    """(azimuth from north, depression below the horizontal) of a NED direction."""
    n, e, d = ned
    return math.atan2(e, n), math.atan2(d, math.hypot(n, e))


MIN_COS_DEPRESSION = 0.02
"""Floor on ``cos(depression)`` in :func:`line_of_sight_sigmas` (about 88.9 deg): at the
nadir the azimuth is undefined and its sigma would be infinite."""


def line_of_sight_sigmas(depression_rad: float, gimbal_sigma_rad: float,
                         pixel_sigma_rad: float) -> tuple[float, float]:
    """``(sigma_azimuth, sigma_depression)`` of a line of sight near the image centre.

    The gimbal's yaw error turns the azimuth one for one and its pitch error the
    depression (its roll turns the image about the point). An angular error
    ``e`` across the ray (the image point's) moves the azimuth by
    ``e / cos(depression)``: a sight near the nadir has its azimuth from a short
    ground range. So ``sigma_az = hypot(gimbal, pixel / cos(depression))``,
    ``sigma_dep = hypot(gimbal, pixel)``, the cosine floored at
    ``MIN_COS_DEPRESSION``.
    """
    cos_dep = max(math.cos(depression_rad), MIN_COS_DEPRESSION)
    return (math.hypot(gimbal_sigma_rad, pixel_sigma_rad / cos_dep),
            math.hypot(gimbal_sigma_rad, pixel_sigma_rad))


def point_as_sight(north_m: float, east_m: float, camera_north_m: float, camera_east_m: float,
                   height_m: float, sigma_m: float) -> tuple[float, float, float, float] | None:
    """A geolocated ground point as the line of sight from a camera ``height_m`` above that
    ground: ``(azimuth, depression, sigma_azimuth, sigma_depression)``, None for a point
    within its own accuracy of the camera's nadir (its azimuth undefined within the
    error) or a camera not above the ground.

    ``sigma_m``, the point's stated accuracy on the ground, becomes the angles'
    sigmas at the point: ``sigma / R`` across (``R`` the ground range) and
    ``sigma h / d^2`` along the range (``d`` the slant distance; ``dR/d(depression)
    = d^2 / h``).
    """
    dn, de = north_m - camera_north_m, east_m - camera_east_m
    ground = math.hypot(dn, de)
    if not (ground > sigma_m and height_m > 0.0):
        return None
    return (math.atan2(de, dn), math.atan2(height_m, ground), sigma_m / ground,
            sigma_m * height_m / (ground * ground + height_m * height_m))


__all__ = [
    "MIN_COS_DEPRESSION",
    "Quaternion",
    "Vec3",
    "azimuth_depression",
    "camera_ray",
    "line_of_sight_sigmas",
    "point_as_sight",
    "quaternion_to_euler",
    "rotate_to_ned",
    "slerp",
]
