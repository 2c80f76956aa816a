"""The emulator with the 6-DOF aircraft (``dynamics = "jsbsim"``) over real UDP.

What a client sees must come from the 6-DOF state: the attitude with its own
pitch (the angle of attack the kinematic model does not have), the body rates,
the servos as SERVO_OUTPUT_RAW; the autopilot's modes (LOITER, GUIDED roll
targets) fly through the aircraft's inner loops; the truth log carries the
control surfaces.
"""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

from simbridge_client import MavClient
from test_endpoint import fast, run, set_mode, stream_roll

from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.truth import read_truth
from tracking_dialect import mavlink


def test_guided_roll_targets_are_flown_by_the_six_dof_aircraft_and_reported_from_it() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        assert await set_mode(c, "GUIDED") == mavlink.MAV_RESULT_ACCEPTED
        v = emu.vehicles[1]
        alt0 = v.state.alt_m
        await stream_roll(emu, c, 0.0, 4.0)
        level = c.of_type("ATTITUDE")[-1][1]
        # Straight and level at 25 m/s the wing needs its angle of attack: a pitch of a
        # few degrees that the kinematic model (pitch = flight-path angle = 0) lacks.
        assert 2.0 < math.degrees(level.pitch) < 10.0
        assert abs(math.degrees(level.roll)) < 1.0
        t0 = emu.clock.now_s()
        await stream_roll(emu, c, 30.0, 8.0)
        assert abs(math.degrees(v.state.bank_rad) - 30.0) < 1.5
        att = c.of_type("ATTITUDE")[-1][1]
        assert abs(math.degrees(att.roll) - 30.0) < 2.0
        # The body yaw rate in a steady 30 deg turn: below g tan(bank) / V (sideslip),
        # and a real body rate (the kinematic model reports exactly that value).
        ideal = 9.80665 * math.tan(math.radians(30.0)) / v.state.airspeed_m_s
        turn = att.yawspeed / math.cos(att.roll)  # body r -> heading rate, about
        assert 0.8 * ideal < turn < 1.05 * ideal
        assert abs(v.state.alt_m - alt0) < 5.0  # the energy loop holds height in the turn
        servos = [m for t, m in c.of_type("SERVO_OUTPUT_RAW") if t >= t0]
        assert 12 <= len(servos) <= 20  # 2 Hz over 8 s
        last = servos[-1]
        for pwm in (last.servo1_raw, last.servo2_raw, last.servo4_raw):
            assert 1100 <= pwm <= 1900
        assert 1100 < last.servo3_raw <= 1900  # throttle above idle in a level turn
        # Each output is its surface's actual deflection over the 25 deg travel about
        # 1500 us (throttle from 1100 us), built from the aircraft's state of the moment.
        sf = v.dynamics.surfaces
        assert sf is not None
        now = v.telemetry.build(mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, v.state,
                                emu.clock.now_s())
        travel = math.radians(25.0)
        assert now.servo1_raw == round(1500 + 400 * sf.aileron_rad / travel)
        assert now.servo2_raw == round(1500 + 400 * sf.elevator_rad / travel)
        assert now.servo3_raw == round(1100 + 800 * sf.throttle)
        assert now.servo4_raw == round(1500 + 400 * sf.rudder_rad / travel)

    run(fast(dynamics="jsbsim"), body)


def test_loiter_is_flown_by_the_same_loops_and_the_truth_log_has_the_surfaces(
        tmp_path: Path) -> None:
    path = tmp_path / "truth.jsonl"

    async def main() -> list[float]:
        config = EmulatorConfig(lockstep=True, dynamics="jsbsim", truth_path=str(path))
        async with Emulator(config) as emu:
            v = emu.vehicles[1]
            lo = v.autopilot.loiter
            assert v.mode_name == "LOITER" and lo is not None
            radii = []
            for _ in range(120):
                await emu.advance(0.5)
                radii.append(math.hypot(v.state.north_m - lo.centre_north_m,
                                        v.state.east_m - lo.centre_east_m))
            return radii

    radii = asyncio.run(main())
    # It starts wings level in trim (the kinematic start is already banked), so it
    # rolls in first; then the L1 loiter holds the 80 m circle through the 6-DOF loops.
    assert max(abs(r - 80.0) for r in radii[40:]) < 8.0
    records = read_truth(path)
    assert records[0]["dynamics"] == "jsbsim"
    last = [r for r in records if r["kind"] == "state"][-1]["vehicles"][0]
    for key in ("aileron_rad", "elevator_rad", "rudder_rad", "throttle", "yaw_rad"):
        assert math.isfinite(last[key])
    assert abs(last["aileron_rad"]) < math.radians(25.0) and 0.0 < last["throttle"] <= 1.0


def test_the_kinematic_aircraft_has_no_servos_to_report() -> None:
    async def body(emu: Emulator, c: MavClient) -> None:
        c.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                       mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 100_000.0)
        ack = await c.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
        assert ack is not None and ack.result != mavlink.MAV_RESULT_ACCEPTED
        await emu.run_for(3.0)
        assert not c.of_type("SERVO_OUTPUT_RAW")
        assert emu.vehicles[1].dynamics.surfaces is None

    run(fast(), body)
