"""The sensor kinds over real UDP loopback: gimbal camera, geolocating camera, cooperative target.

Lockstep simulated time (no wall-clock sleeps); a pymavlink client on each
vehicle's socket; the truth log gives what the messages were made of.
"""

from __future__ import annotations

import asyncio
import itertools
import math
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp
from simbridge_client import MavClient

from sim_bridge.autopilot.vehicle import SimVehicle
from sim_bridge.cli import build_parser
from sim_bridge.dynamics.fixed_wing import AircraftState
from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.fleet import seed_for
from sim_bridge.scenario import Scenario, SensorSpec, TargetSpec, VehicleSpec, scenario_from_dict
from sim_bridge.truth import read_truth
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import TargetTruth
from tracking_dialect import mavlink

M = mavlink

CAM, GIMBAL = 100, 154
TARGET_NE = (20.0, 100.0)  # inside the loiter circle (centre (0, 80), radius 80, 100 m up)
HFOV = math.radians(60.0)
TAN_H = math.tan(HFOV / 2)
TAN_V = TAN_H * 720 / 1280
PIXEL_RAD = 2.0 * 2.0 * TAN_H / 1280  # 2 px at the centre


def _scenario(kind: str, **sensor: Any) -> Scenario:
    return Scenario(name=f"{kind}-test", vehicles=(VehicleSpec(),),
                    target=TargetSpec("static", {"north_m": TARGET_NE[0],
                                                 "east_m": TARGET_NE[1]}),
                    sensor=SensorSpec(kind=kind, **sensor))


def _run(config: EmulatorConfig,
         body: Callable[[Emulator, list[MavClient]], Awaitable[None]]) -> None:
    async def main() -> None:
        async with Emulator(config) as emu:
            clients = [await MavClient.open(emu, i) for i in emu.vehicles]
            try:
                for c in clients:
                    c.hello()
                await emu.advance(0.5)
                await body(emu, clients)
            finally:
                for c in clients:
                    c.close()

    asyncio.run(main())


