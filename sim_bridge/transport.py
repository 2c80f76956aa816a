"""MAVLink links of the emulator: asyncio UDP, TCP (listen or connect) and serial, codec per peer.

pymavlink's codec only (never ``mavutil``'s blocking connections): each peer
gets its own parser (``robust_parsing = True``) and its own encoder per source
component, because sequence numbers and signing state are per peer and per
component. A datagram is parsed with ``parse_buffer(data) or ()``.

Addressing:

- ``udpin://HOST:PORT``: bind and learn peers from the datagrams they send (as
  ArduPilot SITL and PX4 do); telemetry goes to every peer that has sent a
  valid message (at most ``MAX_PEERS``, the longest-silent evicted first).
  Port 0 binds an ephemeral port; ``local_address`` reports it.
- ``udpout://HOST:PORT``: send to that address from an ephemeral port; replies
  from anywhere are accepted and answered.
- ``tcpin://HOST:PORT``: a TCP server, each connection a peer.
- ``tcpout://HOST:PORT``: connect to a listening client (MAVSDK's ``tcpin://``);
  a lost connection is retried every second.
- ``serial:///dev/ttyX[:BAUD]``: a serial port (pyserial, raw 8N1; 57600 by
  default), the other end the one peer.

The strings are MAVSDK 2's, spelled and refused exactly as the companion's
connection strings are (other tools' spellings get the form to write).

Bad input (random bytes, truncated frames, wrong CRCs, unknown message ids,
and with :class:`Signing` unsigned or badly signed frames) is counted in
:class:`LinkStats` and otherwise ignored.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
import os
import re
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, cast

from tracking_dialect import mavlink

log = logging.getLogger(__name__)

MAX_PEERS = 8
MAX_STRANGERS = 64

Outgoing = tuple[int, Any]
MessageSink = Callable[[list[Any], "Peer"], None]


SCHEMES = ("udpin", "udpout", "tcpin", "tcpout", "serial")
_HOST_SCHEMES = frozenset({"udpin", "udpout", "tcpin", "tcpout"})
_LISTENING = frozenset({"udpin", "tcpin"})  # port 0: any free port; no host: all addresses
SERIAL_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1500000)
DEFAULT_BAUD = 57600


@dataclass(frozen=True, slots=True)
class LinkSpec:
    """Where a link listens, sends or connects: a MAVSDK 2 connection string, parsed.

    ``kind`` is udpin | udpout | tcpin | tcpout | serial; serial links use
    ``device`` and ``baud`` (host and port unused).
    """

    kind: str
    host: str
    port: int
    device: str = ""
    baud: int = 0

    def __post_init__(self) -> None:
        if self.kind not in SCHEMES:
            raise ValueError(f"link kind must be one of {', '.join(SCHEMES)}, got {self.kind!r}")
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port {self.port} out of range")
        if self.kind in ("udpout", "tcpout") and self.port == 0:
            raise ValueError(f"{self.kind} needs a port")
        if self.kind == "serial" and (not self.device or self.baud not in SERIAL_BAUDS):
            raise ValueError("serial needs a device and one of the bauds "
                             f"{list(SERIAL_BAUDS)}")

    @classmethod
    def parse(cls, url: str) -> LinkSpec:
        """A MAVSDK 2 connection string, exactly as the companion reads them:
        ``udpin://HOST:PORT``, ``udpout://HOST:PORT``, ``tcpin://HOST:PORT``,
        ``tcpout://HOST:PORT``, ``serial:///dev/ttyX[:BAUD]`` (57600 when omitted).
        Other tools' spellings are refused with the form to write instead."""
        text = url.strip()
        m = re.fullmatch(r"([a-z]+)://(.*)", text)
        if m is None:
            raise ValueError(_other_spelling(text) or (
                f"{text!r}: expected SCHEME://..., one of "
                f"{', '.join(s + '://' for s in SCHEMES)}"))
        scheme, rest = m.group(1), m.group(2)
        if scheme == "serial":
            sm = re.fullmatch(r"(/[^:]+)(?::(\d+))?", rest)
            if sm is None:
                raise ValueError(f"{text!r}: expected serial:///dev/ttyX:BAUD")
            baud = int(sm.group(2) or DEFAULT_BAUD)
            if baud not in SERIAL_BAUDS:
                raise ValueError(f"{text!r}: baud {baud} unsupported; use one of "
                                 f"{sorted(SERIAL_BAUDS)}")
            return cls("serial", "", 0, device=sm.group(1), baud=baud)
        if scheme not in _HOST_SCHEMES:
            raise ValueError(_other_spelling(text) or (
                f"{text!r}: unknown scheme {scheme!r}; use one of "
                f"{', '.join(s + '://' for s in SCHEMES)}"))
        hm = re.fullmatch(r"(\[[0-9a-fA-F:]+\]|[^:/\[\]]*):(\d+)", rest)
        if hm is None:
            raise ValueError(f"{text!r}: expected {scheme}://HOST:PORT")
        host = hm.group(1).strip("[]")
        port = int(hm.group(2))
        lowest = 0 if scheme in _LISTENING else 1
        if not lowest <= port < 65536:
            raise ValueError(f"{text!r}: port {port} not in {lowest}..65535")
        if not host:
            if scheme not in _LISTENING:
                raise ValueError(f"{text!r}: {scheme} needs a host")
            host = "0.0.0.0"
        return cls(scheme, host, port)

    def with_offset(self, offset: int) -> LinkSpec:
        """The spec of vehicle ``offset + 1`` (PORT + i - 1); port 0 stays ephemeral."""
        if self.kind == "serial":
            if offset:
                raise ValueError("serial:// serves one vehicle")
            return self
        return LinkSpec(self.kind, self.host, self.port + offset if self.port else 0)

    def url(self) -> str:
        if self.kind == "serial":
            return f"serial://{self.device}:{self.baud}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.kind}://{host}:{self.port}"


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
                f"'serial://{m.group(1)}:{m.group(2) or DEFAULT_BAUD}'")
    return None


