"""Plausibility of what steers the aircraft: detections and mode changes (sans-io).

MAVLink without signing lets anyone on the link claim to be the sensor or the
autopilot, so what would move the aircraft is held against what physics and a
pilot can do (docs/mavlink.md, "The safety supervisor"):

- A detection puts the target at ``z`` (observer + range along the bearing; a
  camera's ray where it meets the ground; a geolocation or GNSS fix itself) at
  ``t``; the last detection the filter took put it at ``z0`` at ``t0``. To be
  at both it moved at least ``(|z - z0| - n * sigma) / |t - t0|`` on average,
  ``sigma`` the two detections' position sigmas combined (``n`` =
  ``PLAUSIBLE_SIGMAS``). Above ``tracking.max_target_speed_m_s`` it is refused
  before the filter sees it. The bound is held against a measurement, not the
  estimate or its prediction: a manoeuvring target leaves its predicted path
  fast and a lagging filter can be far from the target with a small
  covariance (that is the NIS gate's and the process noise's business), but
  no ground vehicle covers more ground than its top speed allows, whatever
  its turn, so a true detection is refused only beyond ``n`` sigma of noise.
- Mode changes: more than ``engage.mode_flap_max`` changes of the heartbeat's
  mode within ``engage.mode_flap_window_s`` is flapping, which no pilot does
  with a switch. While it lasts the changes are refused as pilot intent (no
  hand-back, no auto-engage, nothing sent; a heartbeat showing another mode
  still stops commands, since that is always safe), counted, and logged once.

Both are plain functions and classes; time is an argument.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import astuple

from companion.core.estimation.measurements import ground_position
from companion.core.types import Measurement

PLAUSIBLE_SIGMAS = 5.0  # measurement and estimate errors allowed before speed counts
MIN_DT_S = 0.05  # below this the distance bound alone (the sigmas) decides


def detection_position_ne_m(det: Measurement) -> tuple[float, float, float] | None:
    """Where a measurement alone puts the target in the local NED frame (north, east,
    and the root of the position covariance's trace, m); None if it cannot say."""
    where = ground_position(det)
    if where is None:
        return None
    n, e, cov = where
    return n, e, math.sqrt(max(float(cov[0, 0] + cov[1, 1]), 0.0))


def implied_speed_m_s(det: Measurement, reference: Measurement,
                      n_sigma: float = PLAUSIBLE_SIGMAS) -> float:
    """Least average target speed that puts it where both measurements say.

    The distance between the two positions, less ``n_sigma`` of their combined
    position sigma (never below zero), over the time between them (at least
    ``MIN_DT_S``). Non-finite inputs give infinity: refused. A finite measurement
    that implies no position by itself (a camera ray at the horizon, which the
    estimator refuses as singular) gives 0: not this check's to refuse.
    """
    z = detection_position_ne_m(det)
    r = detection_position_ne_m(reference)
    if z is None or r is None:
        finite = all(math.isfinite(v) for m in (det, reference) for v in astuple(m))
        return 0.0 if finite else math.inf
    dist_m = math.hypot(z[0] - r[0], z[1] - r[1])
    sigma_m = math.hypot(z[2], r[2])
    dt_s = max(abs(det.t_s - reference.t_s), MIN_DT_S)
    v = max(dist_m - n_sigma * sigma_m, 0.0) / dt_s
    return v if math.isfinite(v) else math.inf


class ModeWatch:
    """Mode changes of the autopilot's heartbeat: how steady, and whether flapping.

    ``changed(t_s, mode)`` for each change the tracker reports; a change beyond
    ``max_changes`` within ``window_s`` is refused (counted under
    ``"mode_flapping"``) and the watch stays flapping until the window holds
    no more than ``max_changes`` again.
    """

    def __init__(self, max_changes: int, window_s: float) -> None:
        if max_changes < 1 or not window_s > 0.0:
            raise ValueError("need max_changes >= 1 and window_s > 0")
        self.max_changes = max_changes
        self.window_s = window_s
        self.refused: Counter[str] = Counter()
        self.last_change_t_s = -math.inf
        self._changes: deque[float] = deque()

    def changed(self, t_s: float) -> bool:
        """A change of mode at ``t_s``; False when it is refused (flapping)."""
        self._expire(t_s)
        self._changes.append(t_s)
        self.last_change_t_s = t_s
        if len(self._changes) > self.max_changes:
            self.refused["mode_flapping"] += 1
            return False
        return True

    def flapping(self, t_s: float) -> bool:
        self._expire(t_s)
        return len(self._changes) > self.max_changes

    def steady_s(self, t_s: float) -> float:
        """How long the heartbeat's mode has not changed (infinite before any change)."""
        return t_s - self.last_change_t_s

    def _expire(self, t_s: float) -> None:
        while self._changes and self._changes[0] <= t_s - self.window_s:
            self._changes.popleft()


__all__ = ["ModeWatch", "detection_position_ne_m", "implied_speed_m_s"]
