"""One emulated vehicle: aircraft, autopilot, telemetry streams and target sensor (sans-io).

Identity (the contract with the companion service):

- vehicle i (1-based) is MAVLink system ``i``; the autopilot is component 1
  (MAV_COMP_ID_AUTOPILOT1);
- the target sensor is component 100 (MAV_COMP_ID_CAMERA) of the same system;
  it sends its own HEARTBEAT (type MAV_TYPE_CAMERA, autopilot
  MAV_AUTOPILOT_INVALID, 1 Hz) and the detections (none with
  ``sensor_component=False``: a cooperative target needs no on-board sensor).
  A gimbal camera payload (:mod:`sim_bridge.world.camera_payload`) registers
  its command handlers in ``payloads`` (by component id: 100, 154).

Region of interest (both personalities, as their mount drivers do): the
autopilot takes MAV_CMD_DO_SET_ROI_LOCATION (195; lat/lon in params 5-6,
altitude in param 7) and MAV_CMD_DO_SET_ROI (201, param1 MAV_ROI_LOCATION)
and keeps ``roi`` (local NED, altitude above the origin) for the gimbal;
MAV_CMD_DO_SET_ROI_NONE (197), DO_SET_ROI with MAV_ROI_NONE, and on ArduPilot a
location of all zeros, clear it. The ACK is ACCEPTED (DENIED for a location out
of range). The altitude: COMMAND_INT by its frame (GLOBAL*: AMSL,
GLOBAL_RELATIVE_ALT*: above home); COMMAND_LONG above home on ArduPilot (which
converts it to a COMMAND_INT in GLOBAL_RELATIVE_ALT) and AMSL on PX4 (whose
navigator passes param 7 on as the ROI's AMSL altitude). Param 1 (the gimbal
device id) is not checked: the vehicle has one gimbal.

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
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from sim_bridge.autopilot.auto import NavItem
from sim_bridge.autopilot.core import FORCE_ARM_MAGIC, Autopilot, float_to_int
from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.autopilot.l1 import LoiterSpec
from sim_bridge.autopilot.mission import (
    ABSOLUTE_FRAMES,
    FENCE,
    MISSION,
    RALLY,
    MissionItem,
    MissionProtocol,
)
from sim_bridge.autopilot.modes import ControlLaw
from sim_bridge.autopilot.params import ParamTable, decode_value, encode_value
from sim_bridge.autopilot.personality import Personality, personality_policy
from sim_bridge.autopilot.telemetry import (
    DATA_STREAM_GROUPS,
    DEFAULT_EPOCH_S,
    DEFAULT_RATES_HZ,
    PROTOCOL_VERSION_MSG_ID,
    SERVO_OUTPUT_RATE_HZ,
    ProtocolVersionMessage,
    StreamTable,
    TelemetryBuilder,
)
from sim_bridge.dynamics.backend import Dynamics, DynamicsName, make_dynamics
from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams
from sim_bridge.world.sensor import SensorDetection
from tracking_dialect import mavlink

AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
SENSOR_COMPID = mavlink.MAV_COMP_ID_CAMERA
ORBIT_STATUS_INTERVAL_S = 0.5  # ORBIT_EXECUTION_STATUS while orbiting (PX4)
REACHED_REPEATS = 10  # PX4 repeats MISSION_ITEM_REACHED with the next 10 MISSION_CURRENTs
FTP_OPCODE_ACK, FTP_OPCODE_NAK = 128, 129
INT32_MAX = 2**31 - 1  # COMMAND_INT x/y "not given"
# The emulated aircraft's airframe unless one is given (the emulator varies it per run
# with dataclasses.replace, e.g. its turn_rate_ratio).
DEFAULT_AIRFRAME = AirframeParams(bank_limit_rad=math.radians(65.0))

Outgoing = tuple[int, Any]  # (source component id, pymavlink message)
PayloadHandler = Callable[[Any, float], list[Outgoing]]


@dataclass(frozen=True, slots=True)
class RegionOfInterest:
    """Where the autopilot points its mount: local NED, altitude above the origin (m)."""

    north_m: float
    east_m: float
    alt_m: float

    @property
    def ned(self) -> tuple[float, float, float]:
        return (self.north_m, self.east_m, -self.alt_m)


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
        dynamics: DynamicsName = "kinematic",
        sensor_component: bool = True,
    ) -> None:
        if not 1 <= sysid <= 250:
            raise ValueError(f"sysid {sysid} outside 1..250")
        self.sysid = sysid
        self.personality: Personality = personality
        self.policy = personality_policy(personality)
        self.airframe = airframe or DEFAULT_AIRFRAME
        self.origin = origin or GeoOrigin()
        defs = self.policy.generation(legacy_params).defs(
            sysid, state.airspeed_m_s, sensor_sigma_range_m, sensor_sigma_bearing_rad,
            sensor_rate_hz)
        self.params = ParamTable(defs, param_overrides)
        self.state = state
        self.dynamics: Dynamics = make_dynamics(dynamics, state, self.airframe,
                                                self.origin.lat_deg, self.origin.lon_deg,
                                                self.origin.alt_m)
        self.autopilot = Autopilot(personality, sysid, self.params, state, mode=mode,
                                   initial_loiter=initial_loiter,
                                   altitude_time_constant_s=self.airframe.altitude_time_constant_s)
        has_servos = self.dynamics.surfaces is not None
        if has_servos and stream_rates_hz is None:
            stream_rates_hz = {**DEFAULT_RATES_HZ,
                               mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: SERVO_OUTPUT_RATE_HZ}
        self.streams = StreamTable(stream_rates_hz)
        self.telemetry = TelemetryBuilder(
            sysid, self.autopilot, self.origin, epoch_s,
            surfaces=(lambda: self.dynamics.surfaces) if has_servos else None,
            surface_travel_rad=self.dynamics.surface_travel_rad)
        self._cam = mavlink.MAVLink(None, sysid, SENSOR_COMPID)
        self._cam_next_hb_s = 0.0
        self.sensor_component = sensor_component
        self.payloads: dict[int, PayloadHandler] = {}
        self.roi: RegionOfInterest | None = None
        self.stats = VehicleStats()
        self._bytewise = self.policy.bytewise_params
        self.missions = MissionProtocol(
            self.policy.mission_rules, self.telemetry._enc, self._home_item,
            self._mission_changed, mission_running=lambda: self.autopilot.mission_running,
            current_seq=lambda: self.autopilot.mission.current)
        self._next_orbit_status_s = 0.0
        self._reached_repeat: tuple[int, int] | None = None  # (seq, repeats left), PX4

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
        if self.dynamics.name != "kinematic" and self.state.alt_m <= 0.0:
            # Down: the 6-DOF model has no ground handling either; it stays where it hit.
            self.state = replace(self.state, t_s=self.state.t_s + dt_s)
            return
        self.state = self.dynamics.step(self.state, controls, wind_ne_m_s, dt_s)
        if self.state.alt_m < 0.0:
            # On the ground: the kinematic model stops there (no ground handling).
            self.state = replace(self.state, alt_m=0.0, climb_rate_m_s=0.0, airspeed_m_s=0.0)

    def due(self, t_s: float) -> list[Outgoing]:
        """Telemetry due at ``t_s`` (autopilot streams plus the sensor's heartbeat)."""
        ids = self.streams.due(t_s)
        out: list[Outgoing] = [(AUTOPILOT_COMPID, m)
                               for m in self.telemetry.build_many(ids, self.state, t_s)]
        out.extend((AUTOPILOT_COMPID, m) for m in self.missions.tick(t_s))
        out.extend(self._mission_reports(t_s, mavlink.MAVLINK_MSG_ID_MISSION_CURRENT in ids))
        out.extend(self._texts())
        if self.sensor_component and t_s + 1e-9 >= self._cam_next_hb_s:
            self._cam_next_hb_s += 1.0
            if self._cam_next_hb_s <= t_s:
                self._cam_next_hb_s = t_s + 1.0
            out.append((SENSOR_COMPID, self._cam.heartbeat_encode(
                mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE)))
        return out

    def _mission_reports(self, t_s: float, current_streamed: bool) -> list[Outgoing]:
        """MISSION_CURRENT on a change, MISSION_ITEM_REACHED, ORBIT_EXECUTION_STATUS."""
        out: list[Outgoing] = []
        runner = self.autopilot.mission
        if runner.changed:
            runner.changed = False
            if not current_streamed:
                out.append(self._now(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, t_s)[0])
        enc = self.telemetry._enc
        for seq in runner.reached:
            out.append((AUTOPILOT_COMPID, enc.mission_item_reached_encode(seq)))
            if not self.policy.mission_rules.home_at_seq0:
                self._reached_repeat = (seq, REACHED_REPEATS)
        runner.reached.clear()
        if current_streamed and self._reached_repeat is not None:
            seq, left = self._reached_repeat
            out.append((AUTOPILOT_COMPID, enc.mission_item_reached_encode(seq)))
            self._reached_repeat = (seq, left - 1) if left > 1 else None
        if self.autopilot.orbiting and t_s + 1e-9 >= self._next_orbit_status_s:
            self._next_orbit_status_s = t_s + ORBIT_STATUS_INTERVAL_S
            c = self.autopilot.loiter
            lat, lon, alt = self.origin.to_geodetic(c.centre_north_m, c.centre_east_m, c.alt_m)
            out.append((AUTOPILOT_COMPID, enc.orbit_execution_status_encode(
                self.telemetry.unix_us(t_s), c.radius_m * c.direction, mavlink.MAV_FRAME_GLOBAL,
                round(lat * 1e7), round(lon * 1e7), alt)))
        return out

    def _texts(self) -> list[Outgoing]:
        texts = [*self.missions.texts,
                 *((mavlink.MAV_SEVERITY_INFO, t) for t in self.autopilot.mission.texts if t),
                 *self.autopilot.texts]
        self.autopilot.texts.clear()
        self.missions.texts.clear()
        self.autopilot.mission.texts.clear()
        enc = self.telemetry._enc
        return [(AUTOPILOT_COMPID, enc.statustext_encode(sev, text.encode("ascii")[:50]))
                for sev, text in texts]

    # --- the mission lists --------------------------------------------------------------------

    def _home_item(self) -> MissionItem:
        """ArduPlane's item 0: home (absolute altitude), whatever was uploaded there."""
        o = self.origin
        return MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
                           0.0, 0.0, 0.0, 0.0, round(o.lat_deg * 1e7), round(o.lon_deg * 1e7),
                           o.alt_m)

    def _mission_changed(self, mission_type: int) -> None:
        count = self.missions.count(mission_type)
        totals = {MISSION: "MIS_TOTAL", FENCE: "FENCE_TOTAL", RALLY: "RALLY_TOTAL"}
        name = totals[mission_type]
        if name in self.params:
            self.params.set(name, count)
        if mission_type == FENCE:
            self.autopilot.fence_items = count
        elif mission_type == MISSION:
            self.autopilot.load_mission([self._nav_item(it)
                                         for it in self.missions.items(MISSION)])

    def _nav_item(self, it: MissionItem) -> NavItem:
        north: float | None = None
        east: float | None = None
        alt: float | None = None
        if it.is_global:
            alt = it.z - self.origin.alt_m if it.frame in ABSOLUTE_FRAMES else it.z
            if it.x != 0 or it.y != 0:
                north, east, _ = self.origin.to_local(it.lat_deg, it.lon_deg, self.origin.alt_m)
        return NavItem(it.seq, it.command, north, east, alt, it.param1, it.param2, it.param3,
                       it.param4)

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
        payload = self.payloads.get(tcomp)
        if payload is not None:
            return payload(msg, t_s) if mtype in ("COMMAND_LONG", "COMMAND_INT") else []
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
        if cmd == C.MAV_CMD_DO_ORBIT and self.policy.modes.orbit_mode is not None:
            return self._orbit(p, msg, is_int, t_s), []
        if cmd == C.MAV_CMD_DO_SET_MISSION_CURRENT:
            return self._set_mission_current(p, t_s)
        if cmd == C.MAV_CMD_MISSION_START:
            return self._mission_start(p, t_s), []
        if cmd == C.MAV_CMD_DO_SET_ROI_LOCATION:
            return self._set_roi(p, msg, is_int), []
        if cmd == C.MAV_CMD_DO_SET_ROI_NONE:
            self.roi = None
            return C.MAV_RESULT_ACCEPTED, []
        if cmd == C.MAV_CMD_DO_SET_ROI:
            mode = float_to_int(p[0])
            if mode == C.MAV_ROI_NONE:
                self.roi = None
                return C.MAV_RESULT_ACCEPTED, []
            if mode == C.MAV_ROI_LOCATION:
                return self._set_roi(p, msg, is_int), []
            return C.MAV_RESULT_UNSUPPORTED, []
        return C.MAV_RESULT_UNSUPPORTED, []

    def _set_roi(self, p: list[float], msg: Any, is_int: bool) -> int:
        """DO_SET_ROI_LOCATION (or DO_SET_ROI, MAV_ROI_LOCATION): the mount's target."""
        if is_int:
            lat, lon, frame = p[4] * 1e-7, p[5] * 1e-7, int(msg.frame)
        else:
            lat, lon = p[4], p[5]
            frame = (mavlink.MAV_FRAME_GLOBAL if self.personality == "px4"
                     else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT)
        alt = p[6]
        if not all(math.isfinite(v) for v in (lat, lon, alt)) \
                or abs(lat) > 90.0 or abs(lon) > 180.0:
            return mavlink.MAV_RESULT_DENIED
        if self.personality == "ardupilot" and lat == 0.0 and lon == 0.0 and alt == 0.0:
            self.roi = None  # ArduPilot: an all-zero location switches the ROI off
            return mavlink.MAV_RESULT_ACCEPTED
        north, east, _ = self.origin.to_local(lat, lon, self.origin.alt_m)
        self.roi = RegionOfInterest(north, east, self._relative_alt(alt, frame))
        return mavlink.MAV_RESULT_ACCEPTED

    def _set_mission_current(self, p: list[float], t_s: float) -> tuple[int, list[Outgoing]]:
        seq = float_to_int(p[0])
        home = self.policy.mission_rules.home_at_seq0
        if seq < 0 or not self.autopilot.set_mission_current(max(seq, 1) if home else seq):
            return (mavlink.MAV_RESULT_FAILED if home else mavlink.MAV_RESULT_DENIED), []
        self.autopilot.mission.changed = False
        return mavlink.MAV_RESULT_ACCEPTED, self._now(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, t_s)

    def _mission_start(self, p: list[float], t_s: float) -> int:
        """MAV_CMD_MISSION_START: the mission mode, from item param1 (0: the current one)."""
        ap = self.autopilot
        first = float_to_int(p[0], 0)
        if first > 0 and not ap.set_mission_current(first):
            return mavlink.MAV_RESULT_DENIED
        mode = next(m for m, law in self.policy.modes.laws.items() if law is ControlLaw.MISSION)
        return ap.set_mode(mode, t_s, self.state, reason="mission_start")

    def _orbit(self, p: list[float], msg: Any, is_int: bool, t_s: float) -> int:
        """PX4's DO_ORBIT: param1 radius (negative CCW; NaN: the current orbit's, else
        NAV_LOITER_RAD clockwise), x/y the centre (NaN, or INT32_MAX in COMMAND_INT: here),
        z the altitude (NaN: as now); param2 (speed) and param3 (yaw) are not flown."""
        ap, st = self.autopilot, self.state
        radius = p[0]
        default_m = self.params[self.policy.params.names.loiter_radius_m]
        if not math.isfinite(radius):
            radius = ap.loiter.radius_m * ap.loiter.direction if ap.orbiting else default_m
        elif abs(radius) < 0.5:
            radius = default_m
        if is_int:
            given = int(msg.x) != INT32_MAX and int(msg.y) != INT32_MAX and (
                int(msg.x) != 0 or int(msg.y) != 0)
            lat, lon = p[4] * 1e-7, p[5] * 1e-7
            frame = int(msg.frame)
        else:
            given = math.isfinite(p[4]) and math.isfinite(p[5])
            lat, lon = p[4], p[5]
            frame = mavlink.MAV_FRAME_GLOBAL
        if given and (abs(lat) > 90.0 or abs(lon) > 180.0):
            return mavlink.MAV_RESULT_DENIED
        if given:
            north, east, _ = self.origin.to_local(lat, lon, self.origin.alt_m)
        else:
            north, east = st.north_m, st.east_m
        alt = st.alt_m if not math.isfinite(p[6]) else self._relative_alt(p[6], frame)
        spec = LoiterSpec(north, east, abs(radius), -1 if radius < 0 else 1, alt)
        return ap.orbit(spec, t_s, st)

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

    @staticmethod
    def _from_autopilot(replies: list[Any]) -> list[Outgoing]:
        return [(AUTOPILOT_COMPID, m) for m in replies]

    def _on_mission_request_list(self, msg: Any, t_s: float) -> list[Outgoing]:
        return self._from_autopilot(self.missions.handle_request_list(msg, t_s))

    def _on_mission_request(self, msg: Any, t_s: float) -> list[Outgoing]:
        return self._from_autopilot(self.missions.handle_request(msg, t_s))

    def _on_mission_count(self, msg: Any, t_s: float) -> list[Outgoing]:
        return self._from_autopilot(self.missions.handle_count(msg, t_s))

    def _on_mission_item(self, msg: Any, t_s: float) -> list[Outgoing]:
        if (self.policy.mission_rules.home_at_seq0 and int(msg.current) in (2, 3)
                and int(getattr(msg, "mission_type", MISSION)) == MISSION):
            return self._guided_item(msg, t_s)
        return self._from_autopilot(self.missions.handle_item(msg, t_s))

    def _guided_item(self, msg: Any, t_s: float) -> list[Outgoing]:
        """ArduPlane's MISSION_ITEM with current = 2 (fly there in GUIDED) or 3 (altitude)."""
        item = MissionItem.from_message(msg)
        nav = self._nav_item(item)
        ap, result = self.autopilot, mavlink.MAV_MISSION_ERROR
        if ap.mode == "GUIDED":
            result = mavlink.MAV_MISSION_ACCEPTED
            if item.current == 3 and nav.alt_m is not None:
                ap.guided_wp = replace(ap.guided_wp, alt_m=nav.alt_m)
            elif item.current == 2 and nav.north_m is not None and nav.east_m is not None:
                ap.reposition(0.0, math.nan, 0.0, nav.north_m, nav.east_m, nav.alt_m, t_s,
                              self.state)
        return [(AUTOPILOT_COMPID, self.telemetry._enc.mission_ack_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), result, MISSION))]

    def _on_mission_clear_all(self, msg: Any, t_s: float) -> list[Outgoing]:
        return self._from_autopilot(self.missions.handle_clear_all(msg, t_s))

    def _on_mission_ack(self, msg: Any, t_s: float) -> list[Outgoing]:
        return self._from_autopilot(self.missions.handle_ack(msg, t_s))

    def _on_mission_set_current(self, msg: Any, t_s: float) -> list[Outgoing]:
        seq = int(msg.seq)
        ap = self.autopilot
        if self.policy.mission_rules.home_at_seq0:
            # ArduPilot: item 0 is home, the next item is flown; MISSION_CURRENT echoes seq.
            if ap.set_mission_current(max(seq, 1)):
                ap.mission.changed = False
                _seq, total, state, mode = ap.mission_current()
                return [(AUTOPILOT_COMPID, self.telemetry._enc.mission_current_encode(
                    seq, total, state, mode))]
            return []
        if self.missions.uploading:
            ap.texts.append((mavlink.MAV_SEVERITY_CRITICAL, "WPM: IGN WP CURR CMD: Busy"))
        elif not ap.set_mission_current(seq):
            ap.texts.append((mavlink.MAV_SEVERITY_CRITICAL, "WPM: WP CURR CMD: Not in list"))
        else:
            ap.mission.changed = False
            return self._now(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, t_s)
        return []

    def _on_file_transfer_protocol(self, msg: Any, t_s: float) -> list[Outgoing]:
        """MAVFTP: every request is refused at once with a NAK (the emulator has no files),
        so clients fall back to the parameter and mission protocols without a timeout."""
        payload = bytes(msg.payload)
        if len(payload) < 12 or payload[3] in (FTP_OPCODE_ACK, FTP_OPCODE_NAK):
            return []
        seq = (int.from_bytes(payload[0:2], "little") + 1) & 0xFFFF
        reply = bytearray(251)
        reply[0:2] = seq.to_bytes(2, "little")
        reply[2] = payload[2]  # session
        reply[3] = FTP_OPCODE_NAK
        reply[4] = 1  # size: the error code
        reply[5] = payload[3]  # req_opcode
        reply[12] = self.policy.ftp_nak_error
        return [(AUTOPILOT_COMPID, self.telemetry._enc.file_transfer_protocol_encode(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)))]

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
    "MISSION_REQUEST": SimVehicle._on_mission_request,
    "MISSION_REQUEST_INT": SimVehicle._on_mission_request,
    "MISSION_COUNT": SimVehicle._on_mission_count,
    "MISSION_ITEM": SimVehicle._on_mission_item,
    "MISSION_ITEM_INT": SimVehicle._on_mission_item,
    "MISSION_CLEAR_ALL": SimVehicle._on_mission_clear_all,
    "MISSION_ACK": SimVehicle._on_mission_ack,
    "MISSION_SET_CURRENT": SimVehicle._on_mission_set_current,
    "FILE_TRANSFER_PROTOCOL": SimVehicle._on_file_transfer_protocol,
    "TIMESYNC": SimVehicle._on_timesync,
}
