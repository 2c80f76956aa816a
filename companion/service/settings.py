"""Service settings from TOML: every setting has a default, a unit and a valid range.

A bad setting fails at start with its dotted name and the reason
(``SettingsError: tracking.rate_hz = 0: must be in (0, 200] Hz``); unknown
sections and keys are errors too, since a typo would otherwise silently fall
back to a default. ``examples/companion.toml`` documents every setting.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from companion.adapters.mavlink.commands import CommandMode
from companion.adapters.mavlink.connection import (
    ConnectionStringError,
    parse_address,
    parse_connection_string,
)
from companion.adapters.mavlink.modes import Personality
from companion.core.estimation.registry import EstimatorName
from companion.core.guidance import OrbitDirection
from companion.core.guidance.iclgl import InsideBranch
from companion.core.step import CoordinationName, GuidanceName
from companion.service.realtime import parse_cpu_list
from companion.service.setting_fields import SettingsError
from companion.service.setting_fields import in_range as _in
from companion.service.setting_fields import parses as _parses
from companion.service.setting_fields import setting as _setting

OriginSource = Literal["home", "fixed"]
LogFormat = Literal["kv", "json"]
LogLevel = Literal["debug", "info", "warning", "error"]
GuidanceSetting = Literal["auto", "mcg", "iclgl", "lvfg", "l1"]


_connection = _parses(parse_connection_string, ConnectionStringError)
_address = _parses(parse_address, ConnectionStringError)
_cpu_list = _parses(parse_cpu_list, ValueError)


@dataclass(frozen=True, slots=True)
class VehicleSettings:
    connection: str = _setting("udpin://0.0.0.0:14550", "", _connection,
                               "not a connection string (udpin://HOST:PORT, udpout://HOST:PORT, "
                               "tcpout://HOST:PORT, tcpin://HOST:PORT or "
                               "serial:///dev/ttyX:BAUD)",
                               "how to reach the autopilot")
    sysid: int = _setting(1, "", _in(1, 255, lo_open=False), "must be in 1..255",
                          "the vehicle's MAVLink system id (the companion uses the same)")
    compid: int = _setting(191, "", _in(1, 255, lo_open=False), "must be in 1..255",
                           "the companion's component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)")
    personality: Personality = _setting("ardupilot", "", None, "", "the autopilot's dialect")
    sensor_compid: int = _setting(100, "", _in(1, 255, lo_open=False), "must be in 1..255",
                                  "component id of the target sensor (100 = camera)")
    heartbeat_timeout_s: float = _setting(3.0, "s", _in(0.5, 30.0), "must be in (0.5, 30] s",
                                          "no autopilot heartbeat for this long: stop and wait")
    heartbeat_rate_hz: float = _setting(1.0, "Hz", _in(0.2, 10.0), "must be in (0.2, 10] Hz",
                                        "rate of the companion's own heartbeat")
    telemetry_rate_hz: float = _setting(10.0, "Hz", _in(1.0, 50.0), "must be in (1, 50] Hz",
                                        "rate requested for GLOBAL_POSITION_INT and ATTITUDE")
    signing_passphrase: str = _setting("", "", None, "",
                                       "MAVLink 2 signing: the passphrase the autopilot's key "
                                       "was set up with (SHA-256, as MAVProxy/QGC); empty: off")
    signing_passphrase_file: str = _setting("", "", None, "",
                                            "MAVLink 2 signing: a file whose first line is "
                                            "the passphrase (prefer it to signing_passphrase); "
                                            "empty: none")
    signing_link_id: int = _setting(0, "", _in(0, 255, lo_open=False), "must be in 0..255",
                                    "MAVLink 2 signing link id of this companion's link")
    signing_timestamp_file: str = _setting("", "", None, "",
                                           "MAVLink 2 signing: file the link's signing "
                                           "timestamp is kept in across restarts (restored "
                                           "at start, written every 30 s and at stop); "
                                           "empty: not kept")
    autopilot_address: str = _setting("", "", lambda v: v == "" or _address(v),
                                      "not HOST:PORT (IPv6 as [ADDR]:PORT; port 0: any port "
                                      "of HOST)",
                                      "udpin/tcpin: the only address the autopilot may speak "
                                      "from; empty: the first that sends its heartbeat")
    max_ground_speed_m_s: float = _setting(150.0, "m/s", _in(10.0, 1000.0),
                                           "must be in (10, 1000] m/s",
                                           "own fixes implying a faster ground speed are "
                                           "refused (about 3x the top airspeed + wind)")


@dataclass(frozen=True, slots=True)
class OriginSettings:
    source: OriginSource = _setting("home", "", None, "",
                           "local NED origin: the vehicle's HOME_POSITION or the point below")
    lat_deg: float = _setting(math.nan, "deg", lambda v: math.isnan(v) or -90 <= v <= 90,
                              "must be in [-90, 90] deg", "origin latitude (source = 'fixed')")
    lon_deg: float = _setting(math.nan, "deg", lambda v: math.isnan(v) or -180 <= v <= 180,
                              "must be in [-180, 180] deg", "origin longitude (source = 'fixed')")
    alt_m: float = _setting(0.0, "m", math.isfinite, "must be finite",
                            "origin altitude AMSL (source = 'fixed')")


@dataclass(frozen=True, slots=True)
class TrackingSettings:
    rate_hz: float = _setting(20.0, "Hz", _in(0.0, 200.0), "must be in (0, 200] Hz",
                              "tracking loop rate")
    estimator: EstimatorName = _setting("otsckf_imm", "", None, "", "target estimator")
    guidance: GuidanceSetting = _setting("auto", "", None, "",
                                         "standoff guidance law: 'auto' (default) is 'mcg' "
                                         "alone and 'iclgl' with the swarm on (MCG's capture "
                                         "is not yet validated against the swarm's separation "
                                         "guard); 'mcg' (moving-circle guidance, this "
                                         "project's: wind, fast targets, no steady offset), "
                                         "'iclgl' (the paper's), 'lvfg', 'l1'")
    standoff_radius_m: float = _setting(200.0, "m", _in(20.0, 5000.0),
                                        "must be in (20, 5000] m", "orbit radius about the target")
    direction: OrbitDirection = _setting("cw", "", None, "", "orbit direction seen from above")
    iclgl_eps: float = _setting(1.0, "1", _in(0.0, 10.0), "must be in (0, 10]",
                                "ICLGL side-bearing gain epsilon (paper eq. 21; eps * k > 1)")
    iclgl_k: float = _setting(10.0, "1", _in(0.0, 100.0), "must be in (0, 100]",
                              "ICLGL gain k (paper eq. 21; eps * k > 1)")
    iclgl_inside: InsideBranch = _setting("symmetric", "", None, "",
                                 "ICLGL inside the circle: 'paper' is eq. 21 as published "
                                 "(slow pull-back, time constant ~ eps k R / V, so estimate "
                                 "noise becomes an inward bias); 'symmetric' mirrors the "
                                 "outside distance term over the forward half (this "
                                 "project's variant, companion eval's iclgl_sym)")
    turn_feedforward: bool = _setting(False, "", None, "",
                                      "ICLGL: feed the estimated target turn forward "
                                      "(not in the paper)")
    wind_estimate: bool = _setting(True, "", None, "",
                                   "estimate the wind from telemetry (WIND_COV when the "
                                   "autopilot sends it, else ground velocity - airspeed along "
                                   "the yaw) and give it to the laws (false: calm)")
    wind_time_constant_s: float = _setting(20.0, "s", _in(0.0, 600.0),
                                           "must be in (0, 600] s",
                                           "low-pass time constant of the telemetry wind "
                                           "estimate (about one orbit's worth of samples)")
    coast_time_s: float = _setting(2.0, "s", _in(0.0, 60.0), "must be in (0, 60] s",
                                   "estimate older than this: keep orbiting the prediction")
    lost_time_s: float = _setting(10.0, "s", _in(0.0, 600.0), "must be in (0, 600] s",
                                  "estimate older than this: loiter at it, stop commanding")
    detection_max_age_s: float = _setting(1.0, "s", _in(0.0, 10.0), "must be in (0, 10] s",
                                          "detections older than this on arrival are dropped")
    init_window_s: float = _setting(3.0, "s", _in(0.0, 30.0, lo_open=False),
                                    "must be in [0, 30] s",
                                    "detections collected to fit a velocity before a track "
                                    "starts (0: start on the first one)")
    tick_on_events: bool = _setting(True, "", None, "",
                                    "also run a tick at once on a new detection or position fix")
    max_target_speed_m_s: float = _setting(40.0, "m/s", lambda v: v == 0.0 or 1.0 <= v <= 300.0,
                                           "must be 0 (off) or in [1, 300] m/s",
                                           "a detection that would have the target move "
                                           "faster than this since the last detection used "
                                           "(beyond 5 sigma of their noise) is refused")


@dataclass(frozen=True, slots=True)
class LimitSettings:
    bank_limit_deg: float = _setting(45.0, "deg", _in(5.0, 80.0), "must be in (5, 80] deg",
                                     "own bank limit (the autopilot's roll limit also applies)")
    bank_rate_limit_deg_s: float = _setting(45.0, "deg/s", _in(1.0, 360.0),
                                            "must be in (1, 360] deg/s", "bank command rate limit")


@dataclass(frozen=True, slots=True)
class CommandSettings:
    mode: CommandMode = _setting("attitude", "", None, "",
                         "SET_ATTITUDE_TARGET flavour; body_rate is PX4 only")
    thrust: float = _setting(-1.0, "1", lambda v: v == -1.0 or 0.0 <= v <= 1.0,
                             "must be -1 (trim) or in [0, 1]",
                             "PX4 thrust sent with the setpoint; -1: the autopilot's "
                             "FW_THR_TRIM (ArduPlane leaves throttle to TECS)")
    airspeed_m_s: float = _setting(0.0, "m/s", lambda v: v == 0.0 or 5.0 <= v <= 60.0,
                                   "must be 0 (off) or in [5, 60] m/s",
                                   "airspeed to fly: DO_CHANGE_SPEED on entry (ArduPlane), "
                                   "the companion's thrust loop (PX4, thrust = -1); 0: off")
    thrust_kp_per_m_s: float = _setting(0.05, "1/(m/s)", _in(0.0, 1.0, lo_open=False),
                                        "must be in [0, 1] per m/s",
                                        "PX4 airspeed hold: thrust per m/s of airspeed error")
    thrust_ki_per_m: float = _setting(0.02, "1/m", _in(0.0, 1.0, lo_open=False),
                                      "must be in [0, 1] per m",
                                      "PX4 airspeed hold: integral gain (thrust per m/s*s)")
    thrust_min: float = _setting(0.05, "1", _in(0.0, 1.0, lo_open=False),
                                 "must be in [0, 1]", "PX4 airspeed hold: lowest thrust")
    thrust_max: float = _setting(1.0, "1", _in(0.0, 1.0), "must be in (0, 1]",
                                 "PX4 airspeed hold: highest thrust")
    thrust_rate_limit_1_s: float = _setting(0.5, "1/s", _in(0.0, 10.0),
                                            "must be in (0, 10] per s",
                                            "PX4 airspeed hold: thrust slew limit")


@dataclass(frozen=True, slots=True)
class EngageSettings:
    auto_engage: bool = _setting(False, "", None, "",
                                 "request GUIDED/OFFBOARD once a track exists (never after "
                                 "the pilot left it)")
    reposition_on_entry: bool = _setting(True, "", None, "",
                                         "on entry, move the autopilot's guided loiter point "
                                         "to the target estimate")
    loiter_radius_m: float = _setting(0.0, "m", lambda v: v == 0.0 or 20.0 <= v <= 5000.0,
                                      "must be 0 (= standoff radius) or in [20, 5000] m",
                                      "radius of the DO_REPOSITION loiter")
    prestream_s: float = _setting(1.0, "s", _in(0.0, 10.0), "must be in (0, 10] s",
                                  "PX4: setpoints streamed before asking for OFFBOARD")
    retry_s: float = _setting(3.0, "s", _in(0.0, 60.0), "must be in (0, 60] s",
                              "time between mode requests")
    max_attempts: int = _setting(3, "", _in(1, 100, lo_open=False), "must be in 1..100",
                                 "mode requests before giving up")
    handback_s: float = _setting(2.0, "s", _in(0.0, 60.0, lo_open=False),
                                 "must be in [0, 60] s",
                                 "after the pilot left GUIDED/OFFBOARD: how long the heartbeat "
                                 "must show it again, unchanged, before that is their "
                                 "hand-back (0: at once)")
    mode_flap_max: int = _setting(4, "", _in(1, 1000, lo_open=False), "must be in 1..1000",
                                  "mode changes within mode_flap_window_s beyond which the "
                                  "mode is flapping: refused as pilot intent, counted")
    mode_flap_window_s: float = _setting(10.0, "s", _in(0.0, 600.0), "must be in (0, 600] s",
                                         "the window mode changes are counted over")
    state_file: str = _setting("", "", None, "",
                               "file that keeps the pilot's override across a restart (empty: "
                               "engage.state in record.directory; no record directory: "
                               "memory only)")


@dataclass(frozen=True, slots=True)
class RecordSettings:
    directory: str = _setting("", "", None, "",
                              "folder for the flight record (empty: no record)")
    tlog: bool = _setting(True, "", None, "", "write all MAVLink traffic to flight.tlog")
    jsonl: bool = _setting(True, "", None, "", "write the per-tick internals to ticks.jsonl")


@dataclass(frozen=True, slots=True)
class StatusSettings:
    rate_hz: float = _setting(1.0, "Hz", _in(0.0, 20.0, lo_open=False), "must be in [0, 20] Hz",
                              "NAMED_VALUE_FLOAT status rate (0: off)")
    late_detection_s: float = _setting(0.3, "s", _in(0.0, 10.0), "must be in (0, 10] s",
                                       "a detection older than this on arrival counts as late")
    tick_late_s: float = _setting(0.1, "s", _in(0.0, 10.0), "must be in (0, 10] s",
                                  "a tick starting later than this after due counts as late")
    warn_fraction: float = _setting(0.2, "1", _in(0.0, 1.0), "must be in (0, 1]",
                                    "late, stale or dropped share of a window that warns "
                                    "the pilot (STATUSTEXT and a log line)")
    warn_window_s: float = _setting(10.0, "s", _in(1.0, 600.0), "must be in (1, 600] s",
                                    "the window those shares are taken over")
    alive_file: str = _setting("", "", None, "",
                               "a file the loop touches every second while it turns, for a "
                               "container healthcheck (empty: none)")


@dataclass(frozen=True, slots=True)
class LogSettings:
    format: LogFormat = _setting("kv", "", None, "", "structured log line format")
    level: LogLevel = _setting("info", "", None, "", "log level")


@dataclass(frozen=True, slots=True)
class RealtimeSettings:
    """Host aids for event-to-command latency (see companion.service.realtime)."""

    cpu_latency_us: int = _setting(-1, "us", lambda v: -1 <= v <= 100_000,
                                   "must be -1 (off) or in 0..100000 us",
                                   "PM QoS CPU wake-up latency held on /dev/cpu_dma_latency "
                                   "while running (0: idle cores poll; -1: no request)")
    sched_priority: int = _setting(0, "", lambda v: 0 <= v <= 99, "must be in 0..99",
                                   "SCHED_FIFO priority of the daemon (0: normal scheduling)")
    lock_memory: bool = _setting(False, "", None, "",
                                 "mlockall the daemon's memory so no page is reclaimed")
    cpu_affinity: str = _setting("", "", _cpu_list, "must be a CPU list such as '1' or '0,2-3'",
                                 "CPUs the daemon runs on (empty: any)")


def _mqtt_id(v: str) -> bool:
    return 0 < len(v) <= 64 and not any(c in v for c in "/+#\0")


@dataclass(frozen=True, slots=True)
class SwarmSettings:
    """Coordination with other companions over MQTT (see companion.service.swarm)."""

    enabled: bool = _setting(False, "", None, "", "join a swarm over MQTT")
    uav_id: str = _setting("", "", lambda v: v == "" or _mqtt_id(v),
                           "must be 1-64 chars without / + # NUL",
                           "this companion's id in the swarm's topics (empty: uav<sysid>)")
    swarm_id: str = _setting("swarm", "", _mqtt_id, "must be 1-64 chars without / + # NUL",
                             "swarm name: topics companion/v1/<swarm_id>/<uav_id>/...")
    host: str = _setting("127.0.0.1", "", lambda v: bool(v), "must not be empty",
                         "MQTT broker host")
    port: int = _setting(1883, "", _in(1, 65535, lo_open=False), "must be in 1..65535",
                         "MQTT broker port (8883 is the usual TLS port)")
    username: str = _setting("", "", None, "", "broker user name (empty: the uav_id, as the "
                             "ACL expects)")
    password: str = _setting("", "", None, "", "broker password (prefer password_file)")
    password_file: str = _setting("", "", None, "",
                                  "file whose first line is the broker password")
    tls_ca_file: str = _setting("", "", None, "", "CA certificate: enables TLS (empty: plain)")
    tls_cert_file: str = _setting("", "", None, "", "client certificate (with tls_key_file)")
    tls_key_file: str = _setting("", "", None, "", "client key (with tls_cert_file)")
    keepalive_s: int = _setting(5, "s", _in(1, 600, lo_open=False), "must be in 1..600 s",
                                "MQTT keep-alive; the broker sends the last will after 1.5x")
    reconnect_max_s: float = _setting(5.0, "s", _in(0.0, 300.0), "must be in (0, 300] s",
                                      "longest wait between reconnection attempts")
    law: CoordinationName = _setting("improved", "", None, "",
                        "coordination law: ring consensus through airspeed, the paper's "
                        "eqs. 35/37 through lateral acceleration, or none")
    peer_timeout_s: float = _setting(3.0, "s", _in(0.0, 60.0), "must be in (0, 60] s",
                                     "a peer silent for this long drops out of coordination")
    publish_rate_hz: float = _setting(10.0, "Hz", _in(0.0, 50.0), "must be in (0, 50] Hz",
                                      "rate of the own state published to the swarm")
    fuse_estimates: bool = _setting(True, "", None, "",
                                    "guide on the covariance intersection of the own and the "
                                    "peers' target estimates")
    mqtt_detections: bool = _setting(True, "", None, "",
                                     "use detections a perception pipeline publishes on this "
                                     "companion's detections topic")
    min_separation_m: float = _setting(50.0, "m", _in(0.0, 1000.0, lo_open=False),
                                       "must be in [0, 1000] m",
                                       "separation guard distance between UAVs")
    nominal_airspeed_m_s: float = _setting(25.0, "m/s", _in(5.0, 60.0),
                                           "must be in (5, 60] m/s",
                                           "coordination: nominal airspeed V0")
    airspeed_min_m_s: float = _setting(16.0, "m/s", _in(5.0, 60.0), "must be in (5, 60] m/s",
                                       "improved law: lowest airspeed commanded (within the "
                                       "autopilot's minimum)")
    airspeed_max_m_s: float = _setting(34.0, "m/s", _in(5.0, 60.0), "must be in (5, 60] m/s",
                                       "improved law: highest airspeed commanded (within the "
                                       "autopilot's maximum)")
    k_speed_1_s: float = _setting(0.05, "1/s", _in(0.0, 10.0, lo_open=False),
                                  "must be in [0, 10] 1/s", "improved law: gap gain")
    k_phase_1_s: float = _setting(0.05, "1/s", _in(0.0, 10.0, lo_open=False),
                                  "must be in [0, 10] 1/s", "paper law: k2 = k3 of eq. 35")
    airspeed_lead_s: float = _setting(3.0, "s", _in(0.0, 30.0, lo_open=False),
                                      "must be in [0, 30] s",
                                      "improved law: lead for the autopilot's airspeed lag")
    airspeed_command_rate_hz: float = _setting(2.0, "Hz", _in(0.0, 20.0),
                                               "must be in (0, 20] Hz",
                                               "most DO_CHANGE_SPEED commands per second")
    max_peers: int = _setting(16, "", _in(1, 255, lo_open=False), "must be in 1..255",
                              "most peers known at once; a new id beyond them is refused while "
                              "all are active (too_many_peers)")
    inbound_queue_max: int = _setting(256, "", _in(1, 100_000, lo_open=False),
                                      "must be in 1..100000",
                                      "most MQTT messages waiting to be read; beyond, the topic "
                                      "holding the most gives up its oldest (queue_full)")
    topic_max_rate_hz: float = _setting(100.0, "Hz", _in(0.0, 10_000.0),
                                        "must be in (0, 10000] Hz",
                                        "most messages per second taken from one peer topic, "
                                        "with a 1 s burst (rate_limited); keep above every "
                                        "peer's publish_rate_hz")


@dataclass(frozen=True, slots=True)
class LiveSettings:
    """The live view for ground tests (see companion.service.live)."""

    enabled: bool = _setting(False, "", None, "",
                             "serve the live view (a web page of the aircraft, the estimate "
                             "and the status; companion run --live overrides)")
    host: str = _setting("127.0.0.1", "", lambda v: bool(v), "must not be empty",
                         "address the live view listens on (127.0.0.1: this computer only)")
    port: int = _setting(8321, "", _in(0, 65535, lo_open=False), "must be in 0..65535",
                         "TCP port of the live view (0: any free one, logged)")


SensorKind = Literal["range_bearing", "camera", "geo", "cooperative"]


def _angle_or_nan(lo: float, hi: float) -> Any:
    return lambda v: math.isnan(v) or lo < v <= hi


@dataclass(frozen=True, slots=True)
class SensorSettings:
    """What detects the target, and how its messages become measurements."""

    kind: SensorKind = _setting(
        "range_bearing", "", None, "",
        "range_bearing: TARGET_RELATIVE from vehicle.sensor_compid; camera: a tracking "
        "gimbal camera's image point (CAMERA_TRACKING_IMAGE_STATUS) and the gimbal's "
        "attitude (GIMBAL_DEVICE_ATTITUDE_STATUS) as a line of sight; geo: the camera's "
        "geolocated target (CAMERA_TRACKING_GEO_STATUS); cooperative: the target's own "
        "GLOBAL_POSITION_INT (or FOLLOW_TARGET) under sensor.target_sysid")
    gimbal_compid: int = _setting(154, "", _in(1, 255, lo_open=False), "must be in 1..255",
                                  "component id of the gimbal device (154 = MAV_COMP_ID_GIMBAL)")
    hfov_deg: float = _setting(math.nan, "deg", _angle_or_nan(0.0, 179.0),
                               "must be in (0, 179] deg or nan",
                               "horizontal field of view (nan: from CAMERA_INFORMATION)")
    vfov_deg: float = _setting(math.nan, "deg", _angle_or_nan(0.0, 179.0),
                               "must be in (0, 179] deg or nan",
                               "vertical field of view (nan: from CAMERA_INFORMATION)")
    image_latency_s: float = _setting(0.05, "s", _in(0.0, 1.0, lo_open=False),
                                      "must be in [0, 1] s",
                                      "age of an image point when it arrives (the tracking "
                                      "message carries no time stamp)")
    sigma_pixel: float = _setting(2.0, "px", _in(0.0, 100.0), "must be in (0, 100] px",
                                  "image point noise, in pixels of the image width")
    image_width_px: int = _setting(1280, "px", _in(1, 100_000, lo_open=False),
                                   "must be in 1..100000 px",
                                   "image width the pixel noise refers to")
    sigma_gimbal_deg: float = _setting(0.2, "deg", _in(0.0, 30.0), "must be in (0, 30] deg",
                                       "gimbal attitude noise per axis, white: what is left "
                                       "beside the bias the filter estimates (with "
                                       "gimbal_bias_sigma_deg = 0 it must cover the bias too, "
                                       "about 1 deg)")
    gimbal_bias_sigma_deg: float = _setting(1.0, "deg", _in(0.0, 30.0, lo_open=False),
                                            "must be in [0, 30] deg",
                                            "prior sigma of the gimbal's constant attitude "
                                            "bias, per axis: the filter estimates it as two "
                                            "line-of-sight bias states (0: it does not)")
    gimbal_max_age_s: float = _setting(0.3, "s", _in(0.0, 5.0), "must be in (0, 5] s",
                                       "a gimbal attitude older than this at the image time "
                                       "refuses the image point (stale_gimbal)")
    terrain_alt_m: float = _setting(0.0, "m", lambda v: math.isfinite(v) and abs(v) <= 10_000,
                                    "must be finite, within +-10 km",
                                    "height of the ground the target is on, above home")
    geo_accuracy_scale: float = _setting(2.0, "", _in(0.0, 100.0), "must be in (0, 100]",
                                         "factor on a geolocating camera's stated h_acc "
                                         "(vendors are optimistic)")
    geo_sigma_m: float = _setting(15.0, "m", _in(0.0, 10_000.0), "must be in (0, 10000] m",
                                  "geolocation accuracy when the camera states none")
    geo_as_sight: bool = _setting(False, "", None, "",
                                  "a geolocating camera without a rangefinder (its point is "
                                  "its ray meeting the ground): take each point as the line "
                                  "of sight from the aircraft to it, so the filter estimates "
                                  "the gimbal's bias as for camera (gimbal_bias_sigma_deg); "
                                  "leave it off for a camera that ranges with a laser")
    target_sysid: int = _setting(200, "", _in(1, 255, lo_open=False), "must be in 1..255",
                                 "system id of a cooperative target")
    gnss_sigma_m: float = _setting(3.0, "m", _in(0.0, 1000.0), "must be in (0, 1000] m",
                                   "a cooperative target's GNSS position accuracy "
                                   "(GLOBAL_POSITION_INT states none)")
    gnss_sigma_velocity_m_s: float = _setting(0.3, "m/s", _in(0.0, 100.0),
                                              "must be in (0, 100] m/s",
                                              "its GNSS velocity accuracy")
    gnss_error_tau_s: float = _setting(60.0, "s", _in(0.0, 3600.0, lo_open=False),
                                       "must be in [0, 3600] s",
                                       "time constant of its GNSS position error, which the "
                                       "filter estimates as two Gauss-Markov states (0: "
                                       "it does not, and takes gnss_sigma_m as white)")
    gnss_white_sigma_m: float = _setting(1.0, "m", _in(0.0, 1000.0),
                                         "must be in (0, 1000] m",
                                         "the white part of gnss_sigma_m, what each fix "
                                         "states beside those states")
    point_camera: bool = _setting(True, "", None, "",
                                  "while tracking, point the camera at the estimate "
                                  "(DO_SET_ROI_LOCATION to the autopilot; DO_SET_ROI_NONE "
                                  "when tracking ends)")
    roi_rate_hz: float = _setting(1.0, "Hz", _in(0.0, 20.0), "must be in (0, 20] Hz",
                                  "how often the region of interest is re-sent")


@dataclass(frozen=True, slots=True)
class Settings:
    vehicle: VehicleSettings = field(default_factory=VehicleSettings)
    origin: OriginSettings = field(default_factory=OriginSettings)
    tracking: TrackingSettings = field(default_factory=TrackingSettings)
    limits: LimitSettings = field(default_factory=LimitSettings)
    command: CommandSettings = field(default_factory=CommandSettings)
    engage: EngageSettings = field(default_factory=EngageSettings)
    record: RecordSettings = field(default_factory=RecordSettings)
    status: StatusSettings = field(default_factory=StatusSettings)
    log: LogSettings = field(default_factory=LogSettings)
    swarm: SwarmSettings = field(default_factory=SwarmSettings)
    realtime: RealtimeSettings = field(default_factory=RealtimeSettings)
    live: LiveSettings = field(default_factory=LiveSettings)
    sensor: SensorSettings = field(default_factory=SensorSettings)

    @property
    def guidance(self) -> GuidanceName:
        """The law flown: ``tracking.guidance``, with "auto" resolved (MCG alone,
        ICLGL in a swarm)."""
        g = self.tracking.guidance
        if g == "auto":
            return "iclgl" if self.swarm.enabled else "mcg"
        return g

    def __post_init__(self) -> None:
        if self.tracking.lost_time_s <= self.tracking.coast_time_s:
            raise SettingsError(
                f"tracking.lost_time_s = {self.tracking.lost_time_s}: must be greater than "
                f"tracking.coast_time_s = {self.tracking.coast_time_s}")
        if self.vehicle.personality == "ardupilot" and self.command.mode == "body_rate":
            raise SettingsError(
                "command.mode = 'body_rate': refused for personality 'ardupilot' because "
                "ArduPlane ignores SET_ATTITUDE_TARGET body rates (it uses roll/pitch/yaw "
                "from the quaternion only); use 'attitude'")
        if self.origin.source == "fixed" and (math.isnan(self.origin.lat_deg)
                                              or math.isnan(self.origin.lon_deg)):
            raise SettingsError("origin.lat_deg/lon_deg: required when origin.source = 'fixed'")
        if not self.tracking.iclgl_eps * self.tracking.iclgl_k > 1.0:
            raise SettingsError(
                f"tracking.iclgl_eps * tracking.iclgl_k = "
                f"{self.tracking.iclgl_eps * self.tracking.iclgl_k:g}: must be > 1 "
                "(the stability proof of the paper, Lemma 1)")
        sw = self.swarm
        c = self.command
        if not c.thrust_min < c.thrust_max:
            raise SettingsError(f"command.thrust_min = {c.thrust_min:g}: must be below "
                                f"command.thrust_max = {c.thrust_max:g}")
        if (sw.enabled and sw.law == "improved" and self.vehicle.personality == "px4"
                and c.thrust >= 0.0):
            raise SettingsError(
                f"command.thrust = {c.thrust:g}: refused with swarm.law = 'improved' and "
                "personality 'px4' because the law flies airspeed, which on PX4 (OFFBOARD "
                "attitude control ignores DO_CHANGE_SPEED) only the companion's thrust loop "
                "can fly; leave command.thrust = -1")
        if self.vehicle.signing_passphrase and self.vehicle.signing_passphrase_file:
            raise SettingsError("vehicle.signing_passphrase and vehicle.signing_passphrase_file: "
                                "set one, not both")
        if sw.password and sw.password_file:
            raise SettingsError("swarm.password and swarm.password_file: set one, not both")
        if bool(sw.tls_cert_file) != bool(sw.tls_key_file):
            raise SettingsError("swarm.tls_cert_file and swarm.tls_key_file go together")
        if not sw.airspeed_min_m_s <= sw.nominal_airspeed_m_s <= sw.airspeed_max_m_s:
            raise SettingsError(
                f"swarm.nominal_airspeed_m_s = {sw.nominal_airspeed_m_s:g}: must be within "
                f"[swarm.airspeed_min_m_s, swarm.airspeed_max_m_s] = "
                f"[{sw.airspeed_min_m_s:g}, {sw.airspeed_max_m_s:g}]")


SECTIONS: dict[str, type] = {
    "vehicle": VehicleSettings, "origin": OriginSettings, "tracking": TrackingSettings,
    "limits": LimitSettings, "command": CommandSettings, "engage": EngageSettings,
    "record": RecordSettings, "status": StatusSettings, "log": LogSettings,
    "swarm": SwarmSettings, "realtime": RealtimeSettings, "live": LiveSettings,
    "sensor": SensorSettings,
}


def _coerce(section: str, key: str, value: Any, expected: type, unit: str) -> Any:
    name = f"{section}.{key}"
    unit_txt = f" ({unit})" if unit and unit != "1" else ""
    if expected is bool:
        if not isinstance(value, bool):
            raise SettingsError(f"{name} = {value!r}: expected true or false")
        return value
    if expected is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SettingsError(f"{name} = {value!r}: expected an integer{unit_txt}")
        return value
    if expected is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SettingsError(f"{name} = {value!r}: expected a number{unit_txt}")
        return float(value)
    if not isinstance(value, str):
        raise SettingsError(f"{name} = {value!r}: expected a string")
    if get_origin(expected) is Literal and value not in get_args(expected):
        words = ", ".join(repr(w) for w in get_args(expected))
        raise SettingsError(f"{name} = {value!r}: must be one of {words}")
    return value


def _section(name: str, cls: type, values: Mapping[str, Any]) -> Any:
    hints = get_type_hints(cls)
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise SettingsError(f"{name}.{unknown[0]}: unknown setting; known in [{name}]: "
                            f"{', '.join(known)}")
    kwargs: dict[str, Any] = {}
    for key, f in known.items():
        value = values.get(key, f.default)
        if key in values:
            value = _coerce(name, key, value, hints[key], f.metadata["unit"])
        check = f.metadata["check"]
        if check is not None and not check(value):
            raise SettingsError(f"{name}.{key} = {value!r}: {f.metadata['why']}")
        kwargs[key] = value
    return cls(**kwargs)


def settings_from_dict(data: Mapping[str, Any]) -> Settings:
    """Settings from a parsed TOML document (sections as tables)."""
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise SettingsError(f"[{unknown[0]}]: unknown section; known: {', '.join(SECTIONS)}")
    parts: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        values = data.get(name, {})
        if not isinstance(values, Mapping):
            raise SettingsError(f"[{name}]: expected a table of settings")
        parts[name] = _section(name, cls, values)
    return Settings(**parts)


def load_settings(path: Path | str) -> Settings:
    """Read and validate a TOML settings file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise SettingsError(f"{p}: cannot read the settings file ({exc.strerror})") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SettingsError(f"{p}: not valid TOML ({exc})") from exc
    return settings_from_dict(data)