@dataclass(slots=True)
class LinkStats:
    """Receive and send counters of one link."""

    datagrams_in: int = 0
    bytes_in: int = 0
    messages_in: int = 0
    bad_frames: int = 0  # CRC errors, truncated or garbled frames, unknown ids, bad signatures
    unknown_ids: int = 0
    crc_errors: int = 0
    bad_signatures: int = 0
    parse_exceptions: int = 0
    messages_out: int = 0
    send_errors: int = 0


SIGNING_EPOCH_S = 1_420_070_400.0  # 2015-01-01T00:00:00Z, MAVLink 2 signing's time origin


@dataclass(frozen=True, slots=True)
class Signing:
    """MAVLink 2 message signing of a link, as ArduPilot and PX4 do it.

    Outgoing frames are signed with ``secret_key`` (32 bytes) and ``link_id``;
    incoming frames must carry a valid signature, except the message ids in
    ``allow_unsigned_ids`` (RADIO_STATUS, as the firmwares allow). The
    signing timestamp (10 us units since 2015-01-01) comes from the simulated
    clock and ``epoch_s``, so it is the same in accelerated runs as in real time.
    """

    secret_key: bytes
    link_id: int = 0
    allow_unsigned_ids: frozenset[int] = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
    epoch_s: float = 1_767_225_600.0

    def __post_init__(self) -> None:
        if len(self.secret_key) != 32:
            raise ValueError("the signing secret key must be 32 bytes")
        if not 0 <= self.link_id <= 255:
            raise ValueError("link_id must fit in a uint8")

    @classmethod
    def from_passphrase(cls, passphrase: str, **kw: Any) -> Signing:
        """The key MAVProxy and QGC derive from a passphrase: SHA-256 of its UTF-8 bytes."""
        return cls(hashlib.sha256(passphrase.encode("utf-8")).digest(), **kw)

    def timestamp(self, t_s: float) -> int:
        return int((self.epoch_s + t_s - SIGNING_EPOCH_S) * 1e5)


