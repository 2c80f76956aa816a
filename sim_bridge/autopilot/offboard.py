"""PX4's offboard control: the set-point stream, the OFFBOARD entry rule and the loss failsafe.

Frame and units as :mod:`sim_bridge.autopilot.attitude`: body roll and pitch in
radians (NED, bank positive right-wing-down), body rates in rad/s, thrust 0..1.

- ``SET_ATTITUDE_TARGET`` is recorded in every mode (PX4 receives the stream
  before the switch) and flown only in OFFBOARD: attitude (ATTITUDE_IGNORE
  clear) or body rates (integrated from the attitude at the switch, within the
  roll and pitch limits), with ``thrust`` mapped to airspeed (THROTTLE_IGNORE
  set: trim airspeed). A set-point with an unusable quaternion (attitude), no
  rate (body rates) or a non-finite thrust is dropped.
- OFFBOARD is refused (MAV_RESULT_TEMPORARILY_REJECTED) unless set-points are
  flowing at > 2 Hz: two within the last second, the latest within 0.5 s and
  within ``COM_OF_LOSS_T``.
- In OFFBOARD, a gap longer than ``COM_OF_LOSS_T`` (default 1 s) runs the
  ``COM_OBL_RC_ACT`` failsafe: 0 Position (POSCTL), 1 Altitude (ALTCTL),
  2 Manual, 3 Return (RTL), 4 Land (emulated as a loiter over home), 5 Hold
  (LOITER), 6/7 (terminate/disarm) are emulated as Hold.
"""

from __future__ import annotations

import collections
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

LOSS_TIMEOUT_PARAM = "COM_OF_LOSS_T"
LOSS_ACTION_PARAM = "COM_OBL_RC_ACT"
LOSS_ACTION_MODES = {0: "POSCTL", 1: "ALTCTL", 2: "MANUAL", 3: "RTL", 4: "LAND",
                     5: "LOITER", 6: "LOITER", 7: "LOITER"}
MIN_RATE_WINDOW_S = 1.0  # two set-points within this long before OFFBOARD ...
MAX_GAP_S = 0.5  # ... and the latest no older than this


@dataclass(frozen=True, slots=True)
class OffboardSetpoint:
    """One PX4 offboard set-point: an attitude, or body rates to integrate; and thrust."""

    roll_rad: float | None  # an attitude set-point's (None: a body-rate one)
    pitch_rad: float | None
    roll_rate_rad_s: float | None  # a body-rate set-point's (None: not this axis)
    pitch_rate_rad_s: float | None
    thrust: float | None  # 0..1 as sent; None: THROTTLE_IGNORE, the trim airspeed

    @classmethod
    def of(cls, target: AttitudeTarget) -> OffboardSetpoint | None:
        """The set-point a SET_ATTITUDE_TARGET carries (None: PX4 drops it)."""
        thrust = None if target.ignores(ATT_IGNORE_THROTTLE) else target.thrust
        if thrust is not None and not math.isfinite(thrust):
            return None
        if not target.ignores(ATT_IGNORE_ATTITUDE):
            if target.roll_rad is None:
                return None
            return cls(target.roll_rad, target.pitch_rad, None, None, thrust)
        roll_rate = None if target.ignores(ATT_IGNORE_ROLL_RATE) else target.roll_rate_rad_s
        pitch_rate = None if target.ignores(ATT_IGNORE_PITCH_RATE) else target.pitch_rate_rad_s
        if roll_rate is None and pitch_rate is None:
            return None
        return cls(None, None, roll_rate, pitch_rate, thrust)


class OffboardSetpoints:
    """One PX4's offboard set-point stream (see the module doc)."""

    def __init__(self, params: ParamTable) -> None:
        self._params = params
        self._times: collections.deque[float] = collections.deque(maxlen=8)
        self._setpoint: OffboardSetpoint | None = None
        self._bank_rad = 0.0  # body rates integrated since the last mode change
        self._pitch_rad = 0.0

    @property
    def setpoint(self) -> OffboardSetpoint | None:
        """The latest set-point taken."""
        return self._setpoint

    def take(self, target: AttitudeTarget, engaged: bool, limits: AttitudeLimits,
             t_s: float) -> bool:
        setpoint = OffboardSetpoint.of(target)
        if setpoint is None:
            return False
        self._setpoint = setpoint
        self._times.append(t_s)
        return engaged

    def reset(self, bank_rad: float) -> None:
        self._bank_rad, self._pitch_rad = bank_rad, 0.0

    def stream_flowing(self, t_s: float) -> bool:
        """PX4's pre-condition for OFFBOARD: set-points arriving at > 2 Hz, and fresh."""
        if not self._times:
            return False
        recent = [t for t in self._times if t_s - t <= MIN_RATE_WINDOW_S]
        last_age = t_s - self._times[-1]
        return (len(recent) >= 2 and last_age <= MAX_GAP_S
                and last_age <= self._params[LOSS_TIMEOUT_PARAM])

    def refusal(self, t_s: float) -> str | None:
        return None if self.stream_flowing(t_s) else "OFFBOARD: no set-point stream > 2 Hz"

    def loss(self, t_s: float) -> TargetLoss | None:
        last = self._times[-1] if self._times else -math.inf
        if t_s - last <= self._params[LOSS_TIMEOUT_PARAM]:
            return None
        action = int(self._params[LOSS_ACTION_PARAM])
        mode = LOSS_ACTION_MODES.get(action, "LOITER")
        return TargetLoss("failsafe", f"offboard lost -> COM_OBL_RC_ACT {action} {mode}", mode)

    def advance(self, dt_s: float, limits: AttitudeLimits) -> None:
        sp = self._setpoint
        if sp is None or sp.roll_rad is not None:
            return  # an attitude set-point is flown as it is
        if sp.roll_rate_rad_s is not None:
            self._bank_rad += sp.roll_rate_rad_s * dt_s
        if sp.pitch_rate_rad_s is not None:
            self._pitch_rad += sp.pitch_rate_rad_s * dt_s
        self._bank_rad = limits.clamp_roll(self._bank_rad)
        self._pitch_rad = limits.clamp_pitch(self._pitch_rad)

    def demand(self, t_s: float) -> ExternalDemand:
        sp = self._setpoint
        if sp is None:
            return ExternalDemand()
        throttle = None if sp.thrust is None else min(max(sp.thrust, 0.0), 1.0)
        if sp.roll_rad is not None:
            return ExternalDemand(sp.roll_rad, sp.pitch_rad, throttle)
        return ExternalDemand(self._bank_rad, self._pitch_rad, throttle)
