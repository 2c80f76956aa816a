"""What differs between the two autopilot personalities: one policy object each.

:data:`ARDUPLANE` and :data:`PX4` are :class:`AutopilotPersonality` tables: the
flight modes and what each flies (:mod:`sim_bridge.autopilot.modes`), the
parameter tables and where in them the flown quantities are
(:mod:`sim_bridge.autopilot.params`), the attitude-target semantics
(:mod:`sim_bridge.autopilot.guided`, :mod:`sim_bridge.autopilot.offboard`), the
return circle, how DO_REPOSITION, disarming, SET_MODE and REQUEST_MESSAGE are
answered, and what AUTOPILOT_VERSION says. The autopilot core, the vehicle and
the telemetry read the policy instead of branching on the personality's name.

Frame of the circles: local NED about home, altitude above home (m).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

from sim_bridge.autopilot.attitude import AttitudeTargets
from sim_bridge.autopilot.auto import ARDUPILOT_AUTO, PX4_AUTO, AutoRules
from sim_bridge.autopilot.guided import GuidedAttitude
from sim_bridge.autopilot.health import SensorBits, arduplane_sensor_bits, px4_sensor_bits
from sim_bridge.autopilot.l1 import LoiterSpec
from sim_bridge.autopilot.mission import ARDUPILOT_MISSION_RULES, PX4_MISSION_RULES, MissionRules
from sim_bridge.autopilot.modes import ARDUPLANE_MODE_TABLE, PX4_MODE_TABLE, ModeTable
from sim_bridge.autopilot.offboard import OffboardSetpoints
from sim_bridge.autopilot.params import (
    ARDUPLANE_LEGACY_NAMES,
    ARDUPLANE_NAMES,
    PX4_NAMES,
    ParamDefs,
    ParamNames,
    ParamTable,
    arduplane_legacy_params,
    arduplane_params,
    px4_params,
)
from tracking_dialect import mavlink

Personality = Literal["ardupilot", "px4"]


@dataclass(frozen=True, slots=True)
class ParamGeneration:
    """A parameter table, and where in it the quantities the autopilot flies by are."""

    defs: ParamDefs
    names: ParamNames


@dataclass(frozen=True, slots=True)
class FirmwareIdentity:
    """What AUTOPILOT_VERSION says about the firmware."""

    param_encoding: int  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST or _BYTEWISE
    sw_version: int  # major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE
    vendor_id: int
    product_id: int


@dataclass(frozen=True, slots=True)
class AutopilotPersonality:
    """One firmware's behaviour, as tables and a few rules (see the module doc)."""

    name: Personality
    modes: ModeTable
    params: ParamGeneration
    legacy_params: ParamGeneration | None  # an older table the firmware's users still fly
    attitude_targets: Callable[[ParamTable], AttitudeTargets]  # one vehicle's, new
    # RTL's circle, from the loiter circle over home at the altitude of the switch.
    return_circle: Callable[[ParamTable, LoiterSpec], LoiterSpec]
    identity: FirmwareIdentity
    defers_reposition: bool  # outside the reposition mode: kept for its next entry, or FAILED
    disarm_refused: int  # MAV_RESULT of a disarm in flight without force
    unknown_message: int  # MAV_RESULT of REQUEST_MESSAGE for a message it cannot send
    set_mode_ack_command: int  # COMMAND_ACK.command answering a SET_MODE message
    data_stream_requests: bool  # honours the deprecated REQUEST_DATA_STREAM
    mission_rules: MissionRules  # the mission protocol (upload, download, resends, errors)
    auto_rules: AutoRules  # how the mission is flown
    mission_mode_needs_items: bool  # PX4 refuses AUTO.MISSION without a mission
    # SYS_STATUS bits from (params, mode, armed, fence items stored).
    sensor_bits: Callable[[ParamTable, str, bool, int], SensorBits]
    ftp_nak_error: int  # the MAVFTP NAK code every request gets (the emulator has no files)

    @property
    def bytewise_params(self) -> bool:
        """PARAM_VALUE carries integer bytes in the float (else the value cast to float)."""
        return self.identity.param_encoding == mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE

    def generation(self, legacy: bool) -> ParamGeneration:
        """The current table, or the legacy one where the firmware has one."""
        return self.legacy_params if legacy and self.legacy_params is not None else self.params

    def names_in(self, params: ParamTable) -> ParamNames:
        """Where ``params`` (one of this firmware's tables) keeps the flown quantities."""
        for generation in (self.params, self.legacy_params):
            if generation is not None and generation.names.fits(params):
                return generation.names
        raise ValueError(f"the parameter table is not a {self.name} one")


