"""Vehicle state tracker: a sans-io view of one autopilot, fed message by message.

Mode and armed state come from the autopilot's own heartbeats only (same
sysid, compid 1, as MAVSDK reads them); link health is the age of the last of
those heartbeats. GLOBAL_POSITION_INT is converted to local NED around a
configured origin, or, when none is configured, around the vehicle's
HOME_POSITION (nothing is reported until one of them is known). Degrees,
1e7 lat/lon, millimetres, centidegrees and ``time_boot_ms`` stop here: what
leaves this module is SI, radians and service-clock seconds.

Everything that steers is checked for what an airframe can do
(:class:`Plausibility`), refused when it cannot be true and counted in
``refused`` by reason: a fix further from the last accepted one than the
airframe can fly in the time between (``position_jump``), a reported ground or
vertical speed beyond the airframe's (``speed_implausible``), a parameter
whose value changes once read (``param_changed``: the first value is kept; the
roll limit is read at start and a change in flight is suspect) or is not
finite (``param_non_finite``). Fixes refused for ``position_reset_s`` in a row
end with the next one taken as a new start (an EKF reset, GPS back after a
glitch), counted in ``position_resets``: the service has not flown on them
meanwhile (a fix older than 1 s is not flown on). Which link address may speak
for the vehicle is the link's business (``connection.MavlinkLink``).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import Any

from companion.adapters.mavlink.modes import (
    Personality,
    is_external_control_mode,
    mode_name,
    personality_of,
)
from companion.core.arc import constant_turn_arc
from companion.core.geometry import GeodeticOrigin, wrap_angle
from companion.core.types import VehicleState
from companion.core.wind import WindFromTelemetry
from tracking_dialect import mavlink

AUTOPILOT_COMPID = 1

# Roll-limit parameters and their scale to radians, per personality.
ROLL_LIMIT_PARAMS: dict[Personality, tuple[tuple[str, float], ...]] = {
    # ArduPlane 4.5+ ROLL_LIMIT_DEG; older builds LIM_ROLL_CD (centidegrees).
    "ardupilot": (("ROLL_LIMIT_DEG", math.radians(1.0)), ("LIM_ROLL_CD", math.radians(0.01))),
    "px4": (("FW_R_LIM", math.radians(1.0)),),
}


@dataclass(frozen=True, slots=True)
class PositionFix:
    """One GLOBAL_POSITION_INT in local NED, stamped on the service clock."""

    t_s: float
    north_m: float
    east_m: float
    down_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    vel_down_m_s: float


@dataclass(frozen=True, slots=True)
class WindEstimate:
    """Mean wind over the last ``time_constant_s`` or so (NED, m/s), service clock.

    ``source`` is "wind_cov" (the autopilot's own WIND_COV), "telemetry" (the
    triangle ground velocity - airspeed along the heading) or "none" (not yet
    known: zero wind is reported).
    """

    north_m_s: float
    east_m_s: float
    source: str
    t_s: float


@dataclass(frozen=True, slots=True)
class Plausibility:
    """What the airframe can do, for refusing own telemetry that cannot be true.

    ``max_ground_speed_m_s`` (m/s, > 0): fastest plausible ground speed, about
    3x the maximum airspeed plus the wind (default 150 m/s); ``max_vertical_speed_m_s``
    (m/s, > 0): fastest climb or sink (default 50 m/s); ``arrival_jitter_s`` (s,
    >= 0): fixes are timed by their arrival, which a stalled read can bunch up,
    so the distance allowed is for ``dt + arrival_jitter_s`` (default 1 s);
    ``position_slack_m`` (m, >= 0): GPS noise and steps (default 30 m);
    ``position_reset_s`` (s, > 0): refused this long in a row, the next fix
    starts the history again (default 5 s).
    """

    max_ground_speed_m_s: float = 150.0
    max_vertical_speed_m_s: float = 50.0
    arrival_jitter_s: float = 1.0
    position_slack_m: float = 30.0
    position_reset_s: float = 5.0

    def __post_init__(self) -> None:
        if not (self.max_ground_speed_m_s > 0.0 and self.max_vertical_speed_m_s > 0.0):
            raise ValueError("the maximum speeds must be > 0 m/s")
        if not (self.arrival_jitter_s >= 0.0 and self.position_slack_m >= 0.0):
            raise ValueError("arrival_jitter_s and position_slack_m must be >= 0")
        if not self.position_reset_s > 0.0:
            raise ValueError("position_reset_s must be > 0 s")

    def speed_plausible(self, fix: PositionFix) -> bool:
        return (math.hypot(fix.vel_north_m_s, fix.vel_east_m_s) <= self.max_ground_speed_m_s
                and abs(fix.vel_down_m_s) <= self.max_vertical_speed_m_s)

    def reachable(self, last: PositionFix, fix: PositionFix) -> bool:
        """Whether the airframe can fly from ``last`` to ``fix`` in the time between."""
        dt_s = max(fix.t_s - last.t_s, 0.0) + self.arrival_jitter_s
        horizontal_m = math.hypot(fix.north_m - last.north_m, fix.east_m - last.east_m)
        vertical_m = abs(fix.down_m - last.down_m)
        return (horizontal_m <= self.max_ground_speed_m_s * dt_s + self.position_slack_m
                and vertical_m <= self.max_vertical_speed_m_s * dt_s + self.position_slack_m)


# Triangle samples pair a fix with the latest VFR_HUD airspeed and ATTITUDE yaw
# (companion.core.wind.WindFromTelemetry); older than this they are not paired.
MAX_AIRSPEED_AGE_S = 2.0  # VFR_HUD comes at ~2 Hz
MAX_ATTITUDE_AGE_S = 0.5


class VehicleTracker:
    """What the service knows of its vehicle (sysid ``sysid``, autopilot compid 1).

    Drive it with ``handle(msg, t_s)``; read ``state(t_s)``, ``link_alive(t_s)``,
    ``in_external_control`` and friends. It never reads a clock.
    """

    def __init__(self, sysid: int, personality: Personality | None = None,
                 origin: GeodeticOrigin | None = None, heartbeat_timeout_s: float = 3.0,
                 history: int = 64, wind_time_constant_s: float = 20.0,
                 plausibility: Plausibility | None = None) -> None:
        if not heartbeat_timeout_s > 0.0:
            raise ValueError("heartbeat_timeout_s must be > 0")
        self.sysid = sysid
        self.configured_personality = personality
        self.personality: Personality | None = personality
        self.origin = origin
        self.origin_from_home = origin is None
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.custom_mode: int | None = None
        self.base_mode = 0
        self.armed = False
        self.last_heartbeat_t_s: float | None = None
        self.heartbeats = 0
        self.mode_changes = 0
        self.fixes: deque[PositionFix] = deque(maxlen=history)
        self.roll_rad = math.nan
        self.yaw_rad = math.nan
        self.attitude_t_s = math.nan
        self.airspeed_m_s = math.nan
        self.vfr_seen = False
        self.home: tuple[float, float, float] | None = None  # lat_rad, lon_rad, alt_m
        self.params: dict[str, float] = {}
        self.acks: dict[int, tuple[int, float]] = {}  # command -> (result, t_s)
        self.wrong_personality = False
        self.yaw_rate_rad_s = 0.0
        self.airspeed_t_s = math.nan
        self.wind_telemetry = WindFromTelemetry(wind_time_constant_s)
        self.wind_cov: tuple[float, float, float] | None = None  # north, east, t_s
        self.plausibility = plausibility if plausibility is not None else Plausibility()
        self.refused: Counter[str] = Counter()  # implausible input, by reason
        self.position_resets = 0
        self._refusing_since_t_s: float | None = None  # first refused fix of a run

    # -- input -----------------------------------------------------------
    def handle(self, msg: Any, t_s: float) -> bool:
        """Take one message; True if it changed the mode seen (first heartbeat too)."""
        if msg.get_srcSystem() != self.sysid:
            return False
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            return self._heartbeat(msg, t_s)
        if msg.get_srcComponent() != AUTOPILOT_COMPID:
            return False
        if mtype == "GLOBAL_POSITION_INT":
            self._position(msg, t_s)
        elif mtype == "ATTITUDE":
            self.roll_rad = float(msg.roll)
            self.yaw_rad = float(msg.yaw)
            self.yaw_rate_rad_s = float(msg.yawspeed)
            self.attitude_t_s = t_s
        elif mtype == "VFR_HUD":
            self.airspeed_m_s = float(msg.airspeed)
            self.airspeed_t_s = t_s
            self.vfr_seen = True
        elif mtype == "WIND_COV":
            wn, we = float(msg.wind_x), float(msg.wind_y)
            if math.isfinite(wn) and math.isfinite(we):
                self.wind_cov = (wn, we, t_s)
        elif mtype == "HOME_POSITION":
            self._home(msg)
        elif mtype == "PARAM_VALUE":
            self._param(msg)
        elif mtype == "COMMAND_ACK":
            self.acks[int(msg.command)] = (int(msg.result), t_s)
        return False

    def _heartbeat(self, msg: Any, t_s: float) -> bool:
        if msg.get_srcComponent() != AUTOPILOT_COMPID:
            return False
        if msg.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
            return False
        seen = personality_of(int(msg.autopilot))
        if seen is None:
            return False
        if self.configured_personality is not None and seen != self.configured_personality:
            # The config names one autopilot and another answers: never command it.
            self.wrong_personality = True
            return False
        self.personality = seen
        self.last_heartbeat_t_s = t_s
        self.heartbeats += 1
        self.base_mode = int(msg.base_mode)
        self.armed = bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        changed = self.custom_mode != int(msg.custom_mode)
        if changed:
            self.mode_changes += 1
        self.custom_mode = int(msg.custom_mode)
        return changed

    def _param(self, msg: Any) -> None:
        """Keep each parameter's first value: the roll limit is read at start, and a
        different value later (a forged PARAM_VALUE lowering the bank limit) is refused."""
        raw = msg.param_id
        name = (raw if isinstance(raw, str) else raw.decode("ascii", "replace")).rstrip("\x00")
        value = float(msg.param_value)
        if not math.isfinite(value):
            self.refused["param_non_finite"] += 1
            return
        first = self.params.get(name)
        if first is None:
            self.params[name] = value
        elif value != first:
            self.refused["param_changed"] += 1

    def _home(self, msg: Any) -> None:
        self.home = (math.radians(msg.latitude * 1e-7), math.radians(msg.longitude * 1e-7),
                     msg.altitude * 1e-3)
        if self.origin_from_home and self.origin is None:
            self.origin = GeodeticOrigin(*self.home)

    def _position(self, msg: Any, t_s: float) -> None:
        if self.origin is None:
            return
        n, e, d = self.origin.to_ned(math.radians(msg.lat * 1e-7), math.radians(msg.lon * 1e-7),
                                     msg.alt * 1e-3)
        fix = PositionFix(t_s, n, e, d, msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01)
        if self.fixes and t_s < self.fixes[-1].t_s:
            return
        if not self._plausible(fix):
            return
        self.fixes.append(fix)
        self._wind_sample(fix)

    def _plausible(self, fix: PositionFix) -> bool:
        """Refuse (and count) a fix the airframe cannot have flown; see ``Plausibility``."""
        p = self.plausibility
        if not p.speed_plausible(fix):
            reason = "speed_implausible"
        elif self.fixes and not p.reachable(self.fixes[-1], fix):
            reason = "position_jump"
        else:
            self._refusing_since_t_s = None
            return True
        since = self._refusing_since_t_s
        if since is None:
            self._refusing_since_t_s = fix.t_s
        elif reason == "position_jump" and fix.t_s - since >= p.position_reset_s:
            # Nothing believable for that long: start again from here (the history
            # before the jump cannot be interpolated across).
            self.fixes.clear()
            self._refusing_since_t_s = None
            self.position_resets += 1
            return True
        self.refused[reason] += 1
        return False

    def _wind_sample(self, fix: PositionFix) -> None:
        """One wind triangle sample: the fix's ground velocity, the latest VFR_HUD airspeed
        and the ATTITUDE yaw moved to the fix's time along ATTITUDE's yaw rate (a 0.1 s
        old yaw on a 200 m orbit is 0.3 m/s of error across track)."""
        t = fix.t_s
        if not (t - self.airspeed_t_s <= MAX_AIRSPEED_AGE_S
                and t - self.attitude_t_s <= MAX_ATTITUDE_AGE_S):
            return  # NaN times (never received) fail the comparisons too
        rate = self.yaw_rate_rad_s if math.isfinite(self.yaw_rate_rad_s) else 0.0
        yaw = self.yaw_rad + rate * (t - self.attitude_t_s)
        self.wind_telemetry.sample(t, fix.vel_north_m_s, fix.vel_east_m_s, self.airspeed_m_s,
                                   yaw)

    # -- output ----------------------------------------------------------
    def link_alive(self, t_s: float) -> bool:
        return (self.last_heartbeat_t_s is not None
                and t_s - self.last_heartbeat_t_s <= self.heartbeat_timeout_s)

    @property
    def in_external_control(self) -> bool:
        """The last heartbeat shows GUIDED (ArduPlane) or OFFBOARD (PX4)."""
        if self.personality is None or self.custom_mode is None:
            return False
        return is_external_control_mode(self.personality, self.custom_mode)

    @property
    def mode(self) -> str:
        if self.personality is None or self.custom_mode is None:
            return ""
        return mode_name(self.personality, self.custom_mode)

    def roll_limit_rad(self) -> float | None:
        """The autopilot's own roll limit, once its parameter has been read."""
        if self.personality is None:
            return None
        for name, scale in ROLL_LIMIT_PARAMS[self.personality]:
            value = self.params.get(name)
            if value is not None and math.isfinite(value) and value > 0.0:
                return value * scale
        return None

    def position_at(self, t_s: float) -> tuple[float, float] | None:
        """Own (north_m, east_m) at ``t_s``: interpolated between fixes, else extrapolated
        with the nearest fix's velocity (detections are stamped between fixes)."""
        if not self.fixes:
            return None
        fixes = self.fixes
        if t_s >= fixes[-1].t_s or len(fixes) == 1:
            f = fixes[-1] if t_s >= fixes[-1].t_s else fixes[0]
            dt = t_s - f.t_s
            return f.north_m + f.vel_north_m_s * dt, f.east_m + f.vel_east_m_s * dt
        if t_s <= fixes[0].t_s:
            f = fixes[0]
            dt = t_s - f.t_s
            return f.north_m + f.vel_north_m_s * dt, f.east_m + f.vel_east_m_s * dt
        for a, b in zip(reversed(fixes), list(reversed(fixes))[1:], strict=False):
            # a is later than b
            if b.t_s <= t_s <= a.t_s:
                span = a.t_s - b.t_s
                w = (t_s - b.t_s) / span if span > 0.0 else 1.0
                return (b.north_m + w * (a.north_m - b.north_m),
                        b.east_m + w * (a.east_m - b.east_m))
        return None  # pragma: no cover - the bracketing loop always finds a pair

    def ned_at(self, t_s: float) -> tuple[float, float, float] | None:
        """Own (north_m, east_m, down_m) at ``t_s``: :meth:`position_at` and the nearest
        fix's height moved along its climb rate (a camera's position at its image time)."""
        ne = self.position_at(t_s)
        if ne is None:
            return None
        f = min(self.fixes, key=lambda fix: abs(fix.t_s - t_s))
        return ne[0], ne[1], f.down_m + f.vel_down_m_s * (t_s - f.t_s)

    def yaw_at(self, t_s: float) -> float | None:
        """The ATTITUDE yaw moved to ``t_s`` along its yaw rate; None if none within
        ``MAX_ATTITUDE_AGE_S``."""
        if not abs(t_s - self.attitude_t_s) <= MAX_ATTITUDE_AGE_S or not math.isfinite(
                self.yaw_rad):
            return None
        rate = self.yaw_rate_rad_s if math.isfinite(self.yaw_rate_rad_s) else 0.0
        return wrap_angle(self.yaw_rad + rate * (t_s - self.attitude_t_s))

    WIND_COV_TIMEOUT_S = 3.0  # the autopilot's own estimate is preferred while this fresh

    def wind(self, t_s: float) -> WindEstimate:
        """The wind to fly on at ``t_s``: WIND_COV while fresh, else the triangle's average."""
        if self.wind_cov is not None and t_s - self.wind_cov[2] <= self.WIND_COV_TIMEOUT_S:
            return WindEstimate(self.wind_cov[0], self.wind_cov[1], "wind_cov", self.wind_cov[2])
        w = self.wind_telemetry
        if w.ready:
            return WindEstimate(w.north_m_s, w.east_m_s, "telemetry", w.last_t_s)
        return WindEstimate(0.0, 0.0, "none", t_s)

    def fix_age_s(self, t_s: float) -> float:
        return t_s - self.fixes[-1].t_s if self.fixes else math.inf

    def course_rate_rad_s(self) -> float:
        """Turn rate measured between the last two fixes (0 with fewer, or a gap > 1 s)."""
        if len(self.fixes) < 2:
            return 0.0
        a, b = self.fixes[-2], self.fixes[-1]
        dt = b.t_s - a.t_s
        if not 0.0 < dt <= 1.0 or math.hypot(a.vel_north_m_s, a.vel_east_m_s) < 1.0:
            return 0.0
        ca = math.atan2(a.vel_east_m_s, a.vel_north_m_s)
        cb = math.atan2(b.vel_east_m_s, b.vel_north_m_s)
        return wrap_angle(cb - ca) / dt

    def state(self, t_s: float) -> VehicleState | None:
        """Own state propagated to ``t_s`` from the latest fix (None before the first).

        Telemetry comes at about 10 Hz while the loop runs at 20 Hz or more, and
        a fix 0.1 s old is 0.0125 rad of course behind on a 200 m orbit at 25 m/s
        (about 1 m of steady radial bias through the law's side-bearing gain), so
        the fix is moved along a constant-rate turn at the fix-to-fix course rate.
        """
        if not self.fixes:
            return None
        f = self.fixes[-1]
        dt = t_s - f.t_s
        vn, ve = f.vel_north_m_s, f.vel_east_m_s
        gs = math.hypot(vn, ve)
        omega = self.course_rate_rad_s()
        if gs > 0.1:
            north, east, c1 = constant_turn_arc(f.north_m, f.east_m, math.atan2(ve, vn), gs,
                                                omega, dt)
            vn, ve = gs * math.cos(c1), gs * math.sin(c1)
        else:
            north, east = f.north_m + vn * dt, f.east_m + ve * dt
        course = math.atan2(ve, vn) if gs > 0.1 else (self.yaw_rad if math.isfinite(
            self.yaw_rad) else 0.0)
        yaw = self.yaw_rad
        if math.isfinite(yaw):
            yaw = wrap_angle(yaw + omega * (t_s - self.attitude_t_s))
        # Before the first ATTITUDE / VFR_HUD: level and groundspeed; after, what they
        # said, NaN included, so that a non-finite input reaches the supervisor.
        airspeed = self.airspeed_m_s if self.vfr_seen else gs
        roll = 0.0 if math.isnan(self.attitude_t_s) else self.roll_rad
        return VehicleState(
            t_s=t_s, north_m=north, east_m=east,
            alt_m=-(f.down_m + f.vel_down_m_s * dt), course_rad=course, groundspeed_m_s=gs,
            airspeed_m_s=airspeed, roll_rad=roll,
            heading_rad=yaw, vel_north_m_s=vn, vel_east_m_s=ve, mode=self.mode,
            armed=self.armed,
        )
