"""Links under attack: a third process on loopback speaking for our vehicle.

Real UDP and TCP sockets on loopback and the real codec; each test is one
attack of the campaign in docs/mavlink.md, "Links under attack".
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from companion.adapters.mavlink.connection import (
    MavlinkLink,
    parse_address,
    signing_key_from_passphrase,
    signing_timestamp_10us,
)
from tracking_dialect import mavlink

KEY = signing_key_from_passphrase("correct horse")
LOOPBACK = "127.0.0.1"


def _heartbeat(custom_mode: int = 15) -> Any:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode, mavlink.MAV_STATE_ACTIVE, 3)


def _position(lat_e7: int = -353632610) -> Any:
    return mavlink.MAVLink_global_position_int_message(0, lat_e7, 1491652300, 684000, 100000,
                                                       2500, 0, 0, 0)


def _detection() -> Any:
    return mavlink.MAVLink_target_relative_message(
        0, 1, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED, 300.0, 0.0, 100.0, [20.0, 3.0, 5.0],
        0.0, [1, 0, 0, 0], [0, 0, 0, 0], mavlink.LANDING_TARGET_TYPE_VISION_OTHER)


def _codec(sysid: int = 1, compid: int = 1, signed_at_10us: int | None = None) -> Any:
    mav = mavlink.MAVLink(None, sysid, compid)
    if signed_at_10us is not None:
        mav.signing.secret_key = KEY
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signed_at_10us
    return mav


def _udp() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOOPBACK, 0))
    sock.setblocking(False)
    return sock


def _received(sock: socket.socket, key: bytes | None = None) -> list[Any]:
    """Everything waiting on ``sock``, decoded (and its signatures checked with ``key``)."""
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    rx.signing.secret_key = key
    out: list[Any] = []
    while True:
        try:
            data = sock.recv(65535)
        except BlockingIOError:
            return [m for m in out if m.get_type() != "BAD_DATA"]
        out += rx.parse_buffer(data) or ()


async def _until(done: Callable[[], bool], timeout_s: float = 5.0) -> None:
    end = time.monotonic() + timeout_s
    while not done() and time.monotonic() < end:
        await asyncio.sleep(0.005)
    assert done()


async def _from_new_ports(frames: list[bytes], to: tuple[str, int]) -> None:
    """Each frame from a socket of its own (a new source port), paced so the
    kernel's receive buffer never overflows."""
    for i, frame in enumerate(frames):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(frame, to)
        if i % 64 == 63:
            await asyncio.sleep(0)


def _port(link: MavlinkLink) -> tuple[str, int]:
    assert link.local_address is not None
    return (LOOPBACK, link.local_address[1])


async def test_udpin_second_sender_claiming_sysid_1_gets_no_replies_and_is_refused() -> None:
    got: list[Any] = []
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append) as link:
        to = _port(link)
        autopilot, attacker = _udp(), _udp()
        ap, evil, cam = _codec(1, 1), _codec(1, 1), _codec(1, 100)
        # Before the autopilot's first heartbeat nobody may speak for system 1.
        attacker.sendto(_position().pack(evil), to)
        await _until(lambda: link.refused["before_autopilot"] == 1)
        autopilot.sendto(_heartbeat().pack(ap), to)
        await _until(lambda: len(got) == 1)
        assert link.autopilot == autopilot.getsockname()
        # The attacker: heartbeats (a pilot override, GUIDED back), a 10 km jump,
        # the camera's detections; all after the autopilot, all from its own port.
        forged = [_heartbeat(12).pack(evil), _heartbeat(15).pack(evil),
                  _position(-352732610).pack(evil)] + [_detection().pack(cam)] * 50
        for i, frame in enumerate(forged):
            attacker.sendto(frame, to)
            if i % 10 == 0:
                autopilot.sendto(_position().pack(ap), to)  # the autopilot goes on
                link.send(_heartbeat())  # the companion answers whoever it believes
                await asyncio.sleep(0.001)
        await _until(lambda: link.refused["foreign_address"] == len(forged))
        await asyncio.sleep(0.02)
        assert _received(attacker) == []
        replies = _received(autopilot)
        assert len(replies) == 6 and {m.get_srcComponent() for m in replies} == {191}
        # Only the autopilot's frames reached the service: its heartbeat and positions.
        assert [m.get_type() for m in got] == ["HEARTBEAT"] + ["GLOBAL_POSITION_INT"] * 6
        # Another system's frames are not ours to refuse (a GCS, another vehicle).
        attacker.sendto(_heartbeat().pack(_codec(2, 1)), to)
        await _until(lambda: len(got) == 8)
        # The autopilot restarting (new codec, sequence from 0) from the same address.
        autopilot.sendto(_heartbeat().pack(_codec(1, 1)), to)
        await _until(lambda: len(got) == 9)
        assert link.send(_heartbeat())
        await asyncio.sleep(0.02)
        assert len(_received(autopilot)) == 1 and _received(attacker) == []
        assert dict(link.refused) == {"before_autopilot": 1, "foreign_address": len(forged)}
        autopilot.close()
        attacker.close()


