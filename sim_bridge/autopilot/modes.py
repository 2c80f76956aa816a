"""Flight-mode tables and HEARTBEAT encoding of the two personalities.

ArduPlane: ``autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA``, ``type =
MAV_TYPE_FIXED_WING``, ``custom_mode`` is Plane's mode number (MANUAL 0,
CIRCLE 1, STABILIZE 2, TRAINING 3, ACRO 4, FBWA 5, FBWB 6, CRUISE 7,
AUTOTUNE 8, AUTO 10, RTL 11, LOITER 12, TAKEOFF 13, GUIDED 15, ...) and
``base_mode`` follows ``GCS_MAVLINK_Plane::base_mode()``.

PX4: ``autopilot = MAV_AUTOPILOT_PX4``, ``custom_mode = main << 16 | sub << 24``
(px4_custom_mode.h): MANUAL 1, ALTCTL 2, POSCTL 3 (sub ORBIT 1: the nav state of
MAV_CMD_DO_ORBIT), AUTO 4 (sub TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6),
ACRO 5, OFFBOARD 6, STABILIZED 7.

Mode names are pymavlink's (``mavutil.mode_mapping_apm`` and ``px4_map``), so
``mavutil.mode_string_v10(heartbeat)`` names the mode the emulator flies.

Each firmware's :class:`ModeTable` also says what each flyable mode flies (its
:class:`ControlLaw`, one controller of :mod:`sim_bridge.autopilot.core` each);
the modes not flown (VTOL, autotune, takeoff, ...) are refused.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from tracking_dialect import mavlink


class ControlLaw(enum.Enum):
    """What a flight mode flies: one controller of the autopilot core each."""

    HOLD = "hold"  # the loiter circle where the mode was entered (or a repositioned one)
    RETURN = "return"  # the loiter circle over home at the return altitude
    GUIDED = "guided"  # ArduPlane GUIDED: attitude targets over heading hold / guided loiter
    OFFBOARD = "offboard"  # PX4 OFFBOARD: the attitude or body-rate set-point
    CIRCLE = "circle"  # a fixed bank of a third of the roll limit (ArduPlane CIRCLE)
    COURSE_HOLD = "course_hold"  # the course at entry, sticks centred (PX4 POSCTL)
    WINGS_LEVEL = "wings_level"  # sticks centred: wings level, altitude and airspeed held
    MISSION = "mission"  # the uploaded mission (ArduPlane AUTO, PX4 AUTO.MISSION)

ARDUPLANE_MODES: dict[str, int] = {
    "MANUAL": 0,
    "CIRCLE": 1,
    "STABILIZE": 2,
    "TRAINING": 3,
    "ACRO": 4,
    "FBWA": 5,
    "FBWB": 6,
    "CRUISE": 7,
    "AUTOTUNE": 8,
    "AUTO": 10,
    "RTL": 11,
    "LOITER": 12,
    "TAKEOFF": 13,
    "AVOID_ADSB": 14,
    "GUIDED": 15,
    "INITIALISING": 16,
    "QSTABILIZE": 17,
    "QHOVER": 18,
    "QLOITER": 19,
    "QLAND": 20,
    "QRTL": 21,
    "QAUTOTUNE": 22,
    "QACRO": 23,
    "THERMAL": 24,
}
ARDUPLANE_MODE_NAMES: dict[int, str] = {v: k for k, v in ARDUPLANE_MODES.items()}

_LAW = ControlLaw
# The modes the emulated plane can fly (AUTO: the uploaded mission, see autopilot/auto.py).
ARDUPLANE_LAWS: dict[str, ControlLaw] = {
    "MANUAL": _LAW.WINGS_LEVEL, "CIRCLE": _LAW.CIRCLE, "STABILIZE": _LAW.WINGS_LEVEL,
    "TRAINING": _LAW.WINGS_LEVEL, "ACRO": _LAW.WINGS_LEVEL, "FBWA": _LAW.WINGS_LEVEL,
    "FBWB": _LAW.WINGS_LEVEL, "CRUISE": _LAW.WINGS_LEVEL, "AUTO": _LAW.MISSION,
    "RTL": _LAW.RETURN, "LOITER": _LAW.HOLD, "GUIDED": _LAW.GUIDED,
}
_ARDUPLANE_MANUAL = frozenset({"MANUAL", "TRAINING", "ACRO"})
_ARDUPLANE_NAV = frozenset(
    {"AUTO", "RTL", "LOITER", "THERMAL", "AVOID_ADSB", "GUIDED", "CIRCLE", "TAKEOFF", "QRTL",
     "QLAND", "QLOITER"}
)

PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_SUB_AUTO_TAKEOFF = 2
PX4_SUB_AUTO_LOITER = 3
PX4_SUB_AUTO_MISSION = 4
PX4_SUB_AUTO_RTL = 5
PX4_SUB_AUTO_LAND = 6
PX4_SUB_POSCTL_ORBIT = 1  # POSCTL's sub-mode of the orbit nav state (MAV_CMD_DO_ORBIT)

# name -> (main, sub)
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (PX4_MAIN_MANUAL, 0),
    "ALTCTL": (PX4_MAIN_ALTCTL, 0),
    "POSCTL": (PX4_MAIN_POSCTL, 0),
    "ORBIT": (PX4_MAIN_POSCTL, PX4_SUB_POSCTL_ORBIT),
    "TAKEOFF": (PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF),
    "LOITER": (PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
    "MISSION": (PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION),
    "RTL": (PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL),
    "LAND": (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND),
    "ACRO": (PX4_MAIN_ACRO, 0),
    "OFFBOARD": (PX4_MAIN_OFFBOARD, 0),
    "STABILIZED": (PX4_MAIN_STABILIZED, 0),
}
PX4_MODE_NAMES: dict[tuple[int, int], str] = {v: k for k, v in PX4_MODES.items()}
# LAND is emulated as a loiter over home. MISSION is refused at the switch while no mission
# is on board. ORBIT (DO_ORBIT's nav state) flies its circle with the loiter law.
PX4_LAWS: dict[str, ControlLaw] = {
    "MANUAL": _LAW.WINGS_LEVEL, "ALTCTL": _LAW.WINGS_LEVEL, "POSCTL": _LAW.COURSE_HOLD,
    "ORBIT": _LAW.HOLD,
    "LOITER": _LAW.HOLD, "MISSION": _LAW.MISSION, "RTL": _LAW.RETURN, "LAND": _LAW.RETURN,
    "ACRO": _LAW.WINGS_LEVEL, "OFFBOARD": _LAW.OFFBOARD, "STABILIZED": _LAW.WINGS_LEVEL,
}
_PX4_MANUAL = frozenset({"MANUAL", "ACRO", "STABILIZED", "ALTCTL", "POSCTL"})

F_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
F_STABILIZE = mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
F_GUIDED = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
F_AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED
F_MANUAL_INPUT = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
F_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@dataclass(frozen=True, slots=True)
class HeartbeatFields:
    """What HEARTBEAT carries for one vehicle state."""

    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int


def _status(armed: bool) -> int:
    return mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY


def arduplane_heartbeat(mode: str, armed: bool) -> HeartbeatFields:
    """ArduPlane's HEARTBEAT for ``mode`` (GCS_MAVLINK_Plane::base_mode, STICK_MIXING on)."""
    base = 0
    if mode in _ARDUPLANE_NAV:
        base |= F_GUIDED | F_STABILIZE
    if mode != "MANUAL":
        base |= F_STABILIZE
    # Stick mixing (the default) gives every mode but INITIALISING a manual override.
    if mode != "INITIALISING":
        base |= F_MANUAL_INPUT
    if mode in _ARDUPLANE_MANUAL:
        base |= F_MANUAL_INPUT
    if armed and mode != "INITIALISING":
        base |= F_ARMED
    base |= F_CUSTOM
    return HeartbeatFields(
        type=mavlink.MAV_TYPE_FIXED_WING,
        autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode=base,
        custom_mode=ARDUPLANE_MODES[mode],
        system_status=_status(armed),
    )


