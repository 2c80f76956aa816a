"""What the swarm bus lets in: a bounded, fair inbound queue and rate-limited refusals.

A peer with valid credentials can publish as fast as its link allows, and
aiomqtt's own incoming queue is unbounded by default (full, it discards the
newest message and logs a warning for each). :class:`InboundQueue` replaces
it (aiomqtt's ``queue_type``) and is sans-io apart from the ``asyncio.Queue``
interface it keeps: fed with messages and the local time, it decides on each
one before it is stored (see ``docs/swarm.md``, "Flood and identity
defences"):

1. ``too_large``: a payload over :data:`~companion.adapters.mqtt.payloads.MAX_PAYLOAD_BYTES`
   is dropped at once, so the queue never holds more than its bound of them;
2. ``rate_limited``: each topic (one sender's state, status or detections) has
   a token bucket of ``max_rate_hz`` with a burst of ``RATE_BURST_S`` of it;
   a message without a token is dropped before anything decodes it, which
   bounds the decoding a flood costs;
3. ``queue_full``: at ``capacity`` messages the topic holding the most gives
   up its oldest one, so a flooding topic pays for its own flood and a quiet
   peer's latest message still gets in; if every topic holds a single message
   the newcomer is the one dropped.

Under the bound the queue is first-in first-out, so nothing is lost or
reordered in normal traffic. :class:`RefusalLog` counts every refusal by
reason and logs at most one WARNING line per reason per interval, with the
count since the previous line, so that no peer can flood the log either.
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter, OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import aiomqtt

from companion.adapters.mqtt.payloads import MAX_PAYLOAD_BYTES

RATE_BURST_S = 1.0  # a topic may send this many seconds' worth of its rate at once
BUCKETS_PER_SLOT = 4  # token buckets kept per queue slot (least recently used forgotten)
DETAIL_MAX_CHARS = 160  # of a peer-controlled string quoted in a log line


@dataclass
class InboundStats:
    """The queue's bookkeeping across connections (the bus owns one)."""

    queued_max: int = 0  # high-water mark of the queue, in messages
    dropped: Counter[str] = field(default_factory=Counter)


class TokenBuckets:
    """Per-key token buckets: ``rate_hz`` on average, ``burst`` at once (sans-io).

    At most ``max_keys`` buckets are kept; the least recently used one is
    forgotten first (it comes back full, which only ever admits more).
    """

    def __init__(self, rate_hz: float, burst: float, max_keys: int) -> None:
        if rate_hz <= 0.0 or burst < 1.0 or max_keys < 1:
            raise ValueError("need rate_hz > 0, burst >= 1 and max_keys >= 1")
        self.rate_hz, self.burst, self.max_keys = rate_hz, burst, max_keys
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()  # tokens, t_s

    def take(self, key: str, now_s: float) -> bool:
        """One token for ``key`` at ``now_s``; False if it has none left."""
        tokens, t_s = self._buckets.pop(key, (self.burst, now_s))
        tokens = min(self.burst, tokens + max(0.0, now_s - t_s) * self.rate_hz)
        ok = tokens >= 1.0 - 1e-9  # a rate's worth of time earns its token despite rounding
        self._buckets[key] = (tokens - 1.0 if ok else tokens, max(t_s, now_s))
        if len(self._buckets) > self.max_keys:
            self._buckets.popitem(last=False)
        return ok

    def __len__(self) -> int:
        return len(self._buckets)