async def _roi(emu: Emulator, c: MavClient, north_m: float, east_m: float) -> None:
    lat, lon, _ = emu.scenario.origin.to_geodetic(north_m, east_m, 0.0)
    c.command_long(M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, lat, lon, 0.0)
    ack = await c.ack(M.MAV_CMD_DO_SET_ROI_LOCATION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED


def _frames(path: Path) -> list[dict[str, Any]]:
    return [r for r in read_truth(path) if r["kind"] == "camera_frame"]


def _matched(c: MavClient, frames: list[dict[str, Any]]) -> list[tuple[Any, dict[str, Any]]]:
    """Each ACTIVE CAMERA_TRACKING_IMAGE_STATUS with its truth record (same float32 point)."""
    by_point = {(np.float32(r["point_u"]), np.float32(r["point_v"])): r
                for r in frames if r["status"] == 1}
    out = []
    for _, m in c.of_type("CAMERA_TRACKING_IMAGE_STATUS", CAM):
        if m.tracking_status == M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE:
            out.append((m, by_point[(np.float32(m.point_x), np.float32(m.point_y))]))
    return out


def _ray_ned(rot: Rotation, u: float, v: float) -> np.ndarray:
    """The pinhole ray of a normalised point (x forward, y right, z down), into NED."""
    return np.asarray(rot.apply([1.0, (u - 0.5) * 2 * TAN_H, (v - 0.5) * 2 * TAN_V]))


def _az_dep(ned: np.ndarray) -> tuple[float, float]:
    return math.atan2(ned[1], ned[0]), math.atan2(ned[2], math.hypot(ned[0], ned[1]))


def _wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


def _earth_from_status(m: Any) -> Rotation:
    """GIMBAL_DEVICE_ATTITUDE_STATUS (YAW_IN_VEHICLE_FRAME) as an earth-frame rotation."""
    w, x, y, z = m.q
    return Rotation.from_euler("z", m.delta_yaw) * Rotation.from_quat([x, y, z, w])


def test_camera_components_rates_and_fields() -> None:
    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        c = cs[0]
        await _roi(emu, c, *TARGET_NE)
        t0 = emu.clock.now_s()
        await emu.advance(20.0)
        srcs = {(m.get_srcSystem(), m.get_srcComponent()) for _, m in c.received}
        assert srcs == {(1, 1), (1, CAM), (1, GIMBAL)}
        hb = {m.get_srcComponent(): m for _, m in c.of_type("HEARTBEAT")}
        assert hb[CAM].type == M.MAV_TYPE_CAMERA and hb[GIMBAL].type == M.MAV_TYPE_GIMBAL
        assert hb[GIMBAL].autopilot == M.MAV_AUTOPILOT_INVALID
        assert not c.of_type("TARGET_RELATIVE")
        window = (t0 + 5.0, t0 + 15.0)

        def rate(mtype: str, comp: int) -> float:
            return len([1 for t, _ in c.of_type(mtype, comp)
                        if window[0] <= t < window[1]]) / 10.0

        assert rate("CAMERA_TRACKING_IMAGE_STATUS", CAM) == pytest.approx(10.0, abs=0.2)
        assert rate("GIMBAL_DEVICE_ATTITUDE_STATUS", GIMBAL) == pytest.approx(10.0, abs=0.2)
        assert rate("HEARTBEAT", GIMBAL) == pytest.approx(1.0, abs=0.15)
        statuses = [m for t, m in c.of_type("CAMERA_TRACKING_IMAGE_STATUS", CAM) if t > t0 + 3]
        assert statuses and all(m.tracking_status == 1 for m in statuses)
        for m in statuses:
            assert m.tracking_mode == M.CAMERA_TRACKING_MODE_POINT
            assert m.target_data == M.CAMERA_TRACKING_TARGET_DATA_IN_STATUS
            assert 0.0 <= m.point_x <= 1.0 and 0.0 <= m.point_y <= 1.0
            assert math.isnan(m.radius) and math.isnan(m.rec_top_x) and math.isnan(m.rec_bottom_y)
        attitudes = {m.time_boot_ms: m for _, m in c.of_type("ATTITUDE", 1)}
        gimbal = [m for _, m in c.of_type("GIMBAL_DEVICE_ATTITUDE_STATUS", GIMBAL)]
        common = [m for m in gimbal if m.time_boot_ms in attitudes]
        assert len(common) > 100
        for m in common:
            assert m.flags == (M.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | M.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
                               | M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
            assert math.fsum(q * q for q in m.q) == pytest.approx(1.0, abs=1e-6)
            assert m.target_system == 0 and m.gimbal_device_id == 0
            # delta_yaw is the vehicle's yaw, as ATTITUDE says at the same time.
            assert _wrap(m.delta_yaw - attitudes[m.time_boot_ms].yaw) == pytest.approx(0, abs=1e-6)
        assert all(0 < b - a <= 110 for a, b in itertools.pairwise(
            m.time_boot_ms for m in gimbal))

        since = emu.clock.now_s()
        c.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_CAMERA_INFORMATION,
                       target_component=CAM)
        info = await c.wait(lambda m: m.get_type() == "CAMERA_INFORMATION")
        ack = [m for _, m in c.of_type("COMMAND_ACK", CAM, since)]
        assert info is not None and ack and ack[0].result == M.MAV_RESULT_ACCEPTED
        assert (info.resolution_h, info.resolution_v, info.gimbal_device_id) == (1280, 720, 154)
        assert 2 * math.atan(info.sensor_size_h / (2 * info.focal_length)) == pytest.approx(HFOV)
        assert 2 * math.atan(info.sensor_size_v / (2 * info.focal_length)) == pytest.approx(
            2 * math.atan(TAN_V), rel=1e-6)
        assert info.flags & M.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT
        c.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_CAMERA_FOV_STATUS,
                       target_component=CAM)
        fov = await c.wait(lambda m: m.get_type() == "CAMERA_FOV_STATUS")
        assert fov is not None
        assert (fov.hfov, fov.vfov) == pytest.approx((60.0, 35.983), abs=1e-3)
        centre = emu.scenario.origin.to_local(fov.lat_image * 1e-7, fov.lon_image * 1e-7,
                                              fov.alt_image * 1e-3)
        # Pointed at the target by the ROI; off by the attitude bias only (a few metres).
        assert math.hypot(centre[0] - TARGET_NE[0], centre[1] - TARGET_NE[1]) < 15.0
        c.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION,
                       target_component=GIMBAL)
        gi = await c.wait(lambda m: m.get_type() == "GIMBAL_DEVICE_INFORMATION")
        assert gi is not None and gi.pitch_min == pytest.approx(-math.pi / 2)
        c.command_long(M.MAV_CMD_IMAGE_START_CAPTURE, target_component=CAM)
        ack = await c.ack(M.MAV_CMD_IMAGE_START_CAPTURE)
        assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
        # The frame rate follows SET_MESSAGE_INTERVAL to the camera.
        c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL,
                       M.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS, 200_000.0,
                       target_component=CAM)
        ack = await c.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        t1 = emu.clock.now_s() + 0.5
        await emu.advance(10.5)
        n = len([1 for t, _ in c.of_type("CAMERA_TRACKING_IMAGE_STATUS", CAM, t1)
                 if t < t1 + 10.0])
        assert n == pytest.approx(50, abs=1)

    _run(EmulatorConfig(scenario=_scenario("camera"), lockstep=True), body)


