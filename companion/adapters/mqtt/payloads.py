"""Versioned swarm payloads on MQTT: encoding, and validation that says why.

Topics (``PREFIX`` = ``companion/v1/<swarm_id>``):

- ``PREFIX/<uav_id>/state``: :class:`PeerState`, published by each companion at
  its tracking rate (QoS 0, not retained: stale state must not be replayed).
- ``PREFIX/<uav_id>/status``: ``{"schema": "companion.status", "version": 1,
  "uav_id": ..., "online": bool}``, retained; the broker publishes the
  ``online: false`` copy as the client's last will when it vanishes.
- ``PREFIX/<uav_id>/detections``: :class:`DetectionPayload`, the TARGET_RELATIVE
  fields of the MAVLink path, from a perception pipeline on that companion.

Times in payloads (``stamp_s``, ``t_s``) are seconds on the *sender's* clock
(its monotonic clock in flight, the simulated clock in the emulator); a
receiver maps them onto its own clock with a per-peer offset estimate, since
aircraft clocks differ and need not even share an epoch.
Positions are geodetic (degrees, metres above the WGS-84 ellipsoid) because
peers do not share a local origin; covariances are in the local NED tangent
plane at the point they describe (m, rad, m/s).

Every decoder raises :class:`PayloadError` with a short machine-readable
``reason`` (counted by the bus) and a human message.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

MAX_PAYLOAD_BYTES = 8192
STATE_SCHEMA = "companion.peer_state"
STATUS_SCHEMA = "companion.status"
DETECTION_SCHEMA = "companion.detection"
SUPPORTED_VERSION = 1


class PayloadError(ValueError):
    """A payload was refused; ``reason`` is a stable short code for counters."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


def topic_prefix(swarm_id: str) -> str:
    _check_id("swarm_id", swarm_id)
    return f"companion/v1/{swarm_id}"


def _check_id(name: str, value: str) -> None:
    if not value or any(c in value for c in "/+#\0") or len(value) > 64:
        raise PayloadError("bad_id", f"{name} {value!r} must be 1-64 chars without / + # NUL")


@dataclass(frozen=True, slots=True)
class TargetEstimatePayload:
    """A peer's target estimate: geodetic position, heading, speed, turn rate."""

    t_s: float
    lat_deg: float
    lon_deg: float
    heading_rad: float
    speed_m_s: float
    covariance: tuple[float, ...]  # 4x4 row-major over (north_m, east_m, heading_rad, speed_m_s)
    turn_rate_rad_s: float
    turn_rate_var: float


@dataclass(frozen=True, slots=True)
class PeerState:
    """What each companion tells the others, version 1."""

    uav_id: str
    sysid: int  # MAVLink system id, unique in the swarm: the coordination laws order by it
    seq: int
    stamp_s: float
    phase_rad: float  # bearing of the UAV seen from its target estimate
    phase_rate_rad_s: float
    radius_m: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    groundspeed_m_s: float
    airspeed_m_s: float
    orbit_ccw: bool
    tracking: bool
    estimate: TargetEstimatePayload | None
    # Ground velocity (NED, m/s), for the peers' predictive separation avoidance.
    # Optional in version 1: absent (NaN) in payloads from older companions.
    vel_north_m_s: float = math.nan
    vel_east_m_s: float = math.nan


@dataclass(frozen=True, slots=True)
class DetectionPayload:
    """A target detection relative to the publishing aircraft (TARGET_RELATIVE fields).

    ``x_m, y_m, z_m`` in LOCAL_OFFSET_NED; ``pos_std_m`` = (range, cross-range,
    down) standard deviations, as on the MAVLink path.
    """

    uav_id: str
    stamp_s: float
    target_id: int
    x_m: float
    y_m: float
    z_m: float
    pos_std_m: tuple[float, float, float]


