"""Connection strings and asyncio transports for one MAVLink link.

Connection strings are MAVSDK 2's, exactly:

- ``udpin://HOST:PORT``   listen on HOST:PORT; replies go to the address the
  autopilot's first heartbeat came from (what a companion does when the
  autopilot or a router sends to it), which no other sender can move;
- ``udpout://HOST:PORT``  send to HOST:PORT from an ephemeral port and accept
  what comes back to that port;
- ``tcpout://HOST:PORT``  connect as a TCP client (ArduPilot SITL's 5760);
- ``tcpin://HOST:PORT``   listen for TCP clients (a router's TCP client end):
  the one that sends the autopilot's heartbeat first is the autopilot until
  it closes, others cannot displace it;
- ``serial:///dev/ttyX:BAUD``  a serial port (raw, 8N1) at BAUD.

Other common spellings (MAVSDK 1's ``tcp://`` and ``udp://``, pymavlink's
``udpin:HOST:PORT`` and ``/dev/ttyUSB0,57600``) are refused with the form to
write instead.

Only pymavlink's codec is used (its ``mavutil`` connections block): one
``MAVLink`` object for what this node sends (its sysid/compid and sequence
numbers) and one parser per remote sender (at most ``MAX_PEERS``, the least
recently heard dropped first, never the autopilot's), with ``robust_parsing``
so garbage is counted and skipped instead of raising.

Links under attack (docs/mavlink.md, "Links under attack"): the autopilot's
address is learned once (or configured) and never moved by another sender;
replies go only there, and frames from elsewhere claiming the vehicle's system
id are refused and counted in ``MavlinkLink.refused``. With a signing key
(MAVLink 2 signing, as ArduPilot and PX4 do it) everything sent is signed, and
incoming frames are checked against one timestamp table per link, keyed by
(system, component, link id) whatever address they come from
(:class:`LinkSigning`): unsigned (RADIO_STATUS excepted), wrongly signed and
replayed frames are refused and counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
import math
import os
import re
import socket
import termios
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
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
MAX_PEERS = 64  # senders with a parser (least recently heard evicted; never the autopilot)
MAX_TCP_CLIENTS = 8  # tcpin: connections kept (least recently heard closed; never the autopilot)
AUTOPILOT_COMPID = 1
SIGNING_SAVE_PERIOD_S = 30.0  # the signing timestamp is written at least this often, and at close

log = logging.getLogger("companion.mavlink")

Peer = tuple[str, int] | str
"""Who sent bytes: a UDP or TCP (host, port), or a serial device's path."""

MessageHandler = Callable[[Any], None]
"""Called with each decoded pymavlink message (in the event loop's thread)."""

RawHandler = Callable[[bytes], None]
"""Called with the raw bytes of every good frame, in and out (for the tlog)."""


@dataclass(slots=True)
class LinkStats:
    """Counters for link health and for the garbage-flood test.

    ``peers`` holds the senders that have a parser now (at most ``MAX_PEERS``);
    ``peers_seen`` counts every sender ever heard, ``peers_evicted`` those
    whose parser was dropped to make room.
    """

    rx_messages: int = 0
    rx_bytes: int = 0
    rx_errors: int = 0
    tx_messages: int = 0
    tx_dropped_no_peer: int = 0
    peers: set[Peer] = field(default_factory=set)
    peers_seen: int = 0
    peers_evicted: int = 0


