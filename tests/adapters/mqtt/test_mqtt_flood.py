"""A peer with valid credentials floods the swarm through a real Mosquitto broker.

The flooder is a separate process (plain paho, as fast as it can write) so that
it does not share the event loop or the CPU accounting of the bus under test.
"""

from __future__ import annotations

import asyncio
import logging
import sys
import time

import pytest

from companion.adapters.mqtt.broker import MosquittoBroker
from companion.adapters.mqtt.bus import MqttBus, MqttSettings
from companion.adapters.mqtt.payloads import PeerState
from companion.adapters.mqtt.peers import PeerTable
from tests.aio_helpers import running, until

FLOOD_MESSAGES = 20_000

_FLOODER = """
import sys
import paho.mqtt.client as mqtt
from companion.adapters.mqtt.payloads import PeerState, encode_state
host, port, password, n = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="flooder")
c.username_pw_set("uav2", password)
c.max_queued_messages_set(0)
c.connect(host, port)
c.loop_start()
base = PeerState("uav2", 2, 0, 0.0, 0.5, 0.125, 200.0, 47.0, 8.0, 500.0, 25.0, 25.0, False,
                 True, None)
template = encode_state(base).replace(b'"seq":0', b'"seq":%d')
print("up", flush=True)
for k in range(n):
    if k % 10 == 9:  # a tenth of it malformed, on its own detections topic
        c.publish("companion/v1/swarm/uav2/detections", b"{not json %d" % k, qos=0)
    else:
        c.publish("companion/v1/swarm/uav2/state", template % (k + 1), qos=0)
c.publish("companion/v1/swarm/uav2/status", b"{}", qos=1).wait_for_publish(30.0)
print("done", flush=True)
c.disconnect()
c.loop_stop()
"""


def _state(uav: str, seq: int) -> PeerState:
    return PeerState(uav, int(uav[-1]), seq, 1.7e9 + seq, 0.1, 0.125, 200.0, 47.0, 8.0,
                     500.0, 25.0, 25.0, False, True, None)


def _settings(broker: MosquittoBroker, uav: str, **kw: float) -> MqttSettings:
    return MqttSettings(uav_id=uav, host=broker.host, port=broker.port, username=uav,
                        password=broker.users[uav], keepalive_s=5, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(("limits", "drop_reason"), [
    ({}, "rate_limited"),  # the defaults: 100 messages/s per topic, 256 waiting
    ({"topic_max_rate_hz": 1e6, "inbound_queue_max": 32}, "queue_full"),  # no rate limit
], ids=["rate_limit", "queue_bound"])
def test_a_flooding_peer_is_dropped_and_the_genuine_peers_latest_state_still_arrives(
        broker: MosquittoBroker, caplog: pytest.LogCaptureFixture, limits: dict[str, float],
        drop_reason: str) -> None:
    async def main() -> None:
        table = PeerTable("uav1", timeout_s=30.0, own_sysid=1)
        bus = MqttBus(_settings(broker, "uav1", **limits), clock=time.monotonic,
                      on_state=table.on_state, on_status=table.on_status)
        genuine = MqttBus(_settings(broker, "uav3"), clock=time.monotonic)
        bound = bus.settings.inbound_queue_max
        async with running(bus, genuine):
            await until(lambda: bus.connected and genuine.connected)
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-c", _FLOODER, broker.host, str(broker.port),
                broker.users["uav2"], str(FLOOD_MESSAGES), stdout=asyncio.subprocess.PIPE)
            assert proc.stdout is not None
            assert (await asyncio.wait_for(proc.stdout.readline(), 20.0)).strip() == b"up"
            seq = 0
            done = asyncio.ensure_future(proc.stdout.readline())
            while not done.done():  # the genuine peer keeps publishing at 20 Hz
                seq += 1
                genuine.publish_state(_state("uav3", seq))
                await asyncio.sleep(0.05)
            assert (await done).strip() == b"done"
            await proc.wait()
            # QoS 0: the broker itself drops some of what it cannot hand on in time, the
            # genuine peer's included; what matters is that its next states get through.
            flood_end_seq = seq
            deadline = time.monotonic() + 15.0
            while not any(v.state.uav_id == "uav3" and v.state.seq > flood_end_seq
                          for v in table.active(time.monotonic())):
                assert time.monotonic() < deadline, "the genuine peer was not heard again"
                seq += 1
                genuine.publish_state(_state("uav3", seq))
                await asyncio.sleep(0.05)
            for _ in range(3):
                seq += 1
                genuine.publish_state(_state("uav3", seq))
                await asyncio.sleep(0.05)
            await until(lambda: any(v.state.uav_id == "uav3" and v.state.seq == seq
                                     for v in table.active(time.monotonic())), timeout_s=2.0)
        dropped = bus.stats.inbound.dropped
        assert bus.stats.inbound.queued_max <= bound
        assert dropped[drop_reason] >= FLOOD_MESSAGES // 4
        assert bus.refused[drop_reason] == dropped[drop_reason]
        assert bus.refused["bad_payload"] >= 1  # the malformed tenth that got through
        assert bus.connected is False and table.known() == 2  # uav2 and uav3
        assert genuine.refused["own_identity"] == 0  # its own echo, however late, is its own
        # One WARNING per reason at most (the whole run is well under the 10 s interval),
        # and none from aiomqtt's own full-queue path.
        refused_lines = [r.getMessage() for r in caplog.records
                         if r.name == "companion.mqtt" and "event=refused uav=uav1 " in
                         r.getMessage()]
        reasons = [line.split("reason=")[1].split()[0] for line in refused_lines]
        assert sorted(reasons) == sorted(set(reasons)) and set(reasons) == set(bus.refused)
        assert bus.refusal_lines == len(reasons)
        assert not [r for r in caplog.records if r.name == "mqtt" and
                    r.levelno >= logging.WARNING]

    with caplog.at_level(logging.INFO):
        t0 = time.process_time()
        asyncio.run(main())
        cpu_s = time.process_time() - t0
    assert cpu_s < 20.0  # the bus's own CPU for 20k messages (a few seconds in practice)
