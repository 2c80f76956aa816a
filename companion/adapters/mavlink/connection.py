"""Connection strings and asyncio transports for one MAVLink link.

Connection strings follow MAVSDK's spelling:

- ``udpin://HOST:PORT``   listen on HOST:PORT; replies go to the last peer heard
  (what a companion does when the autopilot or a router sends to it);
- ``udpout://HOST:PORT``  send to HOST:PORT from an ephemeral port and accept
  what comes back to that port;
- ``tcp://HOST:PORT``     connect as a TCP client (ArduPilot SITL's 5760);
- ``serial:///dev/ttyX:BAUD``  a serial port (raw, 8N1) at BAUD.

Only pymavlink's codec is used (its ``mavutil`` connections block): one
``MAVLink`` object for what this node sends (its sysid/compid and sequence
numbers) and one parser per remote peer, with ``robust_parsing`` so garbage is
counted and skipped instead of raising.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import termios
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

from tracking_dialect import mavlink

Scheme = Literal["udpin", "udpout", "tcp", "serial"]
SCHEMES: tuple[Scheme, ...] = ("udpin", "udpout", "tcp", "serial")

_BAUDS: dict[int, int] = {
    b: getattr(termios, f"B{b}")
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)
    if hasattr(termios, f"B{b}")
}


class ConnectionStringError(ValueError):
    """A connection string that cannot be understood; the message says why."""


@dataclass(frozen=True, slots=True)
class ConnectionSpec:
    """A parsed connection string (see the module docstring)."""

    scheme: Scheme
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial://{self.device}:{self.baud}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme}://{host}:{self.port}"


def parse_connection_string(text: str) -> ConnectionSpec:
    """Parse ``udpin://``, ``udpout://``, ``tcp://`` or ``serial://`` strings."""
    m = re.fullmatch(r"([a-z]+)://(.*)", text.strip())
    if m is None:
        raise ConnectionStringError(
            f"{text!r}: expected SCHEME://..., one of {', '.join(s + '://' for s in SCHEMES)}")
    scheme, rest = m.group(1), m.group(2)
    if scheme == "serial":
        sm = re.fullmatch(r"(/[^:]+)(?::(\d+))?", rest)
        if sm is None:
            raise ConnectionStringError(f"{text!r}: expected serial:///dev/ttyX:BAUD")
        baud = int(sm.group(2) or 57600)
        if baud not in _BAUDS:
            raise ConnectionStringError(
                f"{text!r}: baud {baud} unsupported; use one of {sorted(_BAUDS)}")
        return ConnectionSpec("serial", device=sm.group(1), baud=baud)
    if scheme not in ("udpin", "udpout", "tcp"):
        raise ConnectionStringError(
            f"{text!r}: unknown scheme {scheme!r}; use one of "
            f"{', '.join(s + '://' for s in SCHEMES)}")
    hm = re.fullmatch(r"(\[[0-9a-fA-F:]+\]|[^:/\[\]]*):(\d+)", rest)
    if hm is None:
        raise ConnectionStringError(f"{text!r}: expected {scheme}://HOST:PORT")
    host = hm.group(1).strip("[]")
    port = int(hm.group(2))
    lowest = 0 if scheme == "udpin" else 1  # udpin port 0: any free port
    if not lowest <= port < 65536:
        raise ConnectionStringError(f"{text!r}: port {port} not in {lowest}..65535")
    if not host:
        if scheme != "udpin":
            raise ConnectionStringError(f"{text!r}: {scheme} needs a host")
        host = "0.0.0.0"
    return ConnectionSpec(scheme, host=host, port=port)  # type: ignore[arg-type]


MessageHandler = Callable[[Any], None]
"""Called with each decoded pymavlink message (in the event loop's thread)."""

RawHandler = Callable[[bytes], None]
"""Called with the raw bytes of every good frame, in and out (for the tlog)."""


@dataclass(slots=True)
class LinkStats:
    """Counters for link health and for the garbage-flood test."""

    rx_messages: int = 0
    rx_bytes: int = 0
    rx_errors: int = 0
    tx_messages: int = 0
    tx_dropped_no_peer: int = 0
    peers: set[tuple[str, int] | str] = field(default_factory=set)


def new_codec(sysid: int, compid: int) -> Any:
    """A pymavlink codec for one peer, parsing robustly (never raising on garbage)."""
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.robust_parsing = True
    return mav


