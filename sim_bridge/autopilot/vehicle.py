"""One emulated vehicle: aircraft, autopilot, telemetry streams and target sensor (sans-io).

Identity (the contract with the companion service):

- vehicle i (1-based) is MAVLink system ``i``; the autopilot is component 1
  (MAV_COMP_ID_AUTOPILOT1);
- the target sensor is component 100 (MAV_COMP_ID_CAMERA) of the same system;
  it sends its own HEARTBEAT (type MAV_TYPE_CAMERA, autopilot
  MAV_AUTOPILOT_INVALID, 1 Hz) and the detections.

Detections go out as TARGET_RELATIVE (511), frame
TARGET_OBS_FRAME_LOCAL_OFFSET_NED, with the *range/cross-range* convention:

- ``x = r cos(phi)``, ``y = r sin(phi)``: ``r`` the measured horizontal range,
  ``phi`` the measured NED bearing from north (both noisy);
- ``z`` = target down minus vehicle down (m; positive when the target is below);
- ``pos_std = (sigma_range_m, sigma_bearing_rad * r, sigma_down_m)``: range,
  cross-range and down standard deviations (not north/east/down ones), so a
  receiver recovers ``sigma_bearing_rad = pos_std[1] / hypot(x, y)``;
- ``timestamp`` = UNIX epoch microseconds of the simulated detection time
  (start epoch + simulated ``t_s``); ``id`` = target id; ``type`` =
  LANDING_TARGET_TYPE_VISION_OTHER; ``q_target = q_sensor = (1, 0, 0, 0)``;
  ``yaw_std`` = NaN (not measured).

``handle(msg, t_s)`` takes one decoded message and returns what to send back;
``step`` advances the aircraft; ``due(t_s)`` returns the telemetry due now.
Outgoing messages are ``(compid, message)`` pairs; the endpoint packs them per
peer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from sim_bridge.autopilot.core import FORCE_ARM_MAGIC, Autopilot, float_to_int
from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.autopilot.l1 import LoiterSpec
from sim_bridge.autopilot.params import ParamTable, decode_value, encode_value
from sim_bridge.autopilot.personality import Personality, personality_policy
from sim_bridge.autopilot.telemetry import (
    DATA_STREAM_GROUPS,
    DEFAULT_EPOCH_S,
    PROTOCOL_VERSION_MSG_ID,
    ProtocolVersionMessage,
    StreamTable,
    TelemetryBuilder,
)
from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams, step
from sim_bridge.world.sensor import SensorDetection
from tracking_dialect import mavlink

AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
SENSOR_COMPID = mavlink.MAV_COMP_ID_CAMERA

Outgoing = tuple[int, Any]  # (source component id, pymavlink message)


@dataclass(slots=True)
class VehicleStats:
    """Counters a test reads."""

    messages_in: int = 0
    commands: int = 0
    commands_unsupported: int = 0
    set_attitude_target: int = 0
    set_attitude_target_used: int = 0
    detections: int = 0
    by_type_in: dict[str, int] = field(default_factory=dict)


class SimVehicle:
    """The aircraft, its autopilot and its sensor component, driven by messages and time."""

    def __init__(
        self,
        sysid: int,
        personality: Personality,
        state: AircraftState,
        *,
        airframe: AirframeParams | None = None,
        origin: GeoOrigin | None = None,
        epoch_s: float = DEFAULT_EPOCH_S,
        mode: str = "LOITER",
        initial_loiter: LoiterSpec | None = None,
        param_overrides: dict[str, float] | None = None,
        sensor_sigma_range_m: float = 20.0,
        sensor_sigma_bearing_rad: float = 0.01,
        sensor_rate_hz: float = 10.0,
        stream_rates_hz: dict[int, float] | None = None,
        legacy_params: bool = False,
    ) -> None:
        if not 1 <= sysid <= 250:
            raise ValueError(f"sysid {sysid} outside 1..250")
        self.sysid = sysid
        self.personality: Personality = personality
        self.policy = personality_policy(personality)
        self.airframe = airframe or AirframeParams(bank_limit_rad=math.radians(65.0))
        self.origin = origin or GeoOrigin()
        defs = self.policy.generation(legacy_params).defs(
            sysid, state.airspeed_m_s, sensor_sigma_range_m, sensor_sigma_bearing_rad,
            sensor_rate_hz)
        self.params = ParamTable(defs, param_overrides)
        self.state = state
        self.autopilot = Autopilot(personality, sysid, self.params, state, mode=mode,
                                   initial_loiter=initial_loiter,
                                   altitude_time_constant_s=self.airframe.altitude_time_constant_s)
        self.streams = StreamTable(stream_rates_hz)
        self.telemetry = TelemetryBuilder(sysid, self.autopilot, self.origin, epoch_s)
        self._cam = mavlink.MAVLink(None, sysid, SENSOR_COMPID)
        self._cam_next_hb_s = 0.0
        self.stats = VehicleStats()
        self._bytewise = self.policy.bytewise_params

    # --- pilot and truth ----------------------------------------------------------------------

    @property
    def mode_name(self) -> str:
        return self.autopilot.mode

    def set_mode(self, name: str, t_s: float) -> int:
        """A pilot's mode switch on the RC (no ACK goes out)."""
        return self.autopilot.set_mode(name, t_s, self.state, reason="rc")

    # --- simulation ---------------------------------------------------------------------------

    def step(self, t_s: float, dt_s: float, wind_ne_m_s: tuple[float, float]) -> None:
        """Advance from ``t_s`` to ``t_s + dt_s`` under the autopilot's set-points."""
        controls = self.autopilot.update(self.state, t_s, dt_s)
        self.state = step(self.state, controls, wind_ne_m_s, dt_s, self.airframe)
        if self.state.alt_m < 0.0:
            # On the ground: the kinematic model stops there (no ground handling).
            self.state = replace(self.state, alt_m=0.0, climb_rate_m_s=0.0, airspeed_m_s=0.0)

    def due(self, t_s: float) -> list[Outgoing]:
        """Telemetry due at ``t_s`` (autopilot streams plus the sensor's heartbeat)."""
        ids = self.streams.due(t_s)
        out: list[Outgoing] = [(AUTOPILOT_COMPID, m)
                               for m in self.telemetry.build_many(ids, self.state, t_s)]
        if t_s + 1e-9 >= self._cam_next_hb_s:
            self._cam_next_hb_s += 1.0
            if self._cam_next_hb_s <= t_s:
                self._cam_next_hb_s = t_s + 1.0
            out.append((SENSOR_COMPID, self._cam.heartbeat_encode(
                mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE)))
        return out

    def detection_message(self, det: SensorDetection, down_m: float, sigma_down_m: float,
                          target_id: int) -> Outgoing:
        """TARGET_RELATIVE for one detection (range/cross-range ``pos_std``; see module doc).

        ``down_m`` is target down minus vehicle down (positive: target below).
        """
        r = det.range_m
        self.stats.detections += 1
        msg = self._cam.target_relative_encode(
            self.telemetry.unix_us(det.t_s), target_id,
            mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED,
            r * math.cos(det.bearing_rad), r * math.sin(det.bearing_rad), down_m,
            [det.sigma_range_m, det.sigma_bearing_rad * r, sigma_down_m], math.nan,
            [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
            mavlink.LANDING_TARGET_TYPE_VISION_OTHER)
        return (SENSOR_COMPID, msg)

    # --- incoming -----------------------------------------------------------------------------

    def _ack(self, command: int, result: int, msg: Any) -> Outgoing:
        return (AUTOPILOT_COMPID, self.telemetry._enc.command_ack_encode(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def handle(self, msg: Any, t_s: float) -> list[Outgoing]:
        """React to one incoming message; returns the replies."""
        mtype = msg.get_type()
        self.stats.messages_in += 1
        self.stats.by_type_in[mtype] = self.stats.by_type_in.get(mtype, 0) + 1
        tsys = getattr(msg, "target_system", 0)
        if tsys not in (0, self.sysid):
            return []
        tcomp = getattr(msg, "target_component", 0)
        if tcomp == SENSOR_COMPID:
            return self._sensor_command(msg) if mtype in ("COMMAND_LONG", "COMMAND_INT") else []
        if tcomp not in (0, AUTOPILOT_COMPID):
            return []
        handler = _HANDLERS.get(mtype)
        return handler(self, msg, t_s) if handler is not None else []

    def _sensor_command(self, msg: Any) -> list[Outgoing]:
        """The sensor component answers PROTOCOL_VERSION requests (every node should); the
        rest of the camera protocol is not emulated."""
        asks_version = msg.command == mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION or (
            msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE
            and float_to_int(float(msg.param1)) == PROTOCOL_VERSION_MSG_ID)
        result = mavlink.MAV_RESULT_ACCEPTED if asks_version else mavlink.MAV_RESULT_UNSUPPORTED
        out: list[Outgoing] = [(SENSOR_COMPID, self._cam.command_ack_encode(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))]
        if asks_version:
            out.append((SENSOR_COMPID, ProtocolVersionMessage()))
        return out

    def _on_set_attitude_target(self, msg: Any, t_s: float) -> list[Outgoing]:
        self.stats.set_attitude_target += 1
        if self.autopilot.handle_set_attitude_target(msg, t_s):
            self.stats.set_attitude_target_used += 1
        return []

    def _on_set_mode(self, msg: Any, t_s: float) -> list[Outgoing]:
        custom, sub = self.policy.modes.decode_custom_mode(int(msg.custom_mode))
        result = self.autopilot.do_set_mode(msg.base_mode, custom, sub, t_s, self.state)
        # ArduPilot acknowledges SET_MODE with the message id; PX4 with MAV_CMD_DO_SET_MODE.
        return [self._ack(self.policy.set_mode_ack_command, result, msg)]

    def _on_command(self, msg: Any, t_s: float) -> list[Outgoing]:
        self.stats.commands += 1
        is_int = msg.get_type() == "COMMAND_INT"
        p = [float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)]
        if is_int:
            p += [float(msg.x), float(msg.y), float(msg.z)]
        else:
            p += [float(msg.param5), float(msg.param6), float(msg.param7)]
        cmd = int(msg.command)
        result, extra = self._command(cmd, p, msg, is_int, t_s)
        if result == mavlink.MAV_RESULT_UNSUPPORTED:
            self.stats.commands_unsupported += 1
        return [self._ack(cmd, result, msg), *extra]

    def _command(self, cmd: int, p: list[float], msg: Any, is_int: bool,
                 t_s: float) -> tuple[int, list[Outgoing]]:
        ap, st, C = self.autopilot, self.state, mavlink
        if cmd == C.MAV_CMD_COMPONENT_ARM_DISARM:
            return ap.arm(p[0] >= 0.5, p[1] == FORCE_ARM_MAGIC, t_s, st), []
        if cmd == C.MAV_CMD_DO_SET_MODE:
            return ap.do_set_mode(p[0], p[1], p[2], t_s, st), []
        if cmd == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.set_mode("RTL", t_s, st), []
        if cmd == C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return C.MAV_RESULT_ACCEPTED, self._now(C.MAVLINK_MSG_ID_AUTOPILOT_VERSION, t_s)
        if cmd == C.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return C.MAV_RESULT_ACCEPTED, self._now(PROTOCOL_VERSION_MSG_ID, t_s)
        if cmd == C.MAV_CMD_GET_HOME_POSITION:
            return C.MAV_RESULT_ACCEPTED, self._now(C.MAVLINK_MSG_ID_HOME_POSITION, t_s)
        if cmd == C.MAV_CMD_REQUEST_MESSAGE:
            msg_id = float_to_int(p[0])
            if self.telemetry.can_build(msg_id):
                return C.MAV_RESULT_ACCEPTED, self._now(msg_id, t_s)
            return self.policy.unknown_message, []
        if cmd == C.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id = float_to_int(p[0])
            ok = self.streams.set_interval_us(msg_id, p[1], t_s)
            return (C.MAV_RESULT_ACCEPTED if ok else C.MAV_RESULT_DENIED), []
        if cmd == C.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = float_to_int(p[0])
            if not 0 <= msg_id <= 0xFFFF:
                return C.MAV_RESULT_DENIED, []
            reply = self.telemetry._enc.message_interval_encode(
                msg_id, self.streams.interval_us(msg_id))
            return C.MAV_RESULT_ACCEPTED, [(AUTOPILOT_COMPID, reply)]
        if cmd == C.MAV_CMD_DO_CHANGE_SPEED:
            return ap.change_speed(p[1]), []
        if cmd in (C.MAV_CMD_GUIDED_CHANGE_SPEED, C.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                   C.MAV_CMD_GUIDED_CHANGE_HEADING):
            if cmd == C.MAV_CMD_GUIDED_CHANGE_ALTITUDE and is_int:
                p = [*p[:6], self._relative_alt(p[6], int(msg.frame))]
            return ap.guided_change(cmd, p, t_s, st), []
        if cmd == C.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, msg, is_int, t_s), []
        return C.MAV_RESULT_UNSUPPORTED, []

    def _relative_alt(self, z: float, frame: int) -> float:
        """Altitude above home of a COMMAND_INT z in ``frame``."""
        if frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
            return z - self.origin.alt_m
        return z

    def _reposition(self, p: list[float], msg: Any, is_int: bool, t_s: float) -> int:
        if is_int:
            lat, lon = p[4] * 1e-7, p[5] * 1e-7
            frame = int(msg.frame)
        else:
            lat, lon = p[4], p[5]
            frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0.0 and lon == 0.0) \
                or abs(lat) > 90.0 or abs(lon) > 180.0:
            return mavlink.MAV_RESULT_DENIED
        north, east, _ = self.origin.to_local(lat, lon, self.origin.alt_m)
        z = p[6]
        alt = None if (not math.isfinite(z) or z == 0.0) else self._relative_alt(z, frame)
        return self.autopilot.reposition(p[1], p[2], p[3], north, east, alt, t_s, self.state)

    def _now(self, msg_id: int, t_s: float) -> list[Outgoing]:
        return [(AUTOPILOT_COMPID, self.telemetry.build(msg_id, self.state, t_s))]

    def _on_request_data_stream(self, msg: Any, t_s: float) -> list[Outgoing]:
        if not self.policy.data_stream_requests:
            return []  # PX4 ignores the deprecated stream requests
        ids = DATA_STREAM_GROUPS.get(int(msg.req_stream_id), ())
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        for msg_id in ids:
            self.streams.set_rate_hz(msg_id, rate, t_s)
        return []

    def _param_value(self, name: str) -> Any:
        d = self.params.definition(name)
        value = encode_value(self.params[name], d.param_type, self._bytewise)
        return self.telemetry._enc.param_value_encode(
            name.encode("ascii"), value, d.param_type, len(self.params),
            self.params.index_of(name))

    def _on_param_request_list(self, msg: Any, t_s: float) -> list[Outgoing]:
        return [(AUTOPILOT_COMPID, self._param_value(d.name)) for d in self.params]

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", errors="replace")
        return str(raw).rstrip("\x00")

    def _on_param_request_read(self, msg: Any, t_s: float) -> list[Outgoing]:
        if msg.param_index >= 0:
            d = self.params.by_index(int(msg.param_index))
            name = d.name if d is not None else None
        else:
            name = self._param_name(msg.param_id)
        if name is None or name not in self.params:
            return []
        return [(AUTOPILOT_COMPID, self._param_value(name))]

    def _on_param_set(self, msg: Any, t_s: float) -> list[Outgoing]:
        name = self._param_name(msg.param_id)
        if name not in self.params:
            return []  # both firmwares stay silent on unknown names
        d = self.params.definition(name)
        self.params.set(name, decode_value(float(msg.param_value), d.param_type, self._bytewise))
        # The reply carries the value now in force (unchanged when the write was refused).
        return [(AUTOPILOT_COMPID, self._param_value(name))]

    def _on_mission_request_list(self, msg: Any, t_s: float) -> list[Outgoing]:
        return [(AUTOPILOT_COMPID, self.telemetry._enc.mission_count_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type))]

    def _on_mission_count(self, msg: Any, t_s: float) -> list[Outgoing]:
        # Mission upload is not emulated: refuse it at once rather than stall the client.
        return [(AUTOPILOT_COMPID, self.telemetry._enc.mission_ack_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_UNSUPPORTED,
            msg.mission_type))]

    def _on_mission_clear_all(self, msg: Any, t_s: float) -> list[Outgoing]:
        return [(AUTOPILOT_COMPID, self.telemetry._enc.mission_ack_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED,
            msg.mission_type))]

    def _on_timesync(self, msg: Any, t_s: float) -> list[Outgoing]:
        if msg.tc1 != 0:
            return []
        now_ns = round(t_s * 1e9)
        return [(AUTOPILOT_COMPID, self.telemetry._enc.timesync_encode(now_ns, msg.ts1))]


_HANDLERS = {
    "SET_ATTITUDE_TARGET": SimVehicle._on_set_attitude_target,
    "SET_MODE": SimVehicle._on_set_mode,
    "COMMAND_LONG": SimVehicle._on_command,
    "COMMAND_INT": SimVehicle._on_command,
    "REQUEST_DATA_STREAM": SimVehicle._on_request_data_stream,
    "PARAM_REQUEST_LIST": SimVehicle._on_param_request_list,
    "PARAM_REQUEST_READ": SimVehicle._on_param_request_read,
    "PARAM_SET": SimVehicle._on_param_set,
    "MISSION_REQUEST_LIST": SimVehicle._on_mission_request_list,
    "MISSION_COUNT": SimVehicle._on_mission_count,
    "MISSION_CLEAR_ALL": SimVehicle._on_mission_clear_all,
    "TIMESYNC": SimVehicle._on_timesync,
}