def arduplane_mode_from_command(custom: int, _sub: int) -> str | None:
    """ArduPlane mode name for DO_SET_MODE's param2 (Plane has no sub-modes)."""
    return ARDUPLANE_MODE_NAMES.get(custom)


def arduplane_decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(mode number, sub-mode) of a SET_MODE custom_mode: Plane's is the mode number itself."""
    return custom_mode, 0


def px4_custom_mode(mode: str) -> int:
    main, sub = PX4_MODES[mode]
    return (main << 16) | (sub << 24)


def px4_decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_heartbeat(mode: str, armed: bool) -> HeartbeatFields:
    """PX4's HEARTBEAT for ``mode`` (commander's base-mode flags per nav state)."""
    base = F_CUSTOM
    if mode in _PX4_MANUAL:
        base |= F_MANUAL_INPUT
        if mode != "MANUAL" and mode != "ACRO":
            base |= F_STABILIZE
        if mode == "POSCTL":
            base |= F_GUIDED
    else:
        base |= F_AUTO | F_STABILIZE | F_GUIDED
    if armed:
        base |= F_ARMED
    return HeartbeatFields(
        type=mavlink.MAV_TYPE_FIXED_WING,
        autopilot=mavlink.MAV_AUTOPILOT_PX4,
        base_mode=base,
        custom_mode=px4_custom_mode(mode),
        system_status=_status(armed),
    )


