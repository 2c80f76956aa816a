"""Synthetic autopilot/sensor messages, framed and decoded by the real codec."""

from __future__ import annotations

import math
from typing import Any

from tracking_dialect import mavlink

LAT0_DEG, LON0_DEG, ALT0_M = -35.363261, 149.165230, 584.0


def through_codec(msg: Any, sysid: int = 1, compid: int = 1) -> Any:
    """Pack ``msg`` as (sysid, compid) would and decode it as the companion does."""
    tx = mavlink.MAVLink(None, sysid, compid)
    rx = mavlink.MAVLink(None, 255, 191)
    rx.robust_parsing = True
    (out,) = rx.parse_buffer(msg.pack(tx)) or ()
    return out


def heartbeat(custom_mode: int, autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
              armed: bool = True, sysid: int = 1, compid: int = 1,
              mav_type: int = mavlink.MAV_TYPE_FIXED_WING) -> Any:
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return through_codec(mavlink.MAVLink_heartbeat_message(
        mav_type, autopilot, base, custom_mode, mavlink.MAV_STATE_ACTIVE, 3), sysid, compid)


def global_position(north_m: float, east_m: float, alt_m: float, vn_m_s: float, ve_m_s: float,
                    sysid: int = 1, time_boot_ms: int = 0) -> Any:
    """GLOBAL_POSITION_INT at a NED offset from (LAT0, LON0, ALT0).

    Flat earth with WGS-84's meridional and normal radii at LAT0: an oracle
    independent of pymap3d, good to millimetres over a few hundred metres.
    """
    a, e2 = 6378137.0, 6.69437999014e-3
    s2 = math.sin(math.radians(LAT0_DEG)) ** 2
    meridional = a * (1 - e2) / (1 - e2 * s2) ** 1.5
    normal = a / math.sqrt(1 - e2 * s2)
    lat = LAT0_DEG + math.degrees(north_m / (meridional + ALT0_M))
    lon = LON0_DEG + math.degrees(east_m / ((normal + ALT0_M) * math.cos(math.radians(LAT0_DEG))))
    hdg = round((math.degrees(math.atan2(ve_m_s, vn_m_s)) % 360.0) * 100)
    return through_codec(mavlink.MAVLink_global_position_int_message(
        time_boot_ms, round(lat * 1e7), round(lon * 1e7), round((ALT0_M + alt_m) * 1000),
        round(alt_m * 1000), round(vn_m_s * 100), round(ve_m_s * 100), 0, hdg), sysid, 1)


def home_position(sysid: int = 1) -> Any:
    return through_codec(mavlink.MAVLink_home_position_message(
        round(LAT0_DEG * 1e7), round(LON0_DEG * 1e7), round(ALT0_M * 1000), 0, 0, 0,
        [1, 0, 0, 0], 0, 0, 0), sysid, 1)


def param_value(name: str, value: float, sysid: int = 1) -> Any:
    return through_codec(mavlink.MAVLink_param_value_message(
        name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32, 1, 0), sysid, 1)


def target_relative(range_m: float, bearing_rad: float, sigma_range_m: float = 20.0,
                    sigma_bearing_rad: float = 0.01, stamp_us: int = 0, sysid: int = 1,
                    compid: int = 100, frame: int = mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED,
                    down_m: float = 100.0) -> Any:
    return through_codec(mavlink.MAVLink_target_relative_message(
        stamp_us, 1, frame, range_m * math.cos(bearing_rad), range_m * math.sin(bearing_rad),
        down_m, [sigma_range_m, sigma_bearing_rad * range_m, 5.0], 0.0, [1, 0, 0, 0],
        [0, 0, 0, 0], mavlink.LANDING_TARGET_TYPE_VISION_OTHER), sysid, compid)