class InboundQueue(asyncio.Queue[aiomqtt.Message]):
    """aiomqtt's incoming queue, bounded with the drop policy of the module docstring.

    ``put_nowait`` never raises :class:`asyncio.QueueFull` (aiomqtt would log
    a warning per message); a dropped message is reported to ``on_drop(reason,
    message)`` instead.
    """

    def __init__(self, capacity: int, max_rate_hz: float, clock: Callable[[], float],
                 on_drop: Callable[[str, aiomqtt.Message], None] | None = None,
                 stats: InboundStats | None = None) -> None:
        if capacity < 1:
            raise ValueError("inbound queue capacity must be >= 1")
        self.capacity = capacity
        self.stats = stats if stats is not None else InboundStats()
        self._clock = clock
        self._on_drop = on_drop
        self._buckets = TokenBuckets(max_rate_hz, max(1.0, max_rate_hz * RATE_BURST_S),
                                     BUCKETS_PER_SLOT * capacity)
        self._items: OrderedDict[int, tuple[str, aiomqtt.Message]] = OrderedDict()
        self._by_topic: dict[str, deque[int]] = {}
        self._next_key = 0
        super().__init__(0)  # the bound is ours: the base class must never refuse a put

    # The asyncio.Queue hooks: everything else (get, waiters) is the base class's.
    def _init(self, maxsize: int) -> None:
        pass

    def qsize(self) -> int:
        return len(self._items)

    def empty(self) -> bool:
        return not self._items

    def full(self) -> bool:
        return False

    def _put(self, item: aiomqtt.Message) -> None:
        reason = self._admit(item)
        if reason is not None:
            self._dropped(reason, item)

    def _get(self) -> aiomqtt.Message:
        _, (topic, message) = self._items.popitem(last=False)
        self._pop_oldest_key(topic)
        return message

    def _dropped(self, reason: str, message: aiomqtt.Message) -> None:
        self.stats.dropped[reason] += 1
        if self._on_drop is not None:
            self._on_drop(reason, message)

    def topics(self) -> dict[str, int]:
        """Messages waiting per topic (tests, diagnostics)."""
        return {t: len(keys) for t, keys in self._by_topic.items()}

    def _admit(self, message: aiomqtt.Message) -> str | None:
        """Store ``message`` or return why it was dropped (one message may give way)."""
        payload = message.payload
        if isinstance(payload, bytes | bytearray) and len(payload) > MAX_PAYLOAD_BYTES:
            return "too_large"
        topic = message.topic.value
        if not self._buckets.take(topic, self._clock()):
            return "rate_limited"
        if len(self._items) >= self.capacity:
            victim = self._largest_topic(topic)
            if victim is None:
                return "queue_full"
            _, given_way = self._items.pop(self._pop_oldest_key(victim))
            self._dropped("queue_full", given_way)
        key = self._next_key
        self._next_key += 1
        self._items[key] = (topic, message)
        self._by_topic.setdefault(topic, deque()).append(key)
        self.stats.queued_max = max(self.stats.queued_max, len(self._items))
        return None

    def _largest_topic(self, arriving: str) -> str | None:
        """The topic that gives up a message for ``arriving``, None if none should."""
        held = len(self._by_topic.get(arriving, ()))
        victim, most = arriving, held
        for topic, keys in self._by_topic.items():
            if len(keys) > most:
                victim, most = topic, len(keys)
        if most == 0 or (most == 1 and held == 0):
            return None  # one message each: nobody is hogging, the newcomer waits outside
        return victim

    def _pop_oldest_key(self, topic: str) -> int:
        keys = self._by_topic[topic]
        key = keys.popleft()
        if not keys:
            del self._by_topic[topic]
        return key


def inbound_queue_type(max_rate_hz: float, clock: Callable[[], float],
                       on_drop: Callable[[str, aiomqtt.Message], None],
                       stats: InboundStats) -> type[asyncio.Queue[aiomqtt.Message]]:
    """An :class:`InboundQueue` class for aiomqtt's ``queue_type``, which it builds as
    ``queue_type(maxsize=max_queued_incoming_messages)``."""

    class BoundInboundQueue(InboundQueue):
        def __init__(self, maxsize: int = 0) -> None:
            super().__init__(maxsize, max_rate_hz, clock, on_drop, stats)

    return BoundInboundQueue


def quoted(value: object) -> str:
    """A peer-controlled value for a log line: repr (no raw newlines), truncated."""
    text = repr(value)
    return text if len(text) <= DETAIL_MAX_CHARS else text[:DETAIL_MAX_CHARS] + "..."


class RefusalLog:
    """Refusals counted by reason in ``refused``; one WARNING per reason per interval.

    The first refusal of a reason is logged at once; later ones within
    ``interval_s`` (on the caller's clock) are counted only, and the next line
    after the interval reports how many there were since the previous line.
    """

    def __init__(self, logger: logging.Logger, uav_id: str, interval_s: float = 10.0) -> None:
        if interval_s <= 0.0:
            raise ValueError("refusal log interval_s must be > 0")
        self.refused: Counter[str] = Counter()
        self.lines = 0  # WARNING lines written
        self._log = logger
        self._uav_id = uav_id
        self._interval_s = interval_s
        self._last_line_t_s: dict[str, float] = {}
        self._since_line: Counter[str] = Counter()

    def refuse(self, reason: str, now_s: float, sender: str = "", topic: str = "",
               detail: str = "") -> None:
        self.refused[reason] += 1
        self._since_line[reason] += 1
        last = self._last_line_t_s.get(reason)
        if last is not None and now_s - last < self._interval_s:
            return
        self._log.warning(
            "mqtt event=refused uav=%s reason=%s count=%d total=%d interval_s=%g from=%s "
            "topic=%s detail=%s", self._uav_id, reason, self._since_line[reason],
            self.refused[reason], self._interval_s, quoted(sender), quoted(topic),
            quoted(detail))
        self.lines += 1
        self._last_line_t_s[reason] = now_s
        self._since_line[reason] = 0


__all__ = ["RATE_BURST_S", "InboundQueue", "InboundStats", "RefusalLog", "TokenBuckets",
           "inbound_queue_type", "quoted"]