def _arduplane_return(params: ParamTable, home: LoiterSpec) -> LoiterSpec:
    """RTL_RADIUS (0: the loiter radius; negative: CCW) at ALT_HOLD_RTL (cm; -1: as now)."""
    rtl_radius = params["RTL_RADIUS"]
    if rtl_radius != 0:
        home = replace(home, radius_m=abs(rtl_radius), direction=-1 if rtl_radius < 0 else 1)
    alt_cm = params["ALT_HOLD_RTL"]
    return home if alt_cm < 0 else replace(home, alt_m=alt_cm / 100.0)


def _arduplane_sensor_bits(params: ParamTable, mode: str, armed: bool,
                           fence_items: int) -> SensorBits:
    return arduplane_sensor_bits(mode, armed, round(params.get("FENCE_TYPE", 0)),
                                 params.get("FENCE_ENABLE", 0) != 0, fence_items)


def _px4_sensor_bits(params: ParamTable, mode: str, armed: bool,
                     fence_items: int) -> SensorBits:
    return px4_sensor_bits(mode, armed)


FTP_ERR_UNKNOWN_COMMAND = 7  # MAVFTP's ERR_UnknownCommand


def _px4_return(params: ParamTable, home: LoiterSpec) -> LoiterSpec:
    """The loiter radius, climbing to RTL_RETURN_ALT (m above home) but never descending to it."""
    return replace(home, alt_m=max(home.alt_m, params["RTL_RETURN_ALT"]))


ARDUPLANE = AutopilotPersonality(
    name="ardupilot",
    modes=ARDUPLANE_MODE_TABLE,
    params=ParamGeneration(arduplane_params, ARDUPLANE_NAMES),
    legacy_params=ParamGeneration(arduplane_legacy_params, ARDUPLANE_LEGACY_NAMES),
    attitude_targets=GuidedAttitude,
    return_circle=_arduplane_return,
    identity=FirmwareIdentity(  # ArduPlane 4.6.0 official
        param_encoding=mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
        sw_version=(4 << 24) | (6 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL,
        vendor_id=0x1209, product_id=0x5740),
    defers_reposition=False,
    disarm_refused=mavlink.MAV_RESULT_FAILED,
    unknown_message=mavlink.MAV_RESULT_FAILED,
    set_mode_ack_command=mavlink.MAVLINK_MSG_ID_SET_MODE,
    data_stream_requests=True,
    mission_rules=ARDUPILOT_MISSION_RULES,
    auto_rules=ARDUPILOT_AUTO,
    mission_mode_needs_items=False,  # AUTO is entered, and an empty mission ends in RTL
    sensor_bits=_arduplane_sensor_bits,
    ftp_nak_error=FTP_ERR_UNKNOWN_COMMAND,
)

PX4 = AutopilotPersonality(
    name="px4",
    modes=PX4_MODE_TABLE,
    params=ParamGeneration(px4_params, PX4_NAMES),
    legacy_params=None,
    attitude_targets=OffboardSetpoints,
    return_circle=_px4_return,
    identity=FirmwareIdentity(  # PX4 1.15.0 official
        param_encoding=mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        sw_version=(1 << 24) | (15 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL,
        vendor_id=0x26AC, product_id=0x0011),
    defers_reposition=True,  # the point waits for the next Hold, e.g. the offboard failsafe's
    disarm_refused=mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
    unknown_message=mavlink.MAV_RESULT_UNSUPPORTED,
    set_mode_ack_command=mavlink.MAV_CMD_DO_SET_MODE,
    data_stream_requests=False,
    mission_rules=PX4_MISSION_RULES,
    auto_rules=PX4_AUTO,
    mission_mode_needs_items=True,
    sensor_bits=_px4_sensor_bits,
    ftp_nak_error=FTP_ERR_UNKNOWN_COMMAND,
)

PERSONALITIES: dict[str, AutopilotPersonality] = {p.name: p for p in (ARDUPLANE, PX4)}


def personality_policy(name: str) -> AutopilotPersonality:
    """The policy of ``"ardupilot"`` or ``"px4"``."""
    policy = PERSONALITIES.get(name)
    if policy is None:
        raise ValueError(f"unknown personality {name!r}")
    return policy
