"""Flight modes of the two autopilot personalities, as their heartbeats carry them.

ArduPlane puts its mode number in ``custom_mode`` (GUIDED = 15). PX4 packs
``main_mode`` in bits 16-23 and ``sub_mode`` in bits 24-31 of ``custom_mode``
(OFFBOARD = main mode 6, so ``custom_mode = 6 << 16``).
"""

from __future__ import annotations

from typing import Literal

from pymavlink import mavutil

from tracking_dialect import mavlink

Personality = Literal["ardupilot", "px4"]
PERSONALITIES: tuple[Personality, ...] = ("ardupilot", "px4")

# pymavlink's table, the names MAVProxy and the ArduPilot logs use (16 INITIALISING).
PLANE_MODES: dict[int, str] = dict(mavutil.mode_mapping_apm)
PLANE_GUIDED = 15

PX4_MAIN_MODES: dict[int, str] = {
    1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
    7: "STABILIZED", 8: "RATTITUDE",
}
PX4_AUTO_SUB_MODES: dict[int, str] = {
    1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
    8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF",
}
PX4_OFFBOARD = 6


def personality_of(autopilot: int) -> Personality | None:
    """Personality from HEARTBEAT.autopilot (None for anything else)."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return "px4"
    return None


def px4_main_sub(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(personality: Personality, custom_mode: int) -> str:
    """Human name of a heartbeat's custom mode ("GUIDED", "AUTO.LOITER", ...)."""
    if personality == "ardupilot":
        return PLANE_MODES.get(custom_mode, f"MODE_{custom_mode}")
    main, sub = px4_main_sub(custom_mode)
    name = PX4_MAIN_MODES.get(main, f"MAIN_{main}")
    if main == 4:
        name += "." + PX4_AUTO_SUB_MODES.get(sub, f"SUB_{sub}")
    return name


def is_external_control_mode(personality: Personality, custom_mode: int) -> bool:
    """True only in the mode where the autopilot honours SET_ATTITUDE_TARGET."""
    if personality == "ardupilot":
        return custom_mode == PLANE_GUIDED
    return px4_main_sub(custom_mode)[0] == PX4_OFFBOARD


def external_control_mode_name(personality: Personality) -> str:
    return "GUIDED" if personality == "ardupilot" else "OFFBOARD"
