"""Lateral acceleration to bank and turn-rate commands, with limits.

Coordinated level turn (docs/guidance.md, "Coordinated turn and command
limits"): ``a = g tan(phi)`` and heading rate ``psi' = a / Va``; bank positive
right-wing-down, as MAVLink has it. The limits
are applied in this order: a non-finite demand becomes 0 (wings level: the
safety supervisor, not this function, decides what to do about bad inputs),
the bank angle is clamped to +-bank_limit, then the change from the previous
command is limited to ``bank_rate_limit * dt`` (a pure function of the previous
command and dt; the caller keeps the previous command). The command returned is
self-consistent: its lateral acceleration and turn rate are those of its bank.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.core.geometry import GRAVITY_M_S2
from companion.core.types import GuidanceCommand


@dataclass(frozen=True, slots=True)
class CommandLimits:
    """Command limits.

    bank_limit_rad: |bank| limit, rad, in (0, 80 deg] (ArduPlane ROLL_LIMIT_DEG
        defaults to 45 deg).
    bank_rate_limit_rad_s: |d bank / dt| limit, rad/s, > 0 (inf disables it).
    min_airspeed_m_s: floor of the airspeed used for the turn rate, m/s, > 0.
    """

    bank_limit_rad: float = math.radians(45.0)
    bank_rate_limit_rad_s: float = math.radians(60.0)
    min_airspeed_m_s: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.bank_limit_rad <= math.radians(80.0):
            raise ValueError(f"bank_limit_rad {self.bank_limit_rad} not in (0, 80 deg]")
        if not self.bank_rate_limit_rad_s > 0.0:
            raise ValueError("bank_rate_limit_rad_s must be > 0")
        if not (math.isfinite(self.min_airspeed_m_s) and self.min_airspeed_m_s > 0.0):
            raise ValueError("min_airspeed_m_s must be finite and > 0")

    @property
    def lateral_accel_limit_m_s2(self) -> float:
        return GRAVITY_M_S2 * math.tan(self.bank_limit_rad)


def accel_to_bank_rad(lateral_accel_m_s2: float, limits: CommandLimits) -> float:
    """phi = atan(a / g), clamped to the bank limit; NaN demand -> 0."""
    if math.isnan(lateral_accel_m_s2):
        return 0.0
    bank = math.atan(lateral_accel_m_s2 / GRAVITY_M_S2)  # atan(+-inf) = +-pi/2: finite
    return min(max(bank, -limits.bank_limit_rad), limits.bank_limit_rad)


def bank_to_turn_rate_rad_s(bank_rad: float, airspeed_m_s: float, limits: CommandLimits) -> float:
    """Heading rate of a coordinated turn, g tan(phi) / Va (Va floored)."""
    va = airspeed_m_s if math.isfinite(airspeed_m_s) else limits.min_airspeed_m_s
    return GRAVITY_M_S2 * math.tan(bank_rad) / max(va, limits.min_airspeed_m_s)


def limit_bank_rate(bank_cmd_rad: float, previous_bank_rad: float, dt_s: float,
                    limits: CommandLimits) -> float:
    """Move from the previous command towards ``bank_cmd_rad`` by at most rate * dt.

    A non-finite previous command means "none": the new one passes. A
    non-positive or non-finite dt allows no change (the previous command holds).
    """
    cmd = min(max(bank_cmd_rad, -limits.bank_limit_rad), limits.bank_limit_rad)
    if math.isnan(cmd):
        cmd = 0.0
    if not math.isfinite(previous_bank_rad):
        return cmd
    prev = min(max(previous_bank_rad, -limits.bank_limit_rad), limits.bank_limit_rad)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        return prev
    step = limits.bank_rate_limit_rad_s * dt_s
    return min(max(cmd, prev - step), prev + step)


def is_saturated(lateral_accel_m_s2: float, limits: CommandLimits) -> bool:
    """True when the demand is at or beyond the bank limit (or not a number)."""
    return not abs(lateral_accel_m_s2) < limits.lateral_accel_limit_m_s2


def make_command(t_s: float, lateral_accel_m_s2: float, airspeed_m_s: float,
                 limits: CommandLimits, previous_bank_rad: float = math.nan,
                 dt_s: float = math.nan, airspeed_cmd_m_s: float | None = None
                 ) -> GuidanceCommand:
    """A limited, self-consistent :class:`GuidanceCommand` from a lateral acceleration."""
    bank = limit_bank_rate(accel_to_bank_rad(lateral_accel_m_s2, limits), previous_bank_rad,
                           dt_s, limits)
    return GuidanceCommand(
        t_s=t_s,
        lateral_accel_m_s2=GRAVITY_M_S2 * math.tan(bank),
        bank_rad=bank,
        turn_rate_rad_s=bank_to_turn_rate_rad_s(bank, airspeed_m_s, limits),
        airspeed_m_s=airspeed_cmd_m_s,
    )
