"""TARGET_RELATIVE (511) from the sensor component into core ``Detection`` values.

The sensor reports the target in ``TARGET_OBS_FRAME_LOCAL_OFFSET_NED`` (a NED
offset from the aircraft): ``x = r cos(phi)``, ``y = r sin(phi)`` with ``r`` the
horizontal range and ``phi`` the NED bearing, and ``pos_std = (sigma_range_m,
sigma_bearing_rad * r, sigma_down_m)`` (range, cross-range, down). So
``range_m = hypot(x, y)``, ``bearing_rad = atan2(y, x)`` and
``sigma_bearing_rad = pos_std[1] / range_m`` (paper eq. 4-5's measurement).

``timestamp`` is the detection's UNIX time in microseconds, a clock the service
does not share. :class:`StampMapper` maps it onto the service clock with the
minimum, over a sliding window, of ``arrival - stamp`` (the least-delayed
sample bounds the offset best); with no usable stamp the arrival time is used.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from companion.core.timesync import StampMapper
from companion.core.types import Detection
from tracking_dialect import mavlink

SENSOR_COMPID = mavlink.MAV_COMP_ID_CAMERA  # 100


@dataclass(frozen=True, slots=True)
class Rejected:
    """Why a TARGET_RELATIVE did not become a detection."""

    reason: str


ObserverAt = Callable[[float], "tuple[float, float] | None"]


class DetectionDecoder:
    """TARGET_RELATIVE -> Detection for one vehicle's sensor (sysid, sensor compid).

    ``observer_at(t_s)`` gives own (north_m, east_m) at a time (the vehicle
    tracker's ``position_at``). Stale detections (older than ``max_age_s`` on
    arrival) and out-of-order ones are rejected with a reason and counted.
    """

    def __init__(self, sysid: int, observer_at: ObserverAt, sensor_compid: int = SENSOR_COMPID,
                 max_age_s: float = 1.0, min_range_m: float = 1.0) -> None:
        if not max_age_s > 0.0:
            raise ValueError("max_age_s must be > 0")
        self.sysid = sysid
        self.sensor_compid = sensor_compid
        self.observer_at = observer_at
        self.max_age_s = max_age_s
        self.min_range_m = min_range_m
        self.mapper = StampMapper()
        self.last_t_s = -math.inf
        self.accepted = 0
        self.rejected: dict[str, int] = {}

    def is_detection(self, msg: Any) -> bool:
        return bool(msg.get_type() == "TARGET_RELATIVE" and msg.get_srcSystem() == self.sysid
                    and msg.get_srcComponent() == self.sensor_compid)

    def decode(self, msg: Any, arrival_s: float) -> Detection | Rejected:
        result = self._decode(msg, arrival_s)
        if isinstance(result, Rejected):
            self.rejected[result.reason] = self.rejected.get(result.reason, 0) + 1
        else:
            self.accepted += 1
            self.last_t_s = result.t_s
        return result

    def _decode(self, msg: Any, arrival_s: float) -> Detection | Rejected:
        if msg.frame != mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED:
            return Rejected("frame")
        x, y = float(msg.x), float(msg.y)
        sr, sx = float(msg.pos_std[0]), float(msg.pos_std[1])
        if not all(math.isfinite(v) for v in (x, y, sr, sx)):
            return Rejected("non_finite")
        r = math.hypot(x, y)
        if r < self.min_range_m:
            return Rejected("too_close")  # bearing is singular at overflight
        if not (sr > 0.0 and sx > 0.0):
            return Rejected("bad_std")
        t_s = (self.mapper.map(msg.timestamp * 1e-6, arrival_s) if msg.timestamp > 0
               else arrival_s)
        if arrival_s - t_s > self.max_age_s:
            return Rejected("stale")
        if t_s <= self.last_t_s:
            return Rejected("out_of_order")
        observer = self.observer_at(t_s)
        if observer is None:
            return Rejected("no_own_position")
        return Detection(t_s=t_s, range_m=r, bearing_rad=math.atan2(y, x), sigma_range_m=sr,
                         sigma_bearing_rad=sx / r, observer_north_m=observer[0],
                         observer_east_m=observer[1], sensor_id=int(msg.id))
