"""From telemetry, estimate and peers to the command the autopilot gets.

:class:`CommandShaper` builds the tracking step's inputs from what the
service knows (the vehicle tracker's state and wind, the swarm's peers), runs
the step (:func:`companion.core.step.decide`, the same one the offline
evaluation flies) and shapes what the personality needs beside the bank: the
limits from the autopilot's own roll limit, and PX4's thrust (trim, or the
airspeed hold when there is an airspeed to fly: PX4 in OFFBOARD attitude
control takes thrust from the set-point and ignores DO_CHANGE_SPEED).
"""

from __future__ import annotations

import math

from companion.adapters.mavlink.tracker import VehicleTracker
from companion.core import guidance as gd
from companion.core.guidance.airspeed_hold import AirspeedHold, AirspeedHoldGains
from companion.core.step import GuidanceLaw, StepConfig, StepInputs, StepMemory, Wind, decide
from companion.core.types import GuidanceCommand, TargetEstimate, VehicleState
from companion.service.settings import Settings
from companion.service.swarm import SwarmLink, coordination_gains


def step_config(settings: Settings, limits: gd.CommandLimits,
                law: GuidanceLaw | None = None) -> StepConfig:
    """The settings' laws as one tracking step flies them (``core.step``).

    ICLGL's inside branch defaults to "symmetric": the paper's pulls back with a
    time constant of ~eps k R / V (80 s at R = 200 m, V = 25 m/s), so estimate
    noise that puts the UAV inside is rectified into an inward bias (README, "The
    onboard service"). With the swarm and its improved (speed) law, ICLGL takes
    the modelled airspeed change out (``OwnKinematics.airspeed_rate_m_s2``).
    """
    t = settings.tracking
    direction = t.direction
    iclgl = gd.IclglGains(radius_m=t.standoff_radius_m, eps=t.iclgl_eps, k=t.iclgl_k,
                          direction=direction, turn_feedforward=t.turn_feedforward,
                          inside=t.iclgl_inside)
    coordination = settings.swarm.law if settings.swarm.enabled else "none"
    return StepConfig(
        guidance=settings.guidance, iclgl=iclgl,
        mcg=gd.McgGains(radius_m=t.standoff_radius_m, direction=direction),
        lvfg=gd.LvfgGains(radius_m=t.standoff_radius_m, direction=direction),
        l1=gd.L1LoiterGains(radius_m=t.standoff_radius_m, direction=direction),
        limits=limits, coordination=coordination,
        coordination_gains=coordination_gains(settings), uav_id=settings.vehicle.sysid,
        law=law)


