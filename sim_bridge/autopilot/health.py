"""SYS_STATUS sensor bits (present, enabled, health) of the two personalities (pure).

ArduPlane (``GCS_MAVLINK::update_sensor_status_flags`` and Plane's): the
sensors (gyro, accel, mag, baro, airspeed, GPS, RC, motors, AHRS, battery,
logging) present, enabled and healthy; rate and attitude control enabled (and
healthy) in the stabilised modes, altitude control in FBWB/CRUISE and the
navigation modes, position and yaw control in the navigation modes;
pre-arm checks enabled only while disarmed; the geofence present once a fence
is configured (FENCE_TYPE circle or altitude, or polygons with stored items),
enabled with FENCE_ENABLE, and healthy whenever there is no breach, so a
vehicle without a fence never reads as breached (MAVProxy says "fence breach"
when the health bit drops).

PX4 (``MavlinkStreamSysStatus::fillOutComponent``): a component's health bit
is set unless it reports an error, its enabled bit when it is present (or
required and missing); the mapped components are battery, motors, parachute
(not fitted: healthy only, in the extended bits), accel, gyro, mag, GPS, RC, attitude estimate
(attitude stabilisation and AHRS), local position (XY position control),
logging, baro and airspeed; PREARM_CHECK healthy when the current mode can
arm. PX4 maps no component to the geofence bit; the emulator sets its health
bit alone, so MAVProxy sees no breach either.
"""

from __future__ import annotations

from dataclasses import dataclass

from tracking_dialect import mavlink

S = mavlink
_SENSORS = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | S.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE | S.MAV_SYS_STATUS_SENSOR_GPS
            | S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_BATTERY | S.MAV_SYS_STATUS_LOGGING)
_RATE = S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
_ATTITUDE = S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
_Z = S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
_XY = S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
_YAW = S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
_FENCE = S.MAV_SYS_STATUS_GEOFENCE
_PREARM = S.MAV_SYS_STATUS_PREARM_CHECK

_AP_RATE_ONLY = frozenset({"ACRO"})
_AP_STABILISED = frozenset({"STABILIZE", "FBWA", "AUTOTUNE", "TRAINING", "QSTABILIZE",
                            "QHOVER", "QLOITER", "QACRO", "QAUTOTUNE", "QLAND", "QRTL"})
_AP_ALTITUDE = frozenset({"FBWB", "CRUISE"})
_AP_NAVIGATION = frozenset({"AUTO", "RTL", "LOITER", "AVOID_ADSB", "GUIDED", "CIRCLE",
                            "TAKEOFF", "THERMAL"})
_FENCE_ALT_MAX, _FENCE_CIRCLE, _FENCE_POLYGON, _FENCE_ALT_MIN = 1, 2, 4, 8


@dataclass(frozen=True, slots=True)
class SensorBits:
    """SYS_STATUS's three bitmasks."""

    present: int
    enabled: int
    health: int
    health_extended: int = 0  # MAV_SYS_STATUS_SENSOR_EXTENDED (the recovery system)


def arduplane_sensor_bits(mode: str, armed: bool, fence_type: int, fence_enabled: bool,
                          fence_items: int) -> SensorBits:
    """ArduPlane's bits in ``mode`` (see the module doc)."""
    present = _SENSORS | _RATE | _ATTITUDE | _Z | _XY | _YAW | _PREARM
    enabled = _SENSORS
    health = _SENSORS | _Z | _XY | _YAW | _PREARM | _FENCE
    if mode in _AP_RATE_ONLY | _AP_STABILISED | _AP_ALTITUDE | _AP_NAVIGATION:
        enabled |= _RATE
        health |= _RATE
    if mode in _AP_STABILISED | _AP_ALTITUDE | _AP_NAVIGATION:
        enabled |= _ATTITUDE
        health |= _ATTITUDE
    if mode in _AP_ALTITUDE | _AP_NAVIGATION:
        enabled |= _Z
    if mode in _AP_NAVIGATION:
        enabled |= _XY | _YAW
    if not armed:
        enabled |= _PREARM
    fence_present = bool(fence_type & (_FENCE_ALT_MAX | _FENCE_CIRCLE | _FENCE_ALT_MIN)) or (
        bool(fence_type & _FENCE_POLYGON) and fence_items > 0)
    if fence_present:
        present |= _FENCE
        if fence_enabled:
            enabled |= _FENCE
    return SensorBits(present, enabled, health)


_PX4_COMPONENTS = (S.MAV_SYS_STATUS_SENSOR_BATTERY | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                   | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_SENSOR_3D_GYRO
                   | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_GPS
                   | S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER | _ATTITUDE | _XY
                   | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_LOGGING
                   | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | S.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE)


def px4_sensor_bits(mode: str, armed: bool) -> SensorBits:
    """PX4's bits: every mapped component present, enabled and healthy; the parachute
    (recovery system) absent and healthy; pre-arm healthy; the geofence healthy only."""
    health = _PX4_COMPONENTS | _PREARM | _FENCE
    return SensorBits(_PX4_COMPONENTS, _PX4_COMPONENTS, health,
                      health_extended=S.MAV_SYS_STATUS_RECOVERY_SYSTEM)
