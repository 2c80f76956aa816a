"""The sensors aircraft carry, from their MAVLink messages into core measurements.

``docs/sensors.md`` has the whole contract. Frames: local NED about the origin,
angles from north clockwise; MAVLink units (degE7, centidegrees, cm/s,
``time_boot_ms``) exist only here.

- ``camera``: a tracking gimbal camera. ``CAMERA_TRACKING_IMAGE_STATUS`` (275)
  gives the tracked point in the image, normalised (0, 0) top left to (1, 1)
  bottom right; ``GIMBAL_DEVICE_ATTITUDE_STATUS`` (285) the gimbal's attitude,
  roll and pitch from the horizon and the yaw from the vehicle's heading
  (``YAW_IN_VEHICLE_FRAME``) or from north (``YAW_IN_EARTH_FRAME``; neither flag:
  the legacy rule, vehicle frame unless ``YAW_LOCK``). The camera frame is x
  along the optical axis, y right, z down (the gimbal's forward-right-down), and a
  pinhole camera maps the point to the ray ``(1, (u - 0.5) 2 tan(hfov / 2),
  (v - 0.5) 2 tan(vfov / 2))`` (the geometry is :mod:`companion.core.camera`'s;
  its functions are re-exported here). Rotated to NED, the ray's azimuth and
  depression are a :class:`~companion.core.types.LineOfSight` from the camera
  (the aircraft's position at the image time). The tracking message carries no
  time: the image time is its arrival less ``sensor.image_latency_s``. The
  angles' sigma combines the gimbal error and the pixel noise.
- ``geo``: ``CAMERA_TRACKING_GEO_STATUS`` (276), the camera's own geolocation
  of its target: a :class:`~companion.core.types.PositionFix` with ``h_acc``
  times ``sensor.geo_accuracy_scale`` (``sensor.geo_sigma_m`` when NaN).
- ``cooperative``: the target's own ``GLOBAL_POSITION_INT`` (33) under
  ``sensor.target_sysid``, as ArduPilot's follow mode reads it, or
  ``FOLLOW_TARGET`` (144) from a ground station or phone: a
  :class:`~companion.core.types.GnssFix` of position and velocity, stamped on
  the sender's boot clock and mapped as TARGET_RELATIVE's stamps are.

Every decoder refuses with a reason (``Rejected``) rather than guess: not
tracking or coasting (a coasting camera predicts: its points are no
measurements), no field of view yet, no gimbal attitude within
``sensor.gimbal_max_age_s`` of the image, no own position or heading at the
image time, non-finite fields.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from companion.adapters.mavlink.detections import Rejected
from companion.core.camera import (
    azimuth_depression,
    camera_ray,
    line_of_sight_sigmas,
    point_as_sight,
    quaternion_to_euler,
    rotate_to_ned,
    slerp,
)
from companion.core.geometry import GeodeticOrigin
from companion.core.timesync import StampMapper
from companion.core.types import GnssFix, LineOfSight, PositionFix
from tracking_dialect import mavlink

TRACKING_ACTIVE = mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
YAW_IN_VEHICLE_FRAME = mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
YAW_IN_EARTH_FRAME = mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME
YAW_LOCK = mavlink.GIMBAL_DEVICE_FLAGS_YAW_LOCK
FOLLOW_POS = 1  # FOLLOW_TARGET.est_capabilities: position valid
FOLLOW_VEL = 2  # velocity valid

# (north_m, east_m, down_m) and yaw (rad) of the aircraft at a service time, or None.
OwnAt = Callable[[float], "tuple[float, float, float] | None"]
YawAt = Callable[[float], "float | None"]
OriginOf = Callable[[], "GeodeticOrigin | None"]


@dataclass(frozen=True, slots=True)
class GimbalAttitude:
    """One GIMBAL_DEVICE_ATTITUDE_STATUS on arrival: its quaternion (w, x, y, z) and frame."""

    t_s: float
    q: tuple[float, float, float, float]
    yaw_in_earth_frame: bool


class CameraDecoder:
    """A tracking gimbal camera's messages -> :class:`LineOfSight` (see the module docstring).

    ``own_at(t_s)`` gives the aircraft's (north, east, down) and ``yaw_at(t_s)``
    its heading at a service time (the vehicle tracker's); the field of view
    comes from the settings or from CAMERA_INFORMATION (:meth:`camera_information`).
    """

    def __init__(self, sysid: int, camera_compid: int, gimbal_compid: int, own_at: OwnAt,
                 yaw_at: YawAt, *, hfov_rad: float, vfov_rad: float, latency_s: float,
                 sigma_pixel: float, image_width_px: int, sigma_gimbal_rad: float,
                 gimbal_max_age_s: float, terrain_down_m: float) -> None:
        self.sysid = sysid
        self.camera_compid = camera_compid
        self.gimbal_compid = gimbal_compid
        self.own_at = own_at
        self.yaw_at = yaw_at
        self.hfov_rad, self.vfov_rad = hfov_rad, vfov_rad
        self.latency_s = latency_s
        self.sigma_pixel = sigma_pixel
        self.image_width_px = image_width_px
        self.sigma_gimbal_rad = sigma_gimbal_rad
        self.gimbal_max_age_s = gimbal_max_age_s
        self.terrain_down_m = terrain_down_m
        self.gimbal: deque[GimbalAttitude] = deque(maxlen=8)

    @property
    def has_fov(self) -> bool:
        return math.isfinite(self.hfov_rad) and math.isfinite(self.vfov_rad)

    def is_image_point(self, msg: Any) -> bool:
        return bool(msg.get_type() == "CAMERA_TRACKING_IMAGE_STATUS"
                    and msg.get_srcSystem() == self.sysid
                    and msg.get_srcComponent() == self.camera_compid)

    def observe(self, msg: Any, arrival_s: float) -> bool:
        """Take a gimbal attitude or the camera's information; True if it was one of them."""
        if msg.get_srcSystem() != self.sysid:
            return False
        mtype = msg.get_type()
        if mtype == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            q = tuple(float(v) for v in msg.q)
            if len(q) == 4 and all(map(math.isfinite, q)) and abs(math.hypot(*q) - 1.0) < 0.05:
                earth = bool(msg.flags & YAW_IN_EARTH_FRAME) or (
                    not msg.flags & YAW_IN_VEHICLE_FRAME and bool(msg.flags & YAW_LOCK))
                if self.gimbal and arrival_s < self.gimbal[-1].t_s:
                    return True  # out of order: the newer one stands
                self.gimbal.append(GimbalAttitude(arrival_s, (q[0], q[1], q[2], q[3]), earth))
            return True
        if mtype == "CAMERA_INFORMATION" and msg.get_srcComponent() == self.camera_compid:
            self.camera_information(msg)
            return True
        return False

    def camera_information(self, msg: Any) -> None:
        """The field of view from the focal length and sensor size (FOV = 2 atan(size / 2f))."""
        f = float(msg.focal_length)
        h, v = float(msg.sensor_size_h), float(msg.sensor_size_v)
        if not all(math.isfinite(x) and x > 0.0 for x in (f, h, v)):
            return
        if not math.isfinite(self.hfov_rad):
            self.hfov_rad = 2.0 * math.atan(h / (2.0 * f))
        if not math.isfinite(self.vfov_rad):
            self.vfov_rad = 2.0 * math.atan(v / (2.0 * f))
        if int(msg.resolution_h) > 0:
            self.image_width_px = int(msg.resolution_h)

    def gimbal_at(self, t_s: float) -> GimbalAttitude | None:
        """The gimbal's attitude at ``t_s``: interpolated (slerp) between the reports
        around it, else the nearest within ``gimbal_max_age_s``; None if none is."""
        reports = list(self.gimbal)
        for a, b in itertools.pairwise(reports):
            if a.t_s <= t_s <= b.t_s and a.yaw_in_earth_frame == b.yaw_in_earth_frame:
                span = b.t_s - a.t_s
                if span <= 0.0 or span > 2.0 * self.gimbal_max_age_s:
                    break
                w = (t_s - a.t_s) / span
                return GimbalAttitude(t_s, slerp(a.q, b.q, w), a.yaw_in_earth_frame)
        near = min(reports, key=lambda r: abs(r.t_s - t_s), default=None)
        if near is None or abs(near.t_s - t_s) > self.gimbal_max_age_s:
            return None
        return near

    def decode(self, msg: Any, arrival_s: float) -> LineOfSight | Rejected:
        if not msg.tracking_status & TRACKING_ACTIVE:
            return Rejected("not_tracking")
        if msg.tracking_status & mavlink.CAMERA_TRACKING_STATUS_FLAGS_ERROR:
            return Rejected("tracker_error")
        u, v = float(msg.point_x), float(msg.point_y)
        if not (math.isfinite(u) and math.isfinite(v)):
            return Rejected("non_finite")
        if not (0.0 <= u <= 1.0 and 0.0 <= v <= 1.0):
            return Rejected("outside_image")
        if not self.has_fov:
            return Rejected("no_field_of_view")
        t_s = arrival_s - self.latency_s
        g = self.gimbal_at(t_s)
        if g is None:
            return Rejected("stale_gimbal")
        own = self.own_at(t_s)
        yaw = 0.0 if g.yaw_in_earth_frame else self.yaw_at(t_s)
        if own is None or yaw is None:
            return Rejected("no_own_position")
        roll, pitch, gimbal_yaw = quaternion_to_euler(g.q)
        ray = rotate_to_ned(camera_ray(u, v, self.hfov_rad, self.vfov_rad), roll, pitch,
                            gimbal_yaw + yaw)
        azimuth, depression = azimuth_depression(ray)
        height = self.terrain_down_m - own[2]
        if not height > 0.0:
            return Rejected("below_terrain")
        sigma_az, sigma_dep = line_of_sight_sigmas(
            depression, self.sigma_gimbal_rad,
            self.sigma_pixel / self.image_width_px * self.hfov_rad)
        return LineOfSight(t_s=t_s, azimuth_rad=azimuth, depression_rad=depression,
                           sigma_azimuth_rad=sigma_az, sigma_depression_rad=sigma_dep,
                           camera_north_m=own[0], camera_east_m=own[1],
                           camera_height_m=height, sensor_id=self.camera_compid)


class GeoDecoder:
    """CAMERA_TRACKING_GEO_STATUS -> :class:`PositionFix` (the camera's geolocation), or with
    ``own_at`` -> the :class:`LineOfSight` from the aircraft to that point.

    A camera with no rangefinder geolocates by meeting its ray with the ground, so
    its point carries its gimbal's bias as a position error no filter can tell from
    the target's motion. Taken back as the sight from the aircraft (its position at
    the image time, ``own_at``; the ground at ``terrain_down_m``) it is that ray
    again, whose bias the filters can estimate (docs/sensors.md). The sight's
    sigmas are the stated accuracy (``h_acc`` times the scale) turned into angles
    at the point (:func:`companion.core.camera.point_as_sight`).
    """

    def __init__(self, sysid: int, camera_compid: int, origin: OriginOf, *, latency_s: float,
                 accuracy_scale: float, default_sigma_m: float, own_at: OwnAt | None = None,
                 terrain_down_m: float = 0.0) -> None:
        self.sysid = sysid
        self.camera_compid = camera_compid
        self.origin = origin
        self.latency_s = latency_s
        self.accuracy_scale = accuracy_scale
        self.default_sigma_m = default_sigma_m
        self.own_at = own_at
        self.terrain_down_m = terrain_down_m

    def is_fix(self, msg: Any) -> bool:
        return bool(msg.get_type() == "CAMERA_TRACKING_GEO_STATUS"
                    and msg.get_srcSystem() == self.sysid
                    and msg.get_srcComponent() == self.camera_compid)

    def decode(self, msg: Any, arrival_s: float) -> PositionFix | LineOfSight | Rejected:
        if not msg.tracking_status & TRACKING_ACTIVE:
            return Rejected("not_tracking")
        origin = self.origin()
        if origin is None:
            return Rejected("no_origin")
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if not (math.isfinite(lat) and math.isfinite(lon)) or abs(lat) > 90 or abs(lon) > 180:
            return Rejected("non_finite")
        north, east, _ = origin.to_ned(math.radians(lat), math.radians(lon), origin.alt_m)
        h_acc = float(msg.h_acc)
        sigma = (h_acc * self.accuracy_scale if math.isfinite(h_acc) and h_acc > 0.0
                 else self.default_sigma_m)
        t_s = arrival_s - self.latency_s
        if self.own_at is not None:
            return self._sight(t_s, north, east, sigma)
        return PositionFix(t_s=t_s, north_m=north, east_m=east,
                           sigma_north_m=sigma, sigma_east_m=sigma,
                           sensor_id=self.camera_compid)

    def _sight(self, t_s: float, north: float, east: float, sigma: float
               ) -> LineOfSight | Rejected:
        assert self.own_at is not None
        own = self.own_at(t_s)
        if own is None:
            return Rejected("no_own_position")
        height = self.terrain_down_m - own[2]
        if not height > 0.0:
            return Rejected("below_terrain")
        sight = point_as_sight(north, east, own[0], own[1], height, sigma)
        if sight is None:
            return Rejected("singular")  # the point under the aircraft: no azimuth
        azimuth, depression, sigma_az, sigma_dep = sight
        return LineOfSight(t_s=t_s, azimuth_rad=azimuth, depression_rad=depression,
                           sigma_azimuth_rad=sigma_az, sigma_depression_rad=sigma_dep,
                           camera_north_m=own[0], camera_east_m=own[1],
                           camera_height_m=height, sensor_id=self.camera_compid)


class CooperativeDecoder:
    """A cooperative target's GLOBAL_POSITION_INT or FOLLOW_TARGET -> :class:`GnssFix`.

    Its stamps (``time_boot_ms``, FOLLOW_TARGET's ``timestamp`` in ms) are on the
    target's clock; :class:`StampMapper` maps them on the service clock (the
    least-delayed sample bounds the offset) and ``max_age_s`` refuses stale ones.
    """

    def __init__(self, target_sysid: int, origin: OriginOf, *, sigma_m: float,
                 sigma_velocity_m_s: float, max_age_s: float = 1.0) -> None:
        self.target_sysid = target_sysid
        self.origin = origin
        self.sigma_m = sigma_m
        self.sigma_velocity_m_s = sigma_velocity_m_s
        self.max_age_s = max_age_s
        self.mapper = StampMapper(outlier_s=0.5 * max_age_s)

    def is_fix(self, msg: Any) -> bool:
        return bool(msg.get_srcSystem() == self.target_sysid
                    and msg.get_type() in ("GLOBAL_POSITION_INT", "FOLLOW_TARGET"))

    def decode(self, msg: Any, arrival_s: float) -> GnssFix | Rejected:
        origin = self.origin()
        if origin is None:
            return Rejected("no_origin")
        if msg.get_type() == "FOLLOW_TARGET":
            if not msg.est_capabilities & FOLLOW_POS:
                return Rejected("no_position")
            stamp_s = msg.timestamp * 1e-3
            vel = (tuple(float(x) for x in msg.vel[:2]) if msg.est_capabilities & FOLLOW_VEL
                   else (math.nan, math.nan))
        else:
            stamp_s = msg.time_boot_ms * 1e-3
            vel = (msg.vx * 0.01, msg.vy * 0.01)
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if abs(lat) > 90.0 or abs(lon) > 180.0 or (lat == 0.0 and lon == 0.0):
            return Rejected("no_position")  # 0, 0: GNSS without a fix
        t_s = self.mapper.map_or_refuse(stamp_s, arrival_s)
        if t_s is None:
            return Rejected("stamp_outlier")
        if arrival_s - t_s > self.max_age_s:
            return Rejected("stale")
        north, east, _ = origin.to_ned(math.radians(lat), math.radians(lon), origin.alt_m)
        velocity_known = all(map(math.isfinite, vel))
        return GnssFix(t_s=t_s, north_m=north, east_m=east,
                       vel_north_m_s=vel[0] if velocity_known else math.nan,
                       vel_east_m_s=vel[1] if velocity_known else math.nan,
                       sigma_position_m=self.sigma_m,
                       sigma_velocity_m_s=self.sigma_velocity_m_s if velocity_known else math.nan,
                       sensor_id=self.target_sysid)


__all__ = ["CameraDecoder", "CooperativeDecoder", "GeoDecoder", "GimbalAttitude",
           "azimuth_depression", "camera_ray", "quaternion_to_euler", "rotate_to_ned", "slerp"]