def test_image_points_invert_to_the_true_line_of_sight_and_leave_and_reenter_the_image(
        tmp_path: Path) -> None:
    """True gimbal attitude: within the pixel noise; reported attitude: off by the bias.
    The ROI pointed 500 m away takes the target out of the image; back, it returns."""
    path = tmp_path / "truth.jsonl"
    marks: dict[str, float] = {}

    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        c = cs[0]
        await _roi(emu, c, *TARGET_NE)
        await emu.advance(20.0)
        marks["away"] = emu.clock.now_s()
        await _roi(emu, c, -500.0, 80.0)
        await emu.advance(15.0)
        marks["back"] = emu.clock.now_s()
        await _roi(emu, c, *TARGET_NE)
        await emu.advance(10.0)
        marks["none"] = emu.clock.now_s()
        c.command_long(M.MAV_CMD_DO_SET_ROI_NONE)
        ack = await c.ack(M.MAV_CMD_DO_SET_ROI_NONE)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert emu.vehicles[1].sim.roi is None
        await emu.advance(20.0)
        marks["end"] = emu.clock.now_s()

    _run(EmulatorConfig(scenario=_scenario("camera"), lockstep=True, seed=4,
                        truth_path=str(path)), body)

    records = read_truth(path)
    frames = [r for r in records if r["kind"] == "camera_frame"]
    # Never ACTIVE with the target outside the image.
    assert all(r["in_image"] for r in frames if r["status"] == 1)
    away = [r for r in frames if marks["away"] + 5.0 < r["t_s"] < marks["back"]]
    assert away and not any(r["in_image"] for r in away)
    assert all(r["status"] == 0 and r["point_u"] is None for r in away)
    back = [r for r in frames if marks["back"] + 5.0 < r["t_s"] < marks["none"]]
    assert back and all(r["status"] == 1 for r in back)
    # Without a ROI the tracker holds the target, centred.
    tracked = [r for r in frames if marks["none"] + 2.0 < r["t_s"] < marks["end"]]
    assert tracked and all(r["status"] == 1 for r in tracked)
    assert max(math.hypot(r["true_u"] - 0.5, r["true_v"] - 0.5) for r in tracked) < 0.05
    assert all(r["image_t_s"] == pytest.approx(r["t_s"] - 0.05) for r in frames)