class Peer:
    """A remote endpoint: its parser and our encoders (one per source component)."""

    def __init__(self, addr: Any, sysid: int, send_raw: Callable[[bytes, Any], None],
                 signing: Signing | None = None, now_s: Callable[[], float] = lambda: 0.0,
                 ) -> None:
        self.addr = addr
        self.sysid = sysid
        self.signing = signing
        self._now_s = now_s
        self.rx = mavlink.MAVLink(None, 0, 0)
        self.rx.robust_parsing = True
        if signing is not None:
            allowed = signing.allow_unsigned_ids
            self.rx.signing.secret_key = signing.secret_key
            self.rx.signing.timestamp = signing.timestamp(now_s())
            self.rx.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed
        self._tx: dict[int, Any] = {}
        self._send_raw = send_raw
        self.last_rx_s = 0.0

    def encoder(self, compid: int) -> Any:
        enc = self._tx.get(compid)
        if enc is None:
            enc = self._tx[compid] = mavlink.MAVLink(None, self.sysid, compid)
            if self.signing is not None:
                enc.signing.secret_key = self.signing.secret_key
                enc.signing.link_id = self.signing.link_id
                enc.signing.sign_outgoing = True
                enc.signing.timestamp = self.signing.timestamp(self._now_s())
        elif self.signing is not None:
            # Keep the signing clock on simulated time (pymavlink only counts it up by one).
            enc.signing.timestamp = max(enc.signing.timestamp,
                                        self.signing.timestamp(self._now_s()))
        return enc

    def send(self, compid: int, msg: Any) -> None:
        try:
            data = msg.pack(self.encoder(compid))
        except (struct.error, ValueError, TypeError):
            # A field out of its wire range is a bug in a builder: never let it kill the link.
            log.exception("cannot pack %s", msg.get_type())
            return
        self._send_raw(data, self.addr)

    def send_frame(self, frame: bytes) -> None:
        """An already packed frame (another system's, as routed): sent as it is."""
        self._send_raw(frame, self.addr)


def _reset_parser(rx: Any) -> None:
    rx.buf = bytearray()
    rx.buf_index = 0
    rx.expected_length = mavlink.HEADER_LEN_V1 + 2
    rx.have_prefix_error = False


def parse_into(peer: Peer, data: bytes, stats: LinkStats, datagram: bool = True) -> list[Any]:
    """Decode ``data`` with the peer's parser; count good and bad frames.

    A datagram holds whole frames, so bytes left over at its end are a truncated
    frame: counted and dropped, so they cannot swallow the next datagram's frame.
    """
    stats.bytes_in += len(data)
    try:
        msgs = peer.rx.parse_buffer(data) or ()
    except Exception:  # the codec must never take the emulator down
        stats.parse_exceptions += 1
        stats.bad_frames += 1
        log.debug("parse exception", exc_info=True)
        _reset_parser(peer.rx)
        return []
    if datagram and peer.rx.buf_len() > 0:
        stats.bad_frames += 1
        _reset_parser(peer.rx)
    good = []
    for m in msgs:
        if m.get_type().startswith("UNKNOWN_"):
            stats.bad_frames += 1
            stats.unknown_ids += 1
        elif m.get_type() == "BAD_DATA":
            stats.bad_frames += 1
            reason = str(getattr(m, "reason", ""))
            if "CRC" in reason.upper():
                stats.crc_errors += 1
            elif "signature" in reason:
                stats.bad_signatures += 1
        else:
            good.append(m)
    stats.messages_in += len(good)
    return good


class _PeerFanOut:
    """What every link does with outgoing messages: each goes to every known peer."""

    peers: dict[Any, Peer]

    def broadcast(self, outgoing: Iterable[Outgoing]) -> None:
        peers = list(self.peers.values())
        if not peers:
            return
        for compid, msg in outgoing:
            for peer in peers:
                peer.send(compid, msg)

    def forward(self, frame: bytes) -> None:
        """A frame another link received, sent on unchanged to every peer (routing)."""
        for peer in list(self.peers.values()):
            peer.send_frame(frame)

    def reply(self, peer: Peer, outgoing: Iterable[Outgoing]) -> None:
        """Command replies go to every peer, as an autopilot broadcasts its ACKs on a link."""
        del peer
        self.broadcast(outgoing)