def new_codec(sysid: int, compid: int) -> Any:
    """A pymavlink codec for one peer, parsing robustly (never raising on garbage)."""
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.robust_parsing = True
    return mav


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 in brackets) -> (host, port); port 0 means any port of HOST."""
    m = re.fullmatch(r"(\[[0-9a-fA-F:]+\]|[^:/\[\]\s]+):(\d+)", text.strip())
    if m is None:
        raise ConnectionStringError(f"{text!r}: expected HOST:PORT (IPv6 as [ADDR]:PORT)")
    port = int(m.group(2))
    if not 0 <= port < 65536:
        raise ConnectionStringError(f"{text!r}: port {port} not in 0..65535")
    return m.group(1).strip("[]"), port


SIGNING_EPOCH_S = 1_420_070_400.0  # 2015-01-01T00:00:00Z, MAVLink 2 signing's time origin
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})  # as the firmwares allow
NEW_STREAM_BEHIND_10US = 60 * 100_000  # a new stream may be this far behind (one minute)


def signing_key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy's ``signing setup`` and QGC derive: SHA-256 of the text."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def signing_timestamp_10us(unix_s: float) -> int:
    """MAVLink 2 signing time: 10 us units since 2015-01-01 GMT."""
    return max(int((unix_s - SIGNING_EPOCH_S) * 1e5), 0)


class LinkSigning:
    """MAVLink 2 signing of incoming frames, one state per link (mavlink.io, "Message
    Signing"), whichever sender address a frame comes from.

    Each logical stream (system id, component id, link id) has one last
    accepted timestamp; a frame is accepted only with a good signature and a
    timestamp later than its stream's. A stream not seen before is accepted
    only if its timestamp is at most a minute behind ``accepted_10us``, the
    largest timestamp this link has accepted (or restored from an earlier
    session). Every parser of the link checks through this one object, so a
    frame replayed from a new source port meets the same table.

    Refusals are counted in ``refused``: ``unsigned`` (unsigned, and not on the
    allow-list), ``bad_signature``, ``replay`` (not later than its stream's
    last), ``stale_stream`` (a new stream more than a minute behind).
    """

    def __init__(self, key: bytes, link_id: int, refused: Counter[str],
                 allow_unsigned: frozenset[int] = UNSIGNED_ALLOWED) -> None:
        if len(key) != 32:
            raise ValueError("the MAVLink signing key must be 32 bytes")
        self.key = key
        self.link_id = link_id
        self.allow_unsigned_ids = allow_unsigned
        self.refused = refused
        self.streams: dict[tuple[int, int, int], int] = {}
        self.accepted_10us = 0
        self._why: str | None = None  # the last check's refusal, until the verdict

    def attach(self, parser: Any) -> None:
        """Make ``parser`` verify through this state (its own stream table goes unused)."""
        parser.signing.secret_key = self.key
        parser.signing.link_id = self.link_id
        parser.signing.allow_unsigned_callback = self.allow_unsigned
        parser.check_signature = self.check

    def check(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's ``check_signature``: signature first, then the stream's timestamp
        (a forged frame must not move a stream's timestamp)."""
        digest = hashlib.sha256(self.key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            self._why = "bad_signature"
            return False
        stream = (src_system, src_component, msgbuf[-13])
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        last = self.streams.get(stream)
        if last is not None and stamp <= last:
            self._why = "replay"
            return False
        if last is None and stamp + NEW_STREAM_BEHIND_10US < self.accepted_10us:
            self._why = "stale_stream"
            return False
        self.streams[stream] = stamp
        self.accepted_10us = max(self.accepted_10us, stamp)
        self._why = None
        return True

    def allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink's verdict on every frame that failed ``check`` or was unsigned."""
        allowed = msg_id in self.allow_unsigned_ids
        if not allowed:
            self.refused[self._why or "unsigned"] += 1
        self._why = None
        return allowed


class MavlinkLink:
    """One MAVLink link over UDP, TCP or serial, as an async context manager.

    ``send(msg)`` packs ``msg`` with this node's codec and writes it to the
    autopilot; ``on_message`` receives every good decoded message that passes
    the checks below; ``on_raw`` (optional) every such frame's bytes, in both
    directions.

    The autopilot's address: on ``udpin`` and ``tcpin`` it is learned from the
    first HEARTBEAT of system ``sysid``, component 1, from an autopilot (not a
    GCS or onboard controller) — or fixed by ``autopilot_address`` ("HOST:PORT";
    port 0: whichever port of HOST sends that heartbeat first) — and is never
    moved by another sender; only a new link (the daemon reopening it) learns
    again, and on ``tcpin`` the autopilot's connection closing. Replies go only
    there (none before it is known). Frames from any other address claiming
    ``sysid`` (any component: autopilot, sensor, ...) are refused before
    anyone sees them. ``udpout``, ``tcpout`` and ``serial`` have one peer,
    which is the autopilot.

    ``refused`` counts the frames refused, by reason: ``foreign_address``,
    ``before_autopilot`` (claiming ``sysid`` before the autopilot is known),
    and with signing ``unsigned``, ``bad_signature``, ``replay``,
    ``stale_stream`` (:class:`LinkSigning`).

    With ``signing_timestamp_path`` the signing timestamp (the largest sent or
    accepted) is restored at open and written every ``SIGNING_SAVE_PERIOD_S``
    and at close, so a restart neither reopens old timestamps nor sends older
    ones than the last session did.
    """

    def __init__(self, spec: ConnectionSpec | str, sysid: int, compid: int,
                 on_message: MessageHandler, on_raw: RawHandler | None = None,
                 on_batch_start: Callable[[], None] | None = None,
                 on_batch_end: Callable[[], None] | None = None,
                 signing_key: bytes | None = None, signing_link_id: int = 0,
                 autopilot_address: str | tuple[str, int] | None = None,
                 signing_timestamp_path: str | os.PathLike[str] | None = None,
                 max_peers: int = MAX_PEERS) -> None:
        self.spec = parse_connection_string(spec) if isinstance(spec, str) else spec
        self.sysid = sysid
        self.compid = compid
        self.on_message = on_message
        self.on_raw = on_raw
        # Around each read of everything available (a batch of datagrams or bytes).
        self.on_batch_start = on_batch_start
        self.on_batch_end = on_batch_end
        self.stats = LinkStats()
        self.refused: Counter[str] = Counter()
        if max_peers < 1:
            raise ValueError("max_peers must be >= 1")
        self.max_peers = max_peers
        self.signing_key = signing_key
        self.signing_link_id = signing_link_id
        self.signing: LinkSigning | None = None
        self._tx = new_codec(sysid, compid)
        if signing_key is not None:
            self.signing = LinkSigning(signing_key, signing_link_id, self.refused)
            self._tx.signing.secret_key = signing_key
            self._tx.signing.link_id = signing_link_id
            self._tx.signing.sign_outgoing = True
            # From the wall clock: later than any earlier session's (and see restore).
            self._tx.signing.timestamp = signing_timestamp_10us(time.time())
        self.signing_timestamp_path = (Path(signing_timestamp_path)
                                       if signing_timestamp_path else None)
        self._saved_mono_s = -math.inf
        if isinstance(autopilot_address, str):
            autopilot_address = parse_address(autopilot_address) if autopilot_address else None
        self.autopilot_address = autopilot_address  # as configured
        self._autopilot_rule: tuple[str, int] | None = None  # resolved at open
        self.checks_address = self.spec.scheme in LISTENING
        self.autopilot: Peer | None = None  # the pinned autopilot (udpin, tcpin)
        self._parsers: OrderedDict[Peer, Any] = OrderedDict()
        self._clients: OrderedDict[Peer, _Stream] = OrderedDict()  # tcpin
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

    @property
    def parser_count(self) -> int:
        """Per-sender parsers held now (bounded by ``max_peers``)."""
        return len(self._parsers)

    async def __aenter__(self) -> MavlinkLink:
        await self.open()
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._restore_signing_timestamp()
        s = self.spec
        if s.scheme in ("udpin", "udpout"):
            self._udp = await _open_udp(loop, s)
            if s.scheme == "udpout":
                self._udp_peer = (s.host, s.port)
            else:
                await self._resolve_autopilot(self._udp.family)
                if self._autopilot_rule is not None and self._autopilot_rule[1] != 0:
                    self._pin(self._autopilot_rule)  # replies may go there before it speaks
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
            await self._resolve_autopilot(self._server.sockets[0].family)
        else:
            self._fd = _open_serial(s.device, s.baud)
            loop.add_reader(self._fd, self._read_serial)

    async def _resolve_autopilot(self, family: int) -> None:
        """``autopilot_address`` as the numeric form the socket reports senders in."""
        if self.autopilot_address is None or self._loop is None:
            return
        host, port = self.autopilot_address
        infos = await self._loop.getaddrinfo(host, port or None, family=family)
        self._autopilot_rule = (str(infos[0][4][0]), port)

    def close(self) -> None:
        self.save_signing_timestamp()
        if self._udp is not None:
            if self._loop is not None:
                self._loop.remove_reader(self._udp.fileno())
            self._udp.close()
            self._udp = None
        for client in list(self._clients.values()):
            if client.transport is not None:
                client.transport.close()
        self._clients.clear()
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

    # -- the signing timestamp, across sessions ----------------------------
    def signing_timestamp_10us(self) -> int:
        """This link's signing time: the largest timestamp sent or accepted."""
        if self.signing is None:
            return 0
        return max(int(self._tx.signing.timestamp), self.signing.accepted_10us)

    def _restore_signing_timestamp(self) -> None:
        path = self.signing_timestamp_path
        if self.signing is None or path is None:
            return
        try:
            text = path.read_text(encoding="ascii").strip()
        except FileNotFoundError:
            log.info("signing_timestamp_new path=%s", path)
            return
        except OSError as exc:
            log.warning("signing_timestamp_unreadable path=%s error=%s", path, exc)
            return
        if not text.isdigit():
            log.warning("signing_timestamp_bad path=%s content=%r: starting without it",
                        path, text[:40])
            return
        restored = int(text)
        self.signing.accepted_10us = max(self.signing.accepted_10us, restored)
        self._tx.signing.timestamp = max(int(self._tx.signing.timestamp), restored + 1)
        log.info("signing_timestamp_restored path=%s timestamp_10us=%d", path, restored)

    def save_signing_timestamp(self) -> None:
        """Write the signing timestamp (atomically) if a file is configured."""
        path = self.signing_timestamp_path
        if self.signing is None or path is None:
            return
        self._saved_mono_s = time.monotonic()
        tmp = path.with_name(path.name + ".tmp")
        try:
            tmp.write_text(f"{self.signing_timestamp_10us()}\n", encoding="ascii")
            os.replace(tmp, path)
        except OSError as exc:
            log.warning("signing_timestamp_unwritable path=%s error=%s", path, exc)

    def _save_if_due(self) -> None:
        if (self.signing_timestamp_path is not None
                and time.monotonic() - self._saved_mono_s >= SIGNING_SAVE_PERIOD_S):
            self.save_signing_timestamp()

    # -- who speaks for the vehicle ----------------------------------------
    def _pin(self, peer: Peer) -> None:
        self.autopilot = peer
        if self.spec.scheme == "udpin" and isinstance(peer, tuple):
            self._udp_peer = peer
        elif self.spec.scheme == "tcpin":
            client = self._clients.get(peer)
            self._stream = client.transport if client is not None else None
        log.info("autopilot_address connection=%s address=%s", self.spec, _show(peer))

    def _unpin(self, peer: Peer) -> None:
        if self.autopilot == peer:
            self.autopilot = None
            self._stream = None
            log.warning("autopilot_connection_closed connection=%s address=%s: learning "
                        "again from the next autopilot heartbeat", self.spec, _show(peer))

    def _rule_allows(self, peer: Peer) -> bool:
        rule = self._autopilot_rule
        if rule is None:
            return True
        return isinstance(peer, tuple) and peer[0] == rule[0] and rule[1] in (0, peer[1])

    def _is_autopilot_heartbeat(self, msg: Any) -> bool:
        return bool(msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == AUTOPILOT_COMPID
                    and msg.type not in (mavlink.MAV_TYPE_GCS,
                                         mavlink.MAV_TYPE_ONBOARD_CONTROLLER)
                    and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID)

    def _refusal(self, msg: Any, peer: Peer) -> str | None:
        """Why a good frame from ``peer`` may not be handed on (None: it may)."""
        if not self.checks_address or msg.get_srcSystem() != self.sysid:
            return None
        if self.autopilot is not None:
            return None if peer == self.autopilot else "foreign_address"
        if not self._rule_allows(peer):
            return "foreign_address"
        if self._is_autopilot_heartbeat(msg):
            self._pin(peer)
            return None
        return "before_autopilot"

    def _foreign_claim(self, data: bytes, peer: Peer) -> bool:
        """A datagram that is one whole frame claiming our system id from a sender that is
        not the pinned autopilot: refused as :meth:`_refusal` would, from its header alone.

        A flood of such frames (a radio or network anyone can send on) then costs a
        header read each, not a parser and a decode: the loop keeps its rate. Only
        once the autopilot is known, and on an unsigned link (with signing the
        signature check decides, and counts replays as such); a datagram that is not
        exactly one frame (several, or a broken one) goes through the parser as before.
        """
        if (self.autopilot is None or peer == self.autopilot or not self.checks_address
                or self.signing is not None):
            return False
        n = len(data)
        if n >= 12 and data[0] == 0xFD:  # MAVLink 2: 10-byte header, 2 CRC, 13 if signed
            size = data[1] + 12 + (13 if data[2] & 0x01 else 0)
            return n == size and data[5] == self.sysid
        if n >= 8 and data[0] == 0xFE:  # MAVLink 1: 6-byte header, 2 CRC
            return n == data[1] + 8 and data[3] == self.sysid
        return False

    # -- in --------------------------------------------------------------
    def _parser(self, peer: Peer) -> Any:
        """The sender's parser; the least recently heard one is dropped past ``max_peers``
        (never the autopilot's), so a flood of source ports leaves nothing behind."""
        parser = self._parsers.get(peer)
        if parser is not None:
            self._parsers.move_to_end(peer)
            return parser
        parser = self._parsers[peer] = new_codec(self.sysid, self.compid)
        if self.signing is not None:
            self.signing.attach(parser)
        self.stats.peers.add(peer)
        self.stats.peers_seen += 1
        while len(self._parsers) > self.max_peers:
            old = next((k for k in self._parsers if k != self.autopilot and k != peer), None)
            if old is None:
                break
            self._forget(old)
            self.stats.peers_evicted += 1
        return parser

    def _forget(self, peer: Peer) -> None:
        self._parsers.pop(peer, None)
        self.stats.peers.discard(peer)

    def feed(self, data: bytes, peer: Peer, datagram: bool = False) -> None:
        """Decode bytes that arrived from ``peer`` (one parser per peer).

        A datagram holds whole frames: what is left unparsed at its end is
        garbage, and is dropped so that it cannot swallow the next datagram's
        good frame (a stray 0xFD with a large length byte would).
        """
        if datagram and self._foreign_claim(data, peer):
            self.stats.rx_bytes += len(data)
            self.refused["foreign_address"] += 1
            return
        parser = self._parser(peer)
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
            why = self._refusal(msg, peer)
            if why is not None:
                self.refused[why] += 1
                continue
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

    # -- tcpin clients -----------------------------------------------------
    def _client_connected(self, client: _Stream) -> None:
        while len(self._clients) >= MAX_TCP_CLIENTS:
            old = next((k for k in self._clients if k != self.autopilot), None)
            if old is None:
                break
            stale = self._clients.pop(old)
            self._forget(old)
            if stale.transport is not None:
                stale.transport.close()
        self._clients[client.key] = client
        self.stats.peers.add(client.key)

    def _client_data(self, client: _Stream, data: bytes) -> None:
        if client.key in self._clients:
            self._clients.move_to_end(client.key)
        self._batch(lambda: self.feed(data, client.key))

    def _client_lost(self, client: _Stream) -> None:
        if self._clients.get(client.key) is client:
            del self._clients[client.key]
        self._forget(client.key)
        self._unpin(client.key)

    # -- out -------------------------------------------------------------
    def send(self, msg: Any) -> bool:
        """Pack and write ``msg``; False if there is nobody to send to yet."""
        if self.signing is not None:
            # Our signing time follows the largest accepted (mavlink.io, "Message Signing").
            self._tx.signing.timestamp = max(int(self._tx.signing.timestamp),
                                             self.signing.accepted_10us + 1)
            self._save_if_due()
        frame = bytes(msg.pack(self._tx))
        if not self.write(frame):
            return False
        self.stats.tx_messages += 1
        if self.on_raw is not None:
            self.on_raw(frame)
        return True

    def write(self, frame: bytes) -> bool:
        """Write raw bytes (already packed) to the autopilot."""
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


def _show(peer: Peer) -> str:
    if isinstance(peer, tuple):
        return f"[{peer[0]}]:{peer[1]}" if ":" in peer[0] else f"{peer[0]}:{peer[1]}"
    return peer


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
        self.key: Peer = "tcp"

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        peername = transport.get_extra_info("peername")
        if isinstance(peername, tuple) and len(peername) >= 2:
            self.key = (str(peername[0]), int(peername[1]))
        else:
            self.key = f"tcp:{id(self)}"
        if self.serving:
            # Kept beside the others: a newcomer never displaces the autopilot, it has to
            # send the autopilot's heartbeat while the autopilot's connection is closed.
            self.link._client_connected(self)

    def data_received(self, data: bytes) -> None:
        if self.serving:
            self.link._client_data(self, data)
        else:
            self.link._batch(lambda: self.link.feed(data, self.key))

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.serving:
            self.link.lost = True  # the link's owner reopens it
        else:
            self.link._client_lost(self)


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