def test_inversion_with_the_true_and_the_reported_gimbal_attitude(tmp_path: Path) -> None:
    path = tmp_path / "truth.jsonl"
    got: dict[str, Any] = {}

    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        c = cs[0]
        got["slews"] = [emu.clock.now_s()]
        await _roi(emu, c, TARGET_NE[0] + 25.0, TARGET_NE[1] - 15.0)  # the target off-centre
        await emu.advance(15.0)
        got["slews"].append(emu.clock.now_s())
        await _roi(emu, c, *TARGET_NE)
        await emu.advance(15.0)
        got["client"] = c

    _run(EmulatorConfig(scenario=_scenario("camera"), lockstep=True, seed=8,
                        truth_path=str(path)), body)
    c = got["client"]
    records = read_truth(path)
    pairs = _matched(c, _frames(path))
    assert len(pairs) > 200
    gimbal = [m for _, m in c.of_type("GIMBAL_DEVICE_ATTITUDE_STATUS", GIMBAL)]
    times = np.array([m.time_boot_ms * 1e-3 for m in gimbal])
    slerp = Slerp(times, Rotation.concatenate([_earth_from_status(m) for m in gimbal]))
    reports = [r for r in records if r["kind"] == "gimbal"]
    bias = {k: float(np.mean([r["reported"][k] - r["true"][k] for r in reports]))
            for k in ("roll_rad", "pitch_rad", "yaw_rad")}
    true_err, rep_err, offsets = [], [], []
    for m, r in pairs:
        g = r["gimbal_true"]
        rot = Rotation.from_euler("ZYX", [r["vehicle_yaw_rad"] + g["yaw_rad"], g["pitch_rad"],
                                          g["roll_rad"]])
        az, dep = _az_dep(_ray_ned(rot, m.point_x, m.point_y))
        true_err.append((_wrap(az - r["true_azimuth_rad"]) * math.cos(dep),
                         dep - r["true_depression_rad"]))
        offsets.append(math.hypot(m.point_x - 0.5, m.point_y - 0.5))
        t_img = r["image_t_s"]
        # Interpolating 10 Hz reports cannot follow the corners of a slew (60 deg/s): the
        # comparison with the reports is for a gimbal in its steady motion.
        slewing = any(t <= t_img <= t + 4.0 for t in got["slews"])
        if times[0] <= t_img <= times[-1] and not slewing:
            az_r, dep_r = _az_dep(_ray_ned(slerp([t_img])[0], m.point_x, m.point_y))
            # What the bias alone predicts: the true attitude plus the run's bias.
            biased = Rotation.from_euler("ZYX", [
                r["vehicle_yaw_rad"] + g["yaw_rad"] + bias["yaw_rad"],
                g["pitch_rad"] + bias["pitch_rad"], g["roll_rad"] + bias["roll_rad"]])
            az_b, dep_b = _az_dep(_ray_ned(biased, m.point_x, m.point_y))
            rep_err.append((_wrap(az_r - r["true_azimuth_rad"]),
                            dep_r - r["true_depression_rad"],
                            math.hypot(m.point_x - 0.5, m.point_y - 0.5),
                            _wrap(az_r - az_b), dep_r - dep_b))
    te = np.array(true_err)
    assert max(offsets) > 0.1  # off-centre points were tested too
    # With the true attitude: the pixel noise only (2 px ~ 0.10 deg per axis).
    assert np.abs(te).max() < 5 * PIXEL_RAD
    assert len(rep_err) > 150
    assert np.sqrt(np.mean(te**2, axis=0)) == pytest.approx([PIXEL_RAD, PIXEL_RAD], rel=0.25)
    # With the reported attitude: off by the run's constant bias; at the image centre
    # exactly yaw -> azimuth, pitch -> -depression (off-centre, roll couples in too) ...
    re = np.array(rep_err)
    centred = re[re[:, 2] < 0.01]
    assert len(centred) > 50
    assert np.mean(centred[:, 0]) == pytest.approx(bias["yaw_rad"], abs=math.radians(0.05))
    assert np.mean(centred[:, 1]) == pytest.approx(-bias["pitch_rad"], abs=math.radians(0.05))
    # ... and by nothing else but the reports' white noise (0.1 deg per axis, two reports
    # interpolated half-way: 0.71 of it; yaw noise is azimuth noise as it is): the pixel
    # noise is common to both inversions.
    white = math.radians(0.1)
    assert np.abs(re[:, 3:]).max() < 5 * white
    assert np.sqrt(np.mean(re[:, 3:] ** 2, axis=0)) == pytest.approx([0.75 * white] * 2,
                                                                     rel=0.35)


