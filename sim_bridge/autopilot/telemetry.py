"""Outgoing telemetry: message builders and the per-vehicle stream table.

Units on the wire are MAVLink's (degE7, mm, cm/s, centidegrees, time_boot_ms);
inside they are SI, radians and the local NED frame about the origin (home).
``time_boot_ms`` is simulated milliseconds since the emulator started;
``time_usec`` / ``time_unix_usec`` is the simulated UNIX epoch: the configured
start epoch plus simulated seconds.

Default rates (Hz): HEARTBEAT 1, SYS_STATUS 1, SYSTEM_TIME 1, GPS_RAW_INT 2,
GLOBAL_POSITION_INT 10, ATTITUDE 10, VFR_HUD 4, NAV_CONTROLLER_OUTPUT 4,
EXTENDED_SYS_STATE 1, HOME_POSITION 0.5, MISSION_CURRENT 1 (and at once when the
current item changes); LOCAL_POSITION_NED on request only.
``MAV_CMD_SET_MESSAGE_INTERVAL`` (param2 us; -1 stop, 0 default) and
``REQUEST_DATA_STREAM`` (ArduPilot stream groups) change them.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from sim_bridge.autopilot.core import Autopilot
from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.dynamics.fixed_wing import AircraftState
from tracking_dialect import mavlink

DEFAULT_EPOCH_S = 1_767_225_600.0  # 2026-01-01T00:00:00Z: stamps do not depend on the host clock

MSG = mavlink
DEFAULT_RATES_HZ: dict[int, float] = {
    MSG.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    MSG.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    MSG.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    MSG.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    MSG.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    MSG.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    MSG.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 4.0,
    MSG.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    MSG.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    MSG.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.0,
}

# ArduPilot's REQUEST_DATA_STREAM groups (GCS_Common.cpp / Plane's stream tables).
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    MSG.MAV_DATA_STREAM_EXTENDED_STATUS: (
        MSG.MAVLINK_MSG_ID_SYS_STATUS, MSG.MAVLINK_MSG_ID_GPS_RAW_INT,
        MSG.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT, MSG.MAVLINK_MSG_ID_MISSION_CURRENT),
    MSG.MAV_DATA_STREAM_POSITION: (
        MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    MSG.MAV_DATA_STREAM_EXTRA1: (MSG.MAVLINK_MSG_ID_ATTITUDE,),
    MSG.MAV_DATA_STREAM_EXTRA2: (MSG.MAVLINK_MSG_ID_VFR_HUD,),
    MSG.MAV_DATA_STREAM_EXTRA3: (MSG.MAVLINK_MSG_ID_SYSTEM_TIME,
                                 MSG.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
    # Only the 6-DOF aircraft has servos to report (no stream of it otherwise).
    MSG.MAV_DATA_STREAM_RC_CHANNELS: (MSG.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
}
# SERVO_OUTPUT_RAW with the 6-DOF aircraft: its rate, and the PWM of each output
# (ArduPlane's default SERVO1-4 functions: aileron, elevator, throttle, rudder;
# SERVOn_MIN/TRIM/MAX 1100/1500/1900 us, the throttle from 1100 us at idle).
SERVO_OUTPUT_RATE_HZ = 2.0
PWM_TRIM_US, PWM_HALF_TRAVEL_US, PWM_MIN_US = 1500, 400, 1100
DATA_STREAM_GROUPS[MSG.MAV_DATA_STREAM_ALL] = tuple(
    sorted({m for ms in DATA_STREAM_GROUPS.values() for m in ms}))

PROTOCOL_VERSION_MSG_ID = 300


class ProtocolVersionMessage(mavlink.MAVLink_message):
    """PROTOCOL_VERSION (300): not in the generated dialect, packed by hand (crc_extra 217)."""

    id = PROTOCOL_VERSION_MSG_ID
    msgname = "PROTOCOL_VERSION"
    crc_extra = 217
    _struct = struct.Struct("<HHH8B8B")

    def __init__(self, version: int = 200, min_version: int = 100, max_version: int = 200) -> None:
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = ["version", "min_version", "max_version", "spec_version_hash",
                            "library_version_hash"]
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash = [0] * 8
        self.library_version_hash = [0] * 8

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = self._struct.pack(self.version, self.min_version, self.max_version,
                                    *self.spec_version_hash, *self.library_version_hash)
        return bytes(self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1))


@dataclass(slots=True)
class _Stream:
    interval_s: float  # 0 = off
    next_s: float


class StreamTable:
    """Per-vehicle message intervals and when each is next due (simulated time)."""

    def __init__(self, defaults_hz: dict[int, float] | None = None) -> None:
        self.defaults_hz = dict(DEFAULT_RATES_HZ if defaults_hz is None else defaults_hz)
        self._streams: dict[int, _Stream] = {}
        for msg_id, hz in self.defaults_hz.items():
            self._streams[msg_id] = _Stream(1.0 / hz if hz > 0 else 0.0, 0.0)

    def set_interval_us(self, msg_id: int, interval_us: float, t_s: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 stop, 0 default, else microseconds."""
        if msg_id not in self.defaults_hz or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            interval = 0.0
        elif interval_us == 0:
            hz = self.defaults_hz[msg_id]
            interval = 1.0 / hz if hz > 0 else 0.0
        else:
            interval = interval_us * 1e-6
        self._streams[msg_id] = _Stream(interval, t_s + interval if interval > 0 else 0.0)
        return True

    def set_rate_hz(self, msg_id: int, rate_hz: float, t_s: float) -> bool:
        if rate_hz <= 0:
            return self.set_interval_us(msg_id, -1, t_s)
        return self.set_interval_us(msg_id, 1e6 / rate_hz, t_s)

    def interval_us(self, msg_id: int) -> int:
        """GET_MESSAGE_INTERVAL's answer: -1 when off, 0 when unsupported."""
        s = self._streams.get(msg_id)
        if s is None:
            return 0
        return -1 if s.interval_s <= 0 else round(s.interval_s * 1e6)

    def due(self, t_s: float) -> list[int]:
        """Message ids due at ``t_s``; each is then scheduled one interval later."""
        out = []
        eps = 1e-9
        for msg_id, s in self._streams.items():
            if s.interval_s > 0 and s.next_s <= t_s + eps:
                out.append(msg_id)
                s.next_s += s.interval_s
                if s.next_s <= t_s + eps:  # fell behind (rate above the tick rate): no burst
                    s.next_s = t_s + s.interval_s
        return out


