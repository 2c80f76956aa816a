"""SET_ATTITUDE_TARGET in the autopilot's terms, and what a personality does with it.

Frame: body roll and pitch in radians from the message's quaternion ``q``
(MAVLink [w, x, y, z], aerospace ZYX Euler angles, NED); body rates in rad/s;
``thrust`` the 0..1 throttle. Bank is positive right-wing-down, pitch positive
nose-up. The ``type_mask`` bits say what to ignore (``ATT_IGNORE_*``).

Each personality keeps its own per-vehicle :class:`AttitudeTargets`:
ArduPlane's GUIDED axes (:mod:`sim_bridge.autopilot.guided`) and PX4's offboard
set-point stream (:mod:`sim_bridge.autopilot.offboard`). The autopilot core
gives them the targets and asks what to fly, when to refuse the attitude-target
mode, and what to do when the targets stop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from tracking_dialect import mavlink

ATT_IGNORE_ROLL_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE  # 1
ATT_IGNORE_PITCH_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE  # 2
ATT_IGNORE_THROTTLE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE  # 64
ATT_IGNORE_ATTITUDE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # 128


def quaternion_to_euler(q: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians from a MAVLink quaternion [w, x, y, z] (aerospace ZYX)."""
    w, x, y, z = (float(v) for v in q)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-6:
        raise ValueError("quaternion is not finite or has zero norm")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
    """MAVLink quaternion [w, x, y, z] of a ZYX Euler attitude."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """One SET_ATTITUDE_TARGET, decoded; every field as sent, ignore bits or not."""

    type_mask: int
    roll_rad: float | None  # None (with pitch_rad) when ``q`` is not a usable quaternion
    pitch_rad: float | None
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    thrust: float

    @classmethod
    def from_message(cls, msg: Any) -> AttitudeTarget:
        type_mask = int(msg.type_mask)
        roll: float | None
        pitch: float | None
        try:
            roll, pitch, _yaw = quaternion_to_euler(msg.q)
        except ValueError:
            roll = pitch = None
        return cls(type_mask, roll, pitch, float(msg.body_roll_rate),
                   float(msg.body_pitch_rate), float(msg.thrust))

    def ignores(self, bit: int) -> bool:
        return bool(self.type_mask & bit)


@dataclass(frozen=True, slots=True)
class AttitudeLimits:
    """The roll and pitch limits of the parameter table, now."""

    roll_rad: float
    pitch_min_rad: float
    pitch_max_rad: float

    def clamp_roll(self, roll_rad: float) -> float:
        return min(max(roll_rad, -self.roll_rad), self.roll_rad)

    def clamp_pitch(self, pitch_rad: float) -> float:
        return min(max(pitch_rad, self.pitch_min_rad), self.pitch_max_rad)


@dataclass(frozen=True, slots=True)
class ExternalDemand:
    """What attitude targets fly now; None leaves an axis to the mode's own controller."""

    bank_rad: float | None = None
    pitch_rad: float | None = None  # replaces the altitude hold
    throttle: float | None = None  # 0..1, flown as the airspeed it gives


@dataclass(frozen=True, slots=True)
class TargetLoss:
    """What happens when attitude targets stop: an event, and perhaps a failsafe mode."""

    kind: str  # the event's kind
    detail: str
    mode: str | None = None  # None: the mode stays, its own controller takes over


class AttitudeTargets(Protocol):
    """A personality's attitude-target semantics, with the state they keep for one vehicle."""

    def take(self, target: AttitudeTarget, engaged: bool, limits: AttitudeLimits,
             t_s: float) -> bool:
        """Take one SET_ATTITUDE_TARGET; True if it is flown.

        ``engaged``: the vehicle is in the attitude-target mode.
        """
        ...

    def reset(self, bank_rad: float) -> None:
        """A mode change, at the bank ``bank_rad``."""
        ...

    def refusal(self, t_s: float) -> str | None:
        """Why the attitude-target mode cannot be entered now (None: it can)."""
        ...

    def loss(self, t_s: float) -> TargetLoss | None:
        """Engaged: what the end of the targets does now (None: nothing new)."""
        ...

    def advance(self, dt_s: float, limits: AttitudeLimits) -> None:
        """Engaged: integrate what has to be integrated over one control step."""
        ...

    def demand(self, t_s: float) -> ExternalDemand:
        """What the targets fly at ``t_s`` (no side effect)."""
        ...
