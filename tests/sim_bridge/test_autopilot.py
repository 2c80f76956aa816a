"""The autopilot state machine without sockets: masks, modes, params, loiter, streams, clock."""

from __future__ import annotations

import asyncio
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from sim_bridge.autopilot import modes
from sim_bridge.autopilot.core import (
    Autopilot,
    LoiterSpec,
    euler_to_quaternion,
    quaternion_to_euler,
)
from sim_bridge.autopilot.l1 import l1_loiter
from sim_bridge.autopilot.params import (
    INT8,
    INT16,
    INT32,
    REAL32,
    ParamTable,
    arduplane_params,
    decode_value,
    encode_value,
)
from sim_bridge.autopilot.telemetry import StreamTable
from sim_bridge.autopilot.vehicle import SimVehicle
from sim_bridge.clock import ClockMode, SimClock
from sim_bridge.dynamics.fixed_wing import AircraftState
from tracking_dialect import mavlink

ENC = mavlink.MAVLink(None, 255, 190)
START = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0)


def arduplane() -> Autopilot:
    return Autopilot("ardupilot", 1, ParamTable(arduplane_params(1, 25.0, 20.0, 0.01, 10.0)),
                     START, mode="GUIDED")


def att(type_mask: int, roll_deg: float, pitch_deg: float, thrust: float) -> object:
    q = euler_to_quaternion(math.radians(roll_deg), math.radians(pitch_deg), 0.0)
    return ENC.set_attitude_target_encode(0, 1, 1, type_mask, q, 0.3, 0.3, 0.3, thrust)


@pytest.mark.parametrize(
    ("type_mask", "roll", "pitch", "throttle"),
    [
        (198, True, False, False),  # 128|64|4|2: roll only (the companion's mask)
        (7, True, True, True),  # attitude + throttle (MAVSDK's mask)
        (128 | 64 | 4 | 1, False, True, False),  # pitch only
        (128 | 4 | 2 | 1, False, False, True),  # throttle only
        (255, False, False, False),  # everything ignored
        (64 | 7, True, True, False),  # attitude, no throttle
    ],
)
def test_arduplane_type_mask_selects_axes(type_mask: int, roll: bool, pitch: bool,
                                          throttle: bool) -> None:
    ap = arduplane()
    used = ap.handle_set_attitude_target(att(type_mask, 20.0, 10.0, 1.0), 0.0)
    assert used == (roll or pitch or throttle)
    c = ap.update(START, 0.02, 0.02)
    loiter = arduplane().update(START, 0.02, 0.02)
    assert (abs(c.bank_rad - math.radians(20.0)) < 1e-9) == roll
    assert (c.alt_m != loiter.alt_m) == pitch  # pitch drives the altitude loop
    assert (c.airspeed_m_s != loiter.airspeed_m_s) == throttle
    # Body rates are never used: the 0.3 rad/s in every message changes nothing.


def test_arduplane_ignores_attitude_outside_guided_and_clamps_roll() -> None:
    ap = arduplane()
    ap.set_mode("LOITER", 0.0, START)
    assert not ap.handle_set_attitude_target(att(198, 20.0, 0.0, 0.5), 0.0)
    ap.set_mode("GUIDED", 0.1, START)
    assert ap.handle_set_attitude_target(att(198, 80.0, 0.0, 0.5), 0.1)
    assert ap.update(START, 0.12, 0.02).bank_rad == pytest.approx(math.radians(45.0))
    ap.params.set("ROLL_LIMIT_DEG", 25.0)
    assert ap.update(START, 0.14, 0.02).bank_rad == pytest.approx(math.radians(25.0))


def test_guided_timeout_parameter_sets_the_fallback_time() -> None:
    ap = arduplane()
    ap.params.set("GUIDED_TIMEOUT", 1.5)
    ap.handle_set_attitude_target(att(198, 20.0, 0.0, 0.5), 0.0)
    assert ap.update(START, 1.49, 0.02).bank_rad == pytest.approx(math.radians(20.0))
    c = ap.update(START, 1.51, 0.02)
    assert c.bank_rad != pytest.approx(math.radians(20.0))
    assert [e.kind for e in ap.events] == ["guided_timeout"]


