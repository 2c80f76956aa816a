"""The sensor decoders: a camera's image point and gimbal attitude, a geolocating camera,
a cooperative target's GNSS, from real MAVLink messages (the codec, no sockets)."""

from __future__ import annotations

import math

import pytest

from companion.adapters.mavlink.detections import Rejected
from companion.adapters.mavlink.sensors import (
    CameraDecoder,
    CooperativeDecoder,
    GeoDecoder,
    azimuth_depression,
    rotate_to_ned,
)
from companion.core.geometry import GeodeticOrigin
from companion.core.types import GnssFix, LineOfSight, PositionFix
from tracking_dialect import mavlink

ORIGIN = GeodeticOrigin(math.radians(47.397742), math.radians(8.545594), 488.0)
HFOV, VFOV = math.radians(60.0), 2 * math.atan(math.tan(math.radians(30.0)) * 720 / 1280)
OWN = (40.0, -25.0, -100.0)  # north, east, down of the aircraft
YAW = 0.3  # the aircraft's heading


def _decoded(msg: object) -> object:
    """A message through the codec and back, as it arrives from the link."""
    enc = mavlink.MAVLink(None, 1, 100)
    dec = mavlink.MAVLink(None, 255, 190)
    return dec.parse_buffer(msg.pack(enc))[0]  # type: ignore[attr-defined]