async def test_a_configured_autopilot_address_is_the_only_one_heard() -> None:
    autopilot, attacker = _udp(), _udp()
    ap_host, ap_port = autopilot.getsockname()
    got: list[Any] = []
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append,
                           autopilot_address=f"{ap_host}:{ap_port}") as link:
        to = _port(link)
        assert link.send(_heartbeat())  # known from the start: replies may go out at once
        attacker.sendto(_heartbeat().pack(_codec()), to)  # first, but not the autopilot
        autopilot.sendto(_heartbeat().pack(_codec()), to)
        await _until(lambda: len(got) == 1 and link.refused["foreign_address"] == 1)
        await asyncio.sleep(0.01)
        assert len(_received(autopilot)) == 1 and _received(attacker) == []
    # Port 0: whichever port of that host sends the autopilot's heartbeat first.
    assert parse_address("[::1]:0") == ("::1", 0)
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append,
                           autopilot_address=f"{ap_host}:0") as link:
        assert not link.send(_heartbeat())
        autopilot.sendto(_heartbeat().pack(_codec()), _port(link))
        await _until(lambda: link.autopilot == (ap_host, ap_port))
    autopilot.close()
    attacker.close()


async def test_tcpin_keeps_the_autopilot_connection_and_ignores_a_second_one() -> None:
    got: list[Any] = []
    async with MavlinkLink("tcpin://127.0.0.1:0", 1, 191, got.append) as link:
        to = _port(link)
        ap_r, ap_w = await asyncio.open_connection(*to)
        ap_w.write(_heartbeat().pack(_codec()))
        await _until(lambda: len(got) == 1)
        ev_r, ev_w = await asyncio.open_connection(*to)
        ev_w.write(_heartbeat(12).pack(_codec()) + _position().pack(_codec()))
        await _until(lambda: link.refused["foreign_address"] == 2)
        assert link.send(_heartbeat())
        data = await asyncio.wait_for(ap_r.read(1024), 5)
        assert mavlink.MAVLink(None, 1, 1).parse_buffer(data)[0].get_srcComponent() == 191
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(ev_r.read(1024), 0.05)
        # The autopilot's connection closes (a router restart): the next connection
        # that sends the autopilot's heartbeat is the autopilot.
        ap_w.close()
        await ap_w.wait_closed()
        await _until(lambda: link.autopilot is None)
        assert not link.send(_heartbeat())
        ap_r, ap_w = await asyncio.open_connection(*to)
        ap_w.write(_heartbeat().pack(_codec()))
        await _until(lambda: len(got) == 2)
        assert link.send(_heartbeat())
        assert (await asyncio.wait_for(ap_r.read(1024), 5))[0] == mavlink.PROTOCOL_MARKER_V2
        for w in (ap_w, ev_w):
            w.close()
            await w.wait_closed()
    assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]


async def test_signed_link_refuses_10k_replays_from_new_ports_and_unsigned_frames() -> None:
    now_10us = signing_timestamp_10us(time.time())
    got: list[Any] = []
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append, signing_key=KEY) as link:
        to = _port(link)
        autopilot = _udp()
        ap, cam = _codec(1, 1, now_10us), _codec(1, 100, now_10us)
        captured = [_heartbeat().pack(ap)] + [_position().pack(ap) for _ in range(19)] + [
            _detection().pack(cam) for _ in range(20)]
        for frame in captured:
            autopilot.sendto(frame, to)
        await _until(lambda: len(got) == len(captured))
        # Every captured frame replayed 250 times, each time from a new source port.
        replays = captured * 250
        unsigned = [_position().pack(_codec(1, 1)), _detection().pack(_codec(1, 100)),
                    _heartbeat(12).pack(_codec(1, 1))] * 1000
        # A stream not seen before (another link id), stamped two minutes behind.
        old = _codec(1, 1, now_10us - 120 * 100_000)
        old.signing.link_id = 7
        stale = [_position().pack(old) for _ in range(10)]
        genuine = 0
        for k in range(20):  # the autopilot goes on meanwhile
            await _from_new_ports(replays[k * 500:(k + 1) * 500]
                                  + unsigned[k * 150:(k + 1) * 150], to)
            autopilot.sendto(_position().pack(ap), to)
            genuine += 1
        await _from_new_ports(stale, to)
        # RADIO_STATUS unsigned, as the firmwares allow (from a radio, system 51).
        autopilot.sendto(mavlink.MAVLink_radio_status_message(
            200, 190, 90, 40, 35, 0, 0).pack(_codec(51, 68)), to)
        total = len(replays) + len(unsigned) + len(stale)
        await _until(lambda: sum(link.refused.values()) == total, 20.0)
        await _until(lambda: len(got) == len(captured) + genuine + 1)
        print(f"signed link: {len(replays)} replays from new ports, {len(unsigned)} unsigned, "
              f"{len(stale)} of a stale new stream: {len(got) - len(captured) - genuine - 1} "
              f"accepted; {genuine} genuine frames meanwhile, all accepted; "
              f"{link.parser_count} parsers held of {link.stats.peers_seen} senders")
        assert dict(link.refused) == {"replay": len(replays), "unsigned": len(unsigned),
                                      "stale_stream": len(stale)}
        assert link.parser_count <= link.max_peers
        assert link.send(_heartbeat())  # still answering the autopilot, signed
        await asyncio.sleep(0.01)
        (reply,) = _received(autopilot, KEY)
        assert reply.get_signed()
        autopilot.close()