def with_overrides(settings: Settings, **sections: Mapping[str, Any]) -> Settings:
    """A copy with some settings replaced, validated like a file (for the CLI and tests)."""
    data: dict[str, dict[str, Any]] = {}
    for f in fields(Settings):
        sec = getattr(settings, f.name)
        data[f.name] = {g.name: getattr(sec, g.name) for g in fields(sec)}
    for name, values in sections.items():
        if name not in data:
            raise SettingsError(f"[{name}]: unknown section")
        data[name].update(values)
    return settings_from_dict(data)


def describe() -> list[tuple[str, Any, str, str]]:
    """(dotted name, default, unit, doc) of every setting, for docs and --help."""
    out: list[tuple[str, Any, str, str]] = []
    for name, cls in SECTIONS.items():
        for f in fields(cls):
            out.append((f"{name}.{f.name}", f.default, f.metadata["unit"], f.metadata["doc"]))
    return out


__all__ = ["Settings", "SettingsError", "describe", "load_settings", "replace",
           "settings_from_dict", "with_overrides"]


def signing_passphrase(v: VehicleSettings) -> str:
    """The link's signing passphrase: ``signing_passphrase``, or the first line of
    ``signing_passphrase_file`` (read when the link opens); "" when signing is off.

    Raises :class:`SettingsError` when the file cannot be read or its first line is empty.
    """
    if not v.signing_passphrase_file:
        return v.signing_passphrase
    try:
        text = Path(v.signing_passphrase_file).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise SettingsError(f"vehicle.signing_passphrase_file = {v.signing_passphrase_file!r}: "
                            f"{exc}") from exc
    first = text[0].strip() if text else ""
    if not first:
        raise SettingsError(f"vehicle.signing_passphrase_file = {v.signing_passphrase_file!r}: "
                            "the first line is empty")
    return first
