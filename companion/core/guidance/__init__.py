"""Standoff guidance laws: ICLGL (the paper's), MCG (this project's), LVFG and ArduPlane's L1.

Pure functions of own kinematics, a target estimate, a wind estimate and a
frozen gains object, returning small output records; ``command`` turns a
lateral acceleration into a limited :class:`~companion.core.types.GuidanceCommand`.
Frame and sign conventions: ``kinematics`` and docs/guidance.md, "Conventions".
"""

from companion.core.guidance.command import (
    CommandLimits,
    accel_to_bank_rad,
    bank_to_turn_rate_rad_s,
    is_saturated,
    limit_bank_rate,
    make_command,
)
from companion.core.guidance.dubins import dubins_time_to_circle_s, min_turn_radius_m
from companion.core.guidance.feasibility import (
    Feasibility,
    accel_round_circle_m_s2,
    orbit_feasibility,
    orbit_peak_accel_m_s2,
)
from companion.core.guidance.iclgl import IclglGains, IclglOutput, iclgl, iclgl_accel_cw
from companion.core.guidance.kinematics import (
    OrbitDirection,
    OwnKinematics,
    RelativeMotion,
    TargetKinematics,
    extrapolate_estimate,
    extrapolate_target,
    orbit_sign,
    own_from_vehicle_state,
    relative_motion,
    side_bearing_rad,
    target_from_estimate,
)
from companion.core.guidance.l1 import L1LoiterGains, L1Output, l1_loiter
from companion.core.guidance.lvfg import LvfgGains, LvfgOutput, lvfg, lvfg_field_unit
from companion.core.guidance.mcg import McgGains, McgMemory, McgOutput, mcg

__all__ = [
    "CommandLimits",
    "Feasibility",
    "IclglGains",
    "IclglOutput",
    "L1LoiterGains",
    "L1Output",
    "LvfgGains",
    "LvfgOutput",
    "McgGains",
    "McgMemory",
    "McgOutput",
    "OrbitDirection",
    "OwnKinematics",
    "RelativeMotion",
    "TargetKinematics",
    "accel_round_circle_m_s2",
    "accel_to_bank_rad",
    "bank_to_turn_rate_rad_s",
    "dubins_time_to_circle_s",
    "extrapolate_estimate",
    "extrapolate_target",
    "iclgl",
    "iclgl_accel_cw",
    "is_saturated",
    "l1_loiter",
    "limit_bank_rate",
    "lvfg",
    "lvfg_field_unit",
    "make_command",
    "mcg",
    "min_turn_radius_m",
    "orbit_feasibility",
    "orbit_peak_accel_m_s2",
    "orbit_sign",
    "own_from_vehicle_state",
    "relative_motion",
    "side_bearing_rad",
    "target_from_estimate",
]
