"""The gimbal camera without sockets: pinhole geometry, frames, gimbal, tracker, error model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sim_bridge.world.camera import (
    CameraErrors,
    GimbalAngles,
    GimbalCamera,
    GimbalLimits,
    PinholeCamera,
    TrackStatus,
    VehiclePose,
    aim,
    azimuth_depression,
    ground_intersection,
    rotate,
    rotation_zyx,
    slew,
)
from sim_bridge.world.target import TargetTruth

DT = 0.02
NO_NOISE = CameraErrors(pixel_sigma_px=0.0, attitude_bias_sigma_rad=0.0,
                        attitude_noise_sigma_rad=0.0, latency_s=0.0)


def _target(n: float, e: float, t: float = 0.0) -> TargetTruth:
    return TargetTruth(t, n, e, 0.0, 0.0, 0.0)


def _run(cam: GimbalCamera, seconds: float, pose_at: object, target: TargetTruth,
         roi: tuple[float, float, float] | None = None, t0: float = 0.0) -> list:
    """Step a camera on a 50 Hz grid; returns its frames."""
    frames = []
    steps = round(seconds / DT)
    for k in range(1, steps + 1):
        t = t0 + k * DT
        pose = pose_at(t)  # type: ignore[operator]
        cam.step(pose, target, roi, DT)
        cam.gimbal_report(t)
        f = cam.frame(t)
        if f is not None:
            frames.append(f)
    return frames


def test_the_default_camera_is_1280_by_720_at_60_by_36_deg_and_its_sensor_agrees() -> None:
    c = PinholeCamera()
    assert math.degrees(c.vfov_rad) == pytest.approx(35.983, abs=1e-3)
    # CAMERA_INFORMATION's FOV = 2 atan(size / (2 f)) holds exactly.
    assert 2 * math.atan(c.sensor_width_mm / (2 * c.focal_length_mm)) == pytest.approx(c.hfov_rad)
    assert 2 * math.atan(c.sensor_height_mm / (2 * c.focal_length_mm)) == pytest.approx(
        c.vfov_rad)
    assert (c.sensor_width_mm, c.sensor_height_mm) == pytest.approx((6.4, 3.6))
    assert c.ray(0.5, 0.5) == (1.0, 0.0, 0.0)
    # The image corners are the FOV's edges: x from the left, y from the top.
    assert c.ray(1.0, 0.0)[1:] == pytest.approx((math.tan(c.hfov_rad / 2),
                                                 -math.tan(c.vfov_rad / 2)))
    with pytest.raises(ValueError):
        PinholeCamera(hfov_rad=math.radians(175.0))


@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.1, 100.0))
def test_point_is_the_inverse_of_ray(u: float, v: float, scale: float) -> None:
    c = PinholeCamera()
    r = c.ray(u, v)
    back = c.point((scale * r[0], scale * r[1], scale * r[2]))
    assert back is not None and back == pytest.approx((u, v), abs=1e-12)
    assert c.point((-1.0, 0.0, 0.0)) is None


@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
def test_the_quaternion_and_the_matrix_are_one_zyx_rotation(roll: float, pitch: float,
                                                            yaw: float) -> None:
    a = GimbalAngles(roll, pitch, yaw)
    w, x, y, z = a.quaternion()
    m = Rotation.from_quat([x, y, z, w]).as_matrix()
    assert np.allclose(m, np.array(rotation_zyx(roll, pitch, yaw)), atol=1e-12)
    # q_earth = q_z(vehicle_yaw) * q, as GIMBAL_DEVICE_ATTITUDE_STATUS's delta_yaw says.
    psi = 0.7
    we, xe, ye, ze = a.earth_quaternion(psi)
    earth = Rotation.from_quat([xe, ye, ze, we])
    composed = Rotation.from_euler("z", psi) * Rotation.from_quat([x, y, z, w])
    assert np.allclose(earth.as_matrix(), composed.as_matrix(), atol=1e-12)
    assert np.allclose(earth.as_matrix(), np.array(a.earth_rotation(psi)), atol=1e-12)


def test_aim_centres_a_point_and_the_ground_intersection_finds_it_again() -> None:
    cam_ned = (10.0, -20.0, -150.0)
    point = (200.0, 80.0, 0.0)
    a = aim(cam_ned, point, vehicle_yaw_rad=2.0)
    ray = rotate(a.earth_rotation(2.0), (1.0, 0.0, 0.0))
    hit = ground_intersection(cam_ned, ray)
    assert hit is not None and hit == pytest.approx(point, abs=1e-9)
    az, dep = azimuth_depression((point[0] - 10.0, point[1] + 20.0, 150.0))
    assert a.pitch_rad == pytest.approx(-dep) and a.yaw_rad == pytest.approx(
        math.remainder(az - 2.0, 2 * math.pi))
    assert ground_intersection(cam_ned, (1.0, 0.0, -0.1)) is None  # above the horizon


def test_slew_is_rate_limited_clamped_and_never_wraps_through_the_yaw_limit() -> None:
    lim = GimbalLimits(slew_rate_rad_s=math.radians(60.0))
    a = GimbalAngles(0.0, 0.0, math.radians(170.0))
    goal = GimbalAngles(0.0, math.radians(-120.0), math.radians(-170.0))
    b = slew(a, goal, lim, 0.5)
    # 30 deg in 0.5 s on each axis; yaw goes the long way round (through 0), not across 180.
    assert math.degrees(b.yaw_rad) == pytest.approx(140.0)
    assert math.degrees(b.pitch_rad) == pytest.approx(-30.0)
    for _ in range(20):
        b = slew(b, goal, lim, 0.5)
    assert math.degrees(b.pitch_rad) == pytest.approx(-90.0)  # clamped at the limit
    assert math.degrees(b.yaw_rad) == pytest.approx(-170.0)


def _hover(alt: float = 100.0, yaw: float = 0.3) -> object:
    return lambda t: VehiclePose(t, 0.0, 0.0, alt, yaw, 0.0)


def test_a_noise_free_frame_is_the_true_point_and_the_truth_inverts_to_the_target() -> None:
    cam = GimbalCamera(errors=NO_NOISE, seed=1)
    target = _target(120.0, 60.0)
    roi = (100.0, 40.0, 0.0)  # a point beside the target: the target is off-centre
    frames = _run(cam, 5.0, _hover(), target, roi)
    f = frames[-1]
    assert f.status is TrackStatus.ACTIVE and f.in_image
    assert (f.point_u, f.point_v) == pytest.approx((f.true_u, f.true_v), abs=1e-12)
    assert abs(f.point_u - 0.5) > 0.02  # off-centre indeed
    ray = rotate(f.gimbal_true.earth_rotation(f.vehicle_yaw_rad), cam.camera.ray(f.point_u,
                                                                               f.point_v))
    az, dep = azimuth_depression(ray)
    assert az == pytest.approx(math.atan2(60.0, 120.0), abs=1e-9)
    assert dep == pytest.approx(math.atan2(100.0, math.hypot(120.0, 60.0)), abs=1e-9)
    assert (f.true_azimuth_rad, f.true_depression_rad) == pytest.approx((az, dep), abs=1e-9)


def test_latency_shows_the_world_at_the_image_time() -> None:
    errors = CameraErrors(pixel_sigma_px=0.0, attitude_bias_sigma_rad=0.0,
                          attitude_noise_sigma_rad=0.0, latency_s=0.05)
    cam = GimbalCamera(errors=errors, seed=1)
    # The aircraft flies north at 25 m/s; the frame sent at t shows it at t - 50 ms.
    frames = _run(cam, 3.0, lambda t: VehiclePose(t, 25.0 * t, 0.0, 100.0, 0.0),
                  _target(100.0, 0.0), roi=(100.0, 0.0, 0.0))
    for f in frames:
        assert f.image_t_s == pytest.approx(f.t_s - 0.05)
        assert f.camera_north_m == pytest.approx(25.0 * f.image_t_s, abs=1e-9)
    assert frames[0].t_s == pytest.approx(0.1)  # the first frame whose image time is >= 0


def test_pixel_noise_and_attitude_errors_have_their_stated_sigmas() -> None:
    cam = GimbalCamera(seed=5, errors=CameraErrors(latency_s=0.0))
    frames = _run(cam, 200.0, _hover(), _target(150.0, 0.0), roi=(150.0, 0.0, 0.0))
    active = [f for f in frames if f.status is TrackStatus.ACTIVE]
    assert len(active) > 1900
    du = np.array([f.point_u - f.true_u for f in active]) * 1280
    dv = np.array([f.point_v - f.true_v for f in active]) * 720
    assert np.std(du) == pytest.approx(2.0, rel=0.1) and np.std(dv) == pytest.approx(2.0, rel=0.1)
    dp = np.array([f.gimbal_reported.pitch_rad - f.gimbal_true.pitch_rad for f in active])
    # A constant bias plus white noise of 0.1 deg.
    assert np.mean(dp) == pytest.approx(cam.bias.pitch_rad, abs=1e-4)
    assert np.degrees(np.std(dp)) == pytest.approx(0.1, rel=0.1)


def test_the_bias_is_drawn_per_run_with_one_degree_sigma() -> None:
    biases = np.array([[GimbalCamera(seed=s).bias.roll_rad, GimbalCamera(seed=s).bias.pitch_rad,
                        GimbalCamera(seed=s).bias.yaw_rad] for s in range(400)])
    assert np.degrees(biases.std(axis=0)) == pytest.approx([1.0, 1.0, 1.0], rel=0.12)
    assert GimbalCamera(seed=9).bias == GimbalCamera(seed=9).bias


def test_same_seed_same_frames_whatever_the_dropouts() -> None:
    def run(seed: int, dropout: float) -> list:
        errors = CameraErrors(dropout_probability=dropout)
        cam = GimbalCamera(seed=seed, errors=errors)
        return _run(cam, 20.0, _hover(), _target(150.0, 20.0), roi=(150.0, 20.0, 0.0))

    a, b = run(3, 0.0), run(3, 0.0)
    assert [(f.point_u, f.point_v) for f in a] == [(f.point_u, f.point_v) for f in b]
    assert [(f.point_u, f.point_v) for f in run(4, 0.0)] != [(f.point_u, f.point_v) for f in a]
    dropped = run(3, 0.3)
    kept = [(x, y) for x, y in zip(a, dropped, strict=True) if y.status is TrackStatus.ACTIVE]
    assert 0.6 < len(kept) / len(a) < 0.8
    # A frame that was not dropped carries the same noise as in the run without dropouts.
    assert all(x.point_u == y.point_u for x, y in kept)
    coasting = [f for f in dropped if f.status is TrackStatus.COASTING]
    assert coasting and all(math.isfinite(f.point_u) for f in coasting)


def test_the_tracker_keeps_the_target_centred_without_a_roi_and_loses_it_out_of_range() -> None:
    errors = CameraErrors(max_range_m=400.0)
    cam = GimbalCamera(seed=2, errors=errors)
    # Flying north over a target 300 m ahead: the ROI acquires it, then the tracker holds it.
    pose = lambda t: VehiclePose(t, 25.0 * t, 0.0, 100.0, 0.0)  # noqa: E731
    tgt = _target(300.0, 30.0)
    frames = _run(cam, 2.0, pose, tgt, roi=(300.0, 30.0, 0.0))
    assert frames[-1].status is TrackStatus.ACTIVE
    frames = _run(cam, 10.0, pose, tgt, t0=2.0)  # no ROI: the tracker steers the gimbal
    active = [f for f in frames if f.status is TrackStatus.ACTIVE]
    assert len(active) == len(frames)
    assert max(abs(f.true_u - 0.5) for f in active) < 0.05
    assert max(abs(f.true_v - 0.5) for f in active) < 0.05
    # Past the target and beyond 400 m it is lost: coasting for 1 s, then idle, no point.
    frames = _run(cam, 20.0, pose, tgt, t0=12.0)
    far = [f for f in frames if f.slant_range_m > 400.0]
    assert far and all(f.status is not TrackStatus.ACTIVE for f in far)
    idle = [f for f in far if f.status is TrackStatus.IDLE]
    assert idle and all(math.isnan(f.point_u) for f in idle)
    first_far = far[0].image_t_s
    assert all(f.status is TrackStatus.IDLE for f in far if f.image_t_s > first_far + 1.05)
    assert not cam.tracking


def _along_cross(err_n: float, err_e: float, az: float) -> tuple[float, float]:
    return (err_n * math.cos(az) + err_e * math.sin(az),
            -err_n * math.sin(az) + err_e * math.cos(az))


def test_geolocation_errors_across_runs_follow_the_bias_and_beat_the_claimed_accuracy() -> None:
    """Over 300 runs (seeds), a hovering camera 100 m up looking at a target 150 m away:
    the per-run mean error is the bias's (d^2/h sigma_b along, R sigma_b across), the
    scatter about it the white part, which is what h_acc claims."""
    alt, r = 100.0, 150.0
    d = math.hypot(alt, r)
    means, scatter, h_acc = [], [], []
    for seed in range(300):
        cam = GimbalCamera(seed=seed, geolocate=True)
        frames = _run(cam, 2.0, _hover(alt, 0.0), _target(r, 0.0), roi=(r, 0.0, 0.0))
        geo = [(f.geo.north_m - r, f.geo.east_m) for f in frames
               if f.status is TrackStatus.ACTIVE and f.geo is not None]
        h_acc.extend(f.geo.h_acc_m for f in frames if f.geo is not None)
        errs = np.array([_along_cross(n, e, 0.0) for n, e in geo])
        means.append(errs.mean(axis=0))
        scatter.extend(errs - errs.mean(axis=0))
    means_a = np.array(means)
    sigma_b = math.radians(1.0)
    assert means_a[:, 0].std() == pytest.approx(d * d / alt * sigma_b, rel=0.15)
    assert means_a[:, 1].std() == pytest.approx(r * sigma_b, rel=0.15)
    cam = GimbalCamera()
    sigma_c = math.hypot(2.0 * cam.camera.pixel_angle_rad, math.radians(0.1))
    sc = np.array(scatter)
    assert sc[:, 0].std() == pytest.approx(d * d / alt * sigma_c, rel=0.15)
    assert sc[:, 1].std() < d * sigma_c * 1.15
    claimed = float(np.mean(h_acc))
    assert claimed == pytest.approx(sigma_c * d * math.sqrt(1 + (d / alt) ** 2), rel=0.01)
    # The vendor is optimistic: the true RMS error is several times the claim.
    total_rms = math.sqrt(float(np.mean(np.sum(means_a**2, axis=1))))
    assert total_rms > 3.0 * claimed
