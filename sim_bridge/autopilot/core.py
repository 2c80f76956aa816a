"""The autopilot state machine of both personalities (sans-io: messages and time in).

Frame: local NED about the scenario origin (= home); radians and SI inside.
Time ``t_s`` is the emulator's simulated clock, always an argument.

What differs between ArduPlane and PX4 is in their policy objects
(:mod:`sim_bridge.autopilot.personality`); this module runs either (see
docs/mavlink.md for what is mimicked):

- each flyable mode flies one :class:`~sim_bridge.autopilot.modes.ControlLaw`:
  LOITER, RTL (over home) and PX4 Hold the L1 loiter of
  :mod:`sim_bridge.autopilot.l1`, manual-type modes wings level with altitude
  and airspeed held (sticks centred), ArduPlane CIRCLE a third of the roll limit;
- ``SET_ATTITUDE_TARGET`` goes to the personality's attitude targets (ArduPlane
  GUIDED: :mod:`~sim_bridge.autopilot.guided`; PX4 OFFBOARD:
  :mod:`~sim_bridge.autopilot.offboard`); a pitch target replaces the altitude
  hold, a throttle target the airspeed hold;
- ``DO_REPOSITION`` (COMMAND_INT: param2 flags, param3 radius, param4 != 0 CCW,
  x/y lat/lon 1e7, z alt) moves the circle of the reposition mode (ArduPlane's
  GUIDED waypoint, PX4's Hold point), entering it with
  MAV_DO_REPOSITION_FLAGS_CHANGE_MODE; without the flag, outside that mode,
  ArduPlane answers FAILED and PX4 keeps the point for the next Hold;
- ``GUIDED_CHANGE_SPEED`` / ``_ALTITUDE`` / ``_HEADING`` (43000-43002): ArduPlane,
  in GUIDED only, forgotten at the next mode change;
- ArduPlane AUTO and PX4 AUTO.MISSION fly the stored mission
  (:mod:`~sim_bridge.autopilot.auto`: L1 tracks between waypoints);
- ``DO_ORBIT`` (PX4) flies its circle in the ORBIT mode (POSCTL / sub ORBIT)
  with the loiter law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from sim_bridge.angles import wrap_angle
from sim_bridge.autopilot.attitude import (
    AttitudeTarget,
    ExternalDemand,
    euler_to_quaternion,
    quaternion_to_euler,
)
from sim_bridge.autopilot.auto import Acceptance, Climb, Leg, MissionRunner, NavItem
from sim_bridge.autopilot.l1 import (
    LoiterSpec,
    bank_from_accel,
    heading_hold_accel,
    l1_loiter,
    l1_waypoint,
)
from sim_bridge.autopilot.modes import ControlLaw, HeartbeatFields
from sim_bridge.autopilot.params import FlightParams, ParamTable
from sim_bridge.autopilot.personality import Personality, personality_policy
from sim_bridge.dynamics.fixed_wing import AircraftState, Controls
from tracking_dialect import mavlink

# Names other modules import from here.
__all__ = ["FORCE_ARM_MAGIC", "Autopilot", "Event", "LoiterSpec", "NavOutput", "Personality",
           "euler_to_quaternion", "float_to_int", "quaternion_to_euler"]

FORCE_ARM_MAGIC = 21196.0  # COMPONENT_ARM_DISARM param2: arm or disarm whatever the checks say


def float_to_int(value: float, default: int = -1) -> int:
    """A command parameter as an integer; NaN, inf and out-of-range give ``default``."""
    if not math.isfinite(value) or abs(value) > 2**53:
        return default
    return int(value)


@dataclass(frozen=True, slots=True)
class NavOutput:
    """What NAV_CONTROLLER_OUTPUT reports: the last controller demand."""

    nav_roll_rad: float = 0.0
    nav_pitch_rad: float = 0.0
    nav_bearing_rad: float = 0.0
    target_bearing_rad: float = 0.0
    wp_dist_m: float = 0.0
    alt_error_m: float = 0.0
    aspd_error_m_s: float = 0.0
    xtrack_error_m: float = 0.0


@dataclass(frozen=True, slots=True)
class Event:
    """Something a test or the truth log wants to know happened."""

    t_s: float
    kind: str  # "mode", "mode_refused", "failsafe", "guided_timeout", "arm", "disarm", ...
    detail: str


@dataclass(frozen=True, slots=True)
class HeadingHold:
    """GUIDED_CHANGE_HEADING: the course to turn to, at most this lateral acceleration."""

    course_rad: float
    max_accel_m_s2: float  # 0: unlimited


@dataclass(frozen=True, slots=True)
class Demand:
    """A control law's set-points, before the roll and pitch limits."""

    bank_rad: float
    airspeed_m_s: float
    alt_m: float
    pitch_rad: float | None = None  # replaces the altitude hold
    nav: NavOutput = field(default_factory=NavOutput)  # the guidance part of the report


