"""Messages the companion sends, in each autopilot personality's dialect.

Bank is positive right-wing-down. ArduPlane (GUIDED) takes roll only with
``type_mask = 198`` (ATTITUDE_IGNORE | THROTTLE_IGNORE | pitch- and yaw-rate
ignore: roll from the quaternion, pitch and throttle left to TECS; body rates
are never used by Plane). PX4 (OFFBOARD, fixed wing) takes the attitude
quaternion plus thrust (``type_mask = 7``: body rates ignored) or, as the
turn-rate setpoint, body rates plus thrust (``type_mask = 128``: attitude ignored).
docs/mavlink.md ("Commanding bank") gives the contract these encodings follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from companion.adapters.mavlink.modes import PLANE_GUIDED, PX4_OFFBOARD, Personality
from companion.adapters.mavlink.tracker import ROLL_LIMIT_PARAMS
from tracking_dialect import mavlink

MASK_PLANE_ROLL_ONLY = 198  # 128 | 64 | 4 | 2
MASK_ATTITUDE_THRUST = 7  # ignore the three body rates
MASK_RATES_THRUST = 128  # ignore the attitude quaternion

CommandMode = Literal["attitude", "body_rate"]


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
    """(w, x, y, z) of the ZYX (yaw, pitch, roll) rotation, MAVLink's convention."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def roll_from_quaternion(q: list[float] | tuple[float, ...]) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


