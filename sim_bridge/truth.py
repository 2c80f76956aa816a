"""The truth log: JSON Lines of vehicle and target states, detections and events.

One JSON object per line, each with ``kind`` and simulated ``t_s``:

- ``header`` (first line): ``scenario``, ``personality``, ``dynamics``, ``origin``
  (``lat_deg``, ``lon_deg``, ``alt_m``), ``epoch_s`` (UNIX time of t_s = 0),
  ``format`` (1), ``sensor`` (the sensor kind) and with a cooperative target
  ``target_sysid``;
- ``state`` (at the truth rate): ``target`` {north_m, east_m, heading_rad,
  speed_m_s, turn_rate_rad_s} and ``vehicles`` [{sysid, north_m, east_m, alt_m,
  lat_deg, lon_deg, alt_amsl_m, heading_rad, course_rad, airspeed_m_s,
  groundspeed_m_s, roll_rad, pitch_rad, climb_rate_m_s, mode, armed}, and with
  the 6-DOF aircraft (``dynamics = "jsbsim"``) also yaw_rad and the actual
  aileron_rad, elevator_rad, rudder_rad and throttle (0..1)];
- ``detection``: sysid, range_m, bearing_rad, sigma_range_m, sigma_bearing_rad,
  observer_north_m, observer_east_m (what went out as TARGET_RELATIVE);
- ``camera_frame`` (sensor kinds camera and geo; one per tracker frame, ``t_s``
  its send time): sysid, image_t_s (= t_s - latency), status (0 IDLE, 1
  ACTIVE, 8 COASTING, as sent), point_u/point_v (as sent; null when NaN),
  in_image (the true point inside the image, whatever the range limit and
  dropouts), true_u/true_v (the noise-free image point; null when behind the
  camera), true_azimuth_rad/true_depression_rad (of the target from the camera,
  NED), slant_range_m, camera_north_m/camera_east_m/camera_alt_m,
  vehicle_yaw_rad, gimbal_true and gimbal_reported {roll_rad, pitch_rad,
  yaw_rad} (the attitude the image was made with, and the camera's own estimate
  of it at the image time; yaw relative to the vehicle's), target_north_m,
  target_east_m, and with geo ``geo`` {north_m, east_m, lat_deg, lon_deg,
  alt_amsl_m, h_acc_m, dist_m} (null when not sent). Everything at the image
  time (interpolated between physics ticks);
- ``gimbal`` (one per GIMBAL_DEVICE_ATTITUDE_STATUS): sysid, true and
  reported {roll_rad, pitch_rad, yaw_rad}, vehicle_yaw_rad, vehicle_yaw_rate_rad_s;
- ``cooperative`` (one per position message of the cooperative target): sysid
  (the target's), message, true_north_m, true_east_m, true_alt_m,
  true_vel_north_m_s, true_vel_east_m_s, north_m, east_m, alt_m,
  vel_north_m_s, vel_east_m_s, vel_down_m_s (what was sent, before the
  rounding to MAVLink units);
- ``event``: sysid, event (mode | failsafe | guided_timeout | ...), detail.

Frame: local NED about the origin (= home); radians; altitude above the origin.
The ``*_record`` functions build the records; :class:`TruthLog` writes them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

from sim_bridge.autopilot.core import Event
from sim_bridge.fleet import EmulatedVehicle
from sim_bridge.scenario import Scenario
from sim_bridge.world.camera import CameraFrame, GimbalAngles, GimbalReport
from sim_bridge.world.cooperative import GnssFix
from sim_bridge.world.sensor import SensorDetection
from sim_bridge.world.target import TargetTruth


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no inf/nan
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


class TruthLog:
    """Writes the JSONL truth log (or nothing, with ``path=None``)."""

    def __init__(self, path: str | Path | None) -> None:
        self._f: IO[str] | None = None
        if path is not None:
            p = Path(path)
            p.parent.mkdir(parents=True, exist_ok=True)
            self._f = p.open("w", encoding="utf-8")
        self.records = 0

    @property
    def enabled(self) -> bool:
        return self._f is not None

    def write(self, record: dict[str, Any]) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps({k: _clean(v) for k, v in record.items()},
                                 separators=(",", ":")) + "\n")
        self.records += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def header_record(scenario: Scenario, personality: str, epoch_s: float,
                  vehicles: int, dynamics: str = "kinematic") -> dict[str, Any]:
    origin = scenario.origin
    return {
        "kind": "header", "t_s": 0.0, "format": 1, "scenario": scenario.name,
        "personality": personality, "dynamics": dynamics, "epoch_s": epoch_s,
        "origin": {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m},
        "vehicles": vehicles, "target_id": scenario.target.target_id,
        "sensor": scenario.sensor.kind,
        **({"target_sysid": scenario.sensor.coop_sysid}
           if scenario.sensor.kind == "cooperative" else {}),
    }


def state_record(t_s: float, target: TargetTruth,
                 vehicles: Iterable[EmulatedVehicle]) -> dict[str, Any]:
    return {
        "kind": "state", "t_s": t_s,
        "target": {"north_m": target.north_m, "east_m": target.east_m,
                   "heading_rad": target.heading_rad, "speed_m_s": target.speed_m_s,
                   "turn_rate_rad_s": target.turn_rate_rad_s},
        "vehicles": [_vehicle_state(handle) for handle in vehicles]}


def _vehicle_state(handle: EmulatedVehicle) -> dict[str, Any]:
    s = handle.sim.state
    lat, lon, alt = handle.sim.telemetry.geodetic(s)
    record = {
        "sysid": handle.sysid, "north_m": s.north_m, "east_m": s.east_m,
        "alt_m": s.alt_m, "lat_deg": lat, "lon_deg": lon, "alt_amsl_m": alt,
        "heading_rad": s.heading_rad, "course_rad": s.course_rad,
        "airspeed_m_s": s.airspeed_m_s, "groundspeed_m_s": s.groundspeed_m_s,
        "roll_rad": s.bank_rad, "pitch_rad": handle.sim.telemetry.pitch_rad(s),
        "climb_rate_m_s": s.climb_rate_m_s, "mode": handle.mode_name,
        "armed": handle.armed}
    surfaces = handle.sim.dynamics.surfaces
    if surfaces is not None:  # the 6-DOF aircraft: its yaw and control surfaces too
        record.update(yaw_rad=s.yaw_rad, aileron_rad=surfaces.aileron_rad,
                      elevator_rad=surfaces.elevator_rad, rudder_rad=surfaces.rudder_rad,
                      throttle=surfaces.throttle)
    return record


def detection_record(t_s: float, sysid: int, det: SensorDetection) -> dict[str, Any]:
    return {
        "kind": "detection", "t_s": t_s, "sysid": sysid,
        "range_m": det.range_m, "bearing_rad": det.bearing_rad,
        "sigma_range_m": det.sigma_range_m, "sigma_bearing_rad": det.sigma_bearing_rad,
        "observer_north_m": det.observer_north_m, "observer_east_m": det.observer_east_m}


def _angles(a: GimbalAngles) -> dict[str, float]:
    return {"roll_rad": a.roll_rad, "pitch_rad": a.pitch_rad, "yaw_rad": a.yaw_rad}


def camera_frame_record(sysid: int, frame: CameraFrame,
                        geo_geodetic: tuple[float, float, float] | None = None,
                        ) -> dict[str, Any]:
    """One tracker frame; ``geo_geodetic`` the (lat, lon, alt AMSL) sent for it, if any."""
    geo = None
    if frame.geo is not None and geo_geodetic is not None:
        lat, lon, alt = geo_geodetic
        geo = {"north_m": frame.geo.north_m, "east_m": frame.geo.east_m, "lat_deg": lat,
               "lon_deg": lon, "alt_amsl_m": alt, "h_acc_m": frame.geo.h_acc_m,
               "dist_m": frame.geo.dist_m}
    return {
        "kind": "camera_frame", "t_s": frame.t_s, "sysid": sysid, "image_t_s": frame.image_t_s,
        "status": int(frame.status), "point_u": frame.point_u, "point_v": frame.point_v,
        "in_image": frame.in_image, "true_u": frame.true_u, "true_v": frame.true_v,
        "true_azimuth_rad": frame.true_azimuth_rad,
        "true_depression_rad": frame.true_depression_rad, "slant_range_m": frame.slant_range_m,
        "camera_north_m": frame.camera_north_m, "camera_east_m": frame.camera_east_m,
        "camera_alt_m": frame.camera_alt_m, "vehicle_yaw_rad": frame.vehicle_yaw_rad,
        "gimbal_true": _angles(frame.gimbal_true),
        "gimbal_reported": _angles(frame.gimbal_reported),
        "target_north_m": frame.target_north_m, "target_east_m": frame.target_east_m,
        "geo": geo}


def gimbal_record(sysid: int, report: GimbalReport) -> dict[str, Any]:
    return {"kind": "gimbal", "t_s": report.t_s, "sysid": sysid,
            "true": _angles(report.true), "reported": _angles(report.reported),
            "vehicle_yaw_rad": report.vehicle_yaw_rad,
            "vehicle_yaw_rate_rad_s": report.vehicle_yaw_rate_rad_s}


def cooperative_record(sysid: int, message: str, fix: GnssFix) -> dict[str, Any]:
    return {
        "kind": "cooperative", "t_s": fix.t_s, "sysid": sysid, "message": message,
        "true_north_m": fix.true_north_m, "true_east_m": fix.true_east_m,
        "true_alt_m": fix.true_alt_m, "true_vel_north_m_s": fix.true_vel_north_m_s,
        "true_vel_east_m_s": fix.true_vel_east_m_s, "north_m": fix.north_m,
        "east_m": fix.east_m, "alt_m": fix.alt_m, "vel_north_m_s": fix.vel_north_m_s,
        "vel_east_m_s": fix.vel_east_m_s, "vel_down_m_s": fix.vel_down_m_s}


def event_record(sysid: int, event: Event) -> dict[str, Any]:
    return {"kind": "event", "t_s": event.t_s, "sysid": sysid, "event": event.kind,
            "detail": event.detail}


def read_truth(path: str | Path) -> list[dict[str, Any]]:
    """All records of a truth log (for tests and evaluation)."""
    with Path(path).open(encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]
