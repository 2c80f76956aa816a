"""The emulator over real UDP loopback with a pymavlink client (ArduPlane personality).

Time is accelerated (speedup 20-50) and rates are measured in simulated time.
"""

from __future__ import annotations

import asyncio
import itertools
import math
from collections.abc import Awaitable, Callable

import pytest
from pymavlink import mavutil
from simbridge_client import MavClient

from sim_bridge.autopilot.core import euler_to_quaternion
from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.transport import LinkSpec
from tracking_dialect import mavlink

AP = mavlink.MAV_COMP_ID_AUTOPILOT1
CAM = mavlink.MAV_COMP_ID_CAMERA


def run(config: EmulatorConfig, body: Callable[[Emulator, MavClient], Awaitable[None]]) -> None:
    async def main() -> None:
        async with Emulator(config) as emu:
            client = await MavClient.open(emu)
            try:
                client.hello()
                await emu.run_for(0.5)
                await body(emu, client)
            finally:
                client.close()

    asyncio.run(main())


def fast(**kw: object) -> EmulatorConfig:
    kw.setdefault("speedup", 40.0)
    return EmulatorConfig(**kw)  # type: ignore[arg-type]


def roll_target(client: MavClient, roll_deg: float, type_mask: int = 198) -> None:
    q = euler_to_quaternion(math.radians(roll_deg), 0.0, 0.0)
    client.send(client.mav.set_attitude_target_encode(
        0, 1, 1, type_mask, q, 0.0, 0.0, 0.0, 0.5))


async def stream_roll(emu: Emulator, client: MavClient, roll_deg: float, seconds: float,
                      rate_hz: float = 10.0) -> float:
    """Stream roll targets; returns the simulated time of the last one sent."""
    t_last = emu.clock.now_s()
    for _ in range(round(seconds * rate_hz)):
        t_last = emu.clock.now_s()
        roll_target(client, roll_deg)
        await emu.clock.sleep(1.0 / rate_hz)
    return t_last


async def set_mode(client: MavClient, mode: str) -> int:
    number = {name: num for num, name in mavutil.mode_mapping_apm.items()}[mode]
    client.command_long(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        float(number))
    ack = await client.ack(mavlink.MAV_CMD_DO_SET_MODE)
    assert ack is not None
    return int(ack.result)


def test_link_spec_parses_the_cli_forms() -> None:
    assert LinkSpec.parse("udpin://0.0.0.0:14550") == LinkSpec("udpin", "0.0.0.0", 14550)
    assert LinkSpec.parse("udpout://127.0.0.1:14550").with_offset(2).port == 14552
    assert LinkSpec.parse("udpin://127.0.0.1:0").with_offset(3).port == 0
    assert LinkSpec.parse("serial:///dev/ttyS0") == LinkSpec("serial", "", 0, "/dev/ttyS0", 57600)
    assert LinkSpec.parse("tcpout://127.0.0.1:5760").with_offset(1).port == 5761
    with pytest.raises(ValueError, match="serves one vehicle"):
        LinkSpec.parse("serial:///dev/ttyS0").with_offset(1)


def test_heartbeats_from_autopilot_and_sensor_name_the_mode() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        await emu.run_for(3.0)
        hbs = c.of_type("HEARTBEAT", AP)
        assert len(hbs) >= 2
        hb = hbs[-1][1]
        assert hb.get_srcSystem() == 1
        assert hb.type == mavlink.MAV_TYPE_FIXED_WING
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == 12 and mavutil.mode_string_v10(hb) == "LOITER"
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        cam = c.of_type("HEARTBEAT", CAM)
        assert cam and cam[-1][1].type == mavlink.MAV_TYPE_CAMERA
        assert cam[-1][1].autopilot == mavlink.MAV_AUTOPILOT_INVALID
        # Heartbeat is 1 Hz in simulated time.
        t = [tm for tm, _ in hbs]
        assert all(0.8 < b - a < 1.2 for a, b in itertools.pairwise(t))

    run(fast(), body)


def test_autopilot_version_on_request_with_its_ack() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        for cmd, p1 in ((mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1.0),
                        (mavlink.MAV_CMD_REQUEST_MESSAGE,
                         float(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION))):
            since = emu.clock.now_s()
            c.command_long(cmd, p1)
            ack = await c.ack(cmd)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert ack.target_system == 255 and ack.target_component == 190
            av = await c.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", since_s=since)
            assert av is not None
            need = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)
            assert av.capabilities & need == need
            assert av.flight_sw_version >> 24 == 4

    run(fast(), body)


