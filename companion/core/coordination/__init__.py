"""N-UAV phase separation: the paper's law (eqs. 35, 37) and a ring consensus through airspeed.

See :mod:`companion.core.coordination.phase` for frames, equations, the
handling of stale peers and the separation functions (``predictive_avoidance``,
a look-ahead on the peers' reported velocities, and the reactive
``separation_avoidance``).
"""

from companion.core.coordination.phase import (
    Avoidance,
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
    predictive_avoidance,
    ring_gaps,
    ring_phase_errors_rad,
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