class UdpLink(_PeerFanOut, asyncio.DatagramProtocol):
    """One vehicle's UDP socket (udpin or udpout)."""

    def __init__(self, spec: LinkSpec, sysid: int, sink: MessageSink,
                 now_s: Callable[[], float], signing: Signing | None = None) -> None:
        self.signing = signing
        self.spec = spec
        self.sysid = sysid
        self.sink = sink
        self.now_s = now_s
        self.stats = LinkStats()
        self.peers: dict[Any, Peer] = {}
        self._strangers: dict[Any, Peer] = {}  # heard from, nothing valid yet
        self.transport: asyncio.DatagramTransport | None = None

    @classmethod
    async def open(cls, spec: LinkSpec, sysid: int, sink: MessageSink,
                   now_s: Callable[[], float], signing: Signing | None = None) -> UdpLink:
        loop = asyncio.get_running_loop()
        link = cls(spec, sysid, sink, now_s, signing)
        if spec.kind == "udpin":
            await loop.create_datagram_endpoint(lambda: link, local_addr=(spec.host, spec.port))
        else:
            await loop.create_datagram_endpoint(lambda: link, local_addr=("0.0.0.0", 0))
            remote = (spec.host, spec.port)
            link.peers[remote] = link._peer(remote)
        return link

    @property
    def local_address(self) -> tuple[str, int]:
        assert self.transport is not None
        host, port = self.transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.stats.datagrams_in += 1
        peer = self.peers.get(addr)
        known = peer is not None
        if peer is None:
            peer = self._strangers.pop(addr, None) or self._peer(addr)
        peer.last_rx_s = self.now_s()
        msgs = parse_into(peer, data, self.stats)
        if not known:
            if msgs:
                # A sender becomes a peer (gets telemetry) with its first valid message,
                # so garbage or unsigned floods cannot push real peers out.
                if len(self.peers) >= MAX_PEERS:
                    oldest = min(self.peers.values(), key=lambda p: p.last_rx_s)
                    del self.peers[oldest.addr]
                self.peers[addr] = peer
            else:
                if len(self._strangers) >= MAX_STRANGERS:
                    self._strangers.pop(next(iter(self._strangers)))
                self._strangers[addr] = peer  # keep its parser state for the next datagram
        if msgs:
            self.sink(msgs, peer)

    def _peer(self, addr: Any) -> Peer:
        return Peer(addr, self.sysid, self._send_raw, self.signing, self.now_s)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable when nobody listens yet on a udpout address: keep going.
        self.stats.send_errors += 1

    def _send_raw(self, data: bytes, addr: Any) -> None:
        if self.transport is None or self.transport.is_closing():
            return
        try:
            self.transport.sendto(data, addr)
            self.stats.messages_out += 1
        except OSError:
            self.stats.send_errors += 1

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


class _StreamLink(_PeerFanOut):
    """A byte-stream link (TCP or serial): one parser per connection, frames across reads."""

    def __init__(self, spec: LinkSpec, sysid: int, sink: MessageSink,
                 now_s: Callable[[], float], signing: Signing | None = None) -> None:
        self.signing = signing
        self.spec = spec
        self.sysid = sysid
        self.sink = sink
        self.now_s = now_s
        self.stats = LinkStats()
        self.peers: dict[Any, Peer] = {}
        self._writers: dict[Any, asyncio.StreamWriter] = {}

    def _received(self, peer: Peer, data: bytes) -> None:
        self.stats.datagrams_in += 1
        peer.last_rx_s = self.now_s()
        msgs = parse_into(peer, data, self.stats, datagram=False)
        if msgs:
            self.sink(msgs, peer)

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        addr = writer.get_extra_info("peername")
        peer = self.peers[addr] = Peer(addr, self.sysid, self._send_raw, self.signing,
                                       self.now_s)
        self._writers[addr] = writer
        try:
            while data := await reader.read(4096):
                self._received(peer, data)
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            self.peers.pop(addr, None)
            self._writers.pop(addr, None)
            writer.close()

    def _send_raw(self, data: bytes, addr: Any) -> None:
        writer = self._writers.get(addr)
        if writer is None or writer.is_closing():
            return
        writer.write(data)
        self.stats.messages_out += 1


class TcpLink(_StreamLink):
    """A TCP server for one vehicle (tcpin); each accepted connection is a peer."""

    def __init__(self, spec: LinkSpec, sysid: int, sink: MessageSink,
                 now_s: Callable[[], float], signing: Signing | None = None) -> None:
        super().__init__(spec, sysid, sink, now_s, signing)
        self._server: asyncio.Server | None = None

    @classmethod
    async def open(cls, spec: LinkSpec, sysid: int, sink: MessageSink,
                   now_s: Callable[[], float], signing: Signing | None = None) -> TcpLink:
        link = cls(spec, sysid, sink, now_s, signing)
        link._server = await asyncio.start_server(link._serve, spec.host, spec.port)
        return link

    @property
    def local_address(self) -> tuple[str, int]:
        assert self._server is not None
        host, port = self._server.sockets[0].getsockname()[:2]
        return str(host), int(port)

    def close(self) -> None:
        for w in list(self._writers.values()):
            w.close()
        if self._server is not None:
            self._server.close()