def test_message_interval_changes_the_observed_rate() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        gpi = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(gpi), 250_000.0)  # 4 Hz
        ack = await c.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        t0 = emu.clock.now_s() + 0.5
        await emu.run_for(20.5)
        n = len([1 for t, _ in c.of_type("GLOBAL_POSITION_INT", since_s=t0)
                 if t < t0 + 20.0])
        rate = n / 20.0
        assert abs(rate - 4.0) <= 0.2 * 4.0, rate
        # -1 stops the stream, 0 restores the default (10 Hz).
        c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(gpi), -1.0)
        await c.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
        t1 = emu.clock.now_s() + 0.2
        await emu.run_for(3.0)
        assert not c.of_type("GLOBAL_POSITION_INT", since_s=t1)
        c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(gpi), 0.0)
        await c.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
        t2 = emu.clock.now_s() + 0.2
        await emu.run_for(5.2)
        n2 = len([1 for t, _ in c.of_type("GLOBAL_POSITION_INT", since_s=t2) if t < t2 + 5.0])
        assert abs(n2 / 5.0 - 10.0) <= 2.0
        # An id the vehicle cannot send is refused.
        c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999.0, 100_000.0)
        ack = await c.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
        assert ack is not None and ack.result != mavlink.MAV_RESULT_ACCEPTED

    run(fast(), body)


def test_request_data_stream_sets_ardupilot_stream_groups() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        c.send(c.mav.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 2, 1))
        t0 = emu.clock.now_s() + 0.5
        await emu.run_for(10.5)
        n = len([1 for t, _ in c.of_type("ATTITUDE", since_s=t0) if t < t0 + 10.0])
        assert abs(n / 10.0 - 2.0) <= 0.4

    run(fast(), body)


def test_guided_roll_targets_are_followed_and_clamped() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        assert await set_mode(c, "GUIDED") == mavlink.MAV_RESULT_ACCEPTED
        hb = await c.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == AP
                          and m.custom_mode == 15)
        assert hb is not None and mavutil.mode_string_v10(hb) == "GUIDED"
        v = emu.vehicles[1]
        for roll in (20.0, -25.0):
            await stream_roll(emu, c, roll, 3.0)
            assert abs(math.degrees(v.state.bank_rad) - roll) < 0.5
            att = c.of_type("ATTITUDE")[-1][1]
            assert abs(math.degrees(att.roll) - roll) < 1.0
            nav = c.of_type("NAV_CONTROLLER_OUTPUT")[-1][1]
            assert abs(nav.nav_roll - roll) < 0.5
        # 70 deg is beyond ROLL_LIMIT_DEG (45): clamped.
        await stream_roll(emu, c, 70.0, 3.0)
        assert abs(math.degrees(v.state.bank_rad) - 45.0) < 0.5
        # Lower the limit by parameter: the clamp follows.
        c.send(c.mav.param_set_encode(1, 1, b"ROLL_LIMIT_DEG", 30.0, mavlink.MAV_PARAM_TYPE_REAL32))
        await stream_roll(emu, c, 70.0, 3.0)
        assert abs(math.degrees(v.state.bank_rad) - 30.0) < 0.5
        assert emu.stats.set_attitude_target_used[1] == emu.stats.set_attitude_target[1] >= 100

    run(fast(), body)


def test_attitude_targets_outside_guided_are_ignored() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        await stream_roll(emu, c, 30.0, 2.0)
        assert emu.vehicles[1].mode_name == "LOITER"
        assert emu.stats.set_attitude_target[1] >= 15
        assert emu.stats.set_attitude_target_used[1] == 0
        # Loitering at 25 m/s on an 80 m circle banks ~38 deg right, not the 30 we sent... the
        # loiter's own demand is what NAV_CONTROLLER_OUTPUT shows.
        nav = c.of_type("NAV_CONTROLLER_OUTPUT")[-1][1]
        loiter_bank = math.degrees(math.atan(25.0**2 / 80.0 / 9.80665))
        assert abs(nav.nav_roll - loiter_bank) < 5.0

    run(fast(), body)


def test_stream_stop_falls_back_to_guided_loiter_after_the_timeout() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        assert await set_mode(c, "GUIDED") == mavlink.MAV_RESULT_ACCEPTED
        wp = v.autopilot.guided_wp
        t_last = await stream_roll(emu, c, -10.0, 4.0)
        assert abs(math.degrees(v.state.bank_rad) + 10.0) < 0.5
        await emu.run_for(2.4)
        # Still within GUIDED_TIMEOUT (3 s): the last target holds.
        assert abs(math.degrees(v.state.bank_rad) + 10.0) < 0.5
        await emu.run_for(1.0)
        timeouts = [e for e in v.events if e.kind == "guided_timeout"]
        assert len(timeouts) == 1
        assert 3.0 <= timeouts[0].t_s - t_last <= 3.0 + 0.1
        assert v.mode_name == "GUIDED"  # the timeout changes no mode
        # The fallback is a loiter around the guided waypoint (position at GUIDED entry).
        await emu.run_for(60.0)
        dists = []
        for _ in range(40):
            await emu.run_for(0.5)
            dists.append(math.hypot(v.state.north_m - wp.centre_north_m,
                                    v.state.east_m - wp.centre_east_m))
        assert all(abs(d - wp.radius_m) < 0.1 * wp.radius_m for d in dists), dists

    run(fast(speedup=50.0), body)


