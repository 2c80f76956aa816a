"""The camera (component 100) and gimbal device (component 154) of one vehicle, on MAVLink.

Sans-io, like :mod:`sim_bridge.autopilot.vehicle`: ``tick`` (each physics tick)
returns ``(compid, message)`` pairs for the endpoint to send on the vehicle's
links, and the truth behind them; ``camera_command`` / ``gimbal_command``
answer the commands addressed to each component. The model is
:class:`sim_bridge.world.camera.GimbalCamera` (frames, conventions and error
model are in :mod:`sim_bridge.world.camera`).

Messages out (``time_boot_ms``: the vehicle's boot clock, simulated ms since start):

- camera, MAV_COMP_ID_CAMERA (100): HEARTBEAT (type MAV_TYPE_CAMERA, sent by
  :class:`~sim_bridge.autopilot.vehicle.SimVehicle` as for every sensor);
  CAMERA_TRACKING_IMAGE_STATUS (275) every frame at the frame rate
  (``SensorSpec.rate_hz``, SIM_TGT_RATE, or SET_MESSAGE_INTERVAL 275 to the
  camera): ACTIVE (1) with tracking_mode POINT (1), target_data IN_STATUS (4)
  and the measured ``point_x``/``point_y`` (normalised, x from the left, y from
  the top: the pinhole ray of :class:`~sim_bridge.world.camera.PinholeCamera`);
  COASTING (8, alone: not a measurement) with the predicted point (NaN once it
  left the image; target_data 0 then); IDLE (0) with mode NONE, target_data 0,
  point NaN. ``radius`` and the rectangle are always NaN; camera_device_id 0.
  The message has no time field: the image time is the send time minus the
  camera's latency (``SensorSpec.latency_s``, 50 ms by default), exactly.
- with ``kind = "geo"`` also CAMERA_TRACKING_GEO_STATUS (276) on every ACTIVE
  frame whose ray meets the ground: lat/lon (degE7) and alt (AMSL, the ground
  plane) of the geolocated point, ``h_acc`` by the optimistic vendor rule of
  :mod:`sim_bridge.world.camera`, ``dist`` the slant distance to that point,
  ``v_acc``, velocities, ``vel_acc``, ``hdg``, ``hdg_acc`` NaN (not estimated).
- gimbal device, MAV_COMP_ID_GIMBAL (154): HEARTBEAT (MAV_TYPE_GIMBAL,
  MAV_AUTOPILOT_INVALID, 1 Hz); GIMBAL_DEVICE_ATTITUDE_STATUS (285) at the
  gimbal rate (``SensorSpec.gimbal_rate_hz``, 10 Hz), target 0/0 (broadcast):
  ``flags`` = ROLL_LOCK | PITCH_LOCK | YAW_IN_VEHICLE_FRAME (4 | 8 | 32 = 44);
  ``q`` = [w, x, y, z] of the REPORTED attitude, ZYX Euler (roll, pitch from
  the horizon; yaw from the vehicle's yaw), rotating camera-frame vectors (x
  forward, y right, z down) into the vehicle-yaw frame; ``delta_yaw`` = the
  vehicle's yaw (as ATTITUDE.yaw) and ``delta_yaw_velocity`` its rate, so
  ``q_earth = q_z(delta_yaw) * q``; angular velocities NaN; failure_flags 0;
  gimbal_device_id 0 (a component of its own); ``time_boot_ms`` the report's
  time (the gimbal's, not an image's).

On request (MAV_CMD_REQUEST_MESSAGE, param1 the id; ACK first):

- camera: CAMERA_INFORMATION (259, also MAV_CMD_REQUEST_CAMERA_INFORMATION):
  focal length and sensor size (mm) with FOV = 2 atan(size / (2 f)) exactly,
  the resolution, flags HAS_TRACKING_POINT (| HAS_TRACKING_GEO_STATUS for geo),
  gimbal_device_id 154; CAMERA_FOV_STATUS (271): camera position, the image
  centre's ground point by the camera's last reported attitude (INT32_MIN when
  it does not meet the ground), ``q`` in the earth frame (NED), hfov/vfov deg;
  PROTOCOL_VERSION (300).
- gimbal: GIMBAL_DEVICE_INFORMATION (283, the limits), GIMBAL_DEVICE_ATTITUDE_STATUS
  (285), PROTOCOL_VERSION (300). SET_MESSAGE_INTERVAL 285 sets its rate.

Other commands get MAV_RESULT_UNSUPPORTED. The gimbal is pointed through the
autopilot (MAV_CMD_DO_SET_ROI_LOCATION / _NONE, see
:mod:`sim_bridge.autopilot.vehicle`), as ArduPilot's and PX4's mount drivers do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from sim_bridge.autopilot.core import float_to_int
from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.autopilot.telemetry import (
    PROTOCOL_VERSION_MSG_ID,
    ProtocolVersionMessage,
    TelemetryBuilder,
)
from sim_bridge.world.camera import (
    CameraFrame,
    GimbalCamera,
    GimbalReport,
    TrackStatus,
    Vec3,
    VehiclePose,
)
from sim_bridge.world.target import TargetTruth
from tracking_dialect import mavlink

CAMERA_COMPID = mavlink.MAV_COMP_ID_CAMERA
GIMBAL_COMPID = mavlink.MAV_COMP_ID_GIMBAL
GIMBAL_FLAGS = (mavlink.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | mavlink.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
                | mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
HEARTBEAT_PERIOD_S = 1.0
MAX_RATE_HZ = 100.0

Outgoing = tuple[int, Any]


def _name(text: str) -> list[int]:
    raw = text.encode("ascii")[:32]
    return list(raw) + [0] * (32 - len(raw))


@dataclass(slots=True)
class PayloadTick:
    """What one tick of the payload sent, and the truth behind it."""

    outgoing: list[Outgoing] = field(default_factory=list)
    frames: list[CameraFrame] = field(default_factory=list)
    reports: list[GimbalReport] = field(default_factory=list)


class CameraPayload:
    """The camera and gimbal components of vehicle ``sysid`` around a :class:`GimbalCamera`."""

    def __init__(self, sysid: int, camera: GimbalCamera, origin: GeoOrigin) -> None:
        self.sysid = sysid
        self.camera = camera
        self.origin = origin
        self.default_rate_hz = camera.rate_hz
        self.default_gimbal_rate_hz = camera.gimbal_rate_hz
        # Builds the message objects only: each link packs them per peer and component.
        self._enc = mavlink.MAVLink(None, sysid, CAMERA_COMPID)
        self._next_hb_s = 0.0
        self.pose: VehiclePose | None = None

    @property
    def geolocates(self) -> bool:
        return self.camera.geolocate

    def prime(self, pose: VehiclePose, target: TargetTruth) -> None:
        """Record the world at the start (t = 0), before the first tick."""
        self.pose = pose
        self.camera.step(pose, target, None, 0.0)

    def tick(self, t_s: float, dt_s: float, pose: VehiclePose, target: TargetTruth,
             roi_ned: Vec3 | None) -> PayloadTick:
        """Advance the gimbal to ``t_s`` and return what is due then."""
        self.pose = pose
        cam = self.camera
        cam.step(pose, target, roi_ned, dt_s)
        tick = PayloadTick()
        if t_s + 1e-9 >= self._next_hb_s:
            self._next_hb_s += HEARTBEAT_PERIOD_S
            if self._next_hb_s <= t_s:
                self._next_hb_s = t_s + HEARTBEAT_PERIOD_S
            tick.outgoing.append((GIMBAL_COMPID, self._enc.heartbeat_encode(
                mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE)))
        report = cam.gimbal_report(t_s)
        if report is not None:
            tick.reports.append(report)
            tick.outgoing.append((GIMBAL_COMPID, self.attitude_status(report)))
        frame = cam.frame(t_s)
        if frame is not None:
            tick.frames.append(frame)
            tick.outgoing.append((CAMERA_COMPID, self.image_status(frame)))
            if cam.geolocate and frame.status is TrackStatus.ACTIVE and frame.geo is not None:
                tick.outgoing.append((CAMERA_COMPID, self.geo_status(frame)))
        return tick

    # --- messages -----------------------------------------------------------------------------

    def image_status(self, frame: CameraFrame) -> Any:
        """CAMERA_TRACKING_IMAGE_STATUS of one frame."""
        nan = math.nan
        has_point = math.isfinite(frame.point_u) and math.isfinite(frame.point_v)
        mode = (mavlink.CAMERA_TRACKING_MODE_NONE if frame.status is TrackStatus.IDLE
                else mavlink.CAMERA_TRACKING_MODE_POINT)
        data = mavlink.CAMERA_TRACKING_TARGET_DATA_IN_STATUS if has_point else 0
        return self._enc.camera_tracking_image_status_encode(
            int(frame.status), mode, data, frame.point_u, frame.point_v, nan, nan, nan, nan, nan)

    def geo_status(self, frame: CameraFrame) -> Any:
        """CAMERA_TRACKING_GEO_STATUS of one ACTIVE, geolocated frame."""
        geo = frame.geo
        if geo is None:
            raise ValueError("the frame has no geolocation")
        lat, lon, alt = self.origin.to_geodetic(geo.north_m, geo.east_m, -geo.down_m)
        nan = math.nan
        return self._enc.camera_tracking_geo_status_encode(
            mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE, round(lat * 1e7), round(lon * 1e7), alt,
            geo.h_acc_m, nan, nan, nan, nan, nan, geo.dist_m, nan, nan)

    def attitude_status(self, report: GimbalReport) -> Any:
        """GIMBAL_DEVICE_ATTITUDE_STATUS of one report (vehicle frame; see the module doc)."""
        nan = math.nan
        return self._enc.gimbal_device_attitude_status_encode(
            0, 0, TelemetryBuilder.boot_ms(report.t_s), GIMBAL_FLAGS,
            report.reported.quaternion(), nan, nan, nan, 0, report.vehicle_yaw_rad,
            report.vehicle_yaw_rate_rad_s, 0)

    def camera_information(self, t_s: float) -> Any:
        c = self.camera.camera
        flags = mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT
        if self.camera.geolocate:
            flags |= mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_GEO_STATUS
        return self._enc.camera_information_encode(
            TelemetryBuilder.boot_ms(t_s), _name("sim_bridge"), _name("SIM-TRACKCAM"), 1,
            c.focal_length_mm, c.sensor_width_mm, c.sensor_height_mm, c.width_px, c.height_px,
            0, flags, 0, b"", GIMBAL_COMPID, 0)

    def fov_status(self, t_s: float) -> Any:
        c, pose = self.camera, self.pose
        if pose is None:
            raise RuntimeError("the payload has not seen the vehicle yet")
        lat, lon, alt = self.origin.to_geodetic(pose.north_m, pose.east_m, pose.alt_m)
        centre = c.centre_ground_point(pose)
        if centre is None:
            lat_i = lon_i = alt_i = INT32_MIN
        else:
            la, lo, al = self.origin.to_geodetic(centre[0], centre[1], -centre[2])
            lat_i, lon_i, alt_i = round(la * 1e7), round(lo * 1e7), round(al * 1000.0)
        attitude = (c.last_report.reported if c.last_report is not None
                    else c.angles.plus(c.bias.roll_rad, c.bias.pitch_rad, c.bias.yaw_rad))
        return self._enc.camera_fov_status_encode(
            TelemetryBuilder.boot_ms(t_s), round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000.0), lat_i, lon_i, alt_i, attitude.earth_quaternion(pose.yaw_rad),
            math.degrees(c.camera.hfov_rad), math.degrees(c.camera.vfov_rad))

    def gimbal_information(self, t_s: float) -> Any:
        lim = self.camera.limits
        caps = (mavlink.GIMBAL_DEVICE_CAP_FLAGS_HAS_NEUTRAL
                | mavlink.GIMBAL_DEVICE_CAP_FLAGS_HAS_ROLL_AXIS
                | mavlink.GIMBAL_DEVICE_CAP_FLAGS_HAS_ROLL_LOCK
                | mavlink.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_AXIS
                | mavlink.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_LOCK
                | mavlink.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_AXIS
                | mavlink.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_FOLLOW)
        return self._enc.gimbal_device_information_encode(
            TelemetryBuilder.boot_ms(t_s), b"sim_bridge", b"SIM-GIMBAL", b"", 1, 1, 0, caps, 0,
            0.0, 0.0, lim.pitch_min_rad, lim.pitch_max_rad, -lim.yaw_limit_rad,
            lim.yaw_limit_rad, 0, caps)

    # --- commands -----------------------------------------------------------------------------

    def _reply(self, compid: int, msg: Any, result: int, *extra: Any) -> list[Outgoing]:
        ack = self._enc.command_ack_encode(int(msg.command), result, 0, 0, msg.get_srcSystem(),
                                           msg.get_srcComponent())
        return [(compid, ack), *((compid, m) for m in extra)]

    @staticmethod
    def _interval_rate_hz(interval_us: float, default_hz: float) -> float | None:
        """SET_MESSAGE_INTERVAL's param2 as a rate (None: refused)."""
        if not math.isfinite(interval_us):
            return None
        if interval_us < 0:
            return 0.0
        if interval_us == 0:
            return default_hz
        rate = 1e6 / interval_us
        return rate if rate <= MAX_RATE_HZ else None

    def camera_command(self, msg: Any, t_s: float) -> list[Outgoing]:
        """COMMAND_LONG / COMMAND_INT addressed to the camera."""
        cmd, C = int(msg.command), mavlink
        wanted = float_to_int(float(msg.param1)) if cmd == C.MAV_CMD_REQUEST_MESSAGE else None
        if cmd == C.MAV_CMD_REQUEST_PROTOCOL_VERSION or wanted == PROTOCOL_VERSION_MSG_ID:
            return self._reply(CAMERA_COMPID, msg, C.MAV_RESULT_ACCEPTED,
                               ProtocolVersionMessage())
        if cmd == C.MAV_CMD_REQUEST_CAMERA_INFORMATION or (
                wanted == C.MAVLINK_MSG_ID_CAMERA_INFORMATION):
            return self._reply(CAMERA_COMPID, msg, C.MAV_RESULT_ACCEPTED,
                               self.camera_information(t_s))
        if wanted == C.MAVLINK_MSG_ID_CAMERA_FOV_STATUS and self.pose is not None:
            return self._reply(CAMERA_COMPID, msg, C.MAV_RESULT_ACCEPTED, self.fov_status(t_s))
        if cmd == C.MAV_CMD_SET_MESSAGE_INTERVAL:
            ids = {C.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS}
            if self.camera.geolocate:
                ids.add(C.MAVLINK_MSG_ID_CAMERA_TRACKING_GEO_STATUS)
            if float_to_int(float(msg.param1)) not in ids:
                return self._reply(CAMERA_COMPID, msg, C.MAV_RESULT_UNSUPPORTED)
            rate = self._interval_rate_hz(float(msg.param2), self.default_rate_hz)
            if rate is None:
                return self._reply(CAMERA_COMPID, msg, C.MAV_RESULT_DENIED)
            self.camera.set_rate(rate, t_s)
            return self._reply(CAMERA_COMPID, msg, C.MAV_RESULT_ACCEPTED)
        return self._reply(CAMERA_COMPID, msg, C.MAV_RESULT_UNSUPPORTED)

    def gimbal_command(self, msg: Any, t_s: float) -> list[Outgoing]:
        """COMMAND_LONG / COMMAND_INT addressed to the gimbal device."""
        cmd, C = int(msg.command), mavlink
        wanted = float_to_int(float(msg.param1)) if cmd == C.MAV_CMD_REQUEST_MESSAGE else None
        if cmd == C.MAV_CMD_REQUEST_PROTOCOL_VERSION or wanted == PROTOCOL_VERSION_MSG_ID:
            return self._reply(GIMBAL_COMPID, msg, C.MAV_RESULT_ACCEPTED,
                               ProtocolVersionMessage())
        if wanted == C.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION:
            return self._reply(GIMBAL_COMPID, msg, C.MAV_RESULT_ACCEPTED,
                               self.gimbal_information(t_s))
        if wanted == C.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS \
                and self.camera.last_report is not None:
            return self._reply(GIMBAL_COMPID, msg, C.MAV_RESULT_ACCEPTED,
                               self.attitude_status(self.camera.last_report))
        if cmd == C.MAV_CMD_SET_MESSAGE_INTERVAL:
            if float_to_int(float(msg.param1)) != C.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS:
                return self._reply(GIMBAL_COMPID, msg, C.MAV_RESULT_UNSUPPORTED)
            rate = self._interval_rate_hz(float(msg.param2), self.default_gimbal_rate_hz)
            if rate is None:
                return self._reply(GIMBAL_COMPID, msg, C.MAV_RESULT_DENIED)
            self.camera.set_gimbal_rate(rate, t_s)
            return self._reply(GIMBAL_COMPID, msg, C.MAV_RESULT_ACCEPTED)
        return self._reply(GIMBAL_COMPID, msg, C.MAV_RESULT_UNSUPPORTED)
