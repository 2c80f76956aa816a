"""The truth log: JSON Lines of vehicle and target states, detections and events.

One JSON object per line, each with ``kind`` and simulated ``t_s``:

- ``header`` (first line): ``scenario``, ``personality``, ``dynamics``, ``origin``
  (``lat_deg``, ``lon_deg``, ``alt_m``), ``epoch_s`` (UNIX time of t_s = 0),
  ``format`` (1);
- ``state`` (at the truth rate): ``target`` {north_m, east_m, heading_rad,
  speed_m_s, turn_rate_rad_s} and ``vehicles`` [{sysid, north_m, east_m, alt_m,
  lat_deg, lon_deg, alt_amsl_m, heading_rad, course_rad, airspeed_m_s,
  groundspeed_m_s, roll_rad, pitch_rad, climb_rate_m_s, mode, armed}, and with
  the 6-DOF aircraft (``dynamics = "jsbsim"``) also yaw_rad and the actual
  aileron_rad, elevator_rad, rudder_rad and throttle (0..1)];
- ``detection``: sysid, range_m, bearing_rad, sigma_range_m, sigma_bearing_rad,
  observer_north_m, observer_east_m (what went out as TARGET_RELATIVE);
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
from sim_bridge.world.sensor import SensorDetection
from sim_bridge.world.target import TargetTruth


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no inf/nan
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


def event_record(sysid: int, event: Event) -> dict[str, Any]:
    return {"kind": "event", "t_s": event.t_s, "sysid": sysid, "event": event.kind,
            "detail": event.detail}


def read_truth(path: str | Path) -> list[dict[str, Any]]:
    """All records of a truth log (for tests and evaluation)."""
    with Path(path).open(encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]