def test_geo_position_errors_match_the_stated_model(tmp_path: Path) -> None:
    """Per frame, along and across the line of sight: error = the bias's (d^2/h b_pitch,
    R b_yaw) + white scatter of the stated sigma; h_acc claims the white part only."""
    path = tmp_path / "truth.jsonl"
    got: dict[str, Any] = {}

    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        c = cs[0]
        await _roi(emu, c, *TARGET_NE)
        await emu.advance(60.0)
        got["client"] = c

    _run(EmulatorConfig(scenario=_scenario("geo"), lockstep=True, seed=21,
                        truth_path=str(path)), body)
    c = got["client"]
    records = read_truth(path)
    frames = {(np.float32(r["geo"]["h_acc_m"]), np.float32(r["geo"]["dist_m"])): r
              for r in _frames(path) if r["geo"] is not None}
    reports = [r for r in records if r["kind"] == "gimbal"]
    b_pitch = float(np.mean([r["reported"]["pitch_rad"] - r["true"]["pitch_rad"]
                             for r in reports]))
    b_yaw = float(np.mean([r["reported"]["yaw_rad"] - r["true"]["yaw_rad"] for r in reports]))
    origin = Scenario().origin  # the test scenario's
    z_along, z_cross, ratio, errs = [], [], [], []
    sigma_c = math.hypot(PIXEL_RAD, math.radians(0.1))
    geo_msgs = [m for t, m in c.of_type("CAMERA_TRACKING_GEO_STATUS", CAM) if t > 5.0]
    assert len(geo_msgs) > 500
    for m in geo_msgs:
        assert m.tracking_status == M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
        assert math.isnan(m.vel_n) and math.isnan(m.v_acc) and math.isnan(m.hdg)
        r = frames[(np.float32(m.h_acc), np.float32(m.dist))]
        n, e, _ = origin.to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt)
        assert _ == pytest.approx(0.0, abs=0.01)  # on the ground plane
        dn, de = n - r["target_north_m"], e - r["target_east_m"]
        az = r["true_azimuth_rad"]
        along = dn * math.cos(az) + de * math.sin(az)
        cross = -dn * math.sin(az) + de * math.cos(az)
        h = r["camera_alt_m"]
        d = r["slant_range_m"]
        ground = math.hypot(r["target_north_m"] - r["camera_north_m"],
                            r["target_east_m"] - r["camera_east_m"])
        # The bias's error for a point at the image centre (the ROI holds it there), exactly:
        # the ray turned by b_yaw in azimuth and raised by b_pitch.
        reach = h / math.tan(r["true_depression_rad"] - b_pitch)
        bias_along = reach * math.cos(b_yaw) - ground
        bias_cross = reach * math.sin(b_yaw)
        z_along.append((along - bias_along) / (d * d / h * sigma_c))
        z_cross.append((cross - bias_cross) / math.hypot(d * PIXEL_RAD,
                                                         ground * math.radians(0.1)))
        errs.append((math.hypot(dn, de), math.hypot(along - bias_along, cross - bias_cross),
                     math.hypot(bias_along, bias_cross)))
        # The claim, from the camera's own distance to the point it geolocated.
        ratio.append(m.h_acc / (sigma_c * m.dist * math.sqrt(1 + (m.dist / h) ** 2)))
    za, zc = np.array(z_along), np.array(z_cross)
    assert abs(za.mean()) < 0.3 and abs(zc.mean()) < 0.3
    assert za.std() == pytest.approx(1.0, rel=0.25) and zc.std() == pytest.approx(1.0, rel=0.25)
    assert ratio == pytest.approx([1.0] * len(ratio), rel=1e-3)
    # h_acc claims the white scatter (a little more: it takes d for the cross-range part)
    # and leaves the bias's error out, which adds to it.
    total, white, biased = np.sqrt(np.mean(np.square(errs), axis=0))
    claimed = float(np.mean([m.h_acc for m in geo_msgs]))
    assert 0.7 < white / claimed < 1.1
    assert total**2 == pytest.approx(white**2 + biased**2, rel=0.15)