@given(st.floats(-1.4, 1.4), st.floats(-1.4, 1.4), st.floats(-3.1, 3.1))
def test_quaternion_round_trip(roll: float, pitch: float, yaw: float) -> None:
    r, p, y = quaternion_to_euler(euler_to_quaternion(roll, pitch, yaw))
    assert r == pytest.approx(roll, abs=1e-9)
    assert p == pytest.approx(pitch, abs=1e-9)
    assert math.remainder(y - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def _hb_msg(fields: modes.HeartbeatFields) -> object:
    return ENC.heartbeat_encode(fields.type, fields.autopilot, fields.base_mode,
                                fields.custom_mode, fields.system_status)


@pytest.mark.parametrize("mode", sorted(modes.ARDUPLANE_MODES))
def test_arduplane_mode_names_agree_with_pymavlink(mode: str) -> None:
    hb = _hb_msg(modes.arduplane_heartbeat(mode, True))
    assert mavutil.mode_string_v10(hb) == mode
    assert mavutil.mode_mapping_apm[modes.ARDUPLANE_MODES[mode]] == mode


@pytest.mark.parametrize("mode", sorted(set(modes.PX4_MODES) - {"ORBIT"}))
def test_px4_mode_names_agree_with_pymavlink(mode: str) -> None:
    hb = _hb_msg(modes.px4_heartbeat(mode, True))
    assert mavutil.mode_string_v10(hb) == mode
    _base, main, sub = mavutil.px4_map[mode]
    assert modes.PX4_MODES[mode] == (main, sub)


def test_px4_orbit_is_posctl_with_the_orbit_sub_mode() -> None:
    hb = _hb_msg(modes.px4_heartbeat("ORBIT", True))
    assert hb.custom_mode == (3 << 16) | (1 << 24)  # type: ignore[attr-defined]
    assert mavutil.mode_string_v10(hb) == "POSCTL"  # pymavlink does not name the sub-mode


def test_arduplane_base_mode_flags() -> None:
    manual = modes.arduplane_heartbeat("MANUAL", False)
    assert manual.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED == 0
    assert manual.base_mode & mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED == 0
    guided = modes.arduplane_heartbeat("GUIDED", True)
    assert guided.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    assert guided.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert guided.system_status == mavlink.MAV_STATE_ACTIVE


# Ints whose bit pattern is a signalling NaN cannot survive a Python float (pymavlink packs
# param_value from one), so the property covers the range real parameters use.
@given(st.integers(-(2**22), 2**30))
def test_px4_bytewise_int32_round_trips(value: int) -> None:
    wire = encode_value(value, INT32, bytewise=True)
    assert struct.unpack("<i", struct.pack("<f", wire))[0] == value
    assert decode_value(wire, INT32, bytewise=True) == value


@given(st.integers(-128, 127), st.integers(-32768, 32767), st.floats(-1e6, 1e6))
def test_ardupilot_c_cast_values(i8: int, i16: int, f: float) -> None:
    assert decode_value(encode_value(i8, INT8, False), INT8, False) == i8
    assert decode_value(encode_value(i16, INT16, False), INT16, False) == i16
    assert decode_value(encode_value(f, REAL32, False), REAL32, False) == f


def test_param_table_refuses_out_of_range_and_unknown() -> None:
    t = ParamTable(arduplane_params(1, 25.0, 20.0, 0.01, 10.0))
    assert not t.set("ROLL_LIMIT_DEG", 120.0) and t["ROLL_LIMIT_DEG"] == 45.0
    assert not t.set("NO_SUCH_PARAM", 1.0)
    assert not t.set("GUIDED_TIMEOUT", math.nan)
    assert t.set("WP_LOITER_RAD", -120.4) and t["WP_LOITER_RAD"] == -120.0
    with pytest.raises(ValueError):
        ParamTable(arduplane_params(1, 25.0, 20.0, 0.01, 10.0), {"ROLL_LIMIT_DEG": 200.0})


def test_vehicle_param_protocol_lists_every_index() -> None:
    v = SimVehicle(1, "ardupilot", START)
    out = v.handle(ENC.param_request_list_encode(1, 1), 0.0)
    values = [m for _, m in out]
    assert len(values) == len(v.params) == values[0].param_count
    assert sorted(m.param_index for m in values) == list(range(len(v.params)))
    names = {m.param_id for m in values}
    assert {"ROLL_LIMIT_DEG", "GUIDED_TIMEOUT", "AIRSPEED_CRUISE", "SIM_TGT_RNG_SD"} <= names
    one = v.handle(ENC.param_request_read_encode(1, 1, b"GUIDED_TIMEOUT", -1), 0.0)
    assert one[0][1].param_value == 3.0 and one[0][1].param_type == REAL32
    by_index = v.handle(ENC.param_request_read_encode(1, 1, b"", 3), 0.0)
    assert by_index[0][1].param_index == 3
    # Messages for another system are not ours.
    assert v.handle(ENC.param_request_list_encode(7, 1), 0.0) == []


def test_disarm_in_flight_needs_force() -> None:
    v = SimVehicle(1, "ardupilot", START)
    out = v.handle(ENC.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0), 0.0)
    assert out[0][1].result == mavlink.MAV_RESULT_FAILED and v.autopilot.armed
    out = v.handle(ENC.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0), 0.0)
    assert out[0][1].result == mavlink.MAV_RESULT_ACCEPTED and not v.autopilot.armed


