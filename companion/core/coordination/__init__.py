"""N-UAV coordination: phase separation and lateral separation of UAVs on one orbit.

:mod:`companion.core.coordination.phase`: the paper's law (eqs. 35, 37), a ring
consensus through airspeed, and the frames, equations and handling of stale
peers. :mod:`companion.core.coordination.separation`: ``predictive_avoidance``,
a look-ahead on the peers' reported velocities, and the reactive
``separation_avoidance``.
"""

from companion.core.coordination.phase import (
    CoordinationGains,
    ImprovedPhaseOutput,
    PaperPhaseOutput,
    PeerReport,
    airspeed_for_relative_speed,
    fresh_peers,
    improved_airspeed,
    paper_phase_accel,
    phase_rad,
    phase_rate_rad_s,
    ring_gaps,
    ring_phase_errors_rad,
)
from companion.core.coordination.separation import (
    Avoidance,
    predictive_avoidance,
    separation_avoidance,
)

__all__ = [
    "Avoidance",
    "CoordinationGains",
    "ImprovedPhaseOutput",
    "PaperPhaseOutput",
    "PeerReport",
    "airspeed_for_relative_speed",
    "fresh_peers",
    "improved_airspeed",
    "paper_phase_accel",
    "phase_rad",
    "phase_rate_rad_s",
    "predictive_avoidance",
    "ring_gaps",
    "ring_phase_errors_rad",
    "separation_avoidance",
]
