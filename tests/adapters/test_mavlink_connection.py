"""Connection strings, and the transports over real loopback sockets and a pty."""

from __future__ import annotations

import asyncio
import os
import random
import socket
from typing import Any

import pytest

from companion.adapters.mavlink.connection import (
    ConnectionSpec,
    ConnectionStringError,
    MavlinkLink,
    parse_connection_string,
)
from tracking_dialect import mavlink


def _heartbeat() -> Any:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 15, 4, 3)


@pytest.mark.parametrize(("text", "spec"), [
    ("udpin://0.0.0.0:14540", ConnectionSpec("udpin", "0.0.0.0", 14540)),
    ("udpin://:14550", ConnectionSpec("udpin", "0.0.0.0", 14550)),
    ("udpout://127.0.0.1:14550", ConnectionSpec("udpout", "127.0.0.1", 14550)),
    ("tcpout://localhost:5760", ConnectionSpec("tcpout", "localhost", 5760)),
    ("tcpin://:5760", ConnectionSpec("tcpin", "0.0.0.0", 5760)),
    ("tcpin://127.0.0.1:0", ConnectionSpec("tcpin", "127.0.0.1", 0)),
    ("udpin://[::1]:14550", ConnectionSpec("udpin", "::1", 14550)),
    ("serial:///dev/ttyACM0:115200", ConnectionSpec("serial", device="/dev/ttyACM0", baud=115200)),
    ("serial:///dev/serial0", ConnectionSpec("serial", device="/dev/serial0", baud=57600)),
])
def test_connection_strings_parse_like_mavsdk(text: str, spec: ConnectionSpec) -> None:
    assert parse_connection_string(text) == spec
    assert parse_connection_string(str(spec)) == spec


@pytest.mark.parametrize(("text", "why"), [
    ("ftp://1.2.3.4:5", "unknown scheme"),
    ("127.0.0.1:14550", "SCHEME://"),
    ("udpout://:14550", "needs a host"),
    ("tcpout://:5760", "needs a host"),
    ("tcpout://host:99999", "port"),
    # Other tools' spellings: refused, with the MAVSDK 2 form to write.
    ("tcp://127.0.0.1:5760", "write 'tcpout://127.0.0.1:5760'"),
    ("udp://:14540", "write 'udpin://0.0.0.0:14540'"),
    ("udpin:0.0.0.0:14550", "write 'udpin://0.0.0.0:14550'"),
    ("udpout:10.0.0.2:14550", "write 'udpout://10.0.0.2:14550'"),
    ("tcp:localhost:5760", "write 'tcpout://localhost:5760'"),
    ("/dev/ttyUSB0,57600", "write 'serial:///dev/ttyUSB0:57600'"),
    ("udpin://host", "HOST:PORT"),
    ("serial:///dev/ttyS0:12345", "baud"),
])
def test_bad_connection_strings_say_why(text: str, why: str) -> None:
    with pytest.raises(ConnectionStringError, match=why):
        parse_connection_string(text)


class _Peer(asyncio.DatagramProtocol):
    """A tiny pymavlink peer (an autopilot) on a UDP socket."""

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None, 1, 1)
        self.rx = mavlink.MAVLink(None, 1, 1)
        self.rx.robust_parsing = True
        self.got: asyncio.Queue[tuple[Any, tuple[str, int]]] = asyncio.Queue()

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        for m in self.rx.parse_buffer(data) or ():
            self.got.put_nowait((m, addr))


async def test_udpout_talks_to_a_listening_autopilot() -> None:
    loop = asyncio.get_running_loop()
    peer = _Peer()
    transport, _ = await loop.create_datagram_endpoint(lambda: peer, local_addr=("127.0.0.1", 0))
    port = transport.get_extra_info("sockname")[1]
    got: list[Any] = []
    raw: list[bytes] = []
    async with MavlinkLink(f"udpout://127.0.0.1:{port}", 1, 191, got.append, raw.append) as link:
        assert link.send(_heartbeat())
        msg, addr = await asyncio.wait_for(peer.got.get(), 5)
        assert msg.get_type() == "HEARTBEAT"
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)
        transport.sendto(_heartbeat().pack(peer.mav), addr)
        for _ in range(100):
            if got:
                break
            await asyncio.sleep(0.01)
    transport.close()
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert len(raw) == 2  # one out, one in, as framed bytes for the tlog


