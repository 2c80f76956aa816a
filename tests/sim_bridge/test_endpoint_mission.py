"""Mission protocol, AUTO, DO_ORBIT, MAVFTP refusal and SYS_STATUS bits over real UDP loopback.

A pymavlink client (the codec only, tests/sim_bridge/simbridge_client.py)
talks to the emulator on both personalities; flights run in accelerated
simulated time.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
from simbridge_client import MavClient

from sim_bridge.endpoint import Emulator, EmulatorConfig
from tracking_dialect import mavlink

M = mavlink
AP = M.MAV_COMP_ID_AUTOPILOT1
REL_INT = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def run(personality: str, body: Callable[[Emulator, MavClient], Awaitable[None]],
        speedup: float = 40.0) -> None:
    async def main() -> None:
        config = EmulatorConfig(personality=personality, speedup=speedup)  # type: ignore[arg-type]
        async with Emulator(config) as emu:
            client = await MavClient.open(emu)
            try:
                client.hello()
                await emu.run_for(0.3)
                await body(emu, client)
            finally:
                client.close()

    asyncio.run(main())


def latlon_e7(emu: Emulator, north_m: float, east_m: float) -> tuple[int, int]:
    lat, lon, _ = emu.vehicles[1].sim.origin.to_geodetic(north_m, east_m, 0.0)
    return round(lat * 1e7), round(lon * 1e7)


def waypoint(c: MavClient, emu: Emulator, seq: int, north_m: float, east_m: float,
             alt_m: float = 100.0, command: int = M.MAV_CMD_NAV_WAYPOINT,
             mission_type: int = M.MAV_MISSION_TYPE_MISSION, param1: float = 0.0) -> Any:
    x, y = latlon_e7(emu, north_m, east_m)
    return c.mav.mission_item_int_encode(1, 1, seq, REL_INT, command, int(seq == 0), 1, param1,
                                         0.0, 0.0, math.nan, x, y, alt_m, mission_type)


async def upload(c: MavClient, items: list[Any], mission_type: int = 0) -> Any:
    """Answer the vehicle's requests (MISSION_REQUEST or _INT) until its MISSION_ACK."""
    start = len(c.received)
    c.send(c.mav.mission_count_encode(1, 1, len(items), mission_type))
    served = 0
    while True:
        msg = await c.wait(lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT",
                                                      "MISSION_ACK"), timeout_s=3.0)
        assert msg is not None, [m.get_type() for _, m in c.received[start:]]
        if msg.get_type() == "MISSION_ACK":
            return msg
        c.send(items[msg.seq])
        served += 1
        assert served < 3 * len(items) + 3


async def download(c: MavClient, mission_type: int = 0) -> list[Any]:
    c.send(c.mav.mission_request_list_encode(1, 1, mission_type))
    count = await c.wait(lambda m: m.get_type() == "MISSION_COUNT")
    assert count is not None and count.mission_type == mission_type
    items = []
    for seq in range(count.count):
        c.send(c.mav.mission_request_int_encode(1, 1, seq, mission_type))
        item = await c.wait(lambda m, s=seq: m.get_type() == "MISSION_ITEM_INT" and m.seq == s)
        assert item is not None
        items.append(item)
    c.send(c.mav.mission_ack_encode(1, 1, M.MAV_MISSION_ACCEPTED, mission_type))
    return items


