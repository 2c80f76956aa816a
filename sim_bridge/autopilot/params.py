"""Parameter tables of the two personalities and the PARAM_VALUE wire encoding.

Each table is a realistic subset of the firmware's parameters, with the names,
types, defaults and ranges of the real thing (ArduPlane 4.5/4.6, PX4 1.14/1.15)
for what the emulator models: roll limit, guided / offboard timeouts and
failsafe actions, airspeeds, loiter radius, waypoint acceptance, and the
simulated target sensor and wind (``SIM_*``, as ArduPilot SITL names its
simulation parameters); plus what ground stations read at connect (system id,
format version, mission / fence / rally counts and settings, airframe,
calibration ids, battery), with the firmware's defaults.
:func:`arduplane_legacy_params` is the table of builds before 4.5 (``LIM_ROLL_CD``
and friends, no ``GUIDED_TIMEOUT``).

:class:`ParamNames` says where each table keeps the quantities the autopilot
flies by (``ARDUPLANE_NAMES``, ``ARDUPLANE_LEGACY_NAMES``, ``PX4_NAMES``), and
:class:`FlightParams` reads them in SI units and radians.

Wire encoding of ``param_value`` (a float field): ArduPilot casts the value to
float (``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``); PX4 copies the integer
bytes into the float (``..._PARAM_ENCODE_BYTEWISE``). :func:`encode_value` and
:func:`decode_value` do both.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, replace

from sim_bridge.autopilot.attitude import AttitudeLimits
from tracking_dialect import mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
_INT_TYPES = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter: name (<= 16 chars), MAV_PARAM_TYPE, default and valid range."""

    name: str
    param_type: int
    default: float
    min_value: float
    max_value: float
    description: str = ""

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"parameter name {self.name!r} must be 1..16 chars")
        if not self.min_value <= self.default <= self.max_value:
            raise ValueError(f"{self.name}: default {self.default} outside range")


# A table's definitions from (sysid, cruise_airspeed_m_s, sensor_sigma_range_m,
# sensor_sigma_bearing_rad, sensor_rate_hz).
ParamDefs = Callable[[int, float, float, float, float], list[ParamDef]]


def encode_value(value: float, param_type: int, bytewise: bool) -> float:
    """The float that goes into PARAM_VALUE.param_value."""
    fmt = _INT_TYPES.get(param_type)
    if fmt is None or not bytewise:
        return float(value)
    raw = struct.pack(fmt, int(value)).ljust(4, b"\x00")
    return float(struct.unpack("<f", raw)[0])


def decode_value(wire: float, param_type: int, bytewise: bool) -> float:
    """The value a PARAM_SET.param_value means."""
    fmt = _INT_TYPES.get(param_type)
    if fmt is None:
        return float(wire)
    if not bytewise:
        return float(round(wire)) if math.isfinite(wire) else math.nan
    raw = struct.pack("<f", wire)[: struct.calcsize(fmt)]
    return float(struct.unpack(fmt, raw)[0])