TCP_CONNECT_TIMEOUT_S = 3.0
TCP_RECONNECT_S = 1.0


class TcpOutLink(_StreamLink):
    """tcpout: the vehicle connects to a listening client (as SITL's TCP client end would);
    the first connect must succeed within 3 s, a lost connection is retried every second."""

    def __init__(self, spec: LinkSpec, sysid: int, sink: MessageSink,
                 now_s: Callable[[], float], signing: Signing | None = None) -> None:
        super().__init__(spec, sysid, sink, now_s, signing)
        self._task: asyncio.Task[None] | None = None
        self._local: tuple[str, int] = ("", 0)
        self._closed = False

    @classmethod
    async def open(cls, spec: LinkSpec, sysid: int, sink: MessageSink,
                   now_s: Callable[[], float], signing: Signing | None = None) -> TcpOutLink:
        link = cls(spec, sysid, sink, now_s, signing)
        streams = await asyncio.wait_for(asyncio.open_connection(spec.host, spec.port),
                                         TCP_CONNECT_TIMEOUT_S)
        link._task = asyncio.create_task(link._run(streams), name=f"tcpout-{sysid}")
        return link

    async def _run(self, streams: tuple[asyncio.StreamReader, asyncio.StreamWriter]) -> None:
        while not self._closed:
            reader, writer = streams
            host, port = writer.get_extra_info("sockname")[:2]
            self._local = (str(host), int(port))
            await self._serve(reader, writer)
            while not self._closed:
                await asyncio.sleep(TCP_RECONNECT_S)  # the link's own retry, not flight time
                try:
                    streams = await asyncio.wait_for(
                        asyncio.open_connection(self.spec.host, self.spec.port),
                        TCP_CONNECT_TIMEOUT_S)
                    break
                except (OSError, TimeoutError):
                    continue

    @property
    def local_address(self) -> tuple[str, int]:
        return str(self._local[0]), int(self._local[1])

    def close(self) -> None:
        self._closed = True
        for w in list(self._writers.values()):
            w.close()
        if self._task is not None:
            self._task.cancel()


class SerialLink(_StreamLink):
    """serial: a serial port (raw 8N1 through pyserial), the other end the one peer."""

    def __init__(self, spec: LinkSpec, sysid: int, sink: MessageSink,
                 now_s: Callable[[], float], signing: Signing | None = None) -> None:
        super().__init__(spec, sysid, sink, now_s, signing)
        import serial  # pyserial: only serial links need it

        self._port = serial.Serial(spec.device, spec.baud, timeout=0, write_timeout=0)
        self._fd = self._port.fileno()
        self._peer = self.peers[spec.device] = Peer(spec.device, sysid, self._send_raw,
                                                    signing, now_s)
        asyncio.get_running_loop().add_reader(self._fd, self._readable)

    @classmethod
    async def open(cls, spec: LinkSpec, sysid: int, sink: MessageSink,
                   now_s: Callable[[], float], signing: Signing | None = None) -> SerialLink:
        return cls(spec, sysid, sink, now_s, signing)

    def _readable(self) -> None:
        try:
            data = os.read(self._fd, 4096)
        except BlockingIOError:
            return
        except OSError:
            self.close()  # the device went away
            return
        if data:
            self._received(self._peer, data)

    def _send_raw(self, data: bytes, addr: Any) -> None:
        if self._fd < 0:
            return
        try:
            os.write(self._fd, data)
            self.stats.messages_out += 1
        except OSError:
            self.stats.send_errors += 1

    @property
    def local_address(self) -> tuple[str, int]:
        return self.spec.device, self.spec.baud

    def close(self) -> None:
        if self._fd >= 0:
            with contextlib.suppress(ValueError, OSError):
                asyncio.get_running_loop().remove_reader(self._fd)
            self._port.close()
            self._fd = -1


Link = UdpLink | TcpLink | TcpOutLink | SerialLink


async def open_link(spec: LinkSpec, sysid: int, sink: MessageSink,
                    now_s: Callable[[], float], signing: Signing | None = None) -> Link:
    if spec.kind == "tcpin":
        return await TcpLink.open(spec, sysid, sink, now_s, signing)
    if spec.kind == "tcpout":
        return await TcpOutLink.open(spec, sysid, sink, now_s, signing)
    if spec.kind == "serial":
        return await SerialLink.open(spec, sysid, sink, now_s, signing)
    return await UdpLink.open(spec, sysid, sink, now_s, signing)