def test_mode_change_clears_the_attitude_target() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        await set_mode(c, "GUIDED")
        await stream_roll(emu, c, 30.0, 2.0)
        assert v.autopilot.guided_attitude_active
        v.set_mode("FBWA")  # the pilot takes over
        await emu.run_for(0.2)
        v.set_mode("GUIDED")
        await emu.run_for(2.0)
        assert not v.autopilot.guided_attitude_active
        assert abs(math.degrees(v.autopilot.nav.nav_roll_rad) - 30.0) > 1.0

    run(fast(), body)


def test_reposition_moves_the_guided_loiter_point() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        origin = emu.scenario.origin
        lat, lon, _ = origin.to_geodetic(500.0, -300.0, 0.0)
        def reposition(flags: int) -> None:
            c.send(c.mav.command_int_encode(
                1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION,
                0, 0, -1.0, float(flags), 150.0, 1.0, round(lat * 1e7), round(lon * 1e7), 120.0))
        reposition(0)  # in LOITER without the change-mode flag: refused
        ack = await c.ack(mavlink.MAV_CMD_DO_REPOSITION)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_FAILED
        reposition(mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        ack = await c.ack(mavlink.MAV_CMD_DO_REPOSITION)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert v.mode_name == "GUIDED"
        wp = v.autopilot.guided_wp
        assert abs(wp.centre_north_m - 500.0) < 0.5 and abs(wp.centre_east_m + 300.0) < 0.5
        assert wp.radius_m == 150.0 and wp.direction == -1 and abs(wp.alt_m - 120.0) < 1e-6
        await emu.run_for(120.0)
        d = math.hypot(v.state.north_m - 500.0, v.state.east_m + 300.0)
        assert abs(d - 150.0) < 15.0
        assert abs(v.state.alt_m - 120.0) < 2.0

    run(fast(speedup=50.0), body)


def test_target_relative_carries_the_range_cross_range_convention() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        await emu.run_for(5.0)
        dets = c.of_type("TARGET_RELATIVE", CAM)
        assert len(dets) >= 40  # 10 Hz
        tgt = emu.target_truth  # static target
        errs = []
        for _t, m in dets[-20:]:
            t_s = m.timestamp * 1e-6 - emu.config.epoch_s
            assert m.frame == mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED
            assert m.type == mavlink.LANDING_TARGET_TYPE_VISION_OTHER and m.id == 1
            r = math.hypot(m.x, m.y)
            assert m.pos_std[0] == pytest.approx(20.0)
            assert m.pos_std[1] == pytest.approx(0.01 * r, rel=1e-5)
            assert 90.0 < m.z < 110.0  # the vehicle flies 100 m above the target's level
            assert 0.0 < t_s <= emu.clock.now_s()
            errs.append((m.x, m.y, t_s))
        # The offset points from the vehicle at the detection time to the target (6 sigma).
        v = emu.vehicles[1].state
        x, y, _ = errs[-1]
        r_true = math.hypot(tgt.north_m - v.north_m, tgt.east_m - v.east_m)
        assert abs(math.hypot(x, y) - r_true) < 6 * 20.0 + 25.0 * 0.2

    run(fast(), body)


def test_unsupported_command_and_mission_and_protocol_version() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        c.command_long(mavlink.MAV_CMD_DO_DIGICAM_CONTROL)
        ack = await c.ack(mavlink.MAV_CMD_DO_DIGICAM_CONTROL)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_UNSUPPORTED
        c.send(c.mav.mission_request_list_encode(1, 1, mavlink.MAV_MISSION_TYPE_MISSION))
        mc = await c.wait(lambda m: m.get_type() == "MISSION_COUNT")
        assert mc is not None and mc.count == 0
        n_raw = len(c.raw)
        c.command_long(mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1.0)
        ack = await c.ack(mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        # PROTOCOL_VERSION (300) is not in the project dialect: look for its frame.
        frames = [d for d in c.raw[n_raw:]
                  if d[0] == 0xFD and int.from_bytes(d[7:10], "little") == 300]
        assert frames and int.from_bytes(frames[0][10:12], "little") == 200

    run(fast(), body)
