"""The bus's inbound queue and refusal log, sans-io: fed messages and a synthetic clock."""

from __future__ import annotations

import logging

import aiomqtt
import pytest

from companion.adapters.mqtt.inbound import InboundQueue, RefusalLog, TokenBuckets, quoted
from companion.adapters.mqtt.payloads import MAX_PAYLOAD_BYTES

PREFIX = "companion/v1/swarm"


class Clock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s


def _msg(uav: str, n: int, kind: str = "state", size: int = 0) -> aiomqtt.Message:
    payload = f"{uav}:{n}".encode().ljust(size, b" ")
    return aiomqtt.Message(f"{PREFIX}/{uav}/{kind}", payload, 0, False, 0, None)


def _drain(q: InboundQueue) -> list[bytes]:
    out = []
    while not q.empty():
        payload = q.get_nowait().payload
        assert isinstance(payload, bytes)
        out.append(payload)
    return out


def test_token_buckets_allow_the_rate_and_a_burst() -> None:
    b = TokenBuckets(rate_hz=10.0, burst=5.0, max_keys=2)
    assert sum(b.take("a", 0.0) for _ in range(100)) == 5  # the burst, then nothing
    assert sum(b.take("a", 0.0 + 0.1 * k) for k in range(1, 101)) == 100  # 10 Hz passes
    for key in "bcd":
        b.take(key, 20.0)
    assert len(b) == 2  # least recently used forgotten


def test_under_the_bound_the_queue_is_fifo_and_loses_nothing() -> None:
    clock = Clock()
    q = InboundQueue(capacity=8, max_rate_hz=100.0, clock=clock)
    for n in range(4):
        q.put_nowait(_msg("uav2", n))
        q.put_nowait(_msg("uav3", n, "detections"))
    assert q.qsize() == 8 and not q.full()
    assert _drain(q) == [f"{u}:{n}".encode() for n in range(4) for u in ("uav2", "uav3")]
    assert q.stats.dropped == {} and q.stats.queued_max == 8


def test_a_flooding_topic_gives_way_and_a_quiet_peers_latest_gets_in() -> None:
    clock = Clock()
    drops: list[tuple[str, str]] = []
    q = InboundQueue(capacity=16, max_rate_hz=1e6, clock=clock,
                     on_drop=lambda reason, m: drops.append((reason, m.topic.value)))
    for n in range(5000):
        q.put_nowait(_msg("uav9", n))
        if n % 1000 == 999:
            q.put_nowait(_msg("uav2", n))
            q.put_nowait(_msg("uav3", n, "status"))
        assert q.qsize() <= 16
    waiting = q.topics()
    assert waiting[f"{PREFIX}/uav2/state"] == 5 and waiting[f"{PREFIX}/uav3/status"] == 5
    assert q.stats.dropped == {"queue_full": 5000 + 10 - 16}
    assert {topic for _, topic in drops} == {f"{PREFIX}/uav9/state"}  # only the flood's
    assert waiting[f"{PREFIX}/uav9/state"] == 6
    got = _drain(q)
    assert got[-2:] == [b"uav2:4999", b"uav3:4999"]
    assert b"uav9:4999" in got and b"uav9:4000" not in got  # the flood's newest, not its backlog


def test_when_every_topic_holds_one_message_the_newcomer_waits_outside() -> None:
    clock = Clock()
    q = InboundQueue(capacity=3, max_rate_hz=1e6, clock=clock)
    for uav in ("uav2", "uav3", "uav4", "uav5"):
        q.put_nowait(_msg(uav, 1))
    q.put_nowait(_msg("uav2", 2))  # a topic already waiting replaces its own oldest
    assert q.stats.dropped == {"queue_full": 2}
    assert _drain(q) == [b"uav3:1", b"uav4:1", b"uav2:2"]


def test_a_topic_beyond_its_rate_is_dropped_before_it_is_queued() -> None:
    clock = Clock()
    q = InboundQueue(capacity=1000, max_rate_hz=10.0, clock=clock)  # burst: 10 messages
    for n in range(500):
        q.put_nowait(_msg("uav9", n))
        clock.t_s = 1e-4 * n  # 500 in 50 ms
    q.put_nowait(_msg("uav2", 0))
    assert q.stats.dropped == {"rate_limited": 490} and q.qsize() == 11
    clock.t_s = 1.0
    q.put_nowait(_msg("uav9", 1000))
    assert _drain(q)[-1] == b"uav9:1000"  # tokens come back with time


def test_an_oversized_payload_is_dropped_on_arrival() -> None:
    q = InboundQueue(capacity=4, max_rate_hz=10.0, clock=Clock())
    q.put_nowait(_msg("uav2", 0, size=MAX_PAYLOAD_BYTES + 1))
    q.put_nowait(_msg("uav2", 1, size=MAX_PAYLOAD_BYTES))
    assert q.stats.dropped == {"too_large": 1} and q.qsize() == 1


def test_refusals_are_counted_each_and_logged_once_per_interval(
        caplog: pytest.LogCaptureFixture) -> None:
    log = RefusalLog(logging.getLogger("test.refusals"), "uav1", interval_s=10.0)
    with caplog.at_level(logging.WARNING, logger="test.refusals"):
        for k in range(3000):  # 30 s of 100 refusals a second
            log.refuse("bad_payload", 0.01 * k, "uav9", f"{PREFIX}/uav9/state", "bad_json")
        log.refuse("own_identity", 5.0, "uav9", "", "claims uav1")
    assert log.refused == {"bad_payload": 3000, "own_identity": 1}
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 4 and log.lines == 4  # t = 0, 10, 20 s for one reason; one other
    assert "reason=bad_payload count=1 total=1 " in lines[0]
    assert "reason=bad_payload count=1000 total=1001 " in lines[1]
    assert "reason=bad_payload count=1000 total=2001 " in lines[2]
    assert "reason=own_identity count=1 total=1 " in lines[3]


def test_peer_controlled_text_cannot_forge_log_lines() -> None:
    assert "\n" not in quoted("x\nmqtt event=connected uav=uav1")
    assert len(quoted("y" * 10_000)) < 200