class ParamTable:
    """Ordered parameter table with validated writes and change callbacks."""

    def __init__(self, defs: list[ParamDef], overrides: Mapping[str, float] | None = None) -> None:
        self._defs = list(defs)
        self._index = {d.name: i for i, d in enumerate(self._defs)}
        if len(self._index) != len(self._defs):
            raise ValueError("duplicate parameter names")
        self._values = {d.name: float(d.default) for d in self._defs}
        self._listeners: list[Callable[[str, float], None]] = []
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                raise ValueError(f"parameter override {name}={value} unknown or out of range")

    def __len__(self) -> int:
        return len(self._defs)

    def __iter__(self) -> Iterator[ParamDef]:
        return iter(self._defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get(self, name: str, default: float) -> float:
        return self._values.get(name, default)

    def definition(self, name: str) -> ParamDef:
        return self._defs[self._index[name]]

    def index_of(self, name: str) -> int:
        return self._index[name]

    def by_index(self, index: int) -> ParamDef | None:
        return self._defs[index] if 0 <= index < len(self._defs) else None

    def on_change(self, callback: Callable[[str, float], None]) -> None:
        self._listeners.append(callback)

    def set(self, name: str, value: float) -> bool:
        """Write a parameter; False (unchanged) if unknown, non-finite or out of range."""
        if name not in self._index:
            return False
        d = self._defs[self._index[name]]
        if not math.isfinite(value) or not d.min_value <= value <= d.max_value:
            return False
        if d.param_type in _INT_TYPES:
            value = float(round(value))
        self._values[name] = float(value)
        for cb in self._listeners:
            cb(name, float(value))
        return True


def _sim_params(sensor_sigma_range_m: float, sensor_sigma_bearing_rad: float,
                sensor_rate_hz: float) -> list[ParamDef]:
    return [
        ParamDef("SIM_TGT_RNG_SD", REAL32, sensor_sigma_range_m, 0.0, 1000.0,
                 "target sensor range noise (m, 1 sigma)"),
        ParamDef("SIM_TGT_BRG_SD", REAL32, sensor_sigma_bearing_rad, 0.0, 1.0,
                 "target sensor bearing noise (rad, 1 sigma)"),
        ParamDef("SIM_TGT_RATE", REAL32, sensor_rate_hz, 0.0, 100.0,
                 "target detection rate (Hz, 0 off)"),
    ]


def arduplane_params(
    sysid: int,
    cruise_airspeed_m_s: float,
    sensor_sigma_range_m: float,
    sensor_sigma_bearing_rad: float,
    sensor_rate_hz: float,
) -> list[ParamDef]:
    """The ArduPlane table (names as on 4.5+/4.6 builds)."""
    return [
        ParamDef("FORMAT_VERSION", INT16, 13, 0, 32767, "parameter format version"),
        ParamDef("SYSID_THISMAV", INT16, sysid, 1, 255, "MAVLink system id"),
        ParamDef("SYSID_MYGCS", INT16, 255, 1, 255, "GCS system id"),
        ParamDef("ROLL_LIMIT_DEG", REAL32, 45.0, 0.0, 90.0, "maximum bank (deg)"),
        ParamDef("PTCH_LIM_MAX_DEG", REAL32, 20.0, 0.0, 90.0, "maximum pitch up (deg)"),
        ParamDef("PTCH_LIM_MIN_DEG", REAL32, -25.0, -90.0, 0.0, "maximum pitch down (deg)"),
        ParamDef("GUIDED_TIMEOUT", REAL32, 3.0, 0.0, 10.0,
                 "external attitude target timeout in GUIDED (s)"),
        ParamDef("AIRSPEED_CRUISE", REAL32, cruise_airspeed_m_s, 5.0, 100.0,
                 "cruise airspeed (m/s)"),
        ParamDef("AIRSPEED_MIN", INT16, 15, 5, 100, "minimum airspeed (m/s)"),
        ParamDef("AIRSPEED_MAX", INT16, 35, 5, 100, "maximum airspeed (m/s)"),
        ParamDef("WP_LOITER_RAD", INT16, 80, -32767, 32767,
                 "loiter radius (m), negative for counter-clockwise"),
        ParamDef("RTL_RADIUS", INT16, 0, -32767, 32767, "RTL loiter radius (m), 0 = WP_LOITER_RAD"),
        ParamDef("ALT_HOLD_RTL", INT32, -1, -1, 10_000_000, "RTL altitude (cm), -1 = current"),
        ParamDef("NAVL1_PERIOD", REAL32, 17.0, 1.0, 60.0, "L1 period (s)"),
        ParamDef("NAVL1_DAMPING", REAL32, 0.75, 0.6, 1.0, "L1 damping ratio"),
        ParamDef("STICK_MIXING", INT8, 1, 0, 3, "stick mixing in auto modes"),
        ParamDef("FS_GCS_ENABL", INT8, 0, 0, 3, "GCS failsafe enable"),
        ParamDef("THR_MAX", INT8, 100, 0, 100, "maximum throttle (%)"),
        ParamDef("TRIM_THROTTLE", INT8, 45, 0, 100, "cruise throttle (%)"),
        ParamDef("THR_MIN", INT8, 0, -100, 100, "minimum throttle (%)"),
        ParamDef("SCALING_SPEED", REAL32, 15.0, 0.0, 50.0, "control surface scaling speed (m/s)"),
        ParamDef("STALL_PREVENTION", INT8, 1, 0, 1, "bank limited at low airspeed"),
        ParamDef("TECS_CLMB_MAX", REAL32, 5.0, 0.1, 20.0, "maximum climb rate (m/s)"),
        ParamDef("TECS_SINK_MAX", REAL32, 5.0, 0.0, 20.0, "maximum sink rate (m/s)"),
        ParamDef("WP_RADIUS", INT16, 90, 1, 32767, "waypoint acceptance radius (m)"),
        ParamDef("WP_MAX_RADIUS", INT16, 0, 0, 32767, "waypoint maximum radius (m), 0 = off"),
        ParamDef("RTL_AUTOLAND", INT8, 0, 0, 3, "RTL auto-land (not emulated)"),
        ParamDef("MIS_TOTAL", INT16, 0, 0, 32766,
                 "mission items stored, home included (set by the vehicle)"),
        ParamDef("MIS_RESTART", INT8, 0, 0, 1, "AUTO restarts the mission (1) or resumes (0)"),
        ParamDef("MIS_OPTIONS", INT16, 0, 0, 7, "mission options bitmask"),
        ParamDef("FENCE_ENABLE", INT8, 0, 0, 1, "geofence enable"),
        ParamDef("FENCE_TYPE", INT8, 4, 0, 15,
                 "fence types: 1 max altitude, 2 circle, 4 polygons, 8 min altitude"),
        ParamDef("FENCE_ACTION", INT8, 1, 0, 7, "fence breach action: 0 report, 1 RTL, 6 guided"),
        ParamDef("FENCE_ALT_MAX", REAL32, 100.0, 10.0, 1000.0, "fence maximum altitude (m)"),
        ParamDef("FENCE_ALT_MIN", REAL32, -10.0, -100.0, 100.0, "fence minimum altitude (m)"),
        ParamDef("FENCE_RADIUS", REAL32, 300.0, 30.0, 10000.0, "circular fence radius (m)"),
        ParamDef("FENCE_MARGIN", REAL32, 2.0, 1.0, 10.0, "fence margin (m)"),
        ParamDef("FENCE_TOTAL", INT8, 0, 0, 127, "fence points stored (set by the vehicle)"),
        ParamDef("FENCE_AUTOENABLE", INT8, 0, 0, 3, "fence auto-enable"),
        ParamDef("FENCE_RET_RALLY", INT8, 0, 0, 1, "fence breach returns to a rally point"),
        ParamDef("FENCE_RET_ALT", INT16, 0, 0, 32767, "fence return altitude (m)"),
        ParamDef("FENCE_OPTIONS", INT16, 1, 0, 3, "fence options bitmask"),
        ParamDef("RALLY_TOTAL", INT8, 0, 0, 127, "rally points stored (set by the vehicle)"),
        ParamDef("RALLY_LIMIT_KM", REAL32, 5.0, 0.0, 100.0, "rally point maximum distance (km)"),
        ParamDef("RALLY_INCL_HOME", INT8, 1, 0, 1, "RTL may go home instead of a rally point"),
        ParamDef("Q_ENABLE", INT8, 0, 0, 2, "QuadPlane (VTOL) enable: a plain plane"),
        ParamDef("ARMING_CHECK", INT32, 1, 0, 2**31 - 1, "pre-arm checks bitmask (1 = all)"),
        ParamDef("ARMING_REQUIRE", INT8, 1, 0, 2, "arming required"),
        ParamDef("BATT_MONITOR", INT8, 4, 0, 32, "battery monitor type (4: analog V and A)"),
        ParamDef("BATT_CAPACITY", INT32, 3300, 0, 2**31 - 1, "battery capacity (mAh)"),
        *_sim_params(sensor_sigma_range_m, sensor_sigma_bearing_rad, sensor_rate_hz),
    ]


def arduplane_legacy_params(
    sysid: int,
    cruise_airspeed_m_s: float,
    sensor_sigma_range_m: float,
    sensor_sigma_bearing_rad: float,
    sensor_rate_hz: float,
) -> list[ParamDef]:
    """ArduPlane before 4.5: centidegree roll/pitch limits, TRIM_ARSPD_CM, no GUIDED_TIMEOUT.

    Those builds hard-code the 3 s external-attitude timeout.
    """
    renamed = {
        "ROLL_LIMIT_DEG": ParamDef("LIM_ROLL_CD", INT16, 4500, 0, 9000,
                                   "maximum bank (centidegrees)"),
        "PTCH_LIM_MAX_DEG": ParamDef("LIM_PITCH_MAX", INT16, 2000, 0, 9000,
                                     "maximum pitch up (centidegrees)"),
        "PTCH_LIM_MIN_DEG": ParamDef("LIM_PITCH_MIN", INT16, -2500, -9000, 0,
                                     "maximum pitch down (centidegrees)"),
        "AIRSPEED_CRUISE": ParamDef("TRIM_ARSPD_CM", INT32, round(cruise_airspeed_m_s * 100),
                                    500, 10000, "cruise airspeed (cm/s)"),
        "AIRSPEED_MIN": ParamDef("ARSPD_FBW_MIN", INT16, 15, 5, 100, "minimum airspeed (m/s)"),
        "AIRSPEED_MAX": ParamDef("ARSPD_FBW_MAX", INT16, 35, 5, 100, "maximum airspeed (m/s)"),
    }
    out = []
    for d in arduplane_params(sysid, cruise_airspeed_m_s, sensor_sigma_range_m,
                              sensor_sigma_bearing_rad, sensor_rate_hz):
        if d.name == "GUIDED_TIMEOUT":
            continue
        out.append(renamed.get(d.name, d))
    return out


def px4_params(
    sysid: int,
    cruise_airspeed_m_s: float,
    sensor_sigma_range_m: float,
    sensor_sigma_bearing_rad: float,
    sensor_rate_hz: float,
) -> list[ParamDef]:
    """The PX4 fixed-wing table."""
    return [
        ParamDef("MAV_SYS_ID", INT32, sysid, 1, 250, "MAVLink system id"),
        ParamDef("MAV_COMP_ID", INT32, 1, 1, 250, "MAVLink component id"),
        ParamDef("FW_R_LIM", REAL32, 50.0, 35.0, 65.0, "maximum roll (deg)"),
        ParamDef("FW_P_LIM_MAX", REAL32, 30.0, 0.0, 60.0, "maximum pitch (deg)"),
        ParamDef("FW_P_LIM_MIN", REAL32, -30.0, -60.0, 0.0, "minimum pitch (deg)"),
        ParamDef("FW_AIRSPD_TRIM", REAL32, cruise_airspeed_m_s, 0.5, 100.0,
                 "trim (cruise) airspeed (m/s)"),
        ParamDef("FW_AIRSPD_MIN", REAL32, 15.0, 0.5, 100.0, "minimum airspeed (m/s)"),
        ParamDef("FW_AIRSPD_MAX", REAL32, 35.0, 0.5, 100.0, "maximum airspeed (m/s)"),
        ParamDef("FW_THR_TRIM", REAL32, 0.6, 0.0, 1.0, "trim throttle"),
        ParamDef("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "offboard loss timeout (s)"),
        ParamDef("COM_OBL_RC_ACT", INT32, 0, 0, 7,
                 "offboard loss action: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, "
                 "5 Hold, 6 Terminate, 7 Disarm"),
        ParamDef("NAV_LOITER_RAD", REAL32, 80.0, 25.0, 1000.0, "loiter radius (m)"),
        ParamDef("RTL_RETURN_ALT", REAL32, 60.0, 0.0, 1000.0, "return altitude above home (m)"),
        ParamDef("NAV_DLL_ACT", INT32, 0, 0, 6, "data-link loss action"),
        ParamDef("FW_L1_PERIOD", REAL32, 20.0, 7.0, 50.0, "L1 period (s)"),
        ParamDef("FW_L1_DAMPING", REAL32, 0.75, 0.6, 0.9, "L1 damping"),
        ParamDef("MAV_TYPE", INT32, 1, 0, 22, "MAVLink vehicle type (1: fixed wing)"),
        ParamDef("SYS_AUTOSTART", INT32, 2100, 0, 9_999_999, "airframe (2100: standard plane)"),
        ParamDef("SYS_AUTOCONFIG", INT32, 0, 0, 2, "reset parameters on the next boot"),
        ParamDef("SYS_HITL", INT32, 0, -1, 2, "hardware in the loop"),
        ParamDef("CAL_ACC0_ID", INT32, 1_310_988, 0, 2**31 - 1, "accelerometer 0 device id"),
        ParamDef("CAL_GYRO0_ID", INT32, 1_310_988, 0, 2**31 - 1, "gyroscope 0 device id"),
        ParamDef("CAL_MAG0_ID", INT32, 197_388, 0, 2**31 - 1, "magnetometer 0 device id"),
        ParamDef("COM_RC_IN_MODE", INT32, 3, 0, 4, "RC input mode"),
        ParamDef("COM_RC_LOSS_T", REAL32, 0.5, 0.0, 35.0, "RC loss timeout (s)"),
        ParamDef("COM_DL_LOSS_T", INT32, 10, 5, 300, "data-link loss timeout (s)"),
        ParamDef("FW_AIRSPD_STALL", REAL32, 7.0, 0.5, 40.0, "stall airspeed (m/s)"),
        ParamDef("FW_THR_MAX", REAL32, 1.0, 0.0, 1.0, "maximum throttle"),
        ParamDef("FW_THR_MIN", REAL32, 0.0, 0.0, 1.0, "minimum throttle"),
        ParamDef("NAV_ACC_RAD", REAL32, 10.0, 0.05, 200.0, "waypoint acceptance radius (m)"),
        ParamDef("NAV_FW_ALT_RAD", REAL32, 10.0, 0.05, 200.0,
                 "fixed-wing altitude acceptance radius (m)"),
        ParamDef("NAV_FW_ALTL_RAD", REAL32, 5.0, 0.05, 200.0,
                 "fixed-wing landing altitude acceptance radius (m)"),
        ParamDef("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 80.0, "takeoff altitude (m)"),
        ParamDef("MIS_DIST_1WP", REAL32, 900.0, 0.0, 10_000.0,
                 "maximum distance to the first waypoint (m)"),
        ParamDef("MIS_TKO_LAND_REQ", INT32, 0, 0, 5, "mission takeoff / landing required"),
        ParamDef("GF_ACTION", INT32, 2, 0, 5, "geofence breach action (2: hold)"),
        ParamDef("GF_ALTMODE", INT32, 0, 0, 1, "geofence altitude mode"),
        ParamDef("GF_MAX_HOR_DIST", REAL32, 0.0, 0.0, 10_000.0,
                 "maximum horizontal distance from home (m), 0 = off"),
        ParamDef("GF_MAX_VER_DIST", REAL32, 0.0, 0.0, 10_000.0,
                 "maximum vertical distance from home (m), 0 = off"),
        ParamDef("RTL_TYPE", INT32, 0, 0, 3, "return type"),
        ParamDef("RTL_DESCEND_ALT", REAL32, 30.0, 2.0, 500.0, "return loiter altitude (m)"),
        ParamDef("RTL_LAND_DELAY", REAL32, -1.0, -1.0, 300.0,
                 "return loiter time before landing (s), -1 = for ever"),
        ParamDef("BAT1_N_CELLS", INT32, 4, 1, 50, "battery cells"),
        ParamDef("BAT1_V_CHARGED", REAL32, 4.05, 0.0, 10.0, "cell voltage full (V)"),
        ParamDef("BAT1_V_EMPTY", REAL32, 3.6, 0.0, 10.0, "cell voltage empty (V)"),
        ParamDef("SDLOG_MODE", INT32, 0, -1, 4, "logging mode"),
        *_sim_params(sensor_sigma_range_m, sensor_sigma_bearing_rad, sensor_rate_hz),
    ]


@dataclass(frozen=True, slots=True)
class Scaled:
    """A parameter read in the unit of the quantity it sets: ``table[name] / per_unit``."""

    name: str
    per_unit: float = 1.0  # table units per quantity unit: 100 for centidegrees as degrees

    def read(self, params: ParamTable) -> float:
        return params[self.name] / self.per_unit


@dataclass(frozen=True, slots=True)
class ParamNames:
    """Where one parameter table keeps the quantities the autopilot flies by."""

    roll_limit_deg: Scaled
    pitch_min_deg: Scaled
    pitch_max_deg: Scaled
    cruise_airspeed_m_s: Scaled
    airspeed_min_m_s: Scaled
    airspeed_max_m_s: Scaled
    trim_throttle: Scaled  # fraction 0..1 of full throttle
    loiter_radius_m: str
    loiter_radius_signed: bool  # a negative radius loiters counter-clockwise (ArduPlane)
    l1_period_s: str
    l1_damping: str
    wp_radius_m: str  # the waypoint acceptance radius flown in missions
    alt_radius_m: str | None  # the altitude acceptance (None: not checked)

    def fits(self, params: ParamTable) -> bool:
        """Whether ``params`` has every parameter named here."""
        scaled = (self.roll_limit_deg, self.pitch_min_deg, self.pitch_max_deg,
                  self.cruise_airspeed_m_s, self.airspeed_min_m_s, self.airspeed_max_m_s,
                  self.trim_throttle)
        names = [s.name for s in scaled] + [self.loiter_radius_m, self.l1_period_s,
                                            self.l1_damping, self.wp_radius_m]
        return all(name in params for name in names)

    def loiter_radius_value(self, radius_m: float, ccw: bool) -> float:
        """The loiter radius parameter's value for a circle (CW only where it is unsigned)."""
        return -radius_m if ccw and self.loiter_radius_signed else radius_m


ARDUPLANE_NAMES = ParamNames(
    roll_limit_deg=Scaled("ROLL_LIMIT_DEG"), pitch_min_deg=Scaled("PTCH_LIM_MIN_DEG"),
    pitch_max_deg=Scaled("PTCH_LIM_MAX_DEG"), cruise_airspeed_m_s=Scaled("AIRSPEED_CRUISE"),
    airspeed_min_m_s=Scaled("AIRSPEED_MIN"), airspeed_max_m_s=Scaled("AIRSPEED_MAX"),
    trim_throttle=Scaled("TRIM_THROTTLE", 100.0), loiter_radius_m="WP_LOITER_RAD",
    loiter_radius_signed=True, l1_period_s="NAVL1_PERIOD", l1_damping="NAVL1_DAMPING",
    wp_radius_m="WP_RADIUS", alt_radius_m=None)
ARDUPLANE_LEGACY_NAMES = replace(
    ARDUPLANE_NAMES, roll_limit_deg=Scaled("LIM_ROLL_CD", 100.0),
    pitch_min_deg=Scaled("LIM_PITCH_MIN", 100.0), pitch_max_deg=Scaled("LIM_PITCH_MAX", 100.0),
    cruise_airspeed_m_s=Scaled("TRIM_ARSPD_CM", 100.0), airspeed_min_m_s=Scaled("ARSPD_FBW_MIN"),
    airspeed_max_m_s=Scaled("ARSPD_FBW_MAX"))
PX4_NAMES = ParamNames(
    roll_limit_deg=Scaled("FW_R_LIM"), pitch_min_deg=Scaled("FW_P_LIM_MIN"),
    pitch_max_deg=Scaled("FW_P_LIM_MAX"), cruise_airspeed_m_s=Scaled("FW_AIRSPD_TRIM"),
    airspeed_min_m_s=Scaled("FW_AIRSPD_MIN"), airspeed_max_m_s=Scaled("FW_AIRSPD_MAX"),
    trim_throttle=Scaled("FW_THR_TRIM"), loiter_radius_m="NAV_LOITER_RAD",
    loiter_radius_signed=False, l1_period_s="FW_L1_PERIOD", l1_damping="FW_L1_DAMPING",
    wp_radius_m="NAV_ACC_RAD", alt_radius_m="NAV_FW_ALT_RAD")


class FlightParams:
    """What a parameter table sets, in the autopilot's units (SI, radians), read live.

    PARAM_SET changes parameters in flight, so values are read from the table each
    time; only the attitude limits, asked for twice per physics step, are kept, and
    dropped on any change the table reports.
    """

    def __init__(self, params: ParamTable, names: ParamNames) -> None:
        self._params = params
        self._names = names
        self._limits: AttitudeLimits | None = None
        params.on_change(self._changed)

    def _changed(self, _name: str, _value: float) -> None:
        self._limits = None

    @property
    def roll_limit_rad(self) -> float:
        return math.radians(self._names.roll_limit_deg.read(self._params))

    def pitch_limits_rad(self) -> tuple[float, float]:
        return (math.radians(self._names.pitch_min_deg.read(self._params)),
                math.radians(self._names.pitch_max_deg.read(self._params)))

    def attitude_limits(self) -> AttitudeLimits:
        limits = self._limits
        if limits is None:
            limits = self._limits = AttitudeLimits(self.roll_limit_rad, *self.pitch_limits_rad())
        return limits

    @property
    def cruise_airspeed_m_s(self) -> float:
        return self._names.cruise_airspeed_m_s.read(self._params)

    def airspeed_range_m_s(self) -> tuple[float, float]:
        return (self._names.airspeed_min_m_s.read(self._params),
                self._names.airspeed_max_m_s.read(self._params))

    def throttle_to_airspeed(self, throttle: float) -> float:
        """Steady-state airspeed of a throttle (0..1): piecewise linear through trim."""
        lo, hi = self.airspeed_range_m_s()
        trim_v = self.cruise_airspeed_m_s
        trim_t = min(max(self._names.trim_throttle.read(self._params), 0.05), 0.95)
        if throttle <= trim_t:
            return lo + (trim_v - lo) * throttle / trim_t
        return trim_v + (hi - trim_v) * (throttle - trim_t) / (1.0 - trim_t)

    def loiter_circle(self) -> tuple[float, int]:
        """(radius_m, direction: +1 CW, -1 CCW) of the loiter radius parameter."""
        radius = self._params[self._names.loiter_radius_m]
        if not self._names.loiter_radius_signed:
            return radius, 1
        return max(abs(radius), 1.0), (-1 if radius < 0 else 1)

    def wp_radius_m(self) -> float:
        return self._params[self._names.wp_radius_m]

    def alt_radius_m(self) -> float:
        name = self._names.alt_radius_m
        return math.inf if name is None else self._params[name]

    def l1_tuning(self) -> tuple[float, float]:
        """(period_s, damping) of the L1 loiter."""
        return self._params[self._names.l1_period_s], self._params[self._names.l1_damping]
