"""Standoff guidance laws: ICLGL (the paper's), LVFG and ArduPlane's L1 loiter.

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

__all__ = [
    "CommandLimits",
    "IclglGains",
    "IclglOutput",
    "L1LoiterGains",
    "L1Output",
    "LvfgGains",
    "LvfgOutput",
    "OrbitDirection",
    "OwnKinematics",
    "RelativeMotion",
    "TargetKinematics",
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
    "min_turn_radius_m",
    "orbit_sign",
    "own_from_vehicle_state",
    "relative_motion",
    "side_bearing_rad",
    "target_from_estimate",
]