async def test_udpin_replies_to_the_last_peer_and_survives_a_garbage_flood() -> None:
    got: list[Any] = []
    link = MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append)
    await link.open()
    assert not link.send(_heartbeat())  # nobody heard yet
    assert link.stats.tx_dropped_no_peer == 1
    port = link.local_address[1] if link.local_address else 0
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    mav = mavlink.MAVLink(None, 1, 1)
    rng = random.Random(7)
    good = 0
    for i in range(300):
        if i % 3 == 0:
            sock.sendto(_heartbeat().pack(mav), ("127.0.0.1", port))
            good += 1
        else:
            junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 280)))
            if i % 7 == 0:  # a frame with a bad CRC
                frame = bytearray(_heartbeat().pack(mav))
                frame[-1] ^= 0xFF
                junk = bytes(frame)
            sock.sendto(junk, ("127.0.0.1", port))
        if i % 5 == 0:  # let the loop drain the socket: the kernel buffer is finite
            await asyncio.sleep(0.001)
    for _ in range(200):
        if len([m for m in got if m.get_type() == "HEARTBEAT"]) >= good:
            break
        await asyncio.sleep(0.01)
    heartbeats = [m for m in got if m.get_type() == "HEARTBEAT"]
    # Datagrams are independent: garbage in one never costs the next one its frame.
    assert len(heartbeats) == good
    assert link.stats.rx_errors > 0
    # A garbage-only source does not take the replies over.
    junk_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk_sock.sendto(b"\xfd\x09" + bytes(20), ("127.0.0.1", port))
    await asyncio.sleep(0.02)
    assert link.send(_heartbeat())
    await asyncio.sleep(0.05)
    data = sock.recv(1024)
    junk_sock.close()
    rx = mavlink.MAVLink(None, 1, 1)
    assert [m.get_type() for m in rx.parse_buffer(data) or ()] == ["HEARTBEAT"]
    sock.close()
    link.close()


async def test_tcp_client_link() -> None:
    received: asyncio.Queue[bytes] = asyncio.Queue()

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        writer.write(_heartbeat().pack(mavlink.MAVLink(None, 1, 1)))
        await writer.drain()
        received.put_nowait(await reader.read(1024))
        writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    got: list[Any] = []
    async with MavlinkLink(f"tcpout://127.0.0.1:{port}", 1, 191, got.append) as link:
        for _ in range(200):
            if got:
                break
            await asyncio.sleep(0.01)
        link.send(_heartbeat())
        data = await asyncio.wait_for(received.get(), 5)
    server.close()
    await server.wait_closed()
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert mavlink.MAVLink(None, 1, 1).parse_buffer(data)[0].get_srcComponent() == 191


async def test_tcpin_serves_the_autopilot_that_connects_and_the_one_that_reconnects() -> None:
    got: list[Any] = []
    async with MavlinkLink("tcpin://127.0.0.1:0", 1, 191, got.append) as link:
        assert link.local_address is not None
        port = link.local_address[1]
        assert not link.send(_heartbeat())  # nobody yet
        for k in range(2):  # the autopilot connects, drops, and connects again
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
            writer.write(_heartbeat().pack(mavlink.MAVLink(None, 1, 1)))
            await writer.drain()
            for _ in range(200):
                if len(got) > k:
                    break
                await asyncio.sleep(0.01)
            assert link.send(_heartbeat())
            data = await asyncio.wait_for(reader.read(1024), 5)
            assert mavlink.MAVLink(None, 1, 1).parse_buffer(data)[0].get_srcComponent() == 191
            writer.close()
            await writer.wait_closed()
            for _ in range(200):
                if not link.send(_heartbeat()):
                    break
                await asyncio.sleep(0.01)
            assert not link.lost  # a server outlives its clients
    assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]


async def test_serial_link_over_a_pty() -> None:
    master, slave = os.openpty()
    got: list[Any] = []
    async with MavlinkLink(f"serial://{os.ttyname(slave)}:57600", 1, 191, got.append) as link:
        os.write(master, _heartbeat().pack(mavlink.MAVLink(None, 1, 1)))
        for _ in range(200):
            if got:
                break
            await asyncio.sleep(0.01)
        assert link.send(_heartbeat())
        await asyncio.sleep(0.05)
        data = os.read(master, 1024)
    os.close(master)
    os.close(slave)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    assert mavlink.MAVLink(None, 1, 1).parse_buffer(data)[0].get_srcComponent() == 191


async def test_signed_link_signs_and_refuses_unsigned_frames() -> None:
    from companion.adapters.mavlink.connection import signing_key_from_passphrase

    key = signing_key_from_passphrase("correct horse")
    got: list[Any] = []
    link = MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append, signing_key=key)
    await link.open()
    port = link.local_address[1] if link.local_address else 0
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    signed = mavlink.MAVLink(None, 1, 1)
    signed.signing.secret_key = key
    signed.signing.sign_outgoing = True
    signed.signing.timestamp = 10**12
    unsigned = mavlink.MAVLink(None, 1, 1)
    forged = mavlink.MAVLink(None, 1, 1)
    forged.signing.secret_key = signing_key_from_passphrase("wrong")
    forged.signing.sign_outgoing = True
    forged.signing.timestamp = 10**12 + 5
    for mav in (unsigned, forged, signed):
        sock.sendto(_heartbeat().pack(mav), ("127.0.0.1", port))
    for _ in range(100):
        if got:
            break
        await asyncio.sleep(0.01)
    await asyncio.sleep(0.02)
    assert len(got) == 1 and link.stats.rx_errors == 2  # only the signed one
    assert link.send(_heartbeat())
    sock.settimeout(2.0)
    data = sock.recv(1024)
    rx = mavlink.MAVLink(None, 1, 1)
    rx.signing.secret_key = key
    (msg,) = rx.parse_buffer(data) or ()
    assert msg.get_signed() and msg.get_srcComponent() == 191
    sock.close()
    link.close()