def _quaternion(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def _camera(**kw: object) -> CameraDecoder:
    args: dict[str, object] = dict(
        hfov_rad=HFOV, vfov_rad=VFOV, latency_s=0.05, sigma_pixel=2.0, image_width_px=1280,
        sigma_gimbal_rad=math.radians(1.0), gimbal_max_age_s=0.3, terrain_down_m=0.0)
    args.update(kw)
    return CameraDecoder(1, 100, 154, lambda t: OWN, lambda t: YAW, **args)  # type: ignore[arg-type]


def _image_point(target_ned: tuple[float, float, float], roll: float, pitch: float,
                 yaw_earth: float) -> tuple[float, float]:
    """Where a pinhole camera with that attitude sees the point (the inverse of the decoder)."""
    d = [t - o for t, o in zip(target_ned, OWN, strict=True)]
    # NED -> camera: the transpose of the body-to-NED rotation, column by column.
    cols = [rotate_to_ned(axis, roll, pitch, yaw_earth) for axis in
            ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    x, y, z = (sum(c[i] * d[i] for i in range(3)) for c in cols)
    return (0.5 + y / x / (2 * math.tan(HFOV / 2)), 0.5 + z / x / (2 * math.tan(VFOV / 2)))


@pytest.mark.parametrize("earth_frame", [False, True])
def test_an_image_point_and_the_gimbal_attitude_give_the_true_line_of_sight(
        earth_frame: bool) -> None:
    target = (180.0, 90.0, 0.0)
    true_az, true_dep = azimuth_depression(tuple(t - o for t, o in zip(target, OWN, strict=True)))
    # The gimbal points near, not at, the target: the point is off the image centre.
    roll, pitch, yaw_earth = 0.02, -true_dep + 0.08, true_az - 0.1
    u, v = _image_point(target, roll, pitch, yaw_earth)
    assert 0.0 < u < 1.0 and 0.0 < v < 1.0 and abs(u - 0.5) > 0.05
    flags = (mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME if earth_frame
             else mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
    gimbal_yaw = yaw_earth if earth_frame else yaw_earth - YAW
    cam = _camera()
    assert cam.observe(_decoded(mavlink.MAVLink_gimbal_device_attitude_status_message(
        0, 0, 1000, flags, _quaternion(roll, pitch, gimbal_yaw), 0, 0, 0, 0, 0, 0, 0)), 10.0)
    msg = _decoded(mavlink.MAVLink_camera_tracking_image_status_message(
        mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE, mavlink.CAMERA_TRACKING_MODE_POINT, 1,
        u, v, math.nan, math.nan, math.nan, math.nan, math.nan, 1))
    assert cam.is_image_point(msg)
    los = cam.decode(msg, 10.1)
    assert isinstance(los, LineOfSight)
    assert los.t_s == pytest.approx(10.05)
    assert los.azimuth_rad == pytest.approx(true_az, abs=1e-6)
    assert los.depression_rad == pytest.approx(true_dep, abs=1e-6)
    assert (los.camera_north_m, los.camera_east_m, los.camera_height_m) == (40.0, -25.0, 100.0)
    pixel = 2.0 / 1280 * HFOV
    ground = math.hypot(target[0] - OWN[0], target[1] - OWN[1])
    slant = math.hypot(ground, OWN[2])
    assert los.sigma_depression_rad == pytest.approx(math.hypot(math.radians(1.0), pixel))
    # across the ray, the image's error moves the azimuth by slant / ground range times it
    assert los.sigma_azimuth_rad == pytest.approx(math.hypot(
        math.radians(1.0), pixel * slant / ground))


def test_camera_refusals_say_why() -> None:
    cam = _camera()
    active = mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE

    def image(status: int, u: float = 0.5, v: float = 0.5) -> object:
        return _decoded(mavlink.MAVLink_camera_tracking_image_status_message(
            status, 1, 1, u, v, math.nan, math.nan, math.nan, math.nan, math.nan, 1))

    assert cam.decode(image(active), 5.0) == Rejected("stale_gimbal")  # no attitude yet
    cam.observe(_decoded(mavlink.MAVLink_gimbal_device_attitude_status_message(
        0, 0, 1000, mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME,
        _quaternion(0.0, -0.5, 0.0), 0, 0, 0, 0, 0, 0, 0)), 5.0)
    assert cam.decode(image(0), 5.0) == Rejected("not_tracking")
    assert cam.decode(image(active | mavlink.CAMERA_TRACKING_STATUS_FLAGS_ERROR), 5.0) == \
        Rejected("tracker_error")
    assert cam.decode(image(active, math.nan), 5.0) == Rejected("non_finite")
    assert cam.decode(image(active, 1.4), 5.0) == Rejected("outside_image")
    assert cam.decode(image(active), 6.0) == Rejected("stale_gimbal")  # 1 s old attitude
    assert isinstance(cam.decode(image(active), 5.1), LineOfSight)
    blind = _camera(hfov_rad=math.nan, vfov_rad=math.nan)
    blind.gimbal.extend(cam.gimbal)
    assert blind.decode(image(active), 5.1) == Rejected("no_field_of_view")
    # CAMERA_INFORMATION gives it: 2 atan(size / 2 f).
    info = _decoded(mavlink.MAVLink_camera_information_message(
        0, [0] * 32, [0] * 32, 0, 4.0, 6.4, 3.6, 1280, 720, 0, 0, 0, b"", 0, 0))
    assert blind.observe(info, 5.1)
    assert blind.hfov_rad == pytest.approx(2 * math.atan(6.4 / 8.0))
    assert isinstance(blind.decode(image(active), 5.1), LineOfSight)


def test_a_geolocating_camera_gives_a_position_with_its_inflated_accuracy() -> None:
    geo = GeoDecoder(1, 100, lambda: ORIGIN, latency_s=0.05, accuracy_scale=2.0,
                     default_sigma_m=15.0)
    lat, lon, _ = ORIGIN.to_geodetic(300.0, -120.0, 0.0)

    def status(h_acc: float, flags: int = mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE) -> object:
        return _decoded(mavlink.MAVLink_camera_tracking_geo_status_message(
            flags, round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), 488.0,
            h_acc, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan,
            math.nan, 1))

    msg = status(4.0)
    assert geo.is_fix(msg)
    fix = geo.decode(msg, 20.0)
    assert isinstance(fix, PositionFix)
    assert (fix.north_m, fix.east_m) == (pytest.approx(300.0, abs=0.02),
                                         pytest.approx(-120.0, abs=0.02))
    assert fix.sigma_north_m == 8.0 and fix.t_s == pytest.approx(19.95)
    unknown = geo.decode(status(math.nan), 20.0)
    assert isinstance(unknown, PositionFix) and unknown.sigma_east_m == 15.0
    assert geo.decode(status(4.0, 0), 20.0) == Rejected("not_tracking")


def test_a_geolocation_taken_as_a_sight_is_the_ray_from_the_aircraft_to_the_point() -> None:
    own: tuple[float, float, float] | None = OWN
    geo = GeoDecoder(1, 100, lambda: ORIGIN, latency_s=0.05, accuracy_scale=2.0,
                     default_sigma_m=15.0, own_at=lambda t: own, terrain_down_m=0.0)
    lat, lon, _ = ORIGIN.to_geodetic(300.0, -120.0, 0.0)
    msg = _decoded(mavlink.MAVLink_camera_tracking_geo_status_message(
        mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE, round(math.degrees(lat) * 1e7),
        round(math.degrees(lon) * 1e7), 488.0, 4.0, math.nan, math.nan, math.nan, math.nan,
        math.nan, math.nan, math.nan, math.nan, 1))
    los = geo.decode(msg, 20.0)
    assert isinstance(los, LineOfSight)
    dn, de = 300.0 - OWN[0], -120.0 - OWN[1]
    ground = math.hypot(dn, de)
    assert los.azimuth_rad == pytest.approx(math.atan2(de, dn), abs=1e-4)
    assert los.depression_rad == pytest.approx(math.atan2(100.0, ground), abs=1e-4)
    assert (los.camera_north_m, los.camera_east_m, los.camera_height_m) == (40.0, -25.0, 100.0)
    # Its 8 m (4 m stated, doubled) as angles at the point: across over the ground range,
    # along over dR/d(depression) = slant^2 / height.
    assert los.sigma_azimuth_rad == pytest.approx(8.0 / ground, rel=1e-3)
    assert los.sigma_depression_rad == pytest.approx(8.0 * 100.0 / (ground**2 + 100.0**2),
                                                     rel=1e-3)
    assert los.t_s == pytest.approx(19.95)
    own = None
    assert geo.decode(msg, 20.0) == Rejected("no_own_position")
    own = (300.0, -120.0, -100.0)  # right above the point: no azimuth
    assert geo.decode(msg, 20.0) == Rejected("singular")
    own = (40.0, -25.0, 5.0)
    assert geo.decode(msg, 20.0) == Rejected("below_terrain")


def test_a_cooperative_target_gives_its_gnss_position_and_velocity_on_the_service_clock(
) -> None:
    coop = CooperativeDecoder(200, lambda: ORIGIN, sigma_m=3.0, sigma_velocity_m_s=0.3)
    lat, lon, _ = ORIGIN.to_geodetic(-50.0, 75.0, 0.0)
    enc = mavlink.MAVLink(None, 200, 1)
    dec = mavlink.MAVLink(None, 255, 190)

    def gpi(boot_ms: int) -> object:
        return dec.parse_buffer(mavlink.MAVLink_global_position_int_message(
            boot_ms, round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7),
            488_000, 0, 800, -300, 0, 0).pack(enc))[0]

    fixes = [coop.decode(gpi(5_000 + 200 * k), 1_000.0 + 0.2 * k + 0.01) for k in range(5)]
    assert all(isinstance(f, GnssFix) for f in fixes)
    last = fixes[-1]
    assert isinstance(last, GnssFix) and coop.is_fix(gpi(0))
    assert last.t_s == pytest.approx(1_000.8, abs=0.02)  # the sender's boot clock, mapped
    assert (last.north_m, last.east_m) == (pytest.approx(-50.0, abs=0.02),
                                           pytest.approx(75.0, abs=0.02))
    assert (last.vel_north_m_s, last.vel_east_m_s) == (8.0, -3.0)
    assert last.sigma_position_m == 3.0 and last.sensor_id == 200
    # FOLLOW_TARGET on the same clock: position valid, velocity not.
    follow = dec.parse_buffer(mavlink.MAVLink_follow_target_message(
        6_190, 1, round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), 488.0,
        [1.0, 2.0, 0.0], [0.0] * 3, [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 0).pack(enc))[0]
    f = coop.decode(follow, 1_001.2)
    assert isinstance(f, GnssFix) and math.isnan(f.vel_north_m_s)
    # No GNSS fix (0, 0) is refused, not taken as a position off Africa.
    empty = dec.parse_buffer(mavlink.MAVLink_global_position_int_message(
        9_000, 0, 0, 0, 0, 0, 0, 0, 0).pack(enc))[0]
    assert coop.decode(empty, 1_003.0) == Rejected("no_position")


def test_the_gimbal_attitude_is_interpolated_to_the_image_time() -> None:
    cam = _camera()
    for t, yaw in ((10.0, 0.0), (10.1, 0.2)):
        cam.observe(_decoded(mavlink.MAVLink_gimbal_device_attitude_status_message(
            0, 0, 1000, mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME,
            _quaternion(0.0, -0.4, yaw), 0, 0, 0, 0, 0, 0, 0)), t)
    g = cam.gimbal_at(10.05)  # the image 50 ms before its arrival at 10.1
    assert g is not None
    from companion.adapters.mavlink.sensors import quaternion_to_euler

    roll, pitch, yaw = quaternion_to_euler(g.q)
    assert (roll, pitch, yaw) == (pytest.approx(0.0, abs=1e-6), pytest.approx(-0.4),
                                  pytest.approx(0.1, abs=1e-6))
    assert cam.gimbal_at(10.5) is None  # beyond gimbal_max_age_s of the newest
