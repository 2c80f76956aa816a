"""A small pymavlink client over a real UDP loopback socket, for the emulator's tests.

It uses only the codec (one parser, one encoder), receives in an asyncio
DatagramProtocol and stamps every message with the emulator's simulated time
on arrival, so rates are measured in simulated time.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any, cast

from sim_bridge.endpoint import Emulator
from tracking_dialect import mavlink


class MavClient(asyncio.DatagramProtocol):
    def __init__(self, emu: Emulator, sysid: int = 1) -> None:
        self.emu = emu
        self.target = emu.address(sysid)
        self.target_sysid = sysid
        self.mav = mavlink.MAVLink(None, 255, 190)
        self.mav.robust_parsing = True
        self.received: list[tuple[float, Any]] = []
        self.raw: list[bytes] = []
        self.transport: asyncio.DatagramTransport | None = None

    @classmethod
    async def open(cls, emu: Emulator, sysid: int = 1) -> MavClient:
        loop = asyncio.get_running_loop()
        client = cls(emu, sysid)
        await loop.create_datagram_endpoint(lambda: client, local_addr=("127.0.0.1", 0))
        return client

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.raw.append(data)
        t = self.emu.clock.now_s()
        for m in self.mav.parse_buffer(data) or ():
            self.received.append((t, m))

    def send(self, msg: Any) -> None:
        assert self.transport is not None
        self.transport.sendto(msg.pack(self.mav), self.target)

    def send_raw(self, data: bytes) -> None:
        assert self.transport is not None
        self.transport.sendto(data, self.target)

    def hello(self) -> None:
        """A GCS heartbeat, so a udpin vehicle learns where to send."""
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                            0, 0, mavlink.MAV_STATE_ACTIVE))

    def command_long(self, command: int, *params: float, target_component: int = 1) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.send(self.mav.command_long_encode(self.target_sysid, target_component, command, 0,
                                               *p))

    def of_type(self, mtype: str, compid: int | None = None, since_s: float = -1.0,
                ) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.received
                if m.get_type() == mtype and t >= since_s
                and (compid is None or m.get_srcComponent() == compid)]

    async def wait(self, predicate: Callable[[Any], bool], timeout_s: float = 5.0,
                   since_s: float | None = None) -> Any | None:
        """First matching message received after this call (or at/after ``since_s``)."""
        first = len(self.received) if since_s is None else 0
        start = -1.0 if since_s is None else since_s
        found: list[Any] = []

        def check() -> bool:
            for t, m in self.received[first:]:
                if t >= start and predicate(m):
                    found.append(m)
                    return True
            return False

        await self.emu.wait_for(check, timeout_s, poll_s=0.02)
        return found[0] if found else None

    async def ack(self, command: int, timeout_s: float = 3.0) -> Any | None:
        return await self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                               timeout_s)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
