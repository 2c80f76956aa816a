"""The autopilot state machine of both personalities (sans-io: messages and time in).

Frame: local NED about the scenario origin (= home); radians and SI inside.
Time ``t_s`` is the emulator's simulated clock, always an argument.

What it mimics (see ``shared/design/MAVLINK.md``):

ArduPlane
  - ``SET_ATTITUDE_TARGET`` is used in GUIDED only (ignored otherwise, no ACK).
    ``mask = ~type_mask & 0b10000111``; bit 7 set (ATTITUDE_IGNORE clear): roll,
    pitch and yaw from ``q``; otherwise roll from ``q`` if the roll-rate ignore
    bit is clear, pitch if the pitch-rate bit is clear (yaw is not modelled).
    Throttle (``thrust`` 0..1) is used when THROTTLE_IGNORE (64) is clear. Body
    rates are never used. Roll is clamped to ``ROLL_LIMIT_DEG``, pitch to
    ``PTCH_LIM_*_DEG``. ``type_mask = 198`` is roll only (pitch and throttle
    stay with TECS: altitude and airspeed hold).
  - Each axis times out ``GUIDED_TIMEOUT`` s (default 3) after its last target
    and falls back to the guided loiter around the guided waypoint (the
    position at GUIDED entry unless moved by ``DO_REPOSITION``). Any mode change
    clears the external attitude state.
  - ``DO_REPOSITION`` (COMMAND_INT: param2 flags, param3 radius, param4 != 0
    CCW, x/y lat/lon 1e7, z alt) is accepted in GUIDED or with
    MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (then it enters GUIDED), else FAILED.
  - ``GUIDED_CHANGE_SPEED`` / ``_ALTITUDE`` / ``_HEADING`` (43000-43002) in
    GUIDED only.
PX4
  - ``SET_ATTITUDE_TARGET`` is recorded in every mode (PX4 receives the stream
    before the switch) and flown only in OFFBOARD: attitude (ATTITUDE_IGNORE
    clear) or body rates (integrated), with ``thrust`` mapped to airspeed
    (THROTTLE_IGNORE set: trim airspeed).
  - OFFBOARD is refused (MAV_RESULT_TEMPORARILY_REJECTED) unless set-points are
    flowing at > 2 Hz (two within the last second, the latest within 0.5 s and
    within ``COM_OF_LOSS_T``).
  - In OFFBOARD, a gap longer than ``COM_OF_LOSS_T`` (default 1 s) runs the
    ``COM_OBL_RC_ACT`` failsafe: 0 Position (POSCTL), 1 Altitude (ALTCTL),
    2 Manual, 3 Return (RTL), 4 Land (emulated as a loiter over home),
    5 Hold (LOITER), 6/7 (terminate/disarm) are emulated as Hold.
  - ``DO_REPOSITION`` moves the Hold point (and enters Hold with the
    CHANGE_MODE flag or when already in Hold).

Both: LOITER / RTL / the ArduPlane guided fallback fly the L1 loiter of
:mod:`sim_bridge.autopilot.l1`; manual-type modes hold wings level, altitude
and airspeed (sticks centred); ArduPlane CIRCLE banks at a third of the roll
limit, as Plane does.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Any, Literal

from sim_bridge.angles import wrap_angle
from sim_bridge.autopilot import modes
from sim_bridge.autopilot.l1 import bank_from_accel, heading_hold_accel, l1_loiter
from sim_bridge.autopilot.params import ParamTable
from sim_bridge.dynamics.fixed_wing import AircraftState, Controls
from tracking_dialect import mavlink

Personality = Literal["ardupilot", "px4"]

ATT_IGNORE_ROLL_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE  # 1
ATT_IGNORE_PITCH_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE  # 2
ATT_IGNORE_YAW_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE  # 4
ATT_IGNORE_THROTTLE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE  # 64
ATT_IGNORE_ATTITUDE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # 128
FORCE_ARM_MAGIC = 21196.0
OFFBOARD_MIN_RATE_WINDOW_S = 1.0
OFFBOARD_MAX_GAP_S = 0.5

_PX4_OFFBOARD_LOSS_MODE = {0: "POSCTL", 1: "ALTCTL", 2: "MANUAL", 3: "RTL", 4: "LAND",
                           5: "LOITER", 6: "LOITER", 7: "LOITER"}


def quaternion_to_euler(q: Any) -> tuple[float, float, float]:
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


def float_to_int(value: float, default: int = -1) -> int:
    """A command parameter as an integer; NaN, inf and out-of-range give ``default``."""
    if not math.isfinite(value) or abs(value) > 2**53:
        return default
    return int(value)


@dataclass(frozen=True, slots=True)
class LoiterSpec:
    """A loiter circle: centre (NED), radius, direction (+1 CW, -1 CCW), altitude above home."""

    centre_north_m: float
    centre_east_m: float
    radius_m: float
    direction: int
    alt_m: float

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ValueError("direction must be +1 (CW) or -1 (CCW)")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m must be > 0, got {self.radius_m}")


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
    kind: str  # "mode", "failsafe", "guided_timeout", "arm", "disarm", "reposition"
    detail: str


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
        if personality not in ("ardupilot", "px4"):
            raise ValueError(f"unknown personality {personality!r}")
        self.personality: Personality = personality
        self.sysid = sysid
        self.params = params
        self.armed = armed
        self.events: list[Event] = []
        self.nav = NavOutput()
        self._t_s = state.t_s
        self._alt_tau_s = altitude_time_constant_s
        self._last_nu = 0.0
        self._alt_target_m = state.alt_m
        self._speed_override_m_s: float | None = None
        self._guided_speed_m_s: float | None = None
        self._guided_heading: tuple[float, float] | None = None  # (course_rad, max_accel)
        # ArduPlane forced axes: (value, t_s) or None.
        self._forced_roll: tuple[float, float] | None = None
        self._forced_pitch: tuple[float, float] | None = None
        self._forced_throttle: tuple[float, float] | None = None
        self._guided_timed_out = False
        # PX4 offboard set-points.
        self._sp_times: collections.deque[float] = collections.deque(maxlen=8)
        self._sp: dict[str, Any] | None = None
        self._rate_bank_rad = 0.0
        self._rate_pitch_rad = 0.0
        self._pending_hold: LoiterSpec | None = None
        self._course_hold_rad = state.course_rad
        self.loiter: LoiterSpec = initial_loiter or self._loiter_here(state)
        self.guided_wp: LoiterSpec = self.loiter
        if mode not in self.flyable_modes():
            raise ValueError(f"{personality} cannot start in mode {mode!r}")
        self.mode = mode
        self._enter(mode, state, keep_loiter=initial_loiter is not None)

    # --- identity -----------------------------------------------------------------------------

    def flyable_modes(self) -> frozenset[str]:
        return modes.ARDUPLANE_FLYABLE if self.personality == "ardupilot" else modes.PX4_FLYABLE

    def heartbeat(self) -> modes.HeartbeatFields:
        if self.personality == "ardupilot":
            return modes.arduplane_heartbeat(self.mode, self.armed)
        return modes.px4_heartbeat(self.mode, self.armed)

    @property
    def roll_limit_rad(self) -> float:
        if self.personality == "px4":
            return math.radians(self.params["FW_R_LIM"])
        if "ROLL_LIMIT_DEG" in self.params:
            return math.radians(self.params["ROLL_LIMIT_DEG"])
        return math.radians(self.params["LIM_ROLL_CD"] / 100.0)  # builds before 4.5

    def _pitch_limits_rad(self) -> tuple[float, float]:
        if self.personality == "ardupilot" and "PTCH_LIM_MIN_DEG" in self.params:
            lo, hi = self.params["PTCH_LIM_MIN_DEG"], self.params["PTCH_LIM_MAX_DEG"]
        elif self.personality == "ardupilot":
            lo, hi = self.params["LIM_PITCH_MIN"] / 100.0, self.params["LIM_PITCH_MAX"] / 100.0
        else:
            lo, hi = self.params["FW_P_LIM_MIN"], self.params["FW_P_LIM_MAX"]
        return math.radians(lo), math.radians(hi)

    @property
    def cruise_airspeed_m_s(self) -> float:
        if self.personality == "px4":
            return self.params["FW_AIRSPD_TRIM"]
        if "AIRSPEED_CRUISE" in self.params:
            return self.params["AIRSPEED_CRUISE"]
        return self.params["TRIM_ARSPD_CM"] / 100.0

    def _airspeed_range_m_s(self) -> tuple[float, float]:
        if self.personality == "ardupilot" and "AIRSPEED_MIN" in self.params:
            return self.params["AIRSPEED_MIN"], self.params["AIRSPEED_MAX"]
        if self.personality == "ardupilot":
            return self.params["ARSPD_FBW_MIN"], self.params["ARSPD_FBW_MAX"]
        return self.params["FW_AIRSPD_MIN"], self.params["FW_AIRSPD_MAX"]

    def _loiter_radius(self) -> tuple[float, int]:
        if self.personality == "ardupilot":
            r = self.params["WP_LOITER_RAD"]
            return max(abs(r), 1.0), (-1 if r < 0 else 1)
        return self.params["NAV_LOITER_RAD"], 1

    def _loiter_here(self, state: AircraftState, alt_m: float | None = None) -> LoiterSpec:
        radius, direction = self._loiter_radius()
        return LoiterSpec(state.north_m, state.east_m, radius, direction,
                          state.alt_m if alt_m is None else alt_m)

    # --- modes --------------------------------------------------------------------------------

    def _event(self, t_s: float, kind: str, detail: str) -> None:
        self.events.append(Event(t_s, kind, detail))

    def set_mode(self, name: str, t_s: float, state: AircraftState, reason: str = "gcs") -> int:
        """Change mode; returns a MAV_RESULT (ACCEPTED, or why not)."""
        name = name.upper()
        if name not in self.flyable_modes():
            known = modes.ARDUPLANE_MODES if self.personality == "ardupilot" else modes.PX4_MODES
            return mavlink.MAV_RESULT_FAILED if name in known else mavlink.MAV_RESULT_UNSUPPORTED
        if (self.personality == "px4" and name == "OFFBOARD" and self.mode != "OFFBOARD"
                and not self.offboard_stream_flowing(t_s)):
            self._event(t_s, "mode_refused", "OFFBOARD: no set-point stream > 2 Hz")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if self.personality == "px4" and name == "MISSION":
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # no mission on board
        if name == self.mode:
            return mavlink.MAV_RESULT_ACCEPTED  # as ArduPlane: same mode is a no-op
        old = self.mode
        self.mode = name
        self._enter(name, state, keep_loiter=False)
        self._event(t_s, "mode", f"{old}->{name} ({reason})")
        return mavlink.MAV_RESULT_ACCEPTED

    def _enter(self, name: str, state: AircraftState, keep_loiter: bool) -> None:
        # Any mode change clears the external attitude state (ArduPlane) and guided extras.
        self._forced_roll = self._forced_pitch = self._forced_throttle = None
        self._guided_timed_out = False
        self._guided_speed_m_s = None
        self._guided_heading = None
        self._alt_target_m = state.alt_m
        self._course_hold_rad = state.course_rad
        self._last_nu = 0.0
        self._rate_bank_rad, self._rate_pitch_rad = state.bank_rad, 0.0
        if keep_loiter:
            if name == "GUIDED":
                self.guided_wp = self.loiter
            return
        if name == "LOITER":
            if self.personality == "px4" and self._pending_hold is not None:
                self.loiter, self._pending_hold = self._pending_hold, None
            else:
                self.loiter = self._loiter_here(state)
        elif name in ("RTL", "AUTO", "LAND"):
            self.loiter = self._rtl_loiter(state)
        elif name == "GUIDED":
            self.guided_wp = self._loiter_here(state)

    def _rtl_loiter(self, state: AircraftState) -> LoiterSpec:
        radius, direction = self._loiter_radius()
        if self.personality == "ardupilot":
            rtl_r = self.params["RTL_RADIUS"]
            if rtl_r != 0:
                radius, direction = abs(rtl_r), (-1 if rtl_r < 0 else 1)
            alt_cm = self.params["ALT_HOLD_RTL"]
            alt = state.alt_m if alt_cm < 0 else alt_cm / 100.0
        else:
            alt = max(state.alt_m, self.params["RTL_RETURN_ALT"])
        return LoiterSpec(0.0, 0.0, radius, direction, alt)

    # --- attitude set-points ------------------------------------------------------------------

    def handle_set_attitude_target(self, msg: Any, t_s: float) -> bool:
        """Take a SET_ATTITUDE_TARGET; True if it was used (it is a message: no ACK either way)."""
        type_mask = int(msg.type_mask)
        try:
            roll, pitch, _yaw = quaternion_to_euler(msg.q)
            q_ok = True
        except ValueError:
            roll = pitch = 0.0
            q_ok = False
        if self.personality == "ardupilot":
            return self._arduplane_attitude(type_mask, roll, pitch, q_ok, float(msg.thrust), t_s)
        return self._px4_attitude(type_mask, roll, pitch, q_ok, msg, t_s)

    def _arduplane_attitude(self, type_mask: int, roll: float, pitch: float, q_ok: bool,
                            thrust: float, t_s: float) -> bool:
        if self.mode != "GUIDED":
            return False
        mask = ~type_mask & 0b10000111
        use_roll = bool(mask & 0b10000000) or bool(mask & 0b00000001)
        use_pitch = bool(mask & 0b10000000) or bool(mask & 0b00000010)
        use_throttle = not type_mask & ATT_IGNORE_THROTTLE
        used = False
        if q_ok and use_roll and math.isfinite(roll):
            lim = self.roll_limit_rad
            self._forced_roll = (min(max(roll, -lim), lim), t_s)
            used = True
        if q_ok and use_pitch and math.isfinite(pitch):
            lo, hi = self._pitch_limits_rad()
            self._forced_pitch = (min(max(pitch, lo), hi), t_s)
            used = True
        if use_throttle and math.isfinite(thrust):
            self._forced_throttle = (min(max(thrust, 0.0), 1.0), t_s)
            used = True
        if used:
            self._guided_timed_out = False
        return used

    def _px4_attitude(self, type_mask: int, roll: float, pitch: float, q_ok: bool, msg: Any,
                      t_s: float) -> bool:
        use_att = not type_mask & ATT_IGNORE_ATTITUDE
        rates = {
            "roll_rate": None if type_mask & ATT_IGNORE_ROLL_RATE else float(msg.body_roll_rate),
            "pitch_rate": None if type_mask & ATT_IGNORE_PITCH_RATE else float(msg.body_pitch_rate),
        }
        if use_att and not q_ok:
            return False
        if not use_att and rates["roll_rate"] is None and rates["pitch_rate"] is None:
            return False
        thrust = None if type_mask & ATT_IGNORE_THROTTLE else float(msg.thrust)
        if thrust is not None and not math.isfinite(thrust):
            return False
        self._sp = {"attitude": use_att, "roll": roll, "pitch": pitch, "thrust": thrust, **rates}
        self._sp_times.append(t_s)
        return self.mode == "OFFBOARD"

    def offboard_stream_flowing(self, t_s: float) -> bool:
        """PX4's pre-condition for OFFBOARD: set-points arriving at > 2 Hz, and fresh."""
        if not self._sp_times:
            return False
        recent = [t for t in self._sp_times if t_s - t <= OFFBOARD_MIN_RATE_WINDOW_S]
        last_age = t_s - self._sp_times[-1]
        return (len(recent) >= 2 and last_age <= OFFBOARD_MAX_GAP_S
                and last_age <= self.params["COM_OF_LOSS_T"])

    def _axis_fresh(self, axis: tuple[float, float] | None, t_s: float) -> bool:
        return axis is not None and t_s - axis[1] < self.guided_timeout_s

    @property
    def guided_timeout_s(self) -> float:
        """GUIDED_TIMEOUT, or the 3 s hard-coded in builds without the parameter."""
        return self.params.get("GUIDED_TIMEOUT", 3.0)

    @property
    def guided_attitude_active(self) -> bool:
        """ArduPlane: GUIDED with a fresh external roll target (as of the last update)."""
        return self.mode == "GUIDED" and self._axis_fresh(self._forced_roll, self._t_s)

    # --- commands -----------------------------------------------------------------------------

    def arm(self, arm: bool, force: bool, t_s: float, state: AircraftState) -> int:
        if arm == self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not arm and state.alt_m > 1.0 and not force:
            # Both autopilots refuse to disarm in flight unless forced.
            return (mavlink.MAV_RESULT_FAILED if self.personality == "ardupilot"
                    else mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
        self.armed = arm
        self._event(t_s, "arm" if arm else "disarm", "forced" if force else "")
        return mavlink.MAV_RESULT_ACCEPTED

    def do_set_mode(self, base_mode: float, custom: float, sub: float, t_s: float,
                    state: AircraftState) -> int:
        """MAV_CMD_DO_SET_MODE / SET_MODE: custom mode number (ArduPlane) or main/sub (PX4)."""
        if not float_to_int(base_mode, 0) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if self.personality == "ardupilot":
            name = modes.ARDUPLANE_MODE_NAMES.get(float_to_int(custom))
        else:
            name = modes.px4_mode_from_command(float_to_int(custom), float_to_int(sub, 0))
        if name is None:
            return mavlink.MAV_RESULT_FAILED
        return self.set_mode(name, t_s, state)

    def change_speed(self, speed_m_s: float) -> int:
        if speed_m_s < 0.0 or not math.isfinite(speed_m_s):
            return mavlink.MAV_RESULT_ACCEPTED  # -1: no change, as both firmwares treat it
        lo, hi = self._airspeed_range_m_s()
        if not lo <= speed_m_s <= hi:
            return mavlink.MAV_RESULT_DENIED
        self._speed_override_m_s = speed_m_s
        return mavlink.MAV_RESULT_ACCEPTED

    def guided_change(self, command: int, p: list[float], t_s: float, state: AircraftState) -> int:
        """ArduPlane's GUIDED_CHANGE_SPEED / _ALTITUDE / _HEADING (GUIDED only)."""
        if self.personality != "ardupilot":
            return mavlink.MAV_RESULT_UNSUPPORTED
        if self.mode != "GUIDED":
            return mavlink.MAV_RESULT_FAILED
        if command == mavlink.MAV_CMD_GUIDED_CHANGE_SPEED:
            lo, hi = self._airspeed_range_m_s()
            if not (math.isfinite(p[1]) and lo <= p[1] <= hi):
                return mavlink.MAV_RESULT_DENIED
            self._guided_speed_m_s = p[1]
        elif command == mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            if not math.isfinite(p[6]):
                return mavlink.MAV_RESULT_DENIED
            self._alt_target_m = p[6]
            self.guided_wp = LoiterSpec(self.guided_wp.centre_north_m, self.guided_wp.centre_east_m,
                                        self.guided_wp.radius_m, self.guided_wp.direction, p[6])
        else:
            if not (math.isfinite(p[1]) and math.isfinite(p[2])):
                return mavlink.MAV_RESULT_DENIED
            self._guided_heading = (wrap_angle(math.radians(p[1])), max(p[2], 0.0))
        return mavlink.MAV_RESULT_ACCEPTED

    def reposition(self, flags: float, radius_m: float, ccw: float, north_m: float,
                   east_m: float, alt_m: float | None, t_s: float, state: AircraftState) -> int:
        """MAV_CMD_DO_REPOSITION, already converted to local NED."""
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            return mavlink.MAV_RESULT_DENIED
        change_mode = bool(float_to_int(flags, 0) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        default_r, default_dir = self._loiter_radius()
        direction = -1 if (math.isfinite(ccw) and ccw != 0.0) else 1
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            radius_m, direction = default_r, (default_dir if not math.isfinite(ccw) or ccw == 0.0
                                              else direction)
        alt = state.alt_m if alt_m is None else alt_m
        spec = LoiterSpec(north_m, east_m, radius_m, direction, alt)
        if self.personality == "ardupilot":
            if not (change_mode or self.mode == "GUIDED"):
                return mavlink.MAV_RESULT_FAILED
            if self.mode != "GUIDED":
                self.set_mode("GUIDED", t_s, state, reason="reposition")
            self.guided_wp = spec
            self._guided_heading = None
            self._alt_target_m = alt
        else:
            if change_mode or self.mode == "LOITER":
                self._pending_hold = spec
                if self.mode == "LOITER":
                    self.loiter, self._pending_hold = spec, None
                else:
                    self.set_mode("LOITER", t_s, state, reason="reposition")
            else:
                self._pending_hold = spec  # used by the next Hold, e.g. the offboard failsafe
        self._event(t_s, "reposition", f"{north_m:.1f},{east_m:.1f} r={radius_m:.0f}")
        return mavlink.MAV_RESULT_ACCEPTED

    # --- the control step ---------------------------------------------------------------------

    def _target_airspeed(self) -> float:
        if self.mode == "GUIDED" and self._guided_speed_m_s is not None:
            return self._guided_speed_m_s
        if self._speed_override_m_s is not None:
            return self._speed_override_m_s
        return self.cruise_airspeed_m_s

    def _throttle_to_airspeed(self, throttle: float) -> float:
        """Steady-state airspeed of a throttle (0..1): piecewise linear through trim."""
        lo, hi = self._airspeed_range_m_s()
        trim_v = self.cruise_airspeed_m_s
        trim_t = (self.params["TRIM_THROTTLE"] / 100.0 if self.personality == "ardupilot"
                  else self.params["FW_THR_TRIM"])
        trim_t = min(max(trim_t, 0.05), 0.95)
        if throttle <= trim_t:
            return lo + (trim_v - lo) * throttle / trim_t
        return trim_v + (hi - trim_v) * (throttle - trim_t) / (1.0 - trim_t)

    def _loiter_bank(self, spec: LoiterSpec, state: AircraftState) -> float:
        if self.personality == "ardupilot":
            period, damping = self.params["NAVL1_PERIOD"], self.params["NAVL1_DAMPING"]
        else:
            period, damping = self.params["FW_L1_PERIOD"], self.params["FW_L1_DAMPING"]
        out = l1_loiter(state.north_m, state.east_m, state.vel_north_m_s, state.vel_east_m_s,
                        state.heading_rad, spec.centre_north_m, spec.centre_east_m,
                        spec.radius_m, spec.direction, period, damping, self._last_nu)
        self._last_nu = out.nu_rad
        bank = bank_from_accel(out.lateral_accel_m_s2)
        self.nav = NavOutput(
            nav_bearing_rad=out.nav_bearing_rad,
            target_bearing_rad=out.nav_bearing_rad,
            wp_dist_m=out.distance_to_centre_m,
            xtrack_error_m=out.crosstrack_m,
        )
        return bank

    def _check_failsafes(self, t_s: float, state: AircraftState) -> None:
        if self.personality == "px4" and self.mode == "OFFBOARD":
            last = self._sp_times[-1] if self._sp_times else -math.inf
            if t_s - last > self.params["COM_OF_LOSS_T"]:
                action = int(self.params["COM_OBL_RC_ACT"])
                target = _PX4_OFFBOARD_LOSS_MODE.get(action, "LOITER")
                self._event(t_s, "failsafe", f"offboard lost -> COM_OBL_RC_ACT {action} {target}")
                self.set_mode(target, t_s, state, reason="failsafe")
        if self.personality == "ardupilot" and self.mode == "GUIDED" \
                and self._forced_roll is not None and not self._guided_timed_out \
                and not self._axis_fresh(self._forced_roll, t_s):
            self._guided_timed_out = True
            self._event(t_s, "guided_timeout", "attitude target timeout -> guided loiter")

    def update(self, state: AircraftState, t_s: float, dt_s: float) -> Controls:
        """Run failsafes and the mode's controller; the inner-loop set-points for the next step."""
        self._t_s = t_s
        self._check_failsafes(t_s, state)
        lim = self.roll_limit_rad
        airspeed = self._target_airspeed()
        alt = self._alt_target_m
        pitch_cmd: float | None = None
        mode = self.mode
        if mode == "GUIDED":
            alt = self.guided_wp.alt_m
            if self._axis_fresh(self._forced_roll, t_s):
                assert self._forced_roll is not None
                bank = self._forced_roll[0]
                self.nav = NavOutput()
            elif self._guided_heading is not None:
                course, max_acc = self._guided_heading
                acc = heading_hold_accel(state.course_rad, course, state.groundspeed_m_s)
                if max_acc > 0.0:
                    acc = min(max(acc, -max_acc), max_acc)
                bank = bank_from_accel(acc)
                self.nav = NavOutput(nav_bearing_rad=course, target_bearing_rad=course)
            else:
                bank = self._loiter_bank(self.guided_wp, state)
            if self._axis_fresh(self._forced_pitch, t_s):
                assert self._forced_pitch is not None
                pitch_cmd = self._forced_pitch[0]
            if self._axis_fresh(self._forced_throttle, t_s):
                assert self._forced_throttle is not None
                airspeed = self._throttle_to_airspeed(self._forced_throttle[0])
        elif mode == "OFFBOARD" and self._sp is not None:
            sp = self._sp
            if sp["attitude"]:
                bank = sp["roll"]
                pitch_cmd = sp["pitch"]
            else:
                if sp["roll_rate"] is not None:
                    self._rate_bank_rad += sp["roll_rate"] * dt_s
                if sp["pitch_rate"] is not None:
                    self._rate_pitch_rad += sp["pitch_rate"] * dt_s
                self._rate_bank_rad = min(max(self._rate_bank_rad, -lim), lim)
                lo, hi = self._pitch_limits_rad()
                self._rate_pitch_rad = min(max(self._rate_pitch_rad, lo), hi)
                bank, pitch_cmd = self._rate_bank_rad, self._rate_pitch_rad
            if sp["thrust"] is not None:
                airspeed = self._throttle_to_airspeed(min(max(sp["thrust"], 0.0), 1.0))
            self.nav = NavOutput()
        elif mode in ("LOITER", "RTL", "AUTO", "LAND"):
            alt = self.loiter.alt_m
            bank = self._loiter_bank(self.loiter, state)
        elif mode == "CIRCLE":
            bank = lim / 3.0
            self.nav = NavOutput()
        elif mode == "POSCTL":
            acc = heading_hold_accel(state.course_rad, self._course_hold_rad, state.groundspeed_m_s)
            bank = bank_from_accel(acc)
            self.nav = NavOutput(nav_bearing_rad=self._course_hold_rad)
        else:
            bank = 0.0  # sticks centred: wings level
            self.nav = NavOutput()
        bank = min(max(bank, -lim), lim)
        if pitch_cmd is not None:
            lo, hi = self._pitch_limits_rad()
            pitch_cmd = min(max(pitch_cmd, lo), hi)
            # The altitude loop's set-point that makes climb = V sin(pitch) through its lag.
            alt = state.alt_m + state.airspeed_m_s * math.sin(pitch_cmd) * self._alt_tau_s
            self._alt_target_m = state.alt_m
        elif not self.armed:
            airspeed, alt = self._airspeed_range_m_s()[0], 0.0  # motor off: glide down
        nav_pitch = pitch_cmd if pitch_cmd is not None else 0.0
        self.nav = NavOutput(
            nav_roll_rad=bank,
            nav_pitch_rad=nav_pitch,
            nav_bearing_rad=self.nav.nav_bearing_rad,
            target_bearing_rad=self.nav.target_bearing_rad,
            wp_dist_m=self.nav.wp_dist_m,
            alt_error_m=alt - state.alt_m,
            aspd_error_m_s=airspeed - state.airspeed_m_s,
            xtrack_error_m=self.nav.xtrack_error_m,
        )
        return Controls(bank_rad=bank, airspeed_m_s=airspeed, alt_m=alt)