def test_cooperative_target_is_its_own_system_on_every_vehicle_link(tmp_path: Path) -> None:
    path = tmp_path / "truth.jsonl"
    got: dict[str, Any] = {}
    # A short time constant, so that 300 s hold many independent samples.
    scenario = _scenario("cooperative", coop_time_constant_s=2.0).with_vehicle_count(2)

    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        await emu.advance(300.0)
        got["clients"] = cs

    _run(EmulatorConfig(scenario=scenario, lockstep=True, seed=5, truth_path=str(path)), body)
    c1, c2 = got["clients"]
    for i, c in enumerate((c1, c2), start=1):
        srcs = {(m.get_srcSystem(), m.get_srcComponent()) for _, m in c.received}
        assert srcs == {(i, 1), (200, 1)}  # no sensor component: the target is system 200
        hb = [m for _, m in c.of_type("HEARTBEAT") if m.get_srcSystem() == 200]
        assert hb and hb[-1].type == M.MAV_TYPE_GROUND_ROVER
    pos1 = [(t, m) for t, m in c1.of_type("GLOBAL_POSITION_INT") if m.get_srcSystem() == 200]
    pos2 = [m for _, m in c2.of_type("GLOBAL_POSITION_INT") if m.get_srcSystem() == 200]
    # The same frames (one sequence of the target's own) relayed on both links.
    assert [m.get_msgbuf() for _, m in pos1][-50:] == [m.get_msgbuf() for m in pos2][-50:]
    steady = [m for t, m in pos1 if 50.0 <= t < 290.0]
    assert len(steady) / 240.0 == pytest.approx(5.0, abs=0.1)
    origin = Scenario().origin
    err = []
    for _, m in pos1:
        n, e, alt = origin.to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3)
        err.append((n - TARGET_NE[0], e - TARGET_NE[1], alt, m.vx * 0.01, m.vy * 0.01))
    ea = np.array(err)
    sd = ea.std(axis=0)
    assert sd[0] == pytest.approx(3.0, rel=0.2) and sd[1] == pytest.approx(3.0, rel=0.2)
    assert np.abs(ea[:, :2].mean(axis=0)).max() < 1.0
    assert sd[2] == pytest.approx(4.5, rel=0.25)
    assert sd[3] == pytest.approx(0.3, rel=0.1) and sd[4] == pytest.approx(0.3, rel=0.1)
    truth = [r for r in read_truth(path) if r["kind"] == "cooperative"]
    assert len(truth) == 1503  # 5 Hz over 300.5 s, from grid point 0
    assert read_truth(path)[0]["target_sysid"] == 200


def test_follow_target_instead_and_a_sysid_clash_is_refused() -> None:
    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        await emu.advance(3.0)
        ft = [m for _, m in cs[0].of_type("FOLLOW_TARGET") if m.get_srcSystem() == 201]
        assert len(ft) >= 13 and ft[-1].est_capabilities == 3
        assert all(m.get_srcSystem() == 1 for _, m in cs[0].of_type("GLOBAL_POSITION_INT"))

    _run(EmulatorConfig(scenario=_scenario("cooperative", coop_message="follow_target",
                                           coop_sysid=201), lockstep=True), body)
    with pytest.raises(ValueError, match="coop_sysid"):
        Emulator(EmulatorConfig(scenario=_scenario("cooperative", coop_sysid=2), vehicles=3))


