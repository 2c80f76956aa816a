"""The swarm bus: peer state and detections over MQTT (aiomqtt 2.x).

One :class:`MqttBus` per companion. ``run()`` is the adapter's outer loop: it
connects, announces itself with a retained ``online`` status (the broker keeps
an ``offline`` last will for when it vanishes), subscribes to its peers, and
on any :class:`aiomqtt.MqttError` waits with jittered exponential back-off and
connects again. The tracking loop never waits on the network: it hands the
latest own state to :meth:`MqttBus.publish_state`, which keeps only the newest
one while disconnected, and it receives peers' messages through callbacks
called from the bus task with the local receive time.

What gets in is bounded (``docs/swarm.md``, "Flood and identity defences"):
aiomqtt's incoming queue is an :class:`~companion.adapters.mqtt.inbound.InboundQueue`
of ``inbound_queue_max`` messages with a per-topic rate limit and a fair drop
policy; a payload claiming our identity or another topic's is refused. Every
refusal is counted in :attr:`MqttBus.refused` (coarse reasons, e.g.
``rate_limited``, ``queue_full``, ``too_large``, ``bad_payload``,
``own_identity``) and logged at most once per ``warn_interval_s`` per reason;
the payload checks' detailed reasons are in ``stats.rejected``. Nothing a peer
sends can raise out of the bus.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import socket
import ssl
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import aiomqtt

from companion.adapters.aio import raise_if_cancelling, stop_tasks
from companion.adapters.mqtt.inbound import InboundStats, RefusalLog, inbound_queue_type
from companion.adapters.mqtt.payloads import (
    DetectionPayload,
    PayloadError,
    PeerState,
    decode_detection,
    decode_state,
    decode_status,
    encode_detection,
    encode_state,
    encode_status,
    topic_prefix,
)

log = logging.getLogger("companion.mqtt")


@dataclass(frozen=True, slots=True)
class MqttSettings:
    """Connection settings; every field has a default and a unit."""

    uav_id: str
    swarm_id: str = "swarm"
    host: str = "127.0.0.1"
    port: int = 1883
    username: str | None = None
    password: str | None = None
    tls_ca_file: str | None = None
    tls_cert_file: str | None = None
    tls_key_file: str | None = None
    keepalive_s: int = 5
    connect_timeout_s: float = 3.0
    reconnect_min_s: float = 0.2
    reconnect_max_s: float = 5.0
    inbound_queue_max: int = 256  # messages waiting for the bus task, all topics together
    topic_max_rate_hz: float = 100.0  # messages per second accepted on one topic, on average
    warn_interval_s: float = 10.0  # at most one WARNING per refusal reason this often

    def __post_init__(self) -> None:
        topic_prefix(self.swarm_id)  # validates the id
        topic_prefix(self.uav_id)
        if not 0 < self.port < 65536:
            raise ValueError(f"mqtt.port {self.port} not in 1..65535")
        if self.keepalive_s < 1:
            raise ValueError("mqtt.keepalive_s must be >= 1")
        if not 0.0 < self.reconnect_min_s <= self.reconnect_max_s:
            raise ValueError("mqtt: need 0 < reconnect_min_s <= reconnect_max_s")
        if self.connect_timeout_s <= 0.0:
            raise ValueError("mqtt.connect_timeout_s must be > 0")
        if (self.tls_cert_file is None) != (self.tls_key_file is None):
            raise ValueError("mqtt: tls_cert_file and tls_key_file go together")
        if self.inbound_queue_max < 1:
            raise ValueError("mqtt.inbound_queue_max must be >= 1")
        if self.topic_max_rate_hz <= 0.0 or self.warn_interval_s <= 0.0:
            raise ValueError("mqtt: topic_max_rate_hz and warn_interval_s must be > 0")


@dataclass
class BusStats:
    connects: int = 0
    connection_failures: int = 0
    published: int = 0
    superseded: int = 0  # own states replaced by a newer one before they could be sent
    received: Counter[str] = field(default_factory=Counter)
    rejected: Counter[str] = field(default_factory=Counter)  # the payload checks' reasons
    inbound: InboundStats = field(default_factory=InboundStats)


# A state handler returns None if it took the state, else the reason it refused it
# (counted and logged by the bus like its own refusals).
StateHandler = Callable[[PeerState, float], "str | None"]
StatusHandler = Callable[[str, bool, float], None]
DetectionHandler = Callable[[DetectionPayload, float], None]


# Own state payloads remembered (as hashes) to recognise the broker's echo of them: a
# flood elsewhere can delay the echo by seconds (25 s of states at 10 Hz).
ECHOES_KEPT = 256
# The payload checks' detailed reasons kept as they are in ``refused``; the others
# (malformed JSON, wrong schema, values out of range, ...) are all ``bad_payload``.
PAYLOAD_REASONS_KEPT = frozenset({"too_large", "id_mismatch"})


def backoff_delay_s(attempt: int, min_s: float, max_s: float, rng: random.Random) -> float:
    """Full-jitter exponential back-off: uniform in [min, min * 2**attempt], capped."""
    ceiling = min(max_s, min_s * (2.0 ** min(attempt, 30)))
    return rng.uniform(min_s, max(min_s, ceiling))


class MqttBus:
    """Peer-state and detection exchange for one companion."""

    def __init__(
        self,
        settings: MqttSettings,
        clock: Callable[[], float],
        on_state: StateHandler | None = None,
        on_status: StatusHandler | None = None,
        on_detection: DetectionHandler | None = None,
        rng: random.Random | None = None,
    ) -> None:
        self.settings = settings
        self.stats = BusStats()
        self._refusals = RefusalLog(log, settings.uav_id, settings.warn_interval_s)
        self.refused: Counter[str] = self._refusals.refused
        self._echoes: deque[int] = deque(maxlen=ECHOES_KEPT)
        self._clock = clock
        self._on_state = on_state
        self._on_status = on_status
        self._on_detection = on_detection
        self._rng = rng or random.Random()
        self._prefix = topic_prefix(settings.swarm_id)
        self._pending_state: bytes | None = None
        self._pending_detections: list[bytes] = []
        self._wake = asyncio.Event()
        self._connected = asyncio.Event()
        self._live: aiomqtt.Client | None = None
        self._aborting = False
        self.stopped = False  # run() returned after abort()

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    def abort(self) -> None:
        """Die as a crashed companion would: no DISCONNECT, no goodbye (tests, demo).

        The socket is shut down under the client, so the broker sees the TCP
        connection end without a DISCONNECT and publishes our last will at once;
        ``run()`` then returns instead of reconnecting (``stopped`` becomes True).
        """
        self._aborting = True
        client = self._live
        if client is None:
            return
        sock = client._client.socket()
        if isinstance(sock, socket.socket):
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)

    def refuse(self, reason: str, sender: str = "", topic: str = "", detail: str = "",
               now_s: float | None = None) -> None:
        """Count a refused message in :attr:`refused` and log it (rate-limited per reason)."""
        self._refusals.refuse(reason, self._clock() if now_s is None else now_s, sender, topic,
                              detail)

    @property
    def refusal_lines(self) -> int:
        """WARNING lines written about refusals so far."""
        return self._refusals.lines

    def own_topic(self, kind: str) -> str:
        return f"{self._prefix}/{self.settings.uav_id}/{kind}"

    # -- outgoing, called from the tracking loop; never blocks ------------------------
    def publish_state(self, state: PeerState) -> None:
        if state.uav_id != self.settings.uav_id:
            raise ValueError(
                f"state of {state.uav_id!r} handed to the bus of {self.settings.uav_id!r}")
        if self._pending_state is not None:
            self.stats.superseded += 1
        self._pending_state = encode_state(state)
        self._wake.set()

    def publish_detection(self, det: DetectionPayload) -> None:
        if len(self._pending_detections) >= 100:
            self._pending_detections.pop(0)
            self.stats.superseded += 1
        self._pending_detections.append(encode_detection(det))
        self._wake.set()

    # -- the outer loop ---------------------------------------------------------------
    async def run(self) -> None:
        """Connect, serve, and reconnect forever (cancel the task to stop)."""
        attempt = 0
        while True:
            try:
                async with self._client() as client:
                    attempt = 0
                    self.stats.connects += 1
                    await self._serve(client)
            except aiomqtt.MqttError as exc:
                self.stats.connection_failures += 1
                log.warning("mqtt event=disconnected uav=%s error=%s", self.settings.uav_id, exc)
            finally:
                self._connected.clear()
            if self._aborting:
                log.warning("mqtt event=aborted uav=%s", self.settings.uav_id)
                self.stopped = True
                return
            delay = backoff_delay_s(attempt, self.settings.reconnect_min_s,
                                    self.settings.reconnect_max_s, self._rng)
            attempt += 1
            await asyncio.sleep(delay)

    def _client(self) -> aiomqtt.Client:
        s = self.settings
        tls = None
        if s.tls_ca_file is not None:
            tls = aiomqtt.TLSParameters(ca_certs=s.tls_ca_file, certfile=s.tls_cert_file,
                                        keyfile=s.tls_key_file, cert_reqs=ssl.CERT_REQUIRED)
        will = aiomqtt.Will(self.own_topic("status"), encode_status(s.uav_id, False),
                            qos=1, retain=True)
        queue = inbound_queue_type(s.topic_max_rate_hz, self._clock, self._dropped,
                                   self.stats.inbound)
        return aiomqtt.Client(
            s.host, s.port, username=s.username, password=s.password,
            identifier=f"companion-{s.swarm_id}-{s.uav_id}", will=will, tls_params=tls,
            keepalive=s.keepalive_s, timeout=s.connect_timeout_s, clean_session=True,
            queue_type=queue, max_queued_incoming_messages=s.inbound_queue_max,
        )

    def _dropped(self, reason: str, message: aiomqtt.Message) -> None:
        topic = message.topic.value
        parts = topic.split("/")
        payload = message.payload
        size = len(payload) if isinstance(payload, bytes | bytearray) else 0
        self.refuse(reason, parts[3] if len(parts) == 5 else "", topic, f"{size} bytes")

    async def _serve(self, client: aiomqtt.Client) -> None:
        raise_if_cancelling()  # the connect, too, waits through asyncio.wait_for
        await client.publish(self.own_topic("status"), encode_status(self.settings.uav_id, True),
                             qos=1, retain=True)
        for kind, qos in (("state", 0), ("status", 1), ("detections", 0)):
            await client.subscribe(f"{self._prefix}/+/{kind}", qos=qos)
        raise_if_cancelling()
        self._connected.set()
        self._live = client
        log.info("mqtt event=connected uav=%s broker=%s:%d", self.settings.uav_id,
                 self.settings.host, self.settings.port)
        tasks = {asyncio.create_task(self._receive_loop(client)),
                 asyncio.create_task(self._send_loop(client))}
        try:
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        except asyncio.CancelledError:
            # A clean stop suppresses the last will, so say goodbye ourselves.
            with contextlib.suppress(Exception):
                await asyncio.wait_for(client.publish(
                    self.own_topic("status"), encode_status(self.settings.uav_id, False),
                    qos=1, retain=True), timeout=1.0)
            raise
        finally:
            self._live = None
            await stop_tasks(tasks, what="mqtt_task")
        for task in done:
            task.result()  # re-raises the MqttError that ended the session

    async def _receive_loop(self, client: aiomqtt.Client) -> None:
        async for message in client.messages:
            self._dispatch(str(message.topic), message.payload)

    async def _send_loop(self, client: aiomqtt.Client) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            while self._pending_detections:
                payload = self._pending_detections.pop(0)
                await self._publish(client, "detections", payload)
            if self._pending_state is not None:
                payload, self._pending_state = self._pending_state, None
                self._echoes.append(hash(payload))  # before the publish: the echo may come first
                await self._publish(client, "state", payload)

    async def _publish(self, client: aiomqtt.Client, kind: str, payload: bytes) -> None:
        await client.publish(self.own_topic(kind), payload, qos=0)
        self.stats.published += 1
        # aiomqtt waits for the socket write through asyncio.wait_for, which on
        # Python 3.11 can drop a cancellation that lands as the write completes:
        # without this the loop would go back to waiting for work, never to stop.
        raise_if_cancelling()

    # -- incoming ---------------------------------------------------------------------
    def _dispatch(self, topic: str, raw: object) -> None:
        now_s = self._clock()
        parts = topic.split("/")
        if len(parts) != 5 or "/".join(parts[:3]) != self._prefix:
            self.stats.rejected["bad_topic"] += 1
            self.refuse("bad_topic", "", topic, "not PREFIX/<id>/<kind>", now_s)
            return
        sender, kind = parts[3], parts[4]
        if not isinstance(raw, bytes | bytearray):
            self.stats.rejected["bad_payload_type"] += 1
            self.refuse("bad_payload", sender, topic, f"payload of type {type(raw).__name__}",
                        now_s)
            return
        data = bytes(raw)
        own = self.settings.uav_id
        try:
            if kind == "state":
                if sender == own:
                    if hash(data) not in self._echoes:  # our topic, not our words: an impostor
                        self.stats.rejected["own_identity"] += 1
                        self.refuse("own_identity", sender, topic,
                                    "a state on our own topic that we did not publish", now_s)
                    return
                state = decode_state(data)
                if not self._claims_ok(state.uav_id, sender, topic, now_s):
                    return
                self.stats.received["state"] += 1
                if self._on_state is not None:
                    reason = self._on_state(state, now_s)
                    if reason is not None:
                        self.refuse(reason, sender, topic,
                                    f"uav_id={state.uav_id} sysid={state.sysid}", now_s)
            elif kind == "status":
                if not data:
                    return  # a retained status being cleared
                uav_id, online = decode_status(data)
                if not self._claims_ok(uav_id, sender, topic, now_s) or sender == own:
                    return  # refused, or our own (or the will of our previous session)
                self.stats.received["status"] += 1
                if self._on_status is not None:
                    self._on_status(uav_id, online, now_s)
            elif kind == "detections":
                det = decode_detection(data)
                if not self._claims_ok(det.uav_id, sender, topic, now_s):
                    return
                self.stats.received["detections"] += 1
                if self._on_detection is not None:
                    self._on_detection(det, now_s)
            else:
                self.stats.rejected["bad_topic"] += 1
                self.refuse("bad_topic", sender, topic, f"unknown kind {kind!r}", now_s)
        except PayloadError as exc:
            self.stats.rejected[exc.reason] += 1
            coarse = exc.reason if exc.reason in PAYLOAD_REASONS_KEPT else "bad_payload"
            self.refuse(coarse, sender, topic, str(exc), now_s)

    def _claims_ok(self, uav_id: str, sender: str, topic: str, now_s: float) -> bool:
        """The payload's ``uav_id`` is its topic's; claiming ours elsewhere is refused."""
        if uav_id == sender:
            return True
        if uav_id == self.settings.uav_id:
            self.stats.rejected["own_identity"] += 1
            self.refuse("own_identity", sender, topic, f"payload claims uav_id {uav_id}", now_s)
        else:
            self.stats.rejected["id_mismatch"] += 1
            self.refuse("id_mismatch", sender, topic,
                        f"payload uav_id {uav_id!r} on the topic of {sender!r}", now_s)
        return False
