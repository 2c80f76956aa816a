"""Command encodings per personality, checked by decoding them with the real codec."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavlink_peer import through_codec

from companion.adapters.mavlink.commands import (
    CommandSender,
    quaternion_from_euler,
    roll_from_quaternion,
)
from tracking_dialect import mavlink


@given(roll=st.floats(-1.4, 1.4), pitch=st.floats(-1.4, 1.4), yaw=st.floats(-3.1, 3.1))
def test_quaternion_is_unit_and_gives_back_the_roll(roll: float, pitch: float,
                                                    yaw: float) -> None:
    q = quaternion_from_euler(roll, pitch, yaw)
    assert math.fsum(c * c for c in q) == pytest.approx(1.0)
    assert roll_from_quaternion(q) == pytest.approx(roll, abs=1e-9)


def test_quaternion_matches_the_closed_form_for_pure_roll() -> None:
    phi = math.radians(30.0)
    assert quaternion_from_euler(phi, 0.0, 0.0) == pytest.approx(
        [math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0])


def test_ardupilot_roll_only_mask_198() -> None:
    sender = CommandSender("ardupilot", target_sysid=3)
    msg = through_codec(sender.attitude_target(1234, math.radians(-25.0)), 3, 191)
    assert msg.get_type() == "SET_ATTITUDE_TARGET"
    assert (msg.target_system, msg.target_component, msg.type_mask) == (3, 1, 198)
    assert roll_from_quaternion(list(msg.q)) == pytest.approx(math.radians(-25.0), abs=1e-6)
    # Plane: ATTITUDE_IGNORE set, roll-rate bit clear -> roll from q; pitch, yaw, throttle not.
    assert msg.type_mask & 128 and msg.type_mask & 64 and not msg.type_mask & 1


def test_px4_attitude_plus_thrust_and_body_rates() -> None:
    att = through_codec(CommandSender("px4", 1, thrust=0.6).attitude_target(
        0, 0.3, yaw_rad=1.0), 1, 191)
    assert att.type_mask == 7 and att.thrust == pytest.approx(0.6)
    assert roll_from_quaternion(list(att.q)) == pytest.approx(0.3, abs=1e-6)
    rates = through_codec(CommandSender("px4", 1, command_mode="body_rate").attitude_target(
        0, 0.3, turn_rate_rad_s=0.1, roll_rad=0.3), 1, 191)
    assert rates.type_mask == 128
    assert rates.body_roll_rate == pytest.approx(0.0, abs=1e-7)
    assert rates.body_pitch_rate == pytest.approx(0.1 * math.sin(0.3), rel=1e-6)
    assert rates.body_yaw_rate == pytest.approx(0.1 * math.cos(0.3), rel=1e-6)


def test_body_rates_refused_for_ardupilot_with_the_reason() -> None:
    with pytest.raises(ValueError, match="ignores the body"):
        CommandSender("ardupilot", 1, command_mode="body_rate")


def test_mode_requests_per_personality() -> None:
    plane = through_codec(CommandSender("ardupilot", 1).set_external_control_mode(), 1, 191)
    assert (plane.command, plane.param1, plane.param2) == (mavlink.MAV_CMD_DO_SET_MODE, 1, 15)
    px4 = through_codec(CommandSender("px4", 1).set_external_control_mode(), 1, 191)
    assert (px4.command, px4.param1, px4.param2) == (mavlink.MAV_CMD_DO_SET_MODE, 1, 6)


def test_reposition_speed_interval_and_status() -> None:
    s = CommandSender("ardupilot", 1)
    rep = through_codec(s.reposition(math.radians(-35.0), math.radians(149.0), 650.0, 150.0,
                                     clockwise=False), 1, 191)
    assert rep.get_type() == "COMMAND_INT" and rep.command == mavlink.MAV_CMD_DO_REPOSITION
    assert (rep.x, rep.y, rep.z, rep.param3, rep.param4) == (-350000000, 1490000000, 650.0,
                                                             150.0, 1.0)
    spd = through_codec(s.change_airspeed(22.0), 1, 191)
    assert (spd.command, spd.param1, spd.param2) == (mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 22)
    iv = through_codec(s.set_message_interval(33, 10.0), 1, 191)
    assert (iv.command, iv.param1, iv.param2) == (511, 33, 100000)
    hb = through_codec(s.heartbeat(), 1, 191)
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                       mavlink.MAV_AUTOPILOT_INVALID)
    nv = through_codec(s.named_value(5, "radial_err", 3.5), 1, 191)
    assert nv.name == "radial_err" and nv.value == pytest.approx(3.5)
    with pytest.raises(ValueError, match="longer than 10"):
        s.named_value(0, "much_too_long", 1.0)
    names = [m.param_id for m in s.request_roll_limit()]
    assert [n.encode() if isinstance(n, str) else n for n in names] == [
        b"ROLL_LIMIT_DEG", b"LIM_ROLL_CD"]
