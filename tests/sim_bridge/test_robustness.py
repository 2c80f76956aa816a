"""Bad input at the port is ignored and counted; the vehicle keeps flying and answering."""

from __future__ import annotations

import asyncio
import logging
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from simbridge_client import MavClient

from sim_bridge.autopilot.vehicle import SimVehicle
from sim_bridge.dynamics.fixed_wing import AircraftState
from sim_bridge.endpoint import Emulator, EmulatorConfig
from tracking_dialect import mavlink

HANDLED_COMMANDS = [
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
    mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_DO_REPOSITION,
    mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING,
    mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 31337,
]
ODD_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -1.0, 1e30, -1e30, 3.0, 15.0, 6.0]


def _odd(rng: random.Random) -> float:
    return rng.choice(ODD_FLOATS) if rng.random() < 0.6 else rng.uniform(-1e4, 1e4)


def semantic_garbage(mav: object, rng: random.Random) -> object:
    """Well-formed frames with hostile field values, aimed at vehicle 1."""
    kind = rng.randrange(5)
    m = mav  # the client's encoder
    if kind == 0:
        return m.command_long_encode(1, 1, rng.choice(HANDLED_COMMANDS), 0,  # type: ignore[attr-defined]
                                     *[_odd(rng) for _ in range(7)])
    if kind == 1:
        return m.command_int_encode(1, 1, rng.randrange(20), mavlink.MAV_CMD_DO_REPOSITION, 0, 0,  # type: ignore[attr-defined]
                                    *[_odd(rng) for _ in range(4)],
                                    rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31),
                                    _odd(rng))
    if kind == 2:
        return m.set_attitude_target_encode(0, 1, 1, rng.randrange(256),  # type: ignore[attr-defined]
                                            [_odd(rng) for _ in range(4)], _odd(rng), _odd(rng),
                                            _odd(rng), _odd(rng))
    if kind == 3:
        name = bytes(rng.randrange(256) for _ in range(rng.randrange(17)))
        return m.param_set_encode(1, 1, name, _odd(rng), rng.randrange(12))  # type: ignore[attr-defined]
    return m.set_mode_encode(1, rng.randrange(256), rng.randrange(2**32))  # type: ignore[attr-defined]


def test_flood_of_bad_input_is_counted_and_the_vehicle_keeps_answering(
        caplog: pytest.LogCaptureFixture) -> None:
    rng = random.Random(20261212)

    async def main() -> None:
        config = EmulatorConfig(speedup=20.0, params={"GUIDED_TIMEOUT": 3.0})
        async with Emulator(config) as emu:
            c = await MavClient.open(emu)
            c.hello()
            await emu.run_for(0.5)
            good = c.mav.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0).pack(c.mav)
            v = emu.vehicles[1]
            ticks0, pos0 = emu.stats.ticks, (v.state.north_m, v.state.east_m)
            sent = {"random": 0, "truncated": 0, "crc": 0, "unknown": 0, "semantic": 0}
            for i in range(1500):
                kind = i % 5
                if kind == 0:
                    c.send_raw(bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 300))))
                    sent["random"] += 1
                elif kind == 1:
                    c.send_raw(good[: rng.randrange(1, len(good) - 1)])
                    sent["truncated"] += 1
                elif kind == 2:
                    bad = bytearray(good)
                    bad[rng.randrange(10, len(bad))] ^= 1 << rng.randrange(8)
                    c.send_raw(bytes(bad))
                    sent["crc"] += 1
                elif kind == 3:
                    unk = bytearray(good)
                    unk[7:10] = rng.randrange(60000, 2**24).to_bytes(3, "little")
                    c.send_raw(bytes(unk))
                    sent["unknown"] += 1
                else:
                    c.send(semantic_garbage(c.mav, rng))
                    sent["semantic"] += 1
                # Let the emulator read its socket: a burst of 1500 would overrun the
                # kernel's receive buffer and the drops could not be counted.
                await asyncio.sleep(0)
            await emu.run_for(2.0)
            s = emu.stats
            # Every corrupted frame is counted (random bytes may hold several bad frames).
            assert s.unknown_ids >= sent["unknown"]
            assert s.crc_errors >= sent["crc"]
            assert s.bad_frames >= sent["truncated"] + sent["crc"] + sent["unknown"]
            assert s.datagrams_in >= 1501
            # The semantic garbage parsed as messages and was handled without a crash.
            assert v.stats.messages_in >= sent["semantic"]
            # Still flying, finite, and answering.
            assert s.ticks > ticks0
            st = v.state
            assert all(math.isfinite(x) for x in (st.north_m, st.east_m, st.alt_m, st.bank_rad,
                                                  st.airspeed_m_s))
            assert (st.north_m, st.east_m) != pos0
            since = emu.clock.now_s()
            c.send_raw(good)
            ack = await c.ack(520)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert await c.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", since_s=since)
            hb_after = c.of_type("HEARTBEAT", 1, since_s=since)
            await emu.run_for(1.5)
            assert len(c.of_type("HEARTBEAT", 1, since_s=since)) > len(hb_after)
            c.close()

    asyncio.run(main())
    # No handler raised on the hostile values (the sink would have logged it).
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]


@settings(max_examples=40)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["ardupilot", "px4"]))
def test_hostile_messages_never_make_the_vehicle_non_finite(seed: int, personality: str) -> None:
    rng = random.Random(seed)
    enc = mavlink.MAVLink(None, 255, 190)
    v = SimVehicle(1, personality, AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 25.0),  # type: ignore[arg-type]
                   mode="GUIDED" if personality == "ardupilot" else "LOITER")
    t = 0.0
    for _ in range(30):
        msg = semantic_garbage(enc, rng)
        # Through the wire and back, as the emulator would see it.
        decoded = mavlink.MAVLink(None, 0, 0).parse_buffer(msg.pack(enc))  # type: ignore[attr-defined]
        for m in decoded or ():
            for _compid, reply in v.handle(m, t):
                reply.pack(enc)  # every reply is encodable
        for _ in range(10):
            v.step(t, 0.02, (0.0, 0.0))
            t += 0.02
        s = v.state
        assert all(math.isfinite(x) for x in (s.north_m, s.east_m, s.alt_m, s.heading_rad,
                                              s.bank_rad, s.airspeed_m_s))
        assert abs(s.bank_rad) <= v.autopilot.roll_limit_rad + 1e-9
        assert v.mode_name in v.autopilot.flyable_modes()
