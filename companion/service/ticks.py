"""The flight record's per-tick and per-detection lines (``ticks.jsonl``).

Pure builders: what the loop decided and saw at one tick, or what became of
one detection, as the JSON object the recorder writes. Times are on the
service clock; positions in the local NED frame (m), angles in radians.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.adapters.mavlink.tracker import WindEstimate
from companion.core.types import (
    Detection,
    GnssFix,
    GuidanceCommand,
    LineOfSight,
    Measurement,
    PositionFix,
    TargetEstimate,
    VehicleState,
)
from companion.service.supervisor import Decision


def _sigma_pos_m(est: TargetEstimate) -> float:
    cov = np.asarray(est.covariance)
    return math.sqrt(max(float(cov[0, 0] + cov[1, 1]), 0.0))


def tick_record(t_s: float, decision: Decision, mode: str, det_age_s: float,
                vs: VehicleState | None, est: TargetEstimate | None,
                fused: TargetEstimate | None, wind: WindEstimate | None, accel_m_s2: float,
                cmd: GuidanceCommand | None, bank_limit_rad: float, sent: bool,
                radius_m: float) -> dict[str, Any]:
    """One tick: supervisor state, own state, estimates, wind, demand and command."""
    rec: dict[str, Any] = {"kind": "tick", "t_s": t_s, "state": decision.state.value,
                           "reason": decision.reason, "sent": sent, "mode": mode,
                           "det_age_s": det_age_s}
    if vs is not None:
        rec["own"] = {"north_m": vs.north_m, "east_m": vs.east_m, "alt_m": vs.alt_m,
                      "course_rad": vs.course_rad, "groundspeed_m_s": vs.groundspeed_m_s,
                      "roll_rad": vs.roll_rad}
    if est is not None:
        rec["est"] = {"north_m": est.north_m, "east_m": est.east_m,
                      "heading_rad": est.heading_rad, "speed_m_s": est.speed_m_s,
                      "turn_rate_rad_s": est.turn_rate_rad_s, "sigma_pos_m": _sigma_pos_m(est)}
        if vs is not None:
            r = math.hypot(vs.north_m - est.north_m, vs.east_m - est.east_m)
            rec["range_m"] = r
            rec["radial_error_m"] = r - radius_m
    if fused is not None:
        rec["fused_est"] = {"north_m": fused.north_m, "east_m": fused.east_m,
                            "heading_rad": fused.heading_rad, "speed_m_s": fused.speed_m_s}
    if wind is not None:
        rec["wind"] = {"north_m_s": wind.north_m_s, "east_m_s": wind.east_m_s,
                       "source": wind.source}
    rec["accel_m_s2"] = accel_m_s2
    if cmd is not None:
        rec["bank_cmd_rad"] = cmd.bank_rad
        rec["turn_rate_cmd_rad_s"] = cmd.turn_rate_rad_s
    rec["bank_limit_rad"] = bank_limit_rad
    return rec


def detection_record(t_s: float, det: Measurement | None, outcome: str,
                     nis: float = math.nan) -> dict[str, Any]:
    """What became of one detection: accepted, initiating, or the reason it was refused.

    Its fields by kind: range_m, bearing_rad, observer_ne_m (range-bearing);
    azimuth_rad, depression_rad, camera_ne_m, camera_height_m (a camera's line of
    sight, ``measurement: "line_of_sight"``); north_m, east_m (a geolocation,
    ``"position"``) and vel_ne_m_s (a cooperative target's GNSS, ``"gnss"``).
    """
    rec: dict[str, Any] = {"kind": "detection", "t_s": t_s, "outcome": outcome, "nis": nis}
    if isinstance(det, Detection):
        rec.update(range_m=det.range_m, bearing_rad=det.bearing_rad,
                   observer_ne_m=[det.observer_north_m, det.observer_east_m])
    elif isinstance(det, LineOfSight):
        rec.update(measurement="line_of_sight", azimuth_rad=det.azimuth_rad,
                   depression_rad=det.depression_rad,
                   camera_ne_m=[det.camera_north_m, det.camera_east_m],
                   camera_height_m=det.camera_height_m)
    elif isinstance(det, PositionFix):
        rec.update(measurement="position", north_m=det.north_m, east_m=det.east_m)
    elif isinstance(det, GnssFix):
        rec.update(measurement="gnss", north_m=det.north_m, east_m=det.east_m,
                   vel_ne_m_s=[det.vel_north_m_s, det.vel_east_m_s])
    return rec