def test_same_seed_same_camera_and_target_messages(tmp_path: Path) -> None:
    async def run(kind: str, seed: int, name: str) -> list[dict[str, Any]]:
        path = tmp_path / name
        cfg = EmulatorConfig(scenario=_scenario(kind), lockstep=True, seed=seed,
                             truth_path=str(path), sensor_kind=kind)
        async with Emulator(cfg) as emu:
            emu.vehicles[1].sim.roi = None
            await emu.advance(1.0)
            lat, lon, _ = emu.scenario.origin.to_geodetic(*TARGET_NE, 0.0)
            emu.vehicles[1].sim.handle(
                M.MAVLink(None, 255, 190).command_long_encode(
                    1, 1, M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, 0, lat, lon, 0.0), 1.0)
            await emu.advance(10.0)
        return [r for r in read_truth(path) if r["kind"] in ("camera_frame", "gimbal",
                                                              "cooperative")]

    for kind in ("geo", "cooperative"):
        a = asyncio.run(run(kind, 3, f"{kind}a.jsonl"))
        b = asyncio.run(run(kind, 3, f"{kind}b.jsonl"))
        other = asyncio.run(run(kind, 4, f"{kind}c.jsonl"))
        assert len(a) > 50 and a == b and a != other


def test_range_bearing_stays_the_default_and_unchanged(tmp_path: Path) -> None:
    """The first detections of seed 3 on the loiter preset, as they were before the other
    sensor kinds existed (and as an independent sensor of the same seed makes them)."""
    path = tmp_path / "truth.jsonl"

    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        assert emu.scenario.sensor.kind == "range_bearing"
        assert emu.vehicles[1].camera is None and emu.cooperative is None
        assert isinstance(emu.vehicles[1].sensor, RangeBearingSensor)
        await emu.advance(3.0)
        srcs = {(m.get_srcSystem(), m.get_srcComponent()) for _, m in cs[0].received}
        assert srcs == {(1, 1), (1, 100)}
        assert cs[0].of_type("TARGET_RELATIVE", 100)

    _run(EmulatorConfig(lockstep=True, seed=3, truth_path=str(path)), body)
    records = read_truth(path)
    dets = [r for r in records if r["kind"] == "detection"]
    golden = [(0.02, 846.4080605502925, 0.7816010951731163),
              (0.1, 848.4528146940777, 0.8000690342691668),
              (0.2, 837.714698346733, 0.7839222952920708),
              (0.3, 831.5076510558655, 0.8091176296970035),
              (0.4, 833.0658918867942, 0.7860361503770443),
              (0.5, 847.3387333334929, 0.79240087896402)]
    assert [(r["t_s"], r["range_m"], r["bearing_rad"]) for r in dets[:6]] == golden
    sensor = RangeBearingSensor(seed=seed_for(3, 1), sensor_id=1)
    tgt = TargetTruth(0.0, 600.0, 600.0, 0.0, 0.0, 0.0)
    for r in dets:
        d = sensor.measure(r["t_s"], r["observer_north_m"], r["observer_east_m"], tgt)
        assert d is not None and (d.range_m, d.bearing_rad) == (r["range_m"], r["bearing_rad"])
    assert records[0]["sensor"] == "range_bearing"
    assert not [r for r in records if r["kind"] in ("camera_frame", "gimbal", "cooperative")]


def test_px4_honours_the_roi_too_with_an_amsl_altitude() -> None:
    async def body(emu: Emulator, cs: list[MavClient]) -> None:
        c = cs[0]
        o = emu.scenario.origin
        lat, lon, alt = o.to_geodetic(*TARGET_NE, 0.0)
        c.command_long(M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, lat, lon, alt)
        ack = await c.ack(M.MAV_CMD_DO_SET_ROI_LOCATION)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        roi = emu.vehicles[1].sim.roi
        assert roi is not None and roi.alt_m == pytest.approx(0.0, abs=0.05)
        await emu.advance(6.0)
        st = [m for t, m in c.of_type("CAMERA_TRACKING_IMAGE_STATUS", CAM)
              if t > emu.clock.now_s() - 2.0]
        assert st and all(m.tracking_status == 1 for m in st)

    _run(EmulatorConfig(scenario=_scenario("camera"), personality="px4", lockstep=True), body)