# --- the protocol ---------------------------------------------------------------------------


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_mission_upload_download_clear(personality: str) -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        home = personality == "ardupilot"
        for t in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
            assert await download(c, t) == []  # empty, but answered (count 0)
        wps = [(0.0, 0.0), (500.0, 0.0), (500.0, 500.0), (0.0, 500.0)]
        items = [waypoint(c, emu, i, n, e) for i, (n, e) in enumerate(wps)]
        n_raw = len(c.received)
        ack = await upload(c, items)
        assert ack.type == M.MAV_MISSION_ACCEPTED and ack.target_system == 255
        kinds = {m.get_type() for _, m in c.received[n_raw:]}
        # ArduPlane requests with the legacy MISSION_REQUEST, PX4 with MISSION_REQUEST_INT.
        assert ("MISSION_REQUEST" if home else "MISSION_REQUEST_INT") in kinds
        got = await download(c)
        assert len(got) == 4
        for mine, theirs in zip(items[1:], got[1:], strict=True):
            assert (theirs.x, theirs.y, theirs.z, theirs.command) == (
                mine.x, mine.y, mine.z, mine.command)
        if home:  # item 0 reads back as home, whatever was uploaded there
            o = emu.scenario.origin
            assert got[0].x == round(o.lat_deg * 1e7) and got[0].frame == M.MAV_FRAME_GLOBAL
            assert emu.vehicles[1].sim.params["MIS_TOTAL"] == 4
        else:
            assert got[0].x == items[0].x
        c.send(c.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_MISSION))
        ack = await c.wait(lambda m: m.get_type() == "MISSION_ACK")
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
        assert await download(c) == []

    run(personality, body)


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_mission_errors_are_acked_with_their_result(personality: str) -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        home = personality == "ardupilot"
        bad_cmd = [waypoint(c, emu, 0, 0.0, 0.0), waypoint(c, emu, 1, 100.0, 0.0, command=31337)]
        ack = await upload(c, bad_cmd)
        # ArduPlane's item 0 is the home slot: the bad command is item 1 on both.
        assert ack.type == M.MAV_MISSION_UNSUPPORTED
        c.send(c.mav.mission_count_encode(1, 1, 60_000, 0))
        ack = await c.wait(lambda m: m.get_type() == "MISSION_ACK")
        assert ack is not None and ack.type == M.MAV_MISSION_NO_SPACE
        # A fence item in the rally list; a polygon of two vertices.
        ack = await upload(c, [waypoint(c, emu, 0, 0.0, 0.0, mission_type=2,
                                        command=M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)], 2)
        assert ack.type == M.MAV_MISSION_UNSUPPORTED
        ack = await upload(c, [waypoint(c, emu, 0, 0.0, 0.0, mission_type=1, param1=2.0,
                                        command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)], 1)
        assert ack.type == M.MAV_MISSION_ERROR
        # A stored fence (both firmwares keep it) and a stored rally point.
        fence = [waypoint(c, emu, i, 300.0 * math.cos(a), 300.0 * math.sin(a), mission_type=1,
                          param1=3.0, command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
                 for i, a in enumerate((0.0, 2.1, 4.2))]
        assert (await upload(c, fence, 1)).type == M.MAV_MISSION_ACCEPTED
        rally = [waypoint(c, emu, 0, 200.0, 0.0, mission_type=2,
                          command=M.MAV_CMD_NAV_RALLY_POINT)]
        assert (await upload(c, rally, 2)).type == M.MAV_MISSION_ACCEPTED
        assert len(await download(c, 1)) == 3 and len(await download(c, 2)) == 1
        # An upload the client abandons: the vehicle re-asks, then gives up.
        c.send(c.mav.mission_count_encode(1, 1, 2, 0))
        t0 = emu.clock.now_s()
        ack = await c.wait(lambda m: m.get_type() == "MISSION_ACK"
                           or (m.get_type() == "STATUSTEXT" and "timeout" in m.text),
                           timeout_s=12.0)
        assert ack is not None
        t_end = emu.clock.now_s() - t0
        requests = [m for t, m in c.received if t >= t0
                    and m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
        if home:
            assert ack.get_type() == "MISSION_ACK"
            assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED and 8.0 <= t_end < 9.5
            assert 7 <= len(requests) <= 9  # once a second
        else:  # PX4: a STATUSTEXT, no ack, re-requests every 0.25 s
            assert ack.get_type() == "STATUSTEXT" and 5.0 <= t_end < 6.0
            assert len(requests) >= 15
        assert all(r.seq == 0 for r in requests)

    run(personality, body)


# --- flying ---------------------------------------------------------------------------------


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_auto_flies_the_waypoints_and_reports_them_reached(personality: str) -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        home = personality == "ardupilot"
        v = emu.vehicles[1]
        st = v.state
        legs = [(st.north_m + 500.0, st.east_m), (st.north_m + 500.0, st.east_m + 500.0),
                (st.north_m, st.east_m + 500.0)]
        items = ([waypoint(c, emu, 0, 0.0, 0.0)] if home else []) + [
            waypoint(c, emu, i + int(home), n, e) for i, (n, e) in enumerate(legs)]
        assert (await upload(c, items)).type == M.MAV_MISSION_ACCEPTED
        custom = (10.0, 0.0) if home else (4.0, 4.0)
        c.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *custom)
        ack = await c.ack(M.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        t0 = emu.clock.now_s()
        closest = [math.inf] * len(legs)
        seqs = [i + int(home) for i in range(len(legs))]
        while emu.clock.now_s() - t0 < 110.0:
            await emu.clock.sleep(0.2)
            p = v.state
            for i, (n, e) in enumerate(legs):
                closest[i] = min(closest[i], math.hypot(p.north_m - n, p.east_m - e))
            reached = {m.seq for _, m in c.of_type("MISSION_ITEM_REACHED", AP, t0)}
            if set(seqs) <= reached:
                break
        reached = [m.seq for _, m in c.of_type("MISSION_ITEM_REACHED", AP, t0)]
        assert set(seqs) <= set(reached)
        # Each waypoint passed within its acceptance radius: ArduPlane min(WP_RADIUS, L1)
        # (90 m), PX4 the L1 switch distance (~120 m at 25 m/s).
        limit_m = 90.0 if home else 125.0
        assert all(d <= limit_m + 2.0 for d in closest), closest
        current = [m for _, m in c.of_type("MISSION_CURRENT", AP, t0)]
        assert {m.seq for m in current} >= set(seqs)
        await emu.run_for(2.0)
        if home:  # ArduPlane: "Mission complete, changing mode to RTL"
            assert v.mode_name == "RTL"
        else:  # PX4: stays in AUTO.MISSION, loitering at the last waypoint
            assert v.mode_name == "MISSION"
            assert c.of_type("MISSION_CURRENT", AP)[-1][1].mission_state == \
                M.MISSION_STATE_COMPLETE

    run(personality, body, speedup=60.0)


def test_px4_mission_mode_is_refused_without_a_mission() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        c.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4.0, 4.0)
        ack = await c.ack(M.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED

    run("px4", body)


def test_px4_do_orbit_holds_the_radius() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        cn, ce = v.state.north_m + 400.0, v.state.east_m
        lat, lon = latlon_e7(emu, cn, ce)
        c.send(c.mav.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                        M.MAV_CMD_DO_ORBIT, 0, 0, -150.0, math.nan, math.nan,
                                        math.nan, lat, lon, 100.0))
        ack = await c.ack(M.MAV_CMD_DO_ORBIT)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        await emu.run_for(60.0)  # capture
        hb = c.of_type("HEARTBEAT", AP)[-1][1]
        assert hb.custom_mode == (3 << 16) | (1 << 24)  # POSCTL / ORBIT
        errs = []
        for _ in range(60):
            await emu.clock.sleep(0.5)
            p = v.state
            errs.append(math.hypot(p.north_m - cn, p.east_m - ce) - 150.0)
        assert max(abs(e) for e in errs) < 5.0, max(errs, key=abs)
        status = c.of_type("ORBIT_EXECUTION_STATUS", AP)
        assert status and status[-1][1].radius == pytest.approx(-150.0)  # negative: CCW
        assert abs(status[-1][1].x - lat) <= 1 and abs(status[-1][1].y - lon) <= 1  # 1e-7 deg
        # NaN radius while orbiting: the current one.
        c.command_long(M.MAV_CMD_DO_ORBIT, math.nan, math.nan, math.nan, math.nan, math.nan,
                       math.nan, math.nan)
        ack = await c.ack(M.MAV_CMD_DO_ORBIT)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert v.autopilot.loiter.radius_m == 150.0 and v.autopilot.loiter.direction == -1

    run("px4", body, speedup=60.0)


def test_arduplane_refuses_do_orbit() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        c.command_long(M.MAV_CMD_DO_ORBIT, 100.0)
        ack = await c.ack(M.MAV_CMD_DO_ORBIT)
        assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED

    run("ardupilot", body)


# --- MAVFTP and SYS_STATUS ------------------------------------------------------------------


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_mavftp_is_refused_at_once_with_a_nak(personality: str) -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        path = b"@PARAM/param.pck"
        payload = bytearray(251)
        payload[0:2] = (41).to_bytes(2, "little")
        payload[3] = 4  # OpenFileRO, as MAVProxy's parameter download starts
        payload[4] = len(path)
        payload[12:12 + len(path)] = path
        t0 = emu.clock.now_s()
        c.send(c.mav.file_transfer_protocol_encode(0, 1, 1, list(payload)))
        nak = await c.wait(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", timeout_s=1.0)
        assert nak is not None and emu.clock.now_s() - t0 < 0.2
        reply = bytes(nak.payload)
        assert int.from_bytes(reply[0:2], "little") == 42  # the request's seq + 1
        assert reply[3] == 129 and reply[5] == 4 and reply[4] == 1  # NAK of OpenFileRO
        assert reply[12] == 7  # ERR_UnknownCommand
        assert (nak.target_system, nak.target_component) == (255, 190)

    run(personality, body)


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_sys_status_never_reads_a_fence_breach(personality: str) -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        await emu.run_for(1.5)
        m = c.of_type("SYS_STATUS", AP)[-1][1]
        fence = M.MAV_SYS_STATUS_GEOFENCE
        assert m.onboard_control_sensors_health & fence  # what MAVProxy checks
        assert not m.onboard_control_sensors_present & fence  # no fence configured
        for bit in (M.MAV_SYS_STATUS_SENSOR_3D_GYRO, M.MAV_SYS_STATUS_SENSOR_GPS,
                    M.MAV_SYS_STATUS_AHRS, M.MAV_SYS_STATUS_SENSOR_BATTERY):
            assert m.onboard_control_sensors_present & bit
            assert m.onboard_control_sensors_enabled & bit
            assert m.onboard_control_sensors_health & bit
        if personality == "ardupilot":
            # LOITER: position and altitude control on; pre-arm checks only while disarmed.
            assert m.onboard_control_sensors_enabled & M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            assert not m.onboard_control_sensors_enabled & M.MAV_SYS_STATUS_PREARM_CHECK
            # A circle fence configured and enabled: present and enabled, still healthy.
            for name, value in (("FENCE_TYPE", 2.0), ("FENCE_ENABLE", 1.0)):
                c.send(c.mav.param_set_encode(1, 1, name.encode(), value,
                                              M.MAV_PARAM_TYPE_INT8))
            await emu.run_for(1.5)
            m = c.of_type("SYS_STATUS", AP)[-1][1]
            assert m.onboard_control_sensors_present & fence
            assert m.onboard_control_sensors_enabled & fence
            assert m.onboard_control_sensors_health & fence
        else:
            assert m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
            # The parachute: not fitted, healthy (MAV_SYS_STATUS_SENSOR_EXTENDED bits).
            assert m.onboard_control_sensors_health_extended & M.MAV_SYS_STATUS_RECOVERY_SYSTEM
            assert not m.onboard_control_sensors_present_extended

    run(personality, body)
