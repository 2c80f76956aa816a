"""What one tracking step decides: guidance -> coordination -> limited command.

The onboard service, the offline evaluation and the swarm all fly through
:func:`decide`; they differ only in where its inputs come from (telemetry and
the estimator, or the simulator's truth) and where the command goes (MAVLink,
or the fixed-wing model). So a figure printed by ``companion eval`` is a figure
of the code that flies.

The step (docs/guidance.md, "One tracking step"):

1. the guidance law's lateral acceleration ``a`` from own kinematics, the
   target (its estimate moved to ``t_s``, or truth) and the wind;
2. the coordination law's contribution, given the peers' reports: ``paper``
   adds ``extra`` (eq. 37); ``improved`` looks ahead for separation
   (``avoid`` with ``weight``) and sets the airspeed; ``none`` adds nothing;
3. the blend ``(1 - weight) * clamp(a + extra, +-a_max) + avoid``;
4. the limited command (:func:`~companion.core.guidance.make_command`: bank
   clamp, bank-rate limit from the previous command).

Frame and signs: :mod:`companion.core.guidance.kinematics`. Time is an input;
the only state carried between steps is :class:`StepMemory` (L1's last
``nu``, MCG's integral and flown radius), returned anew.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

from companion.core import guidance as gd
from companion.core.coordination import (
    CoordinationGains,
    PeerReport,
    improved_airspeed,
    paper_phase_accel,
    phase_rad,
    predictive_avoidance,
)
from companion.core.geometry import GRAVITY_M_S2
from companion.core.types import GuidanceCommand

GuidanceName = Literal["mcg", "iclgl", "lvfg", "l1"]
CoordinationName = Literal["none", "paper", "improved"]
GUIDANCE_NAMES: tuple[GuidanceName, ...] = ("mcg", "iclgl", "lvfg", "l1")
COORDINATION_NAMES: tuple[CoordinationName, ...] = ("none", "paper", "improved")

Wind = tuple[float, float]
GuidanceLaw = Callable[[gd.OwnKinematics, gd.TargetKinematics, Wind], float]
"""A law plugged in instead of the named ones: (own, target, wind) -> m/s^2, + right."""

# A roll beyond this (rad) is no coordinated turn: the look-ahead does not extrapolate it.
_MAX_ROLL_FOR_TURN_RAD = 1.5


@dataclass(frozen=True, slots=True)
class StepConfig:
    """The frozen part of a step: which laws, their gains and the command limits.

    ``guidance`` names the standoff law (ICLGL's inside branch is in its gains:
    ``IclglGains.inside``); ``law``, when given, replaces it. ``uav_id`` is the
    own id in the coordination ring (the MAVLink system id in flight).
    """

    guidance: GuidanceName = "iclgl"
    iclgl: gd.IclglGains = field(default_factory=gd.IclglGains)
    mcg: gd.McgGains = field(default_factory=gd.McgGains)
    lvfg: gd.LvfgGains = field(default_factory=gd.LvfgGains)
    l1: gd.L1LoiterGains = field(default_factory=gd.L1LoiterGains)
    limits: gd.CommandLimits = field(default_factory=gd.CommandLimits)
    coordination: CoordinationName = "none"
    coordination_gains: CoordinationGains = field(default_factory=CoordinationGains)
    uav_id: int = 0
    law: GuidanceLaw | None = None

    def __post_init__(self) -> None:
        if self.guidance not in GUIDANCE_NAMES:
            raise ValueError(f"guidance {self.guidance!r} not one of {GUIDANCE_NAMES}")
        if self.coordination not in COORDINATION_NAMES:
            raise ValueError(
                f"coordination {self.coordination!r} not one of {COORDINATION_NAMES}")

    @property
    def radius_m(self) -> float:
        """The standoff radius of the configured law."""
        return {"iclgl": self.iclgl.radius_m, "mcg": self.mcg.radius_m,
                "lvfg": self.lvfg.radius_m, "l1": self.l1.radius_m}[self.guidance]


@dataclass(frozen=True, slots=True)
class StepInputs:
    """Everything a step reads, at time ``t_s``.

    own: own kinematics (ground velocity, airspeed, heading; ``airspeed_rate_m_s2``
        is taken out by ICLGL).
    target: the target's kinematics at ``t_s``.
    wind_ne_m_s: the wind estimate (north, east m/s).
    own_roll_rad: the roll flown now (the look-ahead's current turn; NaN unknown).
    prev_bank_rad: the last bank commanded (NaN: none, no rate limit).
    dt_s: time since that command.
    peers: the peers' last reports (coordination only).
    airspeed_m_s: the airspeed to fly when no coordination law sets one (None: hold).
    """

    t_s: float
    own: gd.OwnKinematics
    target: gd.TargetKinematics
    wind_ne_m_s: Wind = (0.0, 0.0)
    own_roll_rad: float = math.nan
    prev_bank_rad: float = math.nan
    dt_s: float = math.nan
    peers: Sequence[PeerReport] = ()
    airspeed_m_s: float | None = None


@dataclass(frozen=True, slots=True)
class StepMemory:
    """State one step hands to the next: L1's last ``nu`` (rad), MCG's integral and
    flown radius."""

    l1_nu_rad: float = 0.0
    mcg: gd.McgMemory = field(default_factory=gd.McgMemory)


@dataclass(frozen=True, slots=True)
class CoordinationOutput:
    """The coordination law's contribution (all zero without peers or law)."""

    extra_accel_m_s2: float = 0.0  # paper law: added to guidance (eq. 37)
    avoid_accel_m_s2: float = 0.0  # separation manoeuvre
    avoid_weight: float = 0.0  # how much of guidance the manoeuvre replaces, 0..1
    airspeed_m_s: float | None = None  # improved law: the airspeed to fly
    alive: int = 1  # UAVs in the ring, own included
    peers: tuple[int, ...] = ()  # the peer ids taken into account


@dataclass(frozen=True, slots=True)
class StepOutput:
    """What the step decided; ``command`` is None when the law's output is not finite."""

    command: GuidanceCommand | None
    guidance_accel_m_s2: float  # the standoff law's demand
    accel_m_s2: float  # after coordination, before the limits
    coordination: CoordinationOutput
    memory: StepMemory


def guidance_accel(cfg: StepConfig, own: gd.OwnKinematics, target: gd.TargetKinematics,
                   wind_ne_m_s: Wind, memory: StepMemory, dt_s: float = math.nan,
                   own_roll_rad: float = math.nan) -> tuple[float, StepMemory]:
    """The configured standoff law's lateral acceleration (m/s^2, + right).

    ``dt_s`` is the time since the previous step (MCG's integral; NaN: it holds);
    ``own_roll_rad`` the roll flown now (MCG's turn-ratio estimate; NaN: none).
    """
    if cfg.law is not None:
        return cfg.law(own, target, wind_ne_m_s), memory
    if cfg.guidance == "mcg":
        m = gd.mcg(own, target, wind_ne_m_s, cfg.mcg, cfg.limits.bank_limit_rad, dt_s,
                   memory.mcg, own_roll_rad)
        return m.lateral_accel_m_s2, StepMemory(memory.l1_nu_rad, m.memory)
    if cfg.guidance == "iclgl":
        return gd.iclgl(own, target, wind_ne_m_s, cfg.iclgl).lateral_accel_m_s2, memory
    if cfg.guidance == "lvfg":
        return gd.lvfg(own, target, wind_ne_m_s, cfg.lvfg).lateral_accel_m_s2, memory
    out = gd.l1_loiter(own, target, wind_ne_m_s, cfg.l1, memory.l1_nu_rad)
    return out.lateral_accel_m_s2, StepMemory(out.nu_rad, memory.mcg)


def coordinate(cfg: StepConfig, inp: StepInputs, guidance_accel_m_s2: float
               ) -> CoordinationOutput:
    """The coordination law's contribution; finite whatever the peers report."""
    ids = tuple(sorted(p.uav_id for p in inp.peers))
    if cfg.coordination == "none":
        return CoordinationOutput(peers=ids)
    own, g, t_s = inp.own, cfg.coordination_gains, inp.t_s
    ph = phase_rad(own.north_m, own.east_m, inp.target.north_m, inp.target.east_m)
    if cfg.coordination == "paper":
        out = paper_phase_accel(cfg.uav_id, ph, inp.peers, t_s, g)
        extra = out.lateral_accel_m_s2 if math.isfinite(out.lateral_accel_m_s2) else 0.0
        return CoordinationOutput(extra_accel_m_s2=extra, alive=out.alive, peers=ids)
    roll = inp.own_roll_rad
    own_accel = (GRAVITY_M_S2 * math.tan(roll)
                 if math.isfinite(roll) and abs(roll) < _MAX_ROLL_FOR_TURN_RAD else math.nan)
    av = predictive_avoidance(cfg.uav_id, own.north_m, own.east_m, own.vel_north_m_s,
                              own.vel_east_m_s, guidance_accel_m_s2, inp.peers, t_s, g,
                              cfg.limits.lateral_accel_limit_m_s2, own_accel)
    imp = improved_airspeed(cfg.uav_id, ph, inp.peers, t_s, g, own.north_m, own.east_m,
                            (inp.target.vel_north_m_s, inp.target.vel_east_m_s),
                            inp.wind_ne_m_s)
    avoid, weight = av.lateral_accel_m_s2, av.weight
    if not (math.isfinite(avoid) and 0.0 <= weight <= 1.0):
        avoid, weight = 0.0, 0.0
    airspeed = imp.airspeed_m_s if math.isfinite(imp.airspeed_m_s) else g.nominal_airspeed_m_s
    return CoordinationOutput(avoid_accel_m_s2=avoid, avoid_weight=weight,
                              airspeed_m_s=airspeed, alive=imp.alive, peers=ids)


def blend(guidance_accel_m_s2: float, co: CoordinationOutput, limit_m_s2: float) -> float:
    """``(1 - weight) * clamp(a + extra, +-limit) + avoid``."""
    a = min(max(guidance_accel_m_s2 + co.extra_accel_m_s2, -limit_m_s2), limit_m_s2)
    return (1.0 - co.avoid_weight) * a + co.avoid_accel_m_s2


def decide(cfg: StepConfig, inp: StepInputs, memory: StepMemory | None = None) -> StepOutput:
    """One step: guidance, coordination, blend, limited command (module docstring)."""
    memory = memory if memory is not None else StepMemory()
    a, memory = guidance_accel(cfg, inp.own, inp.target, inp.wind_ne_m_s, memory, inp.dt_s,
                               inp.own_roll_rad)
    if not math.isfinite(a):
        return StepOutput(None, a, a, CoordinationOutput(), memory)
    co = coordinate(cfg, inp, a)
    accel = blend(a, co, cfg.limits.lateral_accel_limit_m_s2) \
        if cfg.coordination != "none" else a
    airspeed = co.airspeed_m_s if co.airspeed_m_s is not None else inp.airspeed_m_s
    cmd = gd.make_command(inp.t_s, accel, inp.own.airspeed_m_s, cfg.limits, inp.prev_bank_rad,
                          inp.dt_s, airspeed)
    return StepOutput(cmd if cmd.is_finite() else None, a, accel, co, memory)


__all__ = ["COORDINATION_NAMES", "GUIDANCE_NAMES", "CoordinationName", "CoordinationOutput",
           "GuidanceLaw", "GuidanceName", "StepConfig", "StepInputs", "StepMemory", "StepOutput",
           "Wind", "blend", "coordinate", "decide", "guidance_accel"]
