"""A swarm link's coordination for one tick, as the service's step computes it."""

from __future__ import annotations

import math

from companion.core import guidance as gd
from companion.core.geometry import GRAVITY_M_S2
from companion.core.step import CoordinationOutput, StepInputs, coordinate
from companion.core.types import TargetEstimate, VehicleState
from companion.service.shaper import step_config
from companion.service.swarm import SwarmLink


def coordinate_link(link: SwarmLink, t_s: float, vs: VehicleState, est: TargetEstimate,
                    accel_limit_m_s2: float, guidance_accel_m_s2: float = 0.0
                    ) -> CoordinationOutput:
    """``core.step.coordinate`` on the link's settings and its peers' reports at ``t_s``."""
    limits = gd.CommandLimits(bank_limit_rad=math.atan(accel_limit_m_s2 / GRAVITY_M_S2))
    inputs = StepInputs(t_s, gd.own_from_vehicle_state(vs), gd.target_from_estimate(est),
                        own_roll_rad=vs.roll_rad, peers=link.reports(t_s))
    return coordinate(step_config(link.settings, limits), inputs, guidance_accel_m_s2)