class CommandShaper:
    """The step and the thrust for one vehicle; remembers the last command sent."""

    def __init__(self, settings: Settings, tracker: VehicleTracker, period_s: float,
                 default_thrust: float, swarm: SwarmLink | None = None,
                 law: GuidanceLaw | None = None) -> None:
        self.settings = settings
        self.default_thrust = default_thrust  # PX4 thrust until FW_THR_TRIM has been read
        self.tracker = tracker
        self.swarm = swarm
        self.period_s = period_s
        self._law = law
        self._config: StepConfig | None = None  # rebuilt when the roll limit changes
        self._memory = StepMemory()
        self.prev_bank_rad = math.nan  # last bank sent; NaN after a tick without a command
        self.last_t_s = -math.inf  # the last tick's time
        self.airspeed_hold: AirspeedHold | None = None
        self._hold_trim = math.nan

    # -- limits and laws ---------------------------------------------------------------
    def bank_limit_rad(self) -> float:
        own = math.radians(self.settings.limits.bank_limit_deg)
        autopilot = self.tracker.roll_limit_rad()
        return min(own, autopilot) if autopilot is not None else own

    def config(self) -> StepConfig:
        """The step's laws and limits; rebuilt only when the autopilot's roll limit changes."""
        bank = min(self.bank_limit_rad(), math.radians(80.0))
        cfg = self._config
        if cfg is None or cfg.limits.bank_limit_rad != bank:
            limits = gd.CommandLimits(
                bank_limit_rad=bank,
                bank_rate_limit_rad_s=math.radians(self.settings.limits.bank_rate_limit_deg_s))
            cfg = self._config = step_config(self.settings, limits, self._law)
        return cfg

    def wind_ne_m_s(self, t_s: float) -> Wind:
        """The wind handed to the laws: the tracker's estimate, or calm when it is off.

        ICLGL uses it only without a heading (ATTITUDE yaw); LVFG and L1 fly the
        air-relative geometry on it.
        """
        if not self.settings.tracking.wind_estimate:
            return (0.0, 0.0)
        w = self.tracker.wind(t_s)
        return (w.north_m_s, w.east_m_s)

    # -- the step ----------------------------------------------------------------------
    def inputs(self, t_s: float, vs: VehicleState, est: TargetEstimate) -> StepInputs:
        """The step's inputs from telemetry, the estimate and the peers (may raise ValueError)."""
        swarm = self.swarm
        own = gd.own_from_vehicle_state(vs)
        if swarm is not None:  # a coordination law flies speed: ICLGL takes it out
            # The constructor, not dataclasses.replace (which re-reads the fields per tick).
            own = gd.OwnKinematics(own.north_m, own.east_m, own.vel_north_m_s, own.vel_east_m_s,
                                   own.airspeed_m_s, own.heading_rad,
                                   swarm.airspeed_rate_m_s2(vs))
        prev = self.prev_bank_rad if math.isfinite(self.prev_bank_rad) else vs.roll_rad
        dt = t_s - self.last_t_s if math.isfinite(self.last_t_s) else self.period_s
        return StepInputs(t_s, own, gd.target_from_estimate(est), self.wind_ne_m_s(t_s),
                          vs.roll_rad, prev, dt,
                          swarm.reports(t_s) if swarm is not None else (),
                          self.settings.command.airspeed_m_s or None)

    def command(self, t_s: float, vs: VehicleState, est: TargetEstimate
                ) -> tuple[GuidanceCommand | None, float]:
        """One step; (command or None when it cannot be made finite, the demand m/s^2)."""
        try:
            out = decide(self.config(), self.inputs(t_s, vs, est), self._memory)
        except (ValueError, ZeroDivisionError, OverflowError):
            return None, math.nan
        self._memory = out.memory
        if self.swarm is not None and out.command is not None:
            self.swarm.coordinated(t_s, out.coordination)
        return out.command, out.accel_m_s2

    @property
    def bank_limited(self) -> bool:
        """The last step's circle needed more than MCG's margin of the bank limit."""
        return self._memory.mcg.limited

    def sent(self, t_s: float, cmd: GuidanceCommand | None) -> None:
        """What the tick did: ``cmd`` went out, or nothing did (None)."""
        self.last_t_s = t_s
        self.prev_bank_rad = cmd.bank_rad if cmd is not None else math.nan
        if cmd is None and self.airspeed_hold is not None:
            self.airspeed_hold.reset()

    # -- PX4 thrust --------------------------------------------------------------------
    def trim_thrust(self) -> float:
        """PX4 thrust: the configured one, else the autopilot's trim throttle."""
        if self.settings.command.thrust >= 0.0:
            return self.settings.command.thrust
        trim = self.tracker.params.get("FW_THR_TRIM")
        return trim if trim is not None and 0.0 <= trim <= 1.0 else self.default_thrust

    def thrust(self, t_s: float, vs: VehicleState, cmd: GuidanceCommand) -> float:
        """PX4 thrust: the airspeed hold's when there is an airspeed to fly and thrust is
        left to the companion (command.thrust = -1), else :meth:`trim_thrust`."""
        trim = self.trim_thrust()
        c = self.settings.command
        if (self.settings.vehicle.personality != "px4" or c.thrust >= 0.0
                or cmd.airspeed_m_s is None or not math.isfinite(cmd.airspeed_m_s)):
            return trim
        if self.airspeed_hold is None or trim != self._hold_trim:
            lo, hi = c.thrust_min, c.thrust_max
            self.airspeed_hold = AirspeedHold(AirspeedHoldGains(
                trim_thrust=min(max(trim, lo), hi), kp_per_m_s=c.thrust_kp_per_m_s,
                ki_per_m=c.thrust_ki_per_m, thrust_min=lo, thrust_max=hi,
                rate_limit_1_s=c.thrust_rate_limit_1_s))
            self._hold_trim = trim
        return self.airspeed_hold.update(t_s, cmd.airspeed_m_s, vs.airspeed_m_s)