def _sent_timestamp_10us(frame: bytes) -> int:
    return int.from_bytes(frame[-12:-6], "little")


async def test_signing_timestamp_persisted_and_restored(tmp_path: Path,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "signing_timestamp"
    # The autopilot's signing clock a day ahead of ours: our own follows it.
    ahead_10us = signing_timestamp_10us(time.time()) + 86_400 * 100_000
    captured_early = _position().pack(_codec(1, 1, ahead_10us - 200 * 100_000))
    ap = _codec(1, 1, ahead_10us)
    sent: list[bytes] = []
    got: list[Any] = []
    autopilot = _udp()
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append, sent.append,
                           signing_key=KEY, signing_timestamp_path=path) as link:
        autopilot.sendto(_heartbeat().pack(ap), _port(link))
        await _until(lambda: len(got) == 1)
        link.send(_heartbeat())
    restored = int(path.read_text())
    assert restored >= ahead_10us and restored >= _sent_timestamp_10us(sent[-1])
    # The next session: a stream it has not seen, captured 200 s before the last
    # session's time, is refused; what it sends is later than anything sent before.
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append, sent.append,
                           signing_key=KEY, signing_timestamp_path=path) as link:
        assert link.signing_timestamp_10us() > restored
        autopilot.sendto(captured_early, _port(link))
        await _until(lambda: link.refused["stale_stream"] == 1)
        autopilot.sendto(_heartbeat().pack(ap), _port(link))
        await _until(lambda: len(got) == 2)
        link.send(_heartbeat())
        assert _sent_timestamp_10us(sent[-1]) > restored
    # Without the file the early capture would have passed as a new stream.
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append,
                           signing_key=KEY) as link:
        autopilot.sendto(captured_early, _port(link))
        await _until(lambda: link.refused["before_autopilot"] == 1)  # signature passed
    # A damaged file is reported and the link starts without it.
    path.write_text("not a number\n")
    with caplog.at_level(logging.WARNING, "companion.mavlink"):
        async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append,
                               signing_key=KEY, signing_timestamp_path=path) as link:
            pass
    assert "signing_timestamp_bad" in caplog.text
    assert int(path.read_text()) >= signing_timestamp_10us(time.time()) - 100_000
    autopilot.close()


async def test_20k_source_ports_leave_a_bounded_parser_table() -> None:
    got: list[Any] = []
    async with MavlinkLink("udpin://127.0.0.1:0", 1, 191, got.append) as link:
        to = _port(link)
        autopilot = _udp()
        autopilot.sendto(_heartbeat().pack(_codec()), to)
        await _until(lambda: len(got) == 1)
        flood = [_position().pack(_codec(1, 1))] * 10_000 + [
            _heartbeat().pack(_codec(3, 1))] * 10_000  # ours claimed; another system's
        for i in range(0, len(flood), 1000):
            await _from_new_ports(flood[i:i + 1000], to)
            autopilot.sendto(_position().pack(_codec()), to)
        await _until(lambda: link.refused["foreign_address"] == 10_000
                     and sum(m.get_srcSystem() == 3 for m in got) == 10_000, 20.0)
        # The kernel may hand a closed socket's port to a later one. The frames claiming
        # our system are refused from their header (no parser made for their senders);
        # the other system's senders each get a parser, which the bound then evicts.
        assert link.stats.peers_seen > 0.9 * 10_000
        print(f"20k source ports: {link.parser_count} parsers held, "
              f"{link.stats.peers_evicted} evicted, {len(link.stats.peers)} peers listed")
        assert link.parser_count <= link.max_peers and len(link.stats.peers) <= link.max_peers
        assert link.autopilot in link.stats.peers  # never evicted
        # The autopilot is heard and answered throughout.
        await _until(lambda: sum(m.get_type() == "GLOBAL_POSITION_INT" for m in got) == 20)
        assert link.send(_heartbeat())
        await asyncio.sleep(0.01)
        assert len(_received(autopilot)) == 1
        autopilot.close()