def test_guided_change_heading_turns_to_the_course() -> None:
    v = SimVehicle(1, "ardupilot", START, mode="GUIDED")
    out = v.handle(ENC.command_long_encode(1, 1, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0,
                                           0, 90.0, 3.0, 0, 0, 0, 0), 0.0)
    assert out[0][1].result == mavlink.MAV_RESULT_ACCEPTED
    t = 0.0
    for _ in range(int(60 / 0.02)):
        v.step(t, 0.02, (0.0, 0.0))
        t += 0.02
    assert abs(math.degrees(v.state.course_rad) - 90.0) < 2.0
    # Max lateral acceleration 3 m/s^2 bounds the bank: atan(3/g) ~ 17 deg.
    assert abs(v.autopilot.nav.nav_roll_rad) <= math.atan(3.0 / 9.80665) + 1e-6


@settings(max_examples=12)
@given(st.floats(-math.pi, math.pi), st.sampled_from([1, -1]),
       st.floats(-400.0, 400.0), st.floats(-400.0, 400.0))
def test_l1_loiter_captures_the_circle_from_anywhere(heading: float, direction: int,
                                                     north: float, east: float) -> None:
    from sim_bridge.autopilot.l1 import bank_from_accel
    from sim_bridge.dynamics.fixed_wing import AirframeParams, Controls, step

    params = AirframeParams()
    s = AircraftState(0.0, north, east, 100.0, heading, 25.0)
    last_nu = 0.0
    radii = []
    for k in range(int(150 / 0.05)):
        out = l1_loiter(s.north_m, s.east_m, s.vel_north_m_s, s.vel_east_m_s, s.heading_rad,
                        0.0, 0.0, 100.0, direction, last_nu_rad=last_nu)
        last_nu = out.nu_rad
        s = step(s, Controls(bank_from_accel(out.lateral_accel_m_s2), 25.0, 100.0), (0.0, 0.0),
                 0.05, params)
        if k * 0.05 > 110.0:
            radii.append(math.hypot(s.north_m, s.east_m))
            # Orbit direction: the angular momentum's sign.
            assert (s.north_m * s.vel_east_m_s - s.east_m * s.vel_north_m_s) * direction > 0
    assert max(abs(r - 100.0) for r in radii) < 5.0


def test_loiter_spec_validates() -> None:
    with pytest.raises(ValueError):
        LoiterSpec(0.0, 0.0, 0.0, 1, 100.0)
    with pytest.raises(ValueError):
        LoiterSpec(0.0, 0.0, 50.0, 0, 100.0)