class TelemetryBuilder:
    """Builds one vehicle's outgoing messages from its truth state and autopilot."""

    def __init__(self, sysid: int, autopilot: Autopilot, origin: GeoOrigin,
                 epoch_s: float = DEFAULT_EPOCH_S,
                 surfaces: Callable[[], Any] | None = None,
                 surface_travel_rad: float = math.radians(25.0)) -> None:
        """``surfaces``: the 6-DOF aircraft's actual deflections (aileron_rad,
        elevator_rad, rudder_rad, throttle) for SERVO_OUTPUT_RAW, each surface's full
        travel ``surface_travel_rad``; None: no servos (SERVO_OUTPUT_RAW not built)."""
        self.sysid = sysid
        self._surfaces = surfaces
        self._travel_rad = surface_travel_rad
        self.autopilot = autopilot
        self.origin = origin
        self.epoch_s = epoch_s
        self._enc = mavlink.MAVLink(None, sysid, mavlink.MAV_COMP_ID_AUTOPILOT1)
        self._geo_cache: tuple[float, tuple[float, float, float]] | None = None
        self._builders: dict[int, Callable[[AircraftState, float], Any]] = {
            MSG.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            MSG.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            MSG.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            MSG.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            MSG.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            MSG.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            MSG.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.nav_controller_output,
            MSG.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            MSG.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            MSG.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            PROTOCOL_VERSION_MSG_ID: lambda s, t: ProtocolVersionMessage(),
        }
        if surfaces is not None:
            self._builders[MSG.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW] = self.servo_output_raw

    def can_build(self, msg_id: int) -> bool:
        return msg_id in self._builders

    def build(self, msg_id: int, state: AircraftState, t_s: float) -> Any:
        return self._builders[msg_id](state, t_s)

    def build_many(self, msg_ids: Iterable[int], state: AircraftState, t_s: float) -> list[Any]:
        return [self._builders[m](state, t_s) for m in msg_ids]

    # --- helpers ------------------------------------------------------------------------------

    @staticmethod
    def boot_ms(t_s: float) -> int:
        return int(t_s * 1000.0) & 0xFFFFFFFF

    def unix_us(self, t_s: float) -> int:
        return round((self.epoch_s + t_s) * 1e6)

    def geodetic(self, state: AircraftState) -> tuple[float, float, float]:
        if self._geo_cache is None or self._geo_cache[0] != state.t_s:
            self._geo_cache = (state.t_s,
                               self.origin.to_geodetic(state.north_m, state.east_m, state.alt_m))
        return self._geo_cache[1]

    @staticmethod
    def pitch_rad(state: AircraftState) -> float:
        """The body pitch where the dynamics have it (6-DOF), else ~ the flight-path
        angle (the kinematic model has no angle of attack)."""
        if math.isfinite(state.pitch_rad):
            return state.pitch_rad
        return math.asin(min(max(state.climb_rate_m_s / max(state.airspeed_m_s, 1.0), -1.0), 1.0))

    @staticmethod
    def yaw_rad(state: AircraftState) -> float:
        """The body yaw where the dynamics have it (6-DOF: the heading a compass shows,
        off the air-relative track by the sideslip), else the air-relative heading."""
        return state.yaw_rad if math.isfinite(state.yaw_rad) else state.heading_rad

    # --- builders -----------------------------------------------------------------------------

    def heartbeat(self, state: AircraftState, t_s: float) -> Any:
        hb = self.autopilot.heartbeat()
        return self._enc.heartbeat_encode(hb.type, hb.autopilot, hb.base_mode, hb.custom_mode,
                                          hb.system_status)

    def sys_status(self, state: AircraftState, t_s: float) -> Any:
        ap = self.autopilot
        bits = ap.policy.sensor_bits(ap.params, ap.mode, ap.armed, ap.fence_items)
        return self._enc.sys_status_encode(bits.present, bits.enabled, bits.health, 200,
                                           16_200, 1_200, 90, 0, 0, 0, 0, 0, 0,
                                           0, 0, bits.health_extended)

    def mission_current(self, state: AircraftState, t_s: float) -> Any:
        seq, total, mission_state, mission_mode = self.autopilot.mission_current()
        return self._enc.mission_current_encode(seq, total, mission_state, mission_mode)

    def system_time(self, state: AircraftState, t_s: float) -> Any:
        return self._enc.system_time_encode(self.unix_us(t_s), self.boot_ms(t_s))

    def gps_raw_int(self, state: AircraftState, t_s: float) -> Any:
        lat, lon, alt = self.geodetic(state)
        cog = math.degrees(state.course_rad) % 360.0
        return self._enc.gps_raw_int_encode(
            self.unix_us(t_s), MSG.GPS_FIX_TYPE_3D_FIX, round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000.0), 80, 120, round(state.groundspeed_m_s * 100.0),
            round(cog * 100.0) % 36000, 16)

    def global_position_int(self, state: AircraftState, t_s: float) -> Any:
        lat, lon, alt = self.geodetic(state)
        hdg = round(math.degrees(self.yaw_rad(state)) % 360.0 * 100.0) % 36000
        return self._enc.global_position_int_encode(
            self.boot_ms(t_s), round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0),
            round(state.alt_m * 1000.0), round(state.vel_north_m_s * 100.0),
            round(state.vel_east_m_s * 100.0), round(-state.climb_rate_m_s * 100.0), hdg)

    def local_position_ned(self, state: AircraftState, t_s: float) -> Any:
        return self._enc.local_position_ned_encode(
            self.boot_ms(t_s), state.north_m, state.east_m, -state.alt_m, state.vel_north_m_s,
            state.vel_east_m_s, -state.climb_rate_m_s)

    def attitude(self, state: AircraftState, t_s: float) -> Any:
        if math.isfinite(state.pitch_rate_rad_s):  # 6-DOF: the body rates
            rates = (state.roll_rate_rad_s, state.pitch_rate_rad_s, state.yaw_rate_rad_s)
        else:
            rates = (state.roll_rate_rad_s, 0.0, state.heading_rate_rad_s)
        return self._enc.attitude_encode(
            self.boot_ms(t_s), state.bank_rad, self.pitch_rad(state), self.yaw_rad(state),
            *rates)

    def vfr_hud(self, state: AircraftState, t_s: float) -> Any:
        _, _, alt = self.geodetic(state)
        heading = round(math.degrees(self.yaw_rad(state))) % 360
        throttle = 45 if self.autopilot.armed else 0
        return self._enc.vfr_hud_encode(state.airspeed_m_s, state.groundspeed_m_s, heading,
                                        throttle, alt, state.climb_rate_m_s)

    def servo_output_raw(self, state: AircraftState, t_s: float) -> Any:
        """The outputs as PWM: each surface's deflection over its travel about the trim."""
        sf = self._surfaces() if self._surfaces is not None else None
        if sf is None:
            raise ValueError("no servos: SERVO_OUTPUT_RAW needs the 6-DOF aircraft")

        def surface_us(deflection_rad: float) -> int:
            share = min(max(deflection_rad / self._travel_rad, -1.0), 1.0)
            return round(PWM_TRIM_US + PWM_HALF_TRAVEL_US * share)

        throttle_us = round(PWM_MIN_US + 2 * PWM_HALF_TRAVEL_US * min(max(sf.throttle, 0.0), 1.0))
        return self._enc.servo_output_raw_encode(
            int(t_s * 1e6) & 0xFFFFFFFF, 0, surface_us(sf.aileron_rad),
            surface_us(sf.elevator_rad), throttle_us, surface_us(sf.rudder_rad), 0, 0, 0, 0)

    def nav_controller_output(self, state: AircraftState, t_s: float) -> Any:
        nav = self.autopilot.nav
        return self._enc.nav_controller_output_encode(
            math.degrees(nav.nav_roll_rad), math.degrees(nav.nav_pitch_rad),
            round(math.degrees(nav.nav_bearing_rad)), round(math.degrees(nav.target_bearing_rad)),
            min(max(round(nav.wp_dist_m), 0), 65535), nav.alt_error_m, nav.aspd_error_m_s,
            nav.xtrack_error_m)

    def extended_sys_state(self, state: AircraftState, t_s: float) -> Any:
        landed = (MSG.MAV_LANDED_STATE_IN_AIR if state.alt_m > 0.5
                  else MSG.MAV_LANDED_STATE_ON_GROUND)
        return self._enc.extended_sys_state_encode(MSG.MAV_VTOL_STATE_UNDEFINED, landed)

    def home_position(self, state: AircraftState, t_s: float) -> Any:
        o = self.origin
        return self._enc.home_position_encode(
            round(o.lat_deg * 1e7), round(o.lon_deg * 1e7), round(o.alt_m * 1000.0),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.unix_us(t_s))

    def autopilot_version(self, state: AircraftState, t_s: float) -> Any:
        caps = (MSG.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MSG.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | MSG.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | MSG.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | MSG.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | MSG.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
        ident = self.autopilot.policy.identity
        uid = 0x5349_4D00_0000_0000 | self.sysid
        return self._enc.autopilot_version_encode(
            caps | ident.param_encoding, ident.sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
            ident.vendor_id, ident.product_id, uid, [0] * 18)