def test_roi_commands_on_the_vehicle_without_sockets() -> None:
    enc = M.MAVLink(None, 255, 190)
    for personality, alt_long in (("ardupilot", 30.0), ("px4", 30.0 - 488.0)):
        v = SimVehicle(1, personality, AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0))
        lat, lon, _ = v.origin.to_geodetic(100.0, -50.0, 0.0)
        out = v.handle(enc.command_long_encode(1, 1, M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0,
                                               0, 0, lat, lon, 30.0), 0.0)
        assert out[0][1].result == M.MAV_RESULT_ACCEPTED and v.roi is not None
        assert (v.roi.north_m, v.roi.east_m) == pytest.approx((100.0, -50.0), abs=0.01)
        assert v.roi.alt_m == pytest.approx(alt_long)
        out = v.handle(enc.command_int_encode(
            1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0,
            0, 0, 0, round(lat * 1e7), round(lon * 1e7), 12.0), 0.0)
        assert out[0][1].result == M.MAV_RESULT_ACCEPTED and v.roi.alt_m == 12.0
        out = v.handle(enc.command_long_encode(1, 1, M.MAV_CMD_DO_SET_ROI_NONE, 0, 0, 0, 0, 0,
                                               0, 0, 0), 0.0)
        assert out[0][1].result == M.MAV_RESULT_ACCEPTED and v.roi is None
        out = v.handle(enc.command_long_encode(1, 1, M.MAV_CMD_DO_SET_ROI, 0, M.MAV_ROI_LOCATION,
                                               0, 0, 0, lat, lon, 0.0), 0.0)
        assert out[0][1].result == M.MAV_RESULT_ACCEPTED and v.roi is not None
        out = v.handle(enc.command_long_encode(1, 1, M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0,
                                               0, 0, 95.0, 0.0, 0.0), 0.0)
        assert out[0][1].result == M.MAV_RESULT_DENIED


def test_toml_and_cli_select_the_sensor(tmp_path: Path) -> None:
    sc = scenario_from_dict({"sensor": {"kind": "geo", "hfov_deg": 50.0, "pixel_sigma_px": 1,
                                        "image_width_px": 1920, "image_height_px": 1080,
                                        "gimbal_bias_sigma_deg": 0.5, "latency_s": 0.1,
                                        "coop_sysid": 201, "coop_message": "follow_target"}})
    s = sc.sensor
    assert s.kind == "geo" and s.hfov_rad == pytest.approx(math.radians(50.0))
    assert s.image_width_px == 1920 and isinstance(s.image_width_px, int)
    assert s.gimbal_bias_sigma_rad == pytest.approx(math.radians(0.5))
    assert s.coop_sysid == 201 and s.coop_message == "follow_target"
    for bad in ({"kind": "lidar"}, {"nope_deg": 1.0}, {"image_width_px": 10.5},
                {"latency_s": 3.0}, {"hfov_deg": 60.0, "hfov_rad": 1.0}):
        with pytest.raises(ValueError):
            scenario_from_dict({"sensor": bad})
    assert SensorSpec().kind == "range_bearing"
    args = build_parser().parse_args(["--sensor", "cooperative"])
    assert args.sensor == "cooperative"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--sensor", "radar"])
    emu = Emulator(EmulatorConfig(sensor_kind="camera"))
    assert emu.vehicles[1].camera is not None and emu.vehicles[1].components == (1, 100, 154)
    with pytest.raises(ValueError):
        EmulatorConfig(sensor_kind="sonar")
