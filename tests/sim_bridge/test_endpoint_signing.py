"""MAVLink 2 signing: signed clients are served, unsigned or wrongly signed ones are refused."""

from __future__ import annotations

import asyncio
import hashlib

import pytest
from simbridge_client import MavClient

from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.transport import Signing
from tracking_dialect import mavlink

KEY = hashlib.sha256(b"standoff").digest()


def _sign(client: MavClient, key: bytes) -> None:
    mav = client.mav  # one codec object: signs what it sends, checks what it parses
    mav.signing.secret_key = key
    mav.signing.link_id = 1
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = Signing(key).timestamp(0.0)


def test_signed_client_is_served_and_others_are_refused_and_counted() -> None:
    async def main() -> None:
        cfg = EmulatorConfig(speedup=40.0, signing_key=KEY)
        async with Emulator(cfg) as emu:
            good, plain, wrong = [await MavClient.open(emu) for _ in range(3)]
            _sign(good, KEY)
            _sign(wrong, hashlib.sha256(b"guess").digest())
            for c in (good, plain, wrong):
                c.hello()
                c.command_long(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1.0)
            await emu.run_for(2.0)
            # The signed client got its ACK and telemetry, every frame signed and valid.
            acks = [m for _, m in good.of_type("COMMAND_ACK") if m.command == 520]
            assert len(acks) == 1 and good.of_type("HEARTBEAT", 1)
            assert all(d[0] == 0xFD and d[2] & mavlink.MAVLINK_IFLAG_SIGNED for d in good.raw)
            assert good.mav.signing.goodsig_count == len(good.raw)
            assert good.mav.signing.badsig_count == 0
            # The others never became peers: nothing was sent to them.
            assert plain.raw == [] and wrong.raw == []
            s = emu.stats
            assert s.bad_signatures == 4 and s.messages_in == 2
            assert s.commands[1] == 1
            for c in (good, plain, wrong):
                c.close()

    asyncio.run(main())


def test_passphrase_key_is_sha256_and_validated() -> None:
    assert Signing.from_passphrase("standoff").secret_key == KEY
    with pytest.raises(ValueError):
        Signing(b"short")