class MavlinkLink:
    """One MAVLink link over UDP, TCP or serial, as an async context manager.

    ``send(msg)`` packs ``msg`` with this node's codec and writes it;
    ``on_message`` receives every good decoded message; ``on_raw`` (optional)
    every good frame's bytes in both directions.
    """

    def __init__(self, spec: ConnectionSpec | str, sysid: int, compid: int,
                 on_message: MessageHandler, on_raw: RawHandler | None = None) -> None:
        self.spec = parse_connection_string(spec) if isinstance(spec, str) else spec
        self.sysid = sysid
        self.compid = compid
        self.on_message = on_message
        self.on_raw = on_raw
        self.stats = LinkStats()
        self._tx = new_codec(sysid, compid)
        self._parsers: dict[object, Any] = {}
        self._udp: asyncio.DatagramTransport | None = None
        self._stream: asyncio.Transport | None = None
        self._udp_peer: tuple[str, int] | None = None
        self._fd: int | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound (host, port) of a UDP or TCP socket, None for serial."""
        transport = self._udp or self._stream
        if transport is None:
            return None
        sockname = transport.get_extra_info("sockname")
        return (str(sockname[0]), int(sockname[1])) if sockname else None

    async def __aenter__(self) -> MavlinkLink:
        await self.open()
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self._loop = loop
        s = self.spec
        if s.scheme == "udpin":
            self._udp, _ = await loop.create_datagram_endpoint(
                lambda: _Datagram(self), local_addr=(s.host, s.port))
        elif s.scheme == "udpout":
            self._udp_peer = (s.host, s.port)
            self._udp, _ = await loop.create_datagram_endpoint(
                lambda: _Datagram(self), remote_addr=(s.host, s.port))
        elif s.scheme == "tcp":
            self._stream, _ = await loop.create_connection(lambda: _Stream(self), s.host, s.port)
        else:
            self._fd = _open_serial(s.device, s.baud)
            loop.add_reader(self._fd, self._read_serial)

    def close(self) -> None:
        if self._udp is not None:
            self._udp.close()
            self._udp = None
        if self._stream is not None:
            self._stream.close()
            self._stream = None
        if self._fd is not None:
            if self._loop is not None:
                self._loop.remove_reader(self._fd)
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None

    # -- in --------------------------------------------------------------
    def feed(self, data: bytes, peer: object, datagram: bool = False) -> None:
        """Decode bytes that arrived from ``peer`` (one parser per peer).

        A datagram holds whole frames: what is left unparsed at its end is
        garbage, and is dropped so that it cannot swallow the next datagram's
        good frame (a stray 0xFD with a large length byte would).
        """
        parser = self._parsers.get(peer)
        if parser is None:
            parser = self._parsers[peer] = new_codec(self.sysid, self.compid)
            self.stats.peers.add(peer)  # type: ignore[arg-type]
        self.stats.rx_bytes += len(data)
        errors_before = parser.total_receive_errors
        try:
            msgs = parser.parse_buffer(data) or ()
        except Exception:  # a codec bug must not take the link down
            self.stats.rx_errors += 1
            return
        self.stats.rx_errors += parser.total_receive_errors - errors_before
        if datagram and parser.buf_len() > 0:
            self.stats.rx_errors += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.stats.rx_errors += 1
                continue
            self.stats.rx_messages += 1
            if self.on_raw is not None:
                self.on_raw(bytes(msg.get_msgbuf()))
            self.on_message(msg)

    def _read_serial(self) -> None:
        assert self._fd is not None
        try:
            data = os.read(self._fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self.close()
            return
        if data:
            self.feed(data, self.spec.device)

    # -- out -------------------------------------------------------------
    def send(self, msg: Any) -> bool:
        """Pack and write ``msg``; False if there is nobody to send to yet."""
        frame = bytes(msg.pack(self._tx))
        if not self.write(frame):
            return False
        self.stats.tx_messages += 1
        if self.on_raw is not None:
            self.on_raw(frame)
        return True

    def write(self, frame: bytes) -> bool:
        """Write raw bytes (already packed) to the peer."""
        if self._udp is not None:
            if self.spec.scheme == "udpout":
                self._udp.sendto(frame)
                return True
            if self._udp_peer is None:
                self.stats.tx_dropped_no_peer += 1
                return False
            self._udp.sendto(frame, self._udp_peer)
            return True
        if self._stream is not None:
            self._stream.write(frame)
            return True
        if self._fd is not None:
            try:
                os.write(self._fd, frame)
            except BlockingIOError:
                self.stats.tx_dropped_no_peer += 1
                return False
            return True
        self.stats.tx_dropped_no_peer += 1
        return False


class _Datagram(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        peer = (str(addr[0]), int(addr[1]))
        if self.link.spec.scheme == "udpin":
            self.link._udp_peer = peer
        self.link.feed(data, peer, datagram=True)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the autopilot is not up yet: keep going.
        pass


class _Stream(asyncio.Protocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link

    def data_received(self, data: bytes) -> None:
        self.link.feed(data, "tcp")


def _open_serial(device: str, baud: int) -> int:
    """Open ``device`` raw 8N1 at ``baud``, non-blocking (termios, no pyserial needed)."""
    fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        attrs = termios.tcgetattr(fd)
        iflag, oflag, cflag, lflag = 0, 1, 2, 3
        attrs[iflag] = 0
        attrs[oflag] = 0
        attrs[cflag] = termios.CS8 | termios.CREAD | termios.CLOCAL
        attrs[lflag] = 0
        attrs[4] = attrs[5] = _BAUDS[baud]
        attrs[6][termios.VMIN] = 0
        attrs[6][termios.VTIME] = 0
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except termios.error:
        # A pseudo-terminal in tests may refuse some flags; raw bytes still flow.
        pass
    return fd