def test_stream_table_intervals() -> None:
    s = StreamTable({30: 10.0, 33: 0.0})
    ticks = [k * 0.02 for k in range(1, 501)]  # 10 s at 50 Hz
    assert s.due(0.0) == [30]  # every stream starts at once
    assert sum(30 in s.due(t) for t in ticks) == 100
    assert s.set_interval_us(30, 200_000, 10.0)
    assert sum(30 in s.due(10.0 + t) for t in ticks) == 50
    assert s.interval_us(30) == 200_000 and s.interval_us(33) == -1 and s.interval_us(99) == 0
    assert s.set_interval_us(30, 0, 20.0) and s.interval_us(30) == 100_000
    assert not s.set_interval_us(99, 1000, 20.0)


def test_clock_sleepers_wake_at_their_deadline_in_simulated_time() -> None:
    async def main() -> list[float]:
        clock = SimClock(ClockMode.LOCKSTEP)
        woke: list[float] = []

        async def sleeper(dt: float) -> None:
            await clock.sleep(dt)
            woke.append(clock.now_s())

        tasks = [asyncio.create_task(sleeper(dt)) for dt in (0.3, 0.1, 0.25)]
        await asyncio.sleep(0)
        while clock.next_deadline_s() < math.inf:
            clock.advance_to(clock.next_deadline_s())
            await asyncio.sleep(0)
        await asyncio.gather(*tasks)
        return woke

    assert asyncio.run(main()) == [0.1, 0.25, 0.3]
    with pytest.raises(ValueError):
        SimClock(speedup=0.0)


def _fly(v: SimVehicle, seconds: float, t0: float = 0.0) -> float:
    t = t0
    for _ in range(round(seconds / 0.02)):
        v.step(t, 0.02, (0.0, 0.0))
        t += 0.02
    return t


def test_legacy_arduplane_params_limit_roll_in_centidegrees_and_time_out_at_3_s() -> None:
    v = SimVehicle(1, "ardupilot", START, mode="GUIDED", legacy_params=True)
    names = {d.name for d in v.params}
    assert {"LIM_ROLL_CD", "TRIM_ARSPD_CM", "ARSPD_FBW_MIN"} <= names
    assert not {"ROLL_LIMIT_DEG", "GUIDED_TIMEOUT", "AIRSPEED_CRUISE"} & names
    v.params.set("LIM_ROLL_CD", 3000)
    ap = v.autopilot
    ap.handle_set_attitude_target(att(198, 60.0, 0.0, 0.5), 0.0)
    assert ap.update(START, 0.02, 0.02).bank_rad == pytest.approx(math.radians(30.0))
    assert ap.update(START, 2.99, 0.02).bank_rad == pytest.approx(math.radians(30.0))
    assert ap.update(START, 3.01, 0.02).bank_rad != pytest.approx(math.radians(30.0))
    assert ap.cruise_airspeed_m_s == 25.0


def test_change_speed_commands() -> None:
    v = SimVehicle(1, "ardupilot", START)
    ack = v.handle(ENC.command_long_encode(1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0,
                                           0, 30.0, -1, 0, 0, 0, 0), 0.0)[0][1]
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    t = _fly(v, 20.0)
    assert v.state.airspeed_m_s == pytest.approx(30.0, abs=0.1)
    ack = v.handle(ENC.command_long_encode(1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0,
                                           0, 80.0, -1, 0, 0, 0, 0), t)[0][1]
    assert ack.result == mavlink.MAV_RESULT_DENIED  # beyond AIRSPEED_MAX
    # GUIDED_CHANGE_SPEED: GUIDED only, and forgotten when GUIDED is left.
    gcs = ENC.command_long_encode(1, 1, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0,
                                  0, 20.0, 0, 0, 0, 0, 0)
    assert v.handle(gcs, t)[0][1].result == mavlink.MAV_RESULT_FAILED
    v.set_mode("GUIDED", t)
    assert v.handle(gcs, t)[0][1].result == mavlink.MAV_RESULT_ACCEPTED
    t = _fly(v, 20.0, t)
    assert v.state.airspeed_m_s == pytest.approx(20.0, abs=0.1)
    v.set_mode("LOITER", t)
    _fly(v, 20.0, t)
    assert v.state.airspeed_m_s == pytest.approx(30.0, abs=0.1)
    px4 = SimVehicle(1, "px4", START)
    assert px4.handle(gcs, 0.0)[0][1].result == mavlink.MAV_RESULT_UNSUPPORTED