def _num(obj: dict[str, Any], key: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if key not in obj:
        raise PayloadError("missing_field", f"{key} is missing")
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PayloadError("bad_type", f"{key} must be a number, got {type(value).__name__}")
    f = float(value)
    if not math.isfinite(f):
        raise PayloadError("non_finite", f"{key} is not finite")
    if not lo <= f <= hi:
        raise PayloadError("out_of_range", f"{key}={f} outside [{lo}, {hi}]")
    return f


def _bool(obj: dict[str, Any], key: str) -> bool:
    value = obj.get(key)
    if not isinstance(value, bool):
        raise PayloadError("bad_type", f"{key} must be a boolean")
    return value


def _str_id(obj: dict[str, Any], key: str) -> str:
    value = obj.get(key)
    if not isinstance(value, str):
        raise PayloadError("bad_type", f"{key} must be a string")
    _check_id(key, value)
    return value


def _load(data: bytes, schema: str) -> dict[str, Any]:
    if len(data) > MAX_PAYLOAD_BYTES:
        raise PayloadError("too_large", f"{len(data)} bytes > {MAX_PAYLOAD_BYTES}")
    try:
        obj = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PayloadError("bad_json", str(exc)) from None
    if not isinstance(obj, dict):
        raise PayloadError("bad_json", "payload must be a JSON object")
    if obj.get("schema") != schema:
        raise PayloadError("wrong_schema", f"schema {obj.get('schema')!r}, expected {schema!r}")
    if obj.get("version") != SUPPORTED_VERSION:
        raise PayloadError("unsupported_version", f"version {obj.get('version')!r}")
    return obj


def _covariance(values: Any, size: int) -> tuple[float, ...]:
    if not isinstance(values, list) or len(values) != size * size:
        raise PayloadError("bad_covariance", f"covariance must be a list of {size * size} numbers")
    out: list[float] = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise PayloadError("bad_covariance", "covariance entries must be finite numbers")
        out.append(float(v))
    for i in range(size):
        if out[i * size + i] < 0.0:
            raise PayloadError("bad_covariance", "negative variance")
        for j in range(i):
            a, b = out[i * size + j], out[j * size + i]
            if abs(a - b) > 1e-6 * max(1.0, abs(a), abs(b)):
                raise PayloadError("bad_covariance", "covariance is not symmetric")
    return tuple(out)


def encode_state(state: PeerState) -> bytes:
    est = state.estimate
    obj: dict[str, Any] = {
        "schema": STATE_SCHEMA,
        "version": SUPPORTED_VERSION,
        "uav_id": state.uav_id,
        "sysid": state.sysid,
        "seq": state.seq,
        "stamp_s": state.stamp_s,
        "phase_rad": state.phase_rad,
        "phase_rate_rad_s": state.phase_rate_rad_s,
        "radius_m": state.radius_m,
        "lat_deg": state.lat_deg,
        "lon_deg": state.lon_deg,
        "alt_m": state.alt_m,
        "groundspeed_m_s": state.groundspeed_m_s,
        "airspeed_m_s": state.airspeed_m_s,
        "orbit_ccw": state.orbit_ccw,
        "tracking": state.tracking,
        **({"vel_north_m_s": state.vel_north_m_s, "vel_east_m_s": state.vel_east_m_s}
           if math.isfinite(state.vel_north_m_s) and math.isfinite(state.vel_east_m_s) else {}),
        "estimate": None
        if est is None
        else {
            "t_s": est.t_s,
            "lat_deg": est.lat_deg,
            "lon_deg": est.lon_deg,
            "heading_rad": est.heading_rad,
            "speed_m_s": est.speed_m_s,
            "covariance": list(est.covariance),
            "turn_rate_rad_s": est.turn_rate_rad_s,
            "turn_rate_var": est.turn_rate_var,
        },
    }
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()


def decode_state(data: bytes, topic_uav_id: str | None = None) -> PeerState:
    """Decode and validate a state payload; ``topic_uav_id`` must match its sender."""
    obj = _load(data, STATE_SCHEMA)
    uav_id = _str_id(obj, "uav_id")
    if topic_uav_id is not None and uav_id != topic_uav_id:
        raise PayloadError("id_mismatch", f"payload uav_id {uav_id!r} on topic of {topic_uav_id!r}")
    seq = obj.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise PayloadError("bad_type", "seq must be a non-negative integer")
    sysid = obj.get("sysid")
    if isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255:
        raise PayloadError("bad_type", "sysid must be an integer in 1..255")
    est_obj = obj.get("estimate")
    estimate: TargetEstimatePayload | None = None
    if est_obj is not None:
        if not isinstance(est_obj, dict):
            raise PayloadError("bad_type", "estimate must be an object or null")
        estimate = TargetEstimatePayload(
            t_s=_num(est_obj, "t_s"),
            lat_deg=_num(est_obj, "lat_deg", -90.0, 90.0),
            lon_deg=_num(est_obj, "lon_deg", -180.0, 180.0),
            heading_rad=_num(est_obj, "heading_rad", -4.0, 4.0),
            speed_m_s=_num(est_obj, "speed_m_s", 0.0, 100.0),
            covariance=_covariance(est_obj.get("covariance"), 4),
            turn_rate_rad_s=_num(est_obj, "turn_rate_rad_s", -2.0, 2.0),
            turn_rate_var=_num(est_obj, "turn_rate_var", 0.0),
        )
    return PeerState(
        uav_id=uav_id,
        sysid=sysid,
        seq=seq,
        stamp_s=_num(obj, "stamp_s"),
        phase_rad=_num(obj, "phase_rad", -4.0, 7.0),
        phase_rate_rad_s=_num(obj, "phase_rate_rad_s", -10.0, 10.0),
        radius_m=_num(obj, "radius_m", 1.0, 100_000.0),
        lat_deg=_num(obj, "lat_deg", -90.0, 90.0),
        lon_deg=_num(obj, "lon_deg", -180.0, 180.0),
        alt_m=_num(obj, "alt_m", -1000.0, 50_000.0),
        groundspeed_m_s=_num(obj, "groundspeed_m_s", 0.0, 200.0),
        airspeed_m_s=_num(obj, "airspeed_m_s", 0.0, 200.0),
        orbit_ccw=_bool(obj, "orbit_ccw"),
        tracking=_bool(obj, "tracking"),
        estimate=estimate,
        vel_north_m_s=(_num(obj, "vel_north_m_s", -200.0, 200.0) if "vel_north_m_s" in obj
                       else math.nan),
        vel_east_m_s=(_num(obj, "vel_east_m_s", -200.0, 200.0) if "vel_east_m_s" in obj
                      else math.nan),
    )


def encode_status(uav_id: str, online: bool) -> bytes:
    _check_id("uav_id", uav_id)
    obj = {"schema": STATUS_SCHEMA, "version": SUPPORTED_VERSION, "uav_id": uav_id,
           "online": online}
    return json.dumps(obj, separators=(",", ":")).encode()


def decode_status(data: bytes, topic_uav_id: str | None = None) -> tuple[str, bool]:
    obj = _load(data, STATUS_SCHEMA)
    uav_id = _str_id(obj, "uav_id")
    if topic_uav_id is not None and uav_id != topic_uav_id:
        raise PayloadError("id_mismatch", f"payload uav_id {uav_id!r} on topic of {topic_uav_id!r}")
    return uav_id, _bool(obj, "online")


def encode_detection(det: DetectionPayload) -> bytes:
    obj = {
        "schema": DETECTION_SCHEMA,
        "version": SUPPORTED_VERSION,
        "uav_id": det.uav_id,
        "stamp_s": det.stamp_s,
        "target_id": det.target_id,
        "x_m": det.x_m,
        "y_m": det.y_m,
        "z_m": det.z_m,
        "pos_std_m": list(det.pos_std_m),
    }
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()


def decode_detection(data: bytes, topic_uav_id: str | None = None) -> DetectionPayload:
    obj = _load(data, DETECTION_SCHEMA)
    uav_id = _str_id(obj, "uav_id")
    if topic_uav_id is not None and uav_id != topic_uav_id:
        raise PayloadError("id_mismatch", f"payload uav_id {uav_id!r} on topic of {topic_uav_id!r}")
    target_id = obj.get("target_id")
    if isinstance(target_id, bool) or not isinstance(target_id, int) or not 0 <= target_id <= 255:
        raise PayloadError("bad_type", "target_id must be an integer in [0, 255]")
    std = obj.get("pos_std_m")
    if not isinstance(std, list) or len(std) != 3:
        raise PayloadError("bad_type", "pos_std_m must be a list of 3 numbers")
    std_obj = {f"pos_std_m[{i}]": v for i, v in enumerate(std)}
    pos_std = tuple(_num(std_obj, k, 0.0, 1e5) for k in std_obj)
    if pos_std[0] <= 0.0 or pos_std[1] <= 0.0:
        raise PayloadError("out_of_range", "range and cross-range sigmas must be > 0")
    return DetectionPayload(
        uav_id=uav_id,
        stamp_s=_num(obj, "stamp_s"),
        target_id=target_id,
        x_m=_num(obj, "x_m", -1e6, 1e6),
        y_m=_num(obj, "y_m", -1e6, 1e6),
        z_m=_num(obj, "z_m", -1e6, 1e6),
        pos_std_m=(pos_std[0], pos_std[1], pos_std[2]),
    )
