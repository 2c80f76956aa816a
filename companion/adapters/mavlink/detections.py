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
sample bounds the offset best), refusing samples that one forged or wrong
stamp from the future would otherwise capture it with (``stamp_outlier``: the
stamp maps more than half of ``max_age_s`` after a typical sample's arrival);
with no usable stamp the arrival time is used.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from companion.core.timesync import StampMapper
from companion.core.types import Detection
from tracking_dialect import mavlink

SENSOR_COMPID = mavlink.MAV_COMP_ID_CAMERA  # 100


HOSTILE_REASONS = frozenset({"stamp_outlier"})


@dataclass(frozen=True, slots=True)
class Rejected:
    """Why a TARGET_RELATIVE did not become a detection."""

    reason: str


ObserverAt = Callable[[float], "tuple[float, float] | None"]


class OffsetDetections:
    """A target seen as a horizontal NED offset from the aircraft -> ``Detection``.

    The one decoding of TARGET_RELATIVE's geometry, for every source that
    carries it (the MAVLink sensor, the swarm's ``detections`` topic): each
    source has its own instance, since each stamps on its own clock.
    ``observer_at(t_s)`` gives own (north_m, east_m) at a time (the vehicle
    tracker's ``position_at``). Stale (older than ``max_age_s`` on arrival) and
    duplicated detections are refused with a reason; one that arrives after a
    newer one is passed on at its own time (the track slots it in).
    """

    def __init__(self, observer_at: ObserverAt | None, max_age_s: float = 1.0,
                 min_range_m: float = 1.0) -> None:
        if not max_age_s > 0.0:
            raise ValueError("max_age_s must be > 0")
        self.observer_at = observer_at
        self.max_age_s = max_age_s
        self.min_range_m = min_range_m
        # One outlier may move the mapped clock by at most half the staleness budget,
        # so it cannot make genuine detections (latency < max_age_s / 2) stale.
        self.mapper = StampMapper(outlier_s=0.5 * max_age_s)
        self.last_t_s = -math.inf
        self._recent_t_s: deque[float] = deque(maxlen=64)

    def detection(self, x_m: float, y_m: float, std_range_m: float, std_cross_m: float,
                  stamp_s: float | None, arrival_s: float, sensor_id: int
                  ) -> Detection | Rejected:
        """``stamp_s`` on the source's clock (None: not stamped, the arrival is used)."""
        if not all(math.isfinite(v) for v in (x_m, y_m, std_range_m, std_cross_m)):
            return Rejected("non_finite")
        r = math.hypot(x_m, y_m)
        if r < self.min_range_m:
            return Rejected("too_close")  # bearing is singular at overflight
        if not (std_range_m > 0.0 and std_cross_m > 0.0):
            return Rejected("bad_std")
        t_s: float | None = arrival_s
        if stamp_s is not None:
            t_s = self.mapper.map_or_refuse(stamp_s, arrival_s)
        if t_s is None:
            return Rejected("stamp_outlier")  # e.g. stamped in the future
        if arrival_s - t_s > self.max_age_s:
            return Rejected("stale")
        if t_s in self._recent_t_s:
            return Rejected("duplicate")  # the same sample twice (a router's repeat)
        observer = self.observer_at(t_s) if self.observer_at is not None else None
        if observer is None:
            return Rejected("no_own_position")
        self._recent_t_s.append(t_s)
        self.last_t_s = max(self.last_t_s, t_s)
        return Detection(t_s=t_s, range_m=r, bearing_rad=math.atan2(y_m, x_m),
                         sigma_range_m=std_range_m, sigma_bearing_rad=std_cross_m / r,
                         observer_north_m=observer[0], observer_east_m=observer[1],
                         sensor_id=sensor_id)


class DetectionDecoder:
    """TARGET_RELATIVE -> Detection for one vehicle's sensor (sysid, sensor compid).

    The message's frame and stamp (UNIX microseconds, 0 = none) are read here;
    the geometry, the clock mapping and the refusals are :class:`OffsetDetections`'.
    """

    def __init__(self, sysid: int, observer_at: ObserverAt, sensor_compid: int = SENSOR_COMPID,
                 max_age_s: float = 1.0, min_range_m: float = 1.0) -> None:
        self.sysid = sysid
        self.sensor_compid = sensor_compid
        self.offsets = OffsetDetections(observer_at, max_age_s, min_range_m)
        self.accepted = 0
        self.rejected: dict[str, int] = {}  # every reason, counted
        # The reasons that point at bad or hostile input rather than at the sensor's
        # ordinary losses (stale, duplicate, ...), for the health warnings.
        self.refused: Counter[str] = Counter()

    def is_detection(self, msg: Any) -> bool:
        return bool(msg.get_type() == "TARGET_RELATIVE" and msg.get_srcSystem() == self.sysid
                    and msg.get_srcComponent() == self.sensor_compid)

    def decode(self, msg: Any, arrival_s: float) -> Detection | Rejected:
        result: Detection | Rejected = Rejected("frame")
        if msg.frame == mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED:
            result = self.offsets.detection(
                float(msg.x), float(msg.y), float(msg.pos_std[0]), float(msg.pos_std[1]),
                msg.timestamp * 1e-6 if msg.timestamp > 0 else None, arrival_s, int(msg.id))
        if isinstance(result, Rejected):
            self.rejected[result.reason] = self.rejected.get(result.reason, 0) + 1
            if result.reason in HOSTILE_REASONS:
                self.refused[result.reason] += 1
        else:
            self.accepted += 1
        return result
