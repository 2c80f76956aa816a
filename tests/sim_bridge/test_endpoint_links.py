"""The emulator's tcpout:// and serial:// links (MAVSDK 2 connection strings), for real:
a listening TCP client on loopback, and a pseudo-terminal pair standing in for a serial cable."""

from __future__ import annotations

import asyncio
import contextlib
import os
from typing import Any

import pytest

from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.transport import LinkSpec
from tracking_dialect import mavlink


def _codec() -> Any:
    mav = mavlink.MAVLink(None, 255, 190)
    mav.robust_parsing = True
    return mav


@pytest.mark.parametrize(("text", "why"), [
    ("tcp://127.0.0.1:5760", "write 'tcpout://127.0.0.1:5760'"),
    ("udp://:14540", "write 'udpin://0.0.0.0:14540'"),
    ("/dev/ttyUSB0,57600", "write 'serial:///dev/ttyUSB0:57600'"),
    ("tcpout://:5760", "needs a host"),
    ("serial:///dev/ttyS0:12345", "baud"),
    ("ftp://1.2.3.4:5", "unknown scheme"),
])
def test_other_spellings_are_refused_with_the_form_to_write(text: str, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        LinkSpec.parse(text)


def test_tcpout_reaches_a_listening_client() -> None:
    async def main() -> None:
        got: list[Any] = []
        writers: list[asyncio.StreamWriter] = []
        mav = _codec()

        async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            writers.append(writer)
            while data := await reader.read(4096):
                got.extend(mav.parse_buffer(data) or ())

        server = await asyncio.start_server(client, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        try:
            cfg = EmulatorConfig(listen=f"tcpout://127.0.0.1:{port}", speedup=40.0)
            async with Emulator(cfg) as emu:
                await emu.run_for(1.5)
                assert any(m.get_type() == "HEARTBEAT" for m in got)
                writers[0].write(mav.command_long_encode(
                    1, 1, mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 0, 1, 0, 0, 0, 0, 0, 0
                ).pack(mav))
                await emu.run_for(0.5)
                acks = [m for m in got if m.get_type() == "COMMAND_ACK"]
                assert acks and acks[0].result == mavlink.MAV_RESULT_ACCEPTED
            await asyncio.sleep(0.05)  # let the link's cancelled reader close its end
        finally:
            for w in writers:
                w.close()
            server.close()
            await server.wait_closed()

    asyncio.run(main())


def test_serial_link_over_a_pty_pair() -> None:
    async def main() -> None:
        master, slave = os.openpty()
        os.set_blocking(master, False)
        got: list[Any] = []
        mav = _codec()
        loop = asyncio.get_running_loop()

        def readable() -> None:
            with contextlib.suppress(BlockingIOError):
                got.extend(mav.parse_buffer(os.read(master, 4096)) or ())

        loop.add_reader(master, readable)
        try:
            cfg = EmulatorConfig(listen=f"serial://{os.ttyname(slave)}:115200", speedup=40.0)
            async with Emulator(cfg) as emu:
                await emu.run_for(1.5)
                assert any(m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                           for m in got)
                os.write(master, mav.mission_request_list_encode(1, 1, 0).pack(mav))
                await emu.run_for(0.5)
                assert any(m.get_type() == "MISSION_COUNT" for m in got)
        finally:
            loop.remove_reader(master)
            os.close(master)
            os.close(slave)

    asyncio.run(main())
