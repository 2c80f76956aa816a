"""Connection strings and asyncio transports for one MAVLink link.

Connection strings are MAVSDK 2's, exactly:

- ``udpin://HOST:PORT``   listen on HOST:PORT; replies go to the last peer that
  sent a good frame from our system id (what a companion does when the
  autopilot or a router sends to it; garbage cannot redirect the replies);
- ``udpout://HOST:PORT``  send to HOST:PORT from an ephemeral port and accept
  what comes back to that port;
- ``tcpout://HOST:PORT``  connect as a TCP client (ArduPilot SITL's 5760);
- ``tcpin://HOST:PORT``   listen for a TCP client (a router's TCP client end);
  one at a time, a new one replacing the last;
- ``serial:///dev/ttyX:BAUD``  a serial port (raw, 8N1) at BAUD.

Other common spellings (MAVSDK 1's ``tcp://`` and ``udp://``, pymavlink's
``udpin:HOST:PORT`` and ``/dev/ttyUSB0,57600``) are refused with the form to
write instead.

Only pymavlink's codec is used (its ``mavutil`` connections block): one
``MAVLink`` object for what this node sends (its sysid/compid and sequence
numbers) and one parser per remote peer, with ``robust_parsing`` so garbage is
counted and skipped instead of raising. With a signing key (MAVLink 2 signing,
as ArduPilot and PX4 do it) everything sent is signed and unsigned or wrongly
signed frames are refused (RADIO_STATUS excepted) and counted as errors.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import os
import re
import socket
import termios
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

from tracking_dialect import mavlink

Scheme = Literal["udpin", "udpout", "tcpin", "tcpout", "serial"]
SCHEMES: tuple[Scheme, ...] = ("udpin", "udpout", "tcpin", "tcpout", "serial")
HOST_SCHEMES = frozenset({"udpin", "udpout", "tcpin", "tcpout"})
LISTENING = frozenset({"udpin", "tcpin"})  # port 0: any free port; no host: all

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
    """Parse a MAVSDK 2 connection string (see the module docstring)."""
    text = text.strip()
    m = re.fullmatch(r"([a-z]+)://(.*)", text)
    if m is None:
        raise ConnectionStringError(_other_spelling(text) or (
            f"{text!r}: expected SCHEME://..., one of {', '.join(s + '://' for s in SCHEMES)}"))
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
    if scheme not in HOST_SCHEMES:
        raise ConnectionStringError(_other_spelling(text) or (
            f"{text!r}: unknown scheme {scheme!r}; use one of "
            f"{', '.join(s + '://' for s in SCHEMES)}"))
    hm = re.fullmatch(r"(\[[0-9a-fA-F:]+\]|[^:/\[\]]*):(\d+)", rest)
    if hm is None:
        raise ConnectionStringError(f"{text!r}: expected {scheme}://HOST:PORT")
    host = hm.group(1).strip("[]")
    port = int(hm.group(2))
    lowest = 0 if scheme in LISTENING else 1
    if not lowest <= port < 65536:
        raise ConnectionStringError(f"{text!r}: port {port} not in {lowest}..65535")
    if not host:
        if scheme not in LISTENING:
            raise ConnectionStringError(f"{text!r}: {scheme} needs a host")
        host = "0.0.0.0"
    return ConnectionSpec(scheme, host=host, port=port)  # type: ignore[arg-type]


def _other_spelling(text: str) -> str | None:
    """The MAVSDK 2 form of a string written in another tool's spelling, as advice."""
    m = re.fullmatch(r"(tcp|udp|udpin|udpout|tcpin)(:/?/?)(.*)", text)
    if m is not None:
        scheme, _, rest = m.groups()
        # MAVSDK 1's tcp:// connected and its udp:// listened, as pymavlink's tcp: / udp:.
        want = {"tcp": "tcpout", "udp": "udpin"}.get(scheme, scheme)
        host, _, port = rest.rpartition(":")
        if scheme == "udp" and not host:
            host = "0.0.0.0"  # MAVSDK 1's udp://:14540 listened on every address
        form = f"{want}://{host}:{port}"
        return f"{text!r}: not a MAVSDK 2 connection string; write {form!r}"
    m = re.fullmatch(r"(/dev/[^,:]+)(?:[,:](\d+))?", text)
    if m is not None:
        return (f"{text!r}: not a MAVSDK 2 connection string; write "
                f"'serial://{m.group(1)}:{m.group(2) or 57600}'")
    return None