def test_rtl_loiters_over_home_and_set_mode_message_is_acked() -> None:
    v = SimVehicle(1, "ardupilot", AircraftState(0.0, 800.0, -300.0, 100.0, 0.0, 25.0))
    out = v.handle(ENC.set_mode_encode(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 11), 0.0)
    ack = out[0][1]
    # ArduPilot acknowledges SET_MODE with the message id as the command.
    assert ack.command == mavlink.MAVLINK_MSG_ID_SET_MODE
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and v.mode_name == "RTL"
    _fly(v, 150.0)
    d = math.hypot(v.state.north_m, v.state.east_m)
    assert abs(d - 80.0) < 5.0
    bad = v.handle(ENC.set_mode_encode(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99), 0.0)
    assert bad[0][1].result == mavlink.MAV_RESULT_FAILED and v.mode_name == "RTL"
    vtol = v.handle(ENC.set_mode_encode(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 17), 0.0)
    assert vtol[0][1].result == mavlink.MAV_RESULT_FAILED  # QSTABILIZE: not a quadplane


def _reposition(v: SimVehicle, north_m: float, east_m: float, flags: int, t_s: float) -> int:
    lat, lon, _ = v.origin.to_geodetic(north_m, east_m, 0.0)
    msg = ENC.command_int_encode(1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1.0, float(flags), 120.0,
                                 0.0, round(lat * 1e7), round(lon * 1e7), 0.0)
    return int(v.handle(msg, t_s)[0][1].result)


def test_px4_reposition_sets_the_hold_point_used_by_the_offboard_failsafe() -> None:
    v = SimVehicle(1, "px4", START, param_overrides={"COM_OBL_RC_ACT": 5})
    ap = v.autopilot
    q = euler_to_quaternion(0.2, 0.0, 0.0)
    t = 0.0
    for _ in range(10):  # pre-stream at 10 Hz
        v.handle(ENC.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, 0.6), t)
        t = _fly(v, 0.1, t)
    assert ap.set_mode("OFFBOARD", t, v.state) == mavlink.MAV_RESULT_ACCEPTED
    # Without the change-mode flag the point is kept for the next Hold (the failsafe's).
    assert _reposition(v, 400.0, 250.0, 0, t) == mavlink.MAV_RESULT_ACCEPTED
    assert v.mode_name == "OFFBOARD"
    t = _fly(v, 1.5, t)  # no set-points: loss after COM_OF_LOSS_T -> Hold (5)
    assert v.mode_name == "LOITER"
    lo = ap.loiter
    assert (round(lo.centre_north_m), round(lo.centre_east_m), lo.radius_m) == (400, 250, 120.0)
    # With the flag, a reposition from another mode enters Hold at the point.
    v.set_mode("POSCTL", t)
    assert _reposition(v, -200.0, 0.0, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, t) == 0
    assert v.mode_name == "LOITER" and round(ap.loiter.centre_north_m) == -200


def test_sensor_component_answers_protocol_version_and_refuses_the_rest() -> None:
    v = SimVehicle(3, "ardupilot", START)
    out = v.handle(ENC.command_long_encode(3, 100, mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 0,
                                           1, 0, 0, 0, 0, 0, 0), 0.0)
    assert [c for c, _ in out] == [100, 100]
    assert out[0][1].result == mavlink.MAV_RESULT_ACCEPTED
    frame = out[1][1].pack(mavlink.MAVLink(None, 3, 100))
    assert int.from_bytes(frame[7:10], "little") == 300 and frame[5:7] == bytes([3, 100])
    out = v.handle(ENC.command_long_encode(3, 100, mavlink.MAV_CMD_IMAGE_START_CAPTURE, 0,
                                           0, 0, 0, 0, 0, 0, 0), 0.0)
    assert out[0][1].result == mavlink.MAV_RESULT_UNSUPPORTED and out[0][0] == 100