class Autopilot:
    """One vehicle's autopilot: modes, commands, attitude set-points, failsafes, params."""

    def __init__(
        self,
        personality: Personality,
        sysid: int,
        params: ParamTable,
        state: AircraftState,
        mode: str = "LOITER",
        armed: bool = True,
        initial_loiter: LoiterSpec | None = None,
        altitude_time_constant_s: float = 5.0,
    ) -> None:
        self.policy = personality_policy(personality)
        self.sysid = sysid
        self.params = params
        self._flight = FlightParams(params, self.policy.names_in(params))
        self._targets = self.policy.attitude_targets(params)
        self.armed = armed
        self.events: list[Event] = []
        self.fence_items = 0  # fence items stored (the mission protocol keeps it)
        self.nav = NavOutput()
        self._t_s = state.t_s
        self._alt_tau_s = altitude_time_constant_s
        self._last_nu = 0.0
        self._alt_target_m = state.alt_m
        self._speed_override_m_s: float | None = None
        self._guided_speed_m_s: float | None = None
        self._guided_heading: HeadingHold | None = None
        self._pending_hold: LoiterSpec | None = None  # a reposition waiting for the next Hold
        self._course_hold_rad = state.course_rad
        self.loiter: LoiterSpec = initial_loiter or self._loiter_here(state)
        self.mission = MissionRunner(self.policy.auto_rules)
        self.texts: list[tuple[int, str]] = []  # STATUSTEXTs for the link (severity, text)
        self.guided_wp: LoiterSpec = self.loiter
        if mode not in self.policy.modes.laws:
            raise ValueError(f"{personality} cannot start in mode {mode!r}")
        self.mode = mode
        self._enter(mode, state, keep_loiter=initial_loiter is not None)

    # --- identity and limits ------------------------------------------------------------------

    @property
    def personality(self) -> Personality:
        return self.policy.name

    def flyable_modes(self) -> frozenset[str]:
        return frozenset(self.policy.modes.laws)

    def heartbeat(self) -> HeartbeatFields:
        return self.policy.modes.heartbeat(self.mode, self.armed)

    @property
    def roll_limit_rad(self) -> float:
        return self._flight.roll_limit_rad

    @property
    def cruise_airspeed_m_s(self) -> float:
        return self._flight.cruise_airspeed_m_s

    def _loiter_here(self, state: AircraftState) -> LoiterSpec:
        radius, direction = self._flight.loiter_circle()
        return LoiterSpec(state.north_m, state.east_m, radius, direction, state.alt_m)

    # --- modes --------------------------------------------------------------------------------

    def _event(self, t_s: float, kind: str, detail: str) -> None:
        self.events.append(Event(t_s, kind, detail))

    def _law(self) -> ControlLaw:
        return self.policy.modes.laws[self.mode]

    def set_mode(self, name: str, t_s: float, state: AircraftState, reason: str = "gcs") -> int:
        """Change mode; returns a MAV_RESULT (ACCEPTED, or why not)."""
        name = name.upper()
        modes = self.policy.modes
        if name not in modes.laws:
            known = name in modes.known
            return mavlink.MAV_RESULT_FAILED if known else mavlink.MAV_RESULT_UNSUPPORTED
        if name in modes.unavailable or (
                modes.laws[name] is ControlLaw.MISSION and self.policy.mission_mode_needs_items
                and not self.mission.has_items):
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if name == modes.attitude_target_mode and self.mode != name:
            refusal = self._targets.refusal(t_s)
            if refusal is not None:
                self._event(t_s, "mode_refused", refusal)
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if name == self.mode:
            return mavlink.MAV_RESULT_ACCEPTED  # as ArduPlane: same mode is a no-op
        old = self.mode
        self.mode = name
        self._enter(name, state, keep_loiter=False)
        self._event(t_s, "mode", f"{old}->{name} ({reason})")
        return mavlink.MAV_RESULT_ACCEPTED

    def _enter(self, name: str, state: AircraftState, keep_loiter: bool) -> None:
        # Any mode change clears the attitude targets' state and the guided extras.
        self._targets.reset(state.bank_rad)
        self._guided_speed_m_s = None
        self._guided_heading = None
        self._alt_target_m = state.alt_m
        self._course_hold_rad = state.course_rad
        self._last_nu = 0.0
        law = self.policy.modes.laws[name]
        if keep_loiter:
            if law is ControlLaw.GUIDED:
                self.guided_wp = self.loiter
            return
        if law is ControlLaw.HOLD:
            self.loiter = self._pending_hold or self._loiter_here(state)
            self._pending_hold = None
        elif law is ControlLaw.RETURN:
            radius, direction = self._flight.loiter_circle()
            home = LoiterSpec(0.0, 0.0, radius, direction, state.alt_m)
            self.loiter = self.policy.return_circle(self.params, home)
        elif law is ControlLaw.GUIDED:
            self.guided_wp = self._loiter_here(state)
        elif law is ControlLaw.MISSION:
            self.mission.restart_if_finished()  # both fly a finished mission again
            self.mission.on_enter()

    # --- attitude set-points ------------------------------------------------------------------

    def handle_set_attitude_target(self, msg: Any, t_s: float) -> bool:
        """Take a SET_ATTITUDE_TARGET; True if it was used (it is a message: no ACK either way)."""
        engaged = self.mode == self.policy.modes.attitude_target_mode
        return self._targets.take(AttitudeTarget.from_message(msg), engaged,
                                  self._flight.attitude_limits(), t_s)

    @property
    def guided_attitude_active(self) -> bool:
        """ArduPlane: GUIDED with a fresh external roll target (as of the last update)."""
        return (self._law() is ControlLaw.GUIDED
                and self._targets.demand(self._t_s).bank_rad is not None)

    # --- commands -----------------------------------------------------------------------------

    def arm(self, arm: bool, force: bool, t_s: float, state: AircraftState) -> int:
        if arm == self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not arm and state.alt_m > 1.0 and not force:
            return self.policy.disarm_refused  # no autopilot disarms in flight unless forced
        self.armed = arm
        self._event(t_s, "arm" if arm else "disarm", "forced" if force else "")
        return mavlink.MAV_RESULT_ACCEPTED

    def do_set_mode(self, base_mode: float, custom: float, sub: float, t_s: float,
                    state: AircraftState) -> int:
        """MAV_CMD_DO_SET_MODE / SET_MODE: custom mode number (ArduPlane) or main/sub (PX4)."""
        if not float_to_int(base_mode, 0) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        name = self.policy.modes.from_command(float_to_int(custom), float_to_int(sub, 0))
        if name is None:
            return mavlink.MAV_RESULT_FAILED
        return self.set_mode(name, t_s, state)

    def change_speed(self, speed_m_s: float) -> int:
        if speed_m_s < 0.0 or not math.isfinite(speed_m_s):
            return mavlink.MAV_RESULT_ACCEPTED  # -1: no change, as both firmwares treat it
        lo, hi = self._flight.airspeed_range_m_s()
        if not lo <= speed_m_s <= hi:
            return mavlink.MAV_RESULT_DENIED
        self._speed_override_m_s = speed_m_s
        return mavlink.MAV_RESULT_ACCEPTED

    def guided_change(self, command: int, p: list[float], t_s: float, state: AircraftState) -> int:
        """ArduPlane's GUIDED_CHANGE_SPEED / _ALTITUDE / _HEADING (GUIDED only)."""
        if not self.policy.modes.has(ControlLaw.GUIDED):
            return mavlink.MAV_RESULT_UNSUPPORTED
        if self._law() is not ControlLaw.GUIDED:
            return mavlink.MAV_RESULT_FAILED
        if command == mavlink.MAV_CMD_GUIDED_CHANGE_SPEED:
            lo, hi = self._flight.airspeed_range_m_s()
            if not (math.isfinite(p[1]) and lo <= p[1] <= hi):
                return mavlink.MAV_RESULT_DENIED
            self._guided_speed_m_s = p[1]
        elif command == mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            if not math.isfinite(p[6]):
                return mavlink.MAV_RESULT_DENIED
            self.guided_wp = replace(self.guided_wp, alt_m=p[6])
        else:
            if not (math.isfinite(p[1]) and math.isfinite(p[2])):
                return mavlink.MAV_RESULT_DENIED
            self._guided_heading = HeadingHold(wrap_angle(math.radians(p[1])), max(p[2], 0.0))
        return mavlink.MAV_RESULT_ACCEPTED

    def reposition(self, flags: float, radius_m: float, ccw: float, north_m: float,
                   east_m: float, alt_m: float | None, t_s: float, state: AircraftState) -> int:
        """MAV_CMD_DO_REPOSITION, already converted to local NED."""
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            return mavlink.MAV_RESULT_DENIED
        change_mode = bool(float_to_int(flags, 0) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        spec = self._reposition_circle(radius_m, ccw, north_m, east_m,
                                       state.alt_m if alt_m is None else alt_m)
        target_mode = self.policy.modes.reposition_mode
        if self.mode != target_mode and not change_mode:
            if not self.policy.defers_reposition:
                return mavlink.MAV_RESULT_FAILED
            self._pending_hold = spec
        else:
            if self.mode != target_mode:
                self.set_mode(target_mode, t_s, state, reason="reposition")
            self._fly_reposition(spec)
        self._event(t_s, "reposition", f"{north_m:.1f},{east_m:.1f} r={spec.radius_m:.0f}")
        return mavlink.MAV_RESULT_ACCEPTED

    def _reposition_circle(self, radius_m: float, ccw: float, north_m: float, east_m: float,
                           alt_m: float) -> LoiterSpec:
        """The circle of a DO_REPOSITION; no usable radius: the loiter radius parameter's."""
        ccw_given = math.isfinite(ccw) and ccw != 0.0
        if math.isfinite(radius_m) and radius_m > 0.0:
            return LoiterSpec(north_m, east_m, radius_m, -1 if ccw_given else 1, alt_m)
        radius, direction = self._flight.loiter_circle()
        return LoiterSpec(north_m, east_m, radius, -1 if ccw_given else direction, alt_m)

    def _fly_reposition(self, spec: LoiterSpec) -> None:
        """Make ``spec`` the circle the (current) reposition mode flies."""
        if self._law() is ControlLaw.GUIDED:
            self.guided_wp, self._guided_heading = spec, None  # the waypoint ends a heading hold
        else:
            self.loiter, self._pending_hold = spec, None

    # --- the control step ---------------------------------------------------------------------

    def update(self, state: AircraftState, t_s: float, dt_s: float) -> Controls:
        """Run failsafes and the mode's controller; the inner-loop set-points for the next step."""
        self._t_s = t_s
        self._check_target_loss(t_s, state)
        return self._limited(self._demand(state, t_s, dt_s), state)

    def _check_target_loss(self, t_s: float, state: AircraftState) -> None:
        if self.mode != self.policy.modes.attitude_target_mode:
            return
        loss = self._targets.loss(t_s)
        if loss is None:
            return
        self._event(t_s, loss.kind, loss.detail)
        if loss.mode is not None:
            self.set_mode(loss.mode, t_s, state, reason="failsafe")

    def _demand(self, state: AircraftState, t_s: float, dt_s: float) -> Demand:
        match self._law():
            case ControlLaw.HOLD | ControlLaw.RETURN:
                bank, nav = self._loiter_bank(self.loiter, state)
                return Demand(bank, self._target_airspeed(), self.loiter.alt_m, nav=nav)
            case ControlLaw.GUIDED:
                return self._fly_guided(state, t_s, dt_s)
            case ControlLaw.MISSION:
                return self._fly_mission(state, t_s, dt_s)
            case ControlLaw.OFFBOARD:
                return self._fly_offboard(t_s, dt_s)
            case ControlLaw.CIRCLE:
                return self._fixed_bank(self.roll_limit_rad / 3.0)
            case ControlLaw.COURSE_HOLD:
                return self._fly_course_hold(state)
            case ControlLaw.WINGS_LEVEL:
                return self._fixed_bank(0.0)

    # --- mission ------------------------------------------------------------------------------

    def load_mission(self, items: list[NavItem]) -> None:
        """A new mission list (local frame), as the mission protocol stored it."""
        self.mission.load(items)

    def set_mission_current(self, seq: int) -> bool:
        return self.mission.set_current(seq)

    @property
    def mission_running(self) -> bool:
        """In the mission mode with a mission (ArduPlane refuses MISSION_CLEAR_ALL then)."""
        return self._law() is ControlLaw.MISSION and self.mission.has_items

    def mission_current(self) -> tuple[int, int, int, int]:
        """MISSION_CURRENT's (seq, total, mission_state, mission_mode)."""
        runner, in_mode = self.mission, self._law() is ControlLaw.MISSION
        total = len(runner.items)
        if not runner.has_items:
            state = mavlink.MISSION_STATE_NO_MISSION
        elif runner.finished:
            state = mavlink.MISSION_STATE_COMPLETE
        elif in_mode:
            state = mavlink.MISSION_STATE_ACTIVE
        elif runner.started and self.policy.mission_mode_needs_items:
            state = mavlink.MISSION_STATE_PAUSED
        else:
            state = mavlink.MISSION_STATE_NOT_STARTED
        # ArduPlane: 1 in a mode that flies the mission, else 0; PX4: 1, else 2 (suspended).
        mode = 1 if in_mode else (2 if self.policy.mission_mode_needs_items else 0)
        return (runner.current if runner.has_items else 0), total, state, mode

    def _fly_mission(self, state: AircraftState, t_s: float, dt_s: float) -> Demand:
        radius, direction = self._flight.loiter_circle()
        period_s, damping = self._flight.l1_tuning()
        l1_m = damping * period_s * max(state.groundspeed_m_s, 0.1) / math.pi
        acc = Acceptance(self._flight.wp_radius_m(), self._flight.alt_radius_m(), l1_m)
        was_finished = self.mission.finished
        step = self.mission.step(state.north_m, state.east_m, state.alt_m, state.course_rad,
                                 t_s, acc, radius, direction)
        if step.airspeed_m_s is not None:
            self.change_speed(step.airspeed_m_s)
        if self.mission.finished and not was_finished:
            self._event(t_s, "mission_end", f"after item {self.mission.current}")
            if step.change_mode is None:
                self.texts.append((mavlink.MAV_SEVERITY_INFO, "Mission finished, loitering"))
        if step.change_mode is not None:
            if self.mission.finished:
                self.texts.append((mavlink.MAV_SEVERITY_INFO,
                                   "Mission complete, changing mode to RTL"))
            self.set_mode(step.change_mode, t_s, state, reason="mission")
            return self._demand(state, t_s, dt_s)
        target = step.target or self.mission.end_circle(state.alt_m, radius, direction,
                                                        (state.north_m, state.east_m))
        speed = self._target_airspeed()
        if isinstance(target, Leg):
            out = l1_waypoint(state.north_m, state.east_m, state.vel_north_m_s,
                              state.vel_east_m_s, state.heading_rad, target.a_north_m,
                              target.a_east_m, target.b_north_m, target.b_east_m, period_s,
                              damping, self._last_nu)
            self._last_nu = out.nu_rad
            return Demand(bank_from_accel(out.lateral_accel_m_s2), speed, target.alt_m,
                          nav=NavOutput(nav_bearing_rad=out.nav_bearing_rad,
                                        target_bearing_rad=math.atan2(
                                            target.b_east_m - state.east_m,
                                            target.b_north_m - state.north_m),
                                        wp_dist_m=out.distance_to_b_m,
                                        xtrack_error_m=out.crosstrack_m))
        if isinstance(target, Climb):
            return Demand(0.0, speed, target.alt_m, nav=NavOutput(
                nav_bearing_rad=state.course_rad, target_bearing_rad=state.course_rad))
        bank, nav = self._loiter_bank(target, state)
        return Demand(bank, speed, target.alt_m, nav=nav)

    # --- orbit (PX4) ----------------------------------------------------------------------------

    def orbit(self, spec: LoiterSpec, t_s: float, state: AircraftState) -> int:
        """MAV_CMD_DO_ORBIT: fly ``spec`` in the orbit mode (PX4's POSCTL/ORBIT nav state)."""
        mode = self.policy.modes.orbit_mode
        if mode is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if not self.armed or state.alt_m < 1.0:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if self.mode != mode:
            self._pending_hold = spec
            result = self.set_mode(mode, t_s, state, reason="orbit")
            if result != mavlink.MAV_RESULT_ACCEPTED:
                self._pending_hold = None
                return result
        self.loiter = spec
        self._event(t_s, "orbit", f"{spec.centre_north_m:.1f},{spec.centre_east_m:.1f} "
                                  f"r={spec.radius_m:.0f} dir={spec.direction:+d}")
        return mavlink.MAV_RESULT_ACCEPTED

    @property
    def orbiting(self) -> bool:
        return self.mode == self.policy.modes.orbit_mode

    def _fixed_bank(self, bank_rad: float) -> Demand:
        return Demand(bank_rad, self._target_airspeed(), self._alt_target_m)

    def _fly_course_hold(self, state: AircraftState) -> Demand:
        accel = heading_hold_accel(state.course_rad, self._course_hold_rad, state.groundspeed_m_s)
        return Demand(bank_from_accel(accel), self._target_airspeed(), self._alt_target_m,
                      nav=NavOutput(nav_bearing_rad=self._course_hold_rad))

    def _fly_guided(self, state: AircraftState, t_s: float, dt_s: float) -> Demand:
        """ArduPlane GUIDED: fresh attitude targets over the heading hold or the guided loiter."""
        ext = self._external_demand(t_s, dt_s)
        if ext.bank_rad is not None:
            bank, nav = ext.bank_rad, NavOutput()
        elif self._guided_heading is not None:
            bank, nav = self._heading_hold_bank(self._guided_heading, state)
        else:
            bank, nav = self._loiter_bank(self.guided_wp, state)
        speed = (self._guided_speed_m_s if self._guided_speed_m_s is not None
                 else self._target_airspeed())
        return Demand(bank, self._airspeed_for(ext, speed), self.guided_wp.alt_m, ext.pitch_rad,
                      nav)

    def _fly_offboard(self, t_s: float, dt_s: float) -> Demand:
        """PX4 OFFBOARD: the latest set-point (wings level before there is one)."""
        ext = self._external_demand(t_s, dt_s)
        if ext.bank_rad is None:
            return self._fixed_bank(0.0)
        return Demand(ext.bank_rad, self._airspeed_for(ext, self._target_airspeed()),
                      self._alt_target_m, ext.pitch_rad)

    def _external_demand(self, t_s: float, dt_s: float) -> ExternalDemand:
        self._targets.advance(dt_s, self._flight.attitude_limits())
        return self._targets.demand(t_s)

    def _airspeed_for(self, ext: ExternalDemand, airspeed_m_s: float) -> float:
        """A throttle target's airspeed, else ``airspeed_m_s``."""
        if ext.throttle is None:
            return airspeed_m_s
        return self._flight.throttle_to_airspeed(ext.throttle)

    def _target_airspeed(self) -> float:
        if self._speed_override_m_s is not None:
            return self._speed_override_m_s
        return self.cruise_airspeed_m_s

    def _heading_hold_bank(self, hold: HeadingHold,
                           state: AircraftState) -> tuple[float, NavOutput]:
        accel = heading_hold_accel(state.course_rad, hold.course_rad, state.groundspeed_m_s)
        if hold.max_accel_m_s2 > 0.0:
            accel = min(max(accel, -hold.max_accel_m_s2), hold.max_accel_m_s2)
        return bank_from_accel(accel), NavOutput(nav_bearing_rad=hold.course_rad,
                                                 target_bearing_rad=hold.course_rad)

    def _loiter_bank(self, spec: LoiterSpec, state: AircraftState) -> tuple[float, NavOutput]:
        period_s, damping = self._flight.l1_tuning()
        out = l1_loiter(state.north_m, state.east_m, state.vel_north_m_s, state.vel_east_m_s,
                        state.heading_rad, spec.centre_north_m, spec.centre_east_m,
                        spec.radius_m, spec.direction, period_s, damping, self._last_nu)
        self._last_nu = out.nu_rad
        return bank_from_accel(out.lateral_accel_m_s2), NavOutput(
            nav_bearing_rad=out.nav_bearing_rad,
            target_bearing_rad=out.nav_bearing_rad,
            wp_dist_m=out.distance_to_centre_m,
            xtrack_error_m=out.crosstrack_m,
        )

    def _limited(self, demand: Demand, state: AircraftState) -> Controls:
        """The demand within the roll and pitch limits, as inner-loop set-points; the report."""
        limits = self._flight.attitude_limits()
        bank = limits.clamp_roll(demand.bank_rad)
        airspeed, alt, pitch = demand.airspeed_m_s, demand.alt_m, demand.pitch_rad
        if pitch is not None:
            pitch = limits.clamp_pitch(pitch)
            # The altitude loop's set-point that makes climb = V sin(pitch) through its lag.
            alt = state.alt_m + state.airspeed_m_s * math.sin(pitch) * self._alt_tau_s
            self._alt_target_m = state.alt_m
        elif not self.armed:
            airspeed, alt = self._flight.airspeed_range_m_s()[0], 0.0  # motor off: glide down
        nav = demand.nav  # its bearings and distances, with this step's errors
        self.nav = NavOutput(nav_roll_rad=bank,
                             nav_pitch_rad=pitch if pitch is not None else 0.0,
                             nav_bearing_rad=nav.nav_bearing_rad,
                             target_bearing_rad=nav.target_bearing_rad,
                             wp_dist_m=nav.wp_dist_m, alt_error_m=alt - state.alt_m,
                             aspd_error_m_s=airspeed - state.airspeed_m_s,
                             xtrack_error_m=nav.xtrack_error_m)
        return Controls(bank_rad=bank, airspeed_m_s=airspeed, alt_m=alt)
