"""Flying the uploaded mission: ArduPlane AUTO and PX4 AUTO.MISSION (sans-io).

Frame: local NED about home, altitude above home (m); the vehicle converts
the stored items (:class:`~sim_bridge.autopilot.mission.MissionItem`) into
:class:`NavItem` s. :class:`MissionRunner` keeps the current item and says what
to fly (:class:`Leg`, a track A->B, or a loiter circle, or a climb); the
autopilot core turns that into bank with the L1 laws of
:mod:`sim_bridge.autopilot.l1`.

- ``NAV_WAYPOINT``: the track from the previous waypoint (from where the
  aircraft was when the item started, for the first one) to the item, at the
  item's altitude. Reached: ArduPlane inside ``param2`` if set, else inside
  ``min(WP_RADIUS, L1)`` scaled by the turn to the next leg (``turn_distance``),
  or past the finish line through the waypoint; PX4 inside
  ``max(param2 or NAV_ACC_RAD, min(L1, 500))`` and within ``NAV_FW_ALT_RAD``
  of the altitude. ``param1`` > 0 holds (loitering) that many seconds.
- ``NAV_LOITER_UNLIM`` (and ``NAV_LAND``: the emulator cannot land): loiter
  there for ever (radius ``param3``, negative CCW; 0: the loiter radius).
- ``NAV_LOITER_TIME`` / ``NAV_LOITER_TURNS``: that many seconds / turns.
- ``NAV_TAKEOFF`` in the air: done once at or above its altitude (climbing
  wings level until then).
- ``NAV_RETURN_TO_LAUNCH``: ArduPlane loiters over home (still in AUTO);
  PX4 switches to RTL.
- ``DO_CHANGE_SPEED`` sets the airspeed; ``DO_JUMP`` jumps (``param2``
  repeats, -1 for ever); other DO_ / CONDITION_ items are passed over.
- After the last item: ArduPlane "Mission complete, changing mode to RTL"
  (mode RTL); PX4 stays in AUTO.MISSION loitering at the last position item.

A lat/lon of 0/0 means "where the aircraft is", as ArduPilot reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sim_bridge.autopilot.l1 import LoiterSpec, past_finish_line
from tracking_dialect import mavlink

M = mavlink
NAV_POSITION_COMMANDS = frozenset({
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_LOITER_TURNS, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_NAV_VTOL_TAKEOFF})
NAV_COMMANDS = NAV_POSITION_COMMANDS | {M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_DELAY}
PX4_MAX_SWITCH_DISTANCE_M = 500.0  # the L1 switch distance's cap in PX4's mission


@dataclass(frozen=True, slots=True)
class NavItem:
    """One mission item in the local frame (position None: none given, or 0/0)."""

    seq: int
    command: int
    north_m: float | None
    east_m: float | None
    alt_m: float | None
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0


@dataclass(frozen=True, slots=True)
class Leg:
    """A track A->B at an altitude."""

    a_north_m: float
    a_east_m: float
    b_north_m: float
    b_east_m: float
    alt_m: float


@dataclass(frozen=True, slots=True)
class Climb:
    """Wings level on the course held, climbing to ``alt_m`` (a takeoff in the air)."""

    alt_m: float


Target = Leg | LoiterSpec | Climb


@dataclass(frozen=True, slots=True)
class AutoRules:
    """One firmware's mission flying (see the module doc)."""

    first_seq: int  # 1 on ArduPlane (0 is home), 0 on PX4
    ardupilot_acceptance: bool  # WP_RADIUS/turn_distance (ArduPlane) or NAV_ACC_RAD/L1 (PX4)
    rtl_item_changes_mode: bool  # PX4: NAV_RETURN_TO_LAUNCH switches to RTL
    end_changes_to_rtl: bool  # ArduPlane: mode RTL after the last item


ARDUPILOT_AUTO = AutoRules(first_seq=1, ardupilot_acceptance=True, rtl_item_changes_mode=False,
                           end_changes_to_rtl=True)
PX4_AUTO = AutoRules(first_seq=0, ardupilot_acceptance=False, rtl_item_changes_mode=True,
                     end_changes_to_rtl=False)


@dataclass(frozen=True, slots=True)
class Acceptance:
    """The radii the reached test uses (from the parameters, in metres)."""

    wp_radius_m: float  # ArduPlane WP_RADIUS, PX4 NAV_ACC_RAD
    alt_radius_m: float  # PX4 NAV_FW_ALT_RAD (ArduPlane: not checked)
    l1_distance_m: float  # the L1 distance at the current ground speed


@dataclass(frozen=True, slots=True)
class MissionStep:
    """What one step of the runner asks for."""

    target: Target | None  # None: nothing to fly (mission over or empty)
    airspeed_m_s: float | None = None  # a DO_CHANGE_SPEED met on the way
    change_mode: str | None = None  # "RTL": the autopilot should switch