RECV_BUFFER_BYTES = 4 * 1024 * 1024
UDP_BATCH = 256
TCP_CONNECT_TIMEOUT_S = 3.0  # then TimeoutError, an OSError: the caller's reconnect policy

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


SIGNING_EPOCH_S = 1_420_070_400.0  # 2015-01-01T00:00:00Z, MAVLink 2 signing's time origin
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})  # as the firmwares allow


def signing_key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy's ``signing setup`` and QGC derive: SHA-256 of the text."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def _sign(mav: Any, key: bytes, link_id: int, outgoing: bool) -> None:
    """MAVLink 2 signing on one codec: sign what it packs, or verify what it parses
    (unsigned frames refused except RADIO_STATUS)."""
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    if outgoing:
        mav.signing.sign_outgoing = True
        # 10 us units since 2015 from the wall clock: later than any earlier session's.
        mav.signing.timestamp = int((time.time() - SIGNING_EPOCH_S) * 1e5)
    else:
        mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED
        check = mav.check_signature

        def signature_first(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
            # pymavlink 2.4.50 records a stream's timestamp before it compares the
            # signature, so one forged frame with a late timestamp would make every
            # genuine frame after it "old": compare the signature first.
            digest = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
            if digest != bytes(msgbuf[-6:]):
                return False
            return bool(check(msgbuf, src_system, src_component))

        mav.check_signature = signature_first


class MavlinkLink:
    """One MAVLink link over UDP, TCP or serial, as an async context manager.

    ``send(msg)`` packs ``msg`` with this node's codec and writes it;
    ``on_message`` receives every good decoded message; ``on_raw`` (optional)
    every good frame's bytes in both directions.
    """

    def __init__(self, spec: ConnectionSpec | str, sysid: int, compid: int,
                 on_message: MessageHandler, on_raw: RawHandler | None = None,
                 on_batch_start: Callable[[], None] | None = None,
                 on_batch_end: Callable[[], None] | None = None,
                 signing_key: bytes | None = None, signing_link_id: int = 0) -> None:
        self.spec = parse_connection_string(spec) if isinstance(spec, str) else spec
        self.sysid = sysid
        self.compid = compid
        self.on_message = on_message
        self.on_raw = on_raw
        # Around each read of everything available (a batch of datagrams or bytes).
        self.on_batch_start = on_batch_start
        self.on_batch_end = on_batch_end
        self.stats = LinkStats()
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("the MAVLink signing key must be 32 bytes")
        self.signing_key = signing_key
        self.signing_link_id = signing_link_id
        self._tx = new_codec(sysid, compid)
        if signing_key is not None:
            _sign(self._tx, signing_key, signing_link_id, outgoing=True)
        self._parsers: dict[object, Any] = {}
        self._udp: socket.socket | None = None
        self._stream: asyncio.Transport | None = None
        self._server: asyncio.Server | None = None  # tcpin
        self._udp_peer: tuple[str, int] | None = None
        self._fd: int | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.last_rx_perf_s = 0.0  # perf_counter() when the last datagram was read (benches)
        self.lost = False  # a TCP peer closed or a serial device went away: reopen the link

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound (host, port) of a UDP or TCP socket, None for serial."""
        if self._udp is not None:
            sockname = self._udp.getsockname()
            return (str(sockname[0]), int(sockname[1]))
        if self._server is not None:
            sockname = self._server.sockets[0].getsockname()
            return (str(sockname[0]), int(sockname[1]))
        if self._stream is None:
            return None
        sockname = self._stream.get_extra_info("sockname")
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
        if s.scheme in ("udpin", "udpout"):
            self._udp = await _open_udp(loop, s)
            if s.scheme == "udpout":
                self._udp_peer = (s.host, s.port)
            loop.add_reader(self._udp.fileno(), self._read_udp)
        elif s.scheme == "tcpout":
            # Bounded: an autopilot that does not answer the SYN would hold the caller
            # (and the daemon's watchdog pings) for the kernel's two minutes.
            async with asyncio.timeout(TCP_CONNECT_TIMEOUT_S):
                self._stream, _ = await loop.create_connection(lambda: _Stream(self), s.host,
                                                               s.port)
        elif s.scheme == "tcpin":
            self._server = await loop.create_server(lambda: _Stream(self, serving=True),
                                                    s.host, s.port, reuse_address=True)
        else:
            self._fd = _open_serial(s.device, s.baud)
            loop.add_reader(self._fd, self._read_serial)

    def close(self) -> None:
        if self._udp is not None:
            if self._loop is not None:
                self._loop.remove_reader(self._udp.fileno())
            self._udp.close()
            self._udp = None
        if self._stream is not None:
            self._stream.close()
            self._stream = None
        if self._server is not None:
            self._server.close()
            self._server = None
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
            if self.signing_key is not None:
                _sign(parser, self.signing_key, self.signing_link_id, outgoing=False)
            self.stats.peers.add(peer)  # type: ignore[arg-type]
        self.stats.rx_bytes += len(data)
        errors_before = parser.total_receive_errors
        try:
            msgs = parser.parse_buffer(data) or ()
        except Exception:  # a codec bug must not take the link down
            self.stats.rx_errors += 1
            return
        # A bad frame shows up as a BAD_DATA message, a receive-error count, or both.
        bad = sum(1 for m in msgs if m.get_type() == "BAD_DATA")
        self.stats.rx_errors += max(bad, parser.total_receive_errors - errors_before)
        if datagram and parser.buf_len() > 0:
            self.stats.rx_errors += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            if (self.spec.scheme == "udpin" and msg.get_srcSystem() == self.sysid
                    and isinstance(peer, tuple)):
                # Reply to whoever speaks for our vehicle, never to a source of garbage.
                self._udp_peer = peer
            self.stats.rx_messages += 1
            if self.on_raw is not None:
                self.on_raw(bytes(msg.get_msgbuf()))
            self.on_message(msg)

    def poll(self) -> None:
        """Read whatever is waiting now, without waiting (UDP and serial)."""
        if self._udp is not None:
            self._read_udp()
        elif self._fd is not None:
            self._read_serial()

    def _batch(self, read: Callable[[], None]) -> None:
        if self.on_batch_start is not None:
            self.on_batch_start()
        try:
            read()
        finally:
            if self.on_batch_end is not None:
                self.on_batch_end()

    def _read_udp(self) -> None:
        self._batch(self._drain_udp)

    def _drain_udp(self) -> None:
        """Drain the socket (up to a batch per wake-up): one loop pass per datagram would
        let a flood of garbage starve the good frames behind it in the kernel buffer."""
        sock = self._udp
        if sock is None:
            return
        for _ in range(UDP_BATCH):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # e.g. ICMP port unreachable reported on a connected socket
            self.last_rx_perf_s = time.perf_counter()
            self.feed(data, (str(addr[0]), int(addr[1])), datagram=True)
            if self._udp is None:
                return

    def _read_serial(self) -> None:
        self._batch(self._drain_serial)

    def _drain_serial(self) -> None:
        if self._fd is None:
            return
        try:
            data = os.read(self._fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self.lost = True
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
            if self._udp_peer is None:
                self.stats.tx_dropped_no_peer += 1
                return False
            try:
                if self.spec.scheme == "udpout":
                    self._udp.send(frame)
                else:
                    self._udp.sendto(frame, self._udp_peer)
            except (BlockingIOError, InterruptedError):
                self.stats.tx_dropped_no_peer += 1
                return False
            except OSError:
                # ICMP port unreachable while the autopilot is not up yet: keep going.
                return False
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


async def _open_udp(loop: asyncio.AbstractEventLoop, spec: ConnectionSpec) -> socket.socket:
    """A non-blocking UDP socket, bound (udpin) or connected (udpout) to ``spec``."""
    infos = await loop.getaddrinfo(spec.host, spec.port, type=socket.SOCK_DGRAM)
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setblocking(False)
        # Room for bursts: a flood must overflow a larger buffer before good frames drop.
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
        if spec.scheme == "udpin":
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(addr)
        else:
            sock.connect(addr)  # the kernel then drops datagrams from anyone else
    except OSError:
        sock.close()
        raise
    return sock


class _Stream(asyncio.Protocol):
    """One TCP connection: ours to the autopilot (tcpout), or a client's to us (tcpin)."""

    def __init__(self, link: MavlinkLink, serving: bool = False) -> None:
        self.link = link
        self.serving = serving
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        if self.serving:
            old, self.link._stream = self.link._stream, transport
            if old is not None:
                old.close()  # the newest client is the autopilot (it reconnected)
            self.link.stats.peers.add(str(transport.get_extra_info("peername")))

    def data_received(self, data: bytes) -> None:
        self.link._batch(lambda: self.link.feed(data, "tcp"))

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.serving:
            self.link.lost = True  # the link's owner reopens it
        elif self.link._stream is self.transport:
            self.link._stream = None  # wait for the next client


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