@dataclass(frozen=True, slots=True)
class CommandSender:
    """Builds the messages for one vehicle (target sysid, autopilot compid 1).

    Stateless: every method returns a pymavlink message to hand to the link.
    """

    personality: Personality
    target_sysid: int
    target_compid: int = 1
    command_mode: CommandMode = "attitude"
    thrust: float = 0.6  # PX4 only, normalised [0, 1] (PX4's FW_THR_TRIM default)
    roll_rate_gain_1_s: float = 2.0  # PX4 body-rate mode: p = gain * (bank_cmd - bank)

    def __post_init__(self) -> None:
        if self.personality == "ardupilot" and self.command_mode == "body_rate":
            raise ValueError(
                "command mode 'body_rate' is refused for ArduPlane: Plane ignores the body "
                "rates of SET_ATTITUDE_TARGET (only roll/pitch/yaw from the quaternion and "
                "throttle are used); use 'attitude'")
        if not 0.0 <= self.thrust <= 1.0:
            raise ValueError(f"thrust {self.thrust} not in [0, 1]")

    def attitude_target(self, time_boot_ms: int, bank_rad: float, turn_rate_rad_s: float = 0.0,
                        yaw_rad: float = 0.0, roll_rad: float = 0.0,
                        thrust: float | None = None) -> Any:
        """SET_ATTITUDE_TARGET for a bank (and, for body rates, a turn rate).

        ``thrust`` (PX4 only) overrides the sender's default, e.g. with the
        autopilot's trim throttle once its parameter has been read.
        """
        tb = int(time_boot_ms) & 0xFFFFFFFF
        thr = self.thrust if thrust is None or not 0.0 <= thrust <= 1.0 else thrust
        if self.personality == "ardupilot":
            return mavlink.MAVLink_set_attitude_target_message(
                tb, self.target_sysid, self.target_compid, MASK_PLANE_ROLL_ONLY,
                quaternion_from_euler(bank_rad, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0)
        if self.command_mode == "attitude":
            yaw = yaw_rad if math.isfinite(yaw_rad) else 0.0
            return mavlink.MAVLink_set_attitude_target_message(
                tb, self.target_sysid, self.target_compid, MASK_ATTITUDE_THRUST,
                quaternion_from_euler(bank_rad, 0.0, yaw), 0.0, 0.0, 0.0, thr)
        # Coordinated turn at bank phi and turn rate w: body q = w sin(phi), r = w cos(phi);
        # p closes the bank error so the aircraft rolls into the turn.
        roll = roll_rad if math.isfinite(roll_rad) else 0.0
        p = self.roll_rate_gain_1_s * (bank_rad - roll)
        return mavlink.MAVLink_set_attitude_target_message(
            tb, self.target_sysid, self.target_compid, MASK_RATES_THRUST, [1.0, 0.0, 0.0, 0.0],
            p, turn_rate_rad_s * math.sin(bank_rad), turn_rate_rad_s * math.cos(bank_rad), thr)

    def _long(self, command: int, *params: float) -> Any:
        p = [*params, *([0.0] * (7 - len(params)))]
        return mavlink.MAVLink_command_long_message(
            self.target_sysid, self.target_compid, command, 0, *p)

    def set_external_control_mode(self) -> Any:
        """DO_SET_MODE into GUIDED (Plane 15) or OFFBOARD (PX4 main mode 6)."""
        flag = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if self.personality == "ardupilot":
            return self._long(mavlink.MAV_CMD_DO_SET_MODE, flag, float(PLANE_GUIDED))
        return self._long(mavlink.MAV_CMD_DO_SET_MODE, flag, float(PX4_OFFBOARD), 0.0)

    def reposition(self, lat_rad: float, lon_rad: float, alt_m: float, radius_m: float,
                   clockwise: bool = True, change_mode: bool = False) -> Any:
        """DO_REPOSITION (COMMAND_INT): loiter at a point, radius, direction (param4 != 0: CCW)."""
        flags = float(mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) if change_mode else 0.0
        return mavlink.MAVLink_command_int_message(
            self.target_sysid, self.target_compid, mavlink.MAV_FRAME_GLOBAL,
            mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1.0, flags, float(radius_m),
            0.0 if clockwise else 1.0, round(math.degrees(lat_rad) * 1e7),
            round(math.degrees(lon_rad) * 1e7), float(alt_m))

    def roi_location(self, lat_rad: float, lon_rad: float, alt_amsl_m: float) -> Any:
        """DO_SET_ROI_LOCATION (COMMAND_INT, global frame, AMSL): point the mount there.

        Both autopilots honour it (ArduPilot's mount library, PX4's gimbal manager
        in its legacy ROI mode); param1 0 = every gimbal."""
        return mavlink.MAVLink_command_int_message(
            self.target_sysid, self.target_compid, mavlink.MAV_FRAME_GLOBAL,
            mavlink.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0.0, 0.0, 0.0, 0.0,
            round(math.degrees(lat_rad) * 1e7), round(math.degrees(lon_rad) * 1e7),
            float(alt_amsl_m))

    def roi_none(self) -> Any:
        """DO_SET_ROI_NONE: the mount back to its default (the pilot's or the tracker's)."""
        return self._long(mavlink.MAV_CMD_DO_SET_ROI_NONE, 0.0)

    def change_airspeed(self, airspeed_m_s: float) -> Any:
        """DO_CHANGE_SPEED: param1 0 = airspeed, param3 -1 = throttle unchanged."""
        return self._long(mavlink.MAV_CMD_DO_CHANGE_SPEED, 0.0, float(airspeed_m_s), -1.0)

    def set_message_interval(self, message_id: int, rate_hz: float) -> Any:
        """SET_MESSAGE_INTERVAL (param2 in microseconds; rate 0 -> -1, stop)."""
        interval_us = 1e6 / rate_hz if rate_hz > 0.0 else -1.0
        return self._long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(message_id), interval_us)

    def request_message(self, message_id: int, target_compid: int | None = None) -> Any:
        """REQUEST_MESSAGE to the autopilot, or to another component of the vehicle."""
        msg = self._long(mavlink.MAV_CMD_REQUEST_MESSAGE, float(message_id))
        if target_compid is not None:
            msg.target_component = target_compid
        return msg

    def request_params(self, names: list[str]) -> list[Any]:
        return [mavlink.MAVLink_param_request_read_message(
            self.target_sysid, self.target_compid, name.encode(), -1) for name in names]

    def request_roll_limit(self) -> list[Any]:
        """PARAM_REQUEST_READ for each name the roll limit goes by on this autopilot."""
        return self.request_params([name for name, _ in ROLL_LIMIT_PARAMS[self.personality]])

    def heartbeat(self) -> Any:
        """The companion's own heartbeat: onboard controller, no autopilot."""
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3)

    @staticmethod
    def statustext(severity: int, text: str) -> Any:
        """STATUSTEXT for the pilot's ground station (QGC and MAVProxy show and speak it).

        The field holds 50 bytes: a longer text is cut there (ASCII only, since a
        cut multi-byte character would not decode at the other end).
        """
        data = text.encode("ascii", "replace")[:50]
        return mavlink.MAVLink_statustext_message(int(severity), data)

    @staticmethod
    def named_value(time_boot_ms: int, name: str, value: float) -> Any:
        """NAMED_VALUE_FLOAT status for the ground station (name <= 10 characters)."""
        if len(name) > 10:
            raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} longer than 10 characters")
        return mavlink.MAVLink_named_value_float_message(
            int(time_boot_ms) & 0xFFFFFFFF, name.encode(), float(value))