@dataclass(slots=True)
class MissionRunner:
    """The current item, the position it started from, the reached and notices (see module)."""

    rules: AutoRules
    items: list[NavItem] = field(default_factory=list)
    current: int = 0
    started: bool = False
    finished: bool = False
    reached: list[int] = field(default_factory=list)  # MISSION_ITEM_REACHED to send
    texts: list[str] = field(default_factory=list)  # STATUSTEXT (INFO) to send
    changed: bool = False  # the current item changed (MISSION_CURRENT at once)
    _start: tuple[float, float] | None = None  # where the current position item started from
    _prev_wp: tuple[float, float] | None = None
    _hold_until_s: float | None = None
    _loiter_turn_rad: float = 0.0
    _last_course_rad: float | None = None
    _jumps: dict[int, int] = field(default_factory=dict)
    _last_target: LoiterSpec | None = None

    def __post_init__(self) -> None:
        self.current = self.rules.first_seq

    # --- the list -----------------------------------------------------------------------------

    def load(self, items: list[NavItem]) -> None:
        """A new list (keeps the current index where it still exists, as both firmwares)."""
        self.items = [it for it in items if it.seq >= self.rules.first_seq]
        last = self.rules.first_seq + len(self.items) - 1
        if not self.rules.first_seq <= self.current <= max(last, self.rules.first_seq):
            self._set_current(self.rules.first_seq)
        self.finished = False
        self._jumps.clear()

    @property
    def has_items(self) -> bool:
        return bool(self.items)

    def item(self, seq: int) -> NavItem | None:
        i = seq - self.rules.first_seq
        return self.items[i] if 0 <= i < len(self.items) else None

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: False if ``seq`` is not an item."""
        if self.item(seq) is None:
            return False
        self._set_current(seq)
        self.finished = False
        return True

    def _set_current(self, seq: int) -> None:
        if seq != self.current:
            self.changed = True
        self.current = seq
        self._start = None
        self._hold_until_s = None
        self._loiter_turn_rad = 0.0
        self._last_course_rad = None

    def restart_if_finished(self) -> None:
        if self.finished:
            self.finished = False
            self._set_current(self.rules.first_seq)

    def on_enter(self) -> None:
        """AUTO / MISSION entered: the item resumes from where the aircraft is."""
        self.started = True
        self._start = None
        self._hold_until_s = None

    # --- flying -------------------------------------------------------------------------------

    def step(self, north_m: float, east_m: float, alt_m: float, course_rad: float,
             t_s: float, acc: Acceptance, loiter_radius_m: float,
             loiter_direction: int) -> MissionStep:
        """Advance over passed items and say what to fly now."""
        speed: float | None = None
        for _ in range(len(self.items) + 8):  # DO items and jumps: bounded
            it = self.item(self.current)
            if it is None or self.finished:
                return self._end(speed)
            if it.command == M.MAV_CMD_DO_CHANGE_SPEED:
                if it.param2 > 0.0 and math.isfinite(it.param2):
                    speed = it.param2
                self._advance(reached=False)
                continue
            if it.command == M.MAV_CMD_DO_JUMP:
                self._jump(it)
                continue
            if it.command not in NAV_COMMANDS:
                self._advance(reached=False)
                continue
            if it.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                if self.rules.rtl_item_changes_mode:
                    self._advance(reached=True)
                    return MissionStep(None, speed, change_mode="RTL")
                return MissionStep(LoiterSpec(0.0, 0.0, loiter_radius_m, loiter_direction,
                                              alt_m), speed)
            if it.command == M.MAV_CMD_NAV_DELAY:
                self._advance(reached=True)
                continue
            if self._start is None:
                self._start = (north_m, east_m)
            target, done = self._fly(it, north_m, east_m, alt_m, course_rad, t_s, acc,
                                     loiter_radius_m, loiter_direction)
            if not done:
                return MissionStep(target, speed)
            self._advance(reached=True)
        return MissionStep(self._last_target, speed)

    def _fly(self, it: NavItem, north_m: float, east_m: float, alt_m: float, course_rad: float,
             t_s: float, acc: Acceptance, loiter_radius_m: float,
             loiter_direction: int) -> tuple[Target, bool]:
        assert self._start is not None
        n = it.north_m if it.north_m is not None else self._start[0]
        e = it.east_m if it.east_m is not None else self._start[1]
        alt = it.alt_m if it.alt_m is not None else alt_m
        cmd = it.command
        if cmd in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_VTOL_TAKEOFF):
            return Climb(alt), alt_m >= alt - 1.0
        circle = self._circle(it, n, e, alt, loiter_radius_m, loiter_direction)
        if self._hold_until_s is not None or cmd != M.MAV_CMD_NAV_WAYPOINT:
            return self._loiter(it, circle, north_m, east_m, course_rad, t_s)
        a = self._prev_wp if self._prev_wp is not None else self._start
        leg = Leg(a[0], a[1], n, e, alt)
        dist = math.hypot(north_m - n, east_m - e)
        if self._wp_reached(it, dist, alt_m - alt, acc, north_m, east_m, leg):
            self.texts.append(f"Reached waypoint #{it.seq} dist {round(dist)}m"
                              if self.rules.ardupilot_acceptance else "")
            self._prev_wp = (n, e)
            if it.param1 > 0.0 and math.isfinite(it.param1):
                self._hold_until_s = t_s + it.param1
                return circle, False
            return leg, True
        return leg, False

    def _wp_reached(self, it: NavItem, dist_m: float, alt_err_m: float, acc: Acceptance,
                    north_m: float, east_m: float, leg: Leg) -> bool:
        given = it.param2 if math.isfinite(it.param2) and it.param2 > 0.0 else 0.0
        if not self.rules.ardupilot_acceptance:
            radius = max(given or acc.wp_radius_m,
                         min(acc.l1_distance_m, PX4_MAX_SWITCH_DISTANCE_M))
            return dist_m <= radius and abs(alt_err_m) <= acc.alt_radius_m
        radius = given or min(acc.wp_radius_m, acc.l1_distance_m) * self._turn_factor(it)
        return dist_m <= radius or past_finish_line(north_m, east_m, leg.a_north_m,
                                                    leg.a_east_m, leg.b_north_m, leg.b_east_m)

    def _turn_factor(self, it: NavItem) -> float:
        """ArduPilot's ``turn_distance``: the radius shrinks with the turn to the next leg."""
        nxt = self.item(it.seq + 1)
        if (nxt is None or nxt.command != M.MAV_CMD_NAV_WAYPOINT or nxt.north_m is None
                or nxt.east_m is None or it.north_m is None or it.east_m is None
                or self._start is None):
            return 1.0
        a = self._prev_wp if self._prev_wp is not None else self._start
        c1 = math.atan2(it.east_m - a[1], it.north_m - a[0])
        c2 = math.atan2(nxt.east_m - it.east_m, nxt.north_m - it.north_m)
        turn_deg = abs(math.degrees(math.remainder(c2 - c1, 2.0 * math.pi)))
        return min(turn_deg, 90.0) / 90.0

    @staticmethod
    def _circle(it: NavItem, n: float, e: float, alt: float, loiter_radius_m: float,
                loiter_direction: int) -> LoiterSpec:
        r = it.param3 if it.command != M.MAV_CMD_NAV_LOITER_TO_ALT else it.param2
        if math.isfinite(r) and abs(r) >= 1.0:
            return LoiterSpec(n, e, abs(r), -1 if r < 0 else 1, alt)
        return LoiterSpec(n, e, loiter_radius_m, loiter_direction, alt)

    def _loiter(self, it: NavItem, circle: LoiterSpec, north_m: float, east_m: float,
                course_rad: float, t_s: float) -> tuple[Target, bool]:
        self._last_target = circle
        cmd = it.command
        if self._hold_until_s is not None:  # a waypoint's hold time
            if t_s >= self._hold_until_s:
                return circle, True
            return circle, False
        if cmd == M.MAV_CMD_NAV_LOITER_TIME:
            on_circle = abs(math.hypot(north_m - circle.centre_north_m,
                                       east_m - circle.centre_east_m) - circle.radius_m) < 20.0
            if on_circle and self._hold_until_s is None:
                self._hold_until_s = t_s + max(it.param1, 0.0)
            return circle, False
        if cmd == M.MAV_CMD_NAV_LOITER_TURNS:
            if self._last_course_rad is not None:
                self._loiter_turn_rad += abs(math.remainder(course_rad - self._last_course_rad,
                                                            2.0 * math.pi))
            self._last_course_rad = course_rad
            return circle, self._loiter_turn_rad >= 2.0 * math.pi * max(it.param1, 0.0)
        return circle, False  # LOITER_UNLIM, LAND (no landing here), LOITER_TO_ALT

    def _jump(self, it: NavItem) -> None:
        target, repeat = round(it.param1), round(it.param2)
        done = self._jumps.get(it.seq, 0)
        if self.item(target) is not None and (repeat < 0 or done < repeat):
            self._jumps[it.seq] = done + 1
            self._set_current(target)
        else:
            self._advance(reached=False)

    def _advance(self, reached: bool) -> None:
        it = self.item(self.current)
        if reached and it is not None:
            self.reached.append(it.seq)
        if it is not None and it.north_m is not None and it.command in NAV_POSITION_COMMANDS:
            self._prev_wp = (it.north_m, it.east_m if it.east_m is not None else 0.0)
        if self.item(self.current + 1) is None:
            self.finished = True
            return
        self._set_current(self.current + 1)

    def _end(self, speed: float | None) -> MissionStep:
        if not self.finished:
            self.finished = True
        if self.rules.end_changes_to_rtl:
            return MissionStep(None, speed, change_mode="RTL")
        return MissionStep(self._last_target, speed)

    def end_circle(self, alt_m: float, loiter_radius_m: float, loiter_direction: int,
                   here: tuple[float, float]) -> LoiterSpec:
        """PX4 after the last item: loiter at the last position item (or here)."""
        if self._last_target is not None:
            return self._last_target
        pos = self._prev_wp if self._prev_wp is not None else here
        self._last_target = LoiterSpec(pos[0], pos[1], loiter_radius_m, loiter_direction, alt_m)
        return self._last_target