def px4_mode_from_command(main: int, sub: int) -> str | None:
    """PX4 mode name for DO_SET_MODE's (param2 main, param3 sub); AUTO without sub = LOITER."""
    if main == PX4_MAIN_AUTO and sub == 0:
        sub = PX4_SUB_AUTO_LOITER
    if main != PX4_MAIN_AUTO and not (main == PX4_MAIN_POSCTL and sub == PX4_SUB_POSCTL_ORBIT):
        sub = 0
    return PX4_MODE_NAMES.get((main, sub))


@dataclass(frozen=True, slots=True)
class ModeTable:
    """One firmware's flight modes: names, what each flies, and their MAVLink encoding."""

    known: frozenset[str]  # every mode the firmware has (others are UNSUPPORTED)
    laws: Mapping[str, ControlLaw]  # the modes the emulator flies (the rest are FAILED)
    unavailable: frozenset[str]  # flyable, but the switch is refused (TEMPORARILY_REJECTED)
    attitude_target_mode: str  # the mode that flies SET_ATTITUDE_TARGET
    reposition_mode: str  # the mode that flies the point of a DO_REPOSITION
    heartbeat: Callable[[str, bool], HeartbeatFields]  # (mode, armed)
    from_command: Callable[[int, int], str | None]  # DO_SET_MODE's (custom, sub) -> name
    decode_custom_mode: Callable[[int], tuple[int, int]]  # SET_MODE custom_mode -> (custom, sub)
    orbit_mode: str | None = None  # the mode MAV_CMD_DO_ORBIT flies in (None: no DO_ORBIT)

    def has(self, law: ControlLaw) -> bool:
        return law in self.laws.values()


ARDUPLANE_MODE_TABLE = ModeTable(
    known=frozenset(ARDUPLANE_MODES), laws=ARDUPLANE_LAWS, unavailable=frozenset(),
    attitude_target_mode="GUIDED", reposition_mode="GUIDED", heartbeat=arduplane_heartbeat,
    from_command=arduplane_mode_from_command, decode_custom_mode=arduplane_decode_custom_mode)
PX4_MODE_TABLE = ModeTable(
    known=frozenset(PX4_MODES), laws=PX4_LAWS, unavailable=frozenset(),
    attitude_target_mode="OFFBOARD", reposition_mode="LOITER", heartbeat=px4_heartbeat,
    from_command=px4_mode_from_command, decode_custom_mode=px4_decode_custom_mode,
    orbit_mode="ORBIT")
