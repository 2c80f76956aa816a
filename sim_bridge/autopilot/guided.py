"""ArduPlane's attitude targets in GUIDED: per-axis overrides that time out.

Frame and units as :mod:`sim_bridge.autopilot.attitude`: body roll and pitch in
radians (NED, bank positive right-wing-down), throttle 0..1.

- ``SET_ATTITUDE_TARGET`` is used in GUIDED only (ignored otherwise, no ACK).
  With ATTITUDE_IGNORE (128) clear, roll and pitch come from ``q``; otherwise
  roll from ``q`` if the roll-rate ignore bit is clear, pitch if the pitch-rate
  bit is clear (yaw is not modelled). Throttle (``thrust`` 0..1) is used when
  THROTTLE_IGNORE (64) is clear. Body rates are never used. Roll is clamped to
  the roll limit, pitch to the pitch limits. ``type_mask = 198`` is roll only
  (pitch and throttle stay with TECS: altitude and airspeed hold).
- Each axis times out ``GUIDED_TIMEOUT`` s (default 3) after its last target;
  builds before 4.5 have no such parameter and hard-code 3 s. GUIDED then flies
  its own loiter around the guided waypoint again: the roll timing out is the
  ``guided_timeout`` event, and no mode changes.
- Any mode change clears every axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_bridge.autopilot.attitude import (
    ATT_IGNORE_ATTITUDE,
    ATT_IGNORE_PITCH_RATE,
    ATT_IGNORE_ROLL_RATE,
    ATT_IGNORE_THROTTLE,
    AttitudeLimits,
    AttitudeTarget,
    ExternalDemand,
    TargetLoss,
)
from sim_bridge.autopilot.params import ParamTable

TIMEOUT_PARAM = "GUIDED_TIMEOUT"
BUILTIN_TIMEOUT_S = 3.0  # what builds without GUIDED_TIMEOUT hard-code


@dataclass(frozen=True, slots=True)
class AxisTarget:
    """One axis's latest external target and when it came."""

    value: float  # rad for roll and pitch, 0..1 for throttle
    t_s: float


class GuidedAttitude:
    """One ArduPlane's external roll, pitch and throttle targets (see the module doc)."""

    def __init__(self, params: ParamTable) -> None:
        self._params = params
        self._roll: AxisTarget | None = None
        self._pitch: AxisTarget | None = None
        self._throttle: AxisTarget | None = None
        self._timed_out = False  # the roll's timeout has been reported

    @property
    def timeout_s(self) -> float:
        return self._params.get(TIMEOUT_PARAM, BUILTIN_TIMEOUT_S)

    def take(self, target: AttitudeTarget, engaged: bool, limits: AttitudeLimits,
             t_s: float) -> bool:
        if not engaged:
            return False
        attitude = not target.ignores(ATT_IGNORE_ATTITUDE)
        used = False
        if target.roll_rad is not None and (attitude or not target.ignores(ATT_IGNORE_ROLL_RATE)):
            self._roll = AxisTarget(limits.clamp_roll(target.roll_rad), t_s)
            used = True
        if target.pitch_rad is not None and (
                attitude or not target.ignores(ATT_IGNORE_PITCH_RATE)):
            self._pitch = AxisTarget(limits.clamp_pitch(target.pitch_rad), t_s)
            used = True
        if not target.ignores(ATT_IGNORE_THROTTLE) and math.isfinite(target.thrust):
            self._throttle = AxisTarget(min(max(target.thrust, 0.0), 1.0), t_s)
            used = True
        if used:
            self._timed_out = False
        return used

    def reset(self, bank_rad: float) -> None:
        self._roll = self._pitch = self._throttle = None
        self._timed_out = False

    def refusal(self, t_s: float) -> str | None:
        return None  # GUIDED needs no target to be entered

    def loss(self, t_s: float) -> TargetLoss | None:
        if self._roll is None or self._timed_out or self._fresh(self._roll, t_s) is not None:
            return None
        self._timed_out = True
        return TargetLoss("guided_timeout", "attitude target timeout -> guided loiter")

    def advance(self, dt_s: float, limits: AttitudeLimits) -> None:
        """Angles and throttle are flown as they are: nothing to integrate."""

    def demand(self, t_s: float) -> ExternalDemand:
        return ExternalDemand(self._fresh(self._roll, t_s), self._fresh(self._pitch, t_s),
                              self._fresh(self._throttle, t_s))

    def _fresh(self, axis: AxisTarget | None, t_s: float) -> float | None:
        """The axis's target if it has not timed out at ``t_s``."""
        if axis is None or not t_s - axis.t_s < self.timeout_s:
            return None
        return axis.value
