"""The PX4 personality over real UDP loopback: OFFBOARD entry rules, set-points, loss failsafe."""

from __future__ import annotations

import asyncio
import math
import struct
from collections.abc import Awaitable, Callable

from pymavlink import mavutil
from simbridge_client import MavClient

from sim_bridge.autopilot.core import euler_to_quaternion
from sim_bridge.endpoint import Emulator, EmulatorConfig
from tracking_dialect import mavlink

AP = mavlink.MAV_COMP_ID_AUTOPILOT1
ATTITUDE_AND_THRUST = 0b00000111  # body rates ignored: attitude + thrust (what MAVSDK sends)
RATES_AND_THRUST = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


def run(body: Callable[[Emulator, MavClient], Awaitable[None]], **kw: object) -> None:
    async def main() -> None:
        config = EmulatorConfig(personality="px4", speedup=40.0, **kw)  # type: ignore[arg-type]
        async with Emulator(config) as emu:
            client = await MavClient.open(emu)
            try:
                client.hello()
                await emu.run_for(0.5)
                await body(emu, client)
            finally:
                client.close()

    asyncio.run(main())


def attitude_sp(c: MavClient, roll_deg: float, thrust: float = 0.6,
                type_mask: int = ATTITUDE_AND_THRUST, roll_rate: float = 0.0) -> None:
    q = euler_to_quaternion(math.radians(roll_deg), 0.0, 0.0)
    c.send(c.mav.set_attitude_target_encode(0, 1, 1, type_mask, q, roll_rate, 0.0, 0.0, thrust))


async def stream(emu: Emulator, c: MavClient, roll_deg: float, seconds: float,
                 rate_hz: float = 10.0, **kw: float) -> float:
    t_last = emu.clock.now_s()
    for _ in range(round(seconds * rate_hz)):
        t_last = emu.clock.now_s()
        attitude_sp(c, roll_deg, **kw)  # type: ignore[arg-type]
        await emu.clock.sleep(1.0 / rate_hz)
    return t_last


async def offboard(c: MavClient) -> int:
    c.command_long(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6.0)
    ack = await c.ack(mavlink.MAV_CMD_DO_SET_MODE)
    assert ack is not None
    return int(ack.result)


def last_heartbeat(c: MavClient) -> object:
    return c.of_type("HEARTBEAT", AP)[-1][1]


def test_px4_heartbeat_encodes_main_and_sub_mode() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        await emu.run_for(1.5)
        hb = last_heartbeat(c)
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4  # type: ignore[attr-defined]
        assert hb.custom_mode == (4 << 16) | (3 << 24)  # type: ignore[attr-defined]
        assert mavutil.mode_string_v10(hb) == "LOITER"

    run(body)


def test_offboard_is_refused_without_a_setpoint_stream() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        assert await offboard(c) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        # A 1 Hz stream is not "> 2 Hz": still refused.
        await stream(emu, c, 10.0, 3.0, rate_hz=1.0)
        assert await offboard(c) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert emu.vehicles[1].mode_name == "LOITER"

    run(body)


def test_offboard_attitude_is_flown_and_loss_runs_the_failsafe() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        await stream(emu, c, 15.0, 1.0)
        # Set-points before the switch are received but not flown.
        assert emu.stats.set_attitude_target_used[1] == 0
        assert await offboard(c) == mavlink.MAV_RESULT_ACCEPTED
        t_last = await stream(emu, c, 15.0, 3.0)
        assert abs(math.degrees(v.state.bank_rad) - 15.0) < 0.5
        hb = last_heartbeat(c)
        assert hb.custom_mode == 6 << 16 and mavutil.mode_string_v10(hb) == "OFFBOARD"  # type: ignore[attr-defined]
        # Stop: after COM_OF_LOSS_T (1 s) COM_OBL_RC_ACT 0 (Position) takes over.
        await emu.run_for(0.8)
        assert v.mode_name == "OFFBOARD"
        await emu.run_for(0.5)
        assert v.mode_name == "POSCTL"
        fs = [e for e in v.events if e.kind == "failsafe"]
        assert len(fs) == 1 and 1.0 <= fs[0].t_s - t_last <= 1.1
        await emu.run_for(1.5)
        assert mavutil.mode_string_v10(last_heartbeat(c)) == "POSCTL"
        # Position mode holds wings level: the bank leaves the offboard set-point.
        assert abs(math.degrees(v.state.bank_rad)) < 5.0

    run(body)


def test_offboard_loss_action_return_is_configurable_by_int_param() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        # PX4 encodes integer parameters byte-wise in the float field.
        wire = struct.unpack("<f", struct.pack("<i", 3))[0]
        c.send(c.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", wire, mavlink.MAV_PARAM_TYPE_INT32))
        pv = await c.wait(lambda m: m.get_type() == "PARAM_VALUE"
                          and m.param_id == "COM_OBL_RC_ACT")
        assert pv is not None
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 3
        assert v.params["COM_OBL_RC_ACT"] == 3
        await stream(emu, c, -20.0, 1.0)
        assert await offboard(c) == mavlink.MAV_RESULT_ACCEPTED
        await stream(emu, c, -20.0, 4.0)
        assert abs(math.degrees(v.state.bank_rad) + 20.0) < 0.5
        await emu.run_for(1.5)
        assert v.mode_name == "RTL"
        await emu.run_for(1.0)
        assert mavutil.mode_string_v10(last_heartbeat(c)) == "RTL"

    run(body)


def test_offboard_body_rates_integrate_into_bank() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        await stream(emu, c, 0.0, 1.0, type_mask=RATES_AND_THRUST, roll_rate=0.0)
        assert await offboard(c) == mavlink.MAV_RESULT_ACCEPTED
        await stream(emu, c, 0.0, 1.0, type_mask=RATES_AND_THRUST, roll_rate=0.0)
        bank0 = v.state.bank_rad
        await stream(emu, c, 0.0, 2.0, type_mask=RATES_AND_THRUST, roll_rate=-0.1)
        # 2 s at -0.1 rad/s: about -0.2 rad more (less the bank lag).
        assert -0.25 < v.state.bank_rad - bank0 < -0.12

    run(body)


def test_thrust_sets_the_airspeed_through_trim() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        v = emu.vehicles[1]
        await stream(emu, c, 0.0, 1.0, thrust=1.0)
        assert await offboard(c) == mavlink.MAV_RESULT_ACCEPTED
        await stream(emu, c, 0.0, 20.0, thrust=1.0)
        assert v.state.airspeed_m_s > 33.0  # FW_AIRSPD_MAX 35

    run(body)
