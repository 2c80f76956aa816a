"""The swarm bus against a real Mosquitto broker on loopback."""

from __future__ import annotations

import asyncio
import sys
import time

import aiomqtt
import pytest

from companion.adapters.mqtt.broker import MosquittoBroker
from companion.adapters.mqtt.bus import MqttBus, MqttSettings, backoff_delay_s
from companion.adapters.mqtt.payloads import PeerState, encode_state
from companion.adapters.mqtt.peers import PeerTable
from tests.aio_helpers import running, until


def _state(uav: str, seq: int) -> PeerState:
    return PeerState(uav, int(uav[-1]), seq, 1.7e9 + seq, 0.1 * seq, 0.125, 200.0, 47.0, 8.0,
                     500.0, 25.0, 25.0, False, True, None)


def _bus(broker: MosquittoBroker, uav: str, table: PeerTable | None = None,
         password: str | None = None) -> MqttBus:
    settings = MqttSettings(uav_id=uav, host=broker.host, port=broker.port, username=uav,
                            password=password or broker.users[uav], reconnect_min_s=0.05,
                            reconnect_max_s=0.5, keepalive_s=2)
    return MqttBus(settings, clock=time.monotonic,
                   on_state=table.on_state if table else None,
                   on_status=table.on_status if table else None)


def test_backoff_grows_and_is_capped() -> None:
    import random
    rng = random.Random(1)
    delays = [backoff_delay_s(a, 0.1, 2.0, rng) for a in range(20)]
    assert all(0.1 <= d <= 2.0 for d in delays)
    assert max(delays[:2]) <= 0.2 + 1e-12


def test_peers_exchange_state(broker: MosquittoBroker) -> None:
    async def main() -> None:
        t1, t2 = PeerTable("uav1"), PeerTable("uav2")
        b1, b2 = _bus(broker, "uav1", t1), _bus(broker, "uav2", t2)
        async with running(b1), running(b2):
            await until(lambda: b1.connected and b2.connected)
            for seq in range(1, 4):
                b1.publish_state(_state("uav1", seq))
                b2.publish_state(_state("uav2", seq))
                await asyncio.sleep(0.05)
            await until(lambda: any(v.state.seq == 3 for v in t1.active(time.monotonic()))
                         and any(v.state.seq == 3 for v in t2.active(time.monotonic())))
            assert b1.stats.rejected == {} and b2.stats.rejected == {}
            assert b1.refused == {} and b2.refused == {}  # own echoes and peers: all accepted
    asyncio.run(main())


_VANISHING_PEER = """
import asyncio, sys, time
from companion.adapters.mqtt.bus import MqttBus, MqttSettings
async def main():
    bus = MqttBus(MqttSettings("uav2", host=sys.argv[1], port=int(sys.argv[2]), username="uav2",
                               password=sys.argv[3], keepalive_s=1), clock=time.monotonic)
    task = asyncio.create_task(bus.run())
    while not bus.connected:
        await asyncio.sleep(0.01)
    print("up", flush=True)
    await task
asyncio.run(main())
"""


def test_a_vanished_peer_is_announced_by_its_last_will_and_a_stopped_one_says_goodbye(
        broker: MosquittoBroker) -> None:
    async def main() -> None:
        status: dict[str, bool] = {}
        obs = MqttBus(MqttSettings("uav3", host=broker.host, port=broker.port, username="uav3",
                                   password=broker.users["uav3"]), clock=time.monotonic,
                      on_status=lambda u, online, _t: status.__setitem__(u, online))
        async with running(obs):
            await until(lambda: obs.connected)
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-c", _VANISHING_PEER, broker.host, str(broker.port),
                broker.users["uav2"], stdout=asyncio.subprocess.PIPE)
            assert proc.stdout is not None
            assert (await asyncio.wait_for(proc.stdout.readline(), 20.0)).strip() == b"up"
            await until(lambda: status.get("uav2") is True)
            proc.kill()  # no DISCONNECT: only the broker's keep-alive notices
            await proc.wait()
            await until(lambda: status.get("uav2") is False, timeout_s=10.0)
            b1 = _bus(broker, "uav1")
            async with running(b1):
                await until(lambda: status.get("uav1") is True)
            await until(lambda: status.get("uav1") is False)  # clean stop: explicit goodbye
    asyncio.run(main())


def test_wrong_credentials_cannot_connect(broker: MosquittoBroker) -> None:
    async def main() -> None:
        with pytest.raises(aiomqtt.MqttError):
            async with aiomqtt.Client(broker.host, broker.port, username="uav1",
                                      password="wrong", timeout=3):
                pass
        with pytest.raises(aiomqtt.MqttError):
            async with aiomqtt.Client(broker.host, broker.port, timeout=3):  # anonymous
                pass
    asyncio.run(main())


def test_a_companion_cannot_publish_into_another_ones_topics(broker: MosquittoBroker) -> None:
    """ACL: uav2 writing on uav1's state topic never reaches the swarm."""
    async def main() -> None:
        table = PeerTable("uav3")
        b3 = _bus(broker, "uav3", table)
        async with running(b3):
            await until(lambda: b3.connected)
            async with aiomqtt.Client(broker.host, broker.port, username="uav2",
                                      password=broker.users["uav2"]) as rogue:
                await rogue.publish("companion/v1/swarm/uav1/state",
                                    encode_state(_state("uav1", 9)), qos=1)
                await rogue.publish("companion/v1/swarm/uav2/state",
                                    encode_state(_state("uav2", 9)), qos=1)
                # a forged id on its own topic is refused by the payload check instead
                await rogue.publish("companion/v1/swarm/uav2/state",
                                    encode_state(_state("uav1", 10)), qos=1)
                await rogue.publish("companion/v1/swarm/uav2/state", b"{not json", qos=1)
            await until(lambda: b3.stats.received["state"] >= 1
                         and sum(b3.stats.rejected.values()) >= 2)
            await asyncio.sleep(0.3)
            ids = [v.state.uav_id for v in table.active(time.monotonic())]
            assert ids == ["uav2"]
            assert b3.stats.rejected["id_mismatch"] == 1
            assert b3.stats.rejected["bad_json"] == 1
    asyncio.run(main())


def test_bus_reconnects_after_the_broker_is_killed_and_restarted(broker: MosquittoBroker) -> None:
    async def main() -> None:
        t2 = PeerTable("uav2", timeout_s=30.0)
        b1, b2 = _bus(broker, "uav1"), _bus(broker, "uav2", t2)
        async with running(b1), running(b2):
            await until(lambda: b1.connected and b2.connected)
            b1.publish_state(_state("uav1", 1))
            await until(lambda: bool(t2.active(time.monotonic())))
            broker.kill()
            await until(lambda: not b1.connected and not b2.connected)
            for seq in range(2, 6):  # the tracking loop keeps handing states over
                b1.publish_state(_state("uav1", seq))
            await asyncio.sleep(0.5)
            broker.start()
            await until(lambda: b1.connected and b2.connected, timeout_s=15.0)
            b1.publish_state(_state("uav1", 6))
            await until(lambda: t2.active(time.monotonic())[0].state.seq == 6)
            assert b1.stats.connects >= 2 and b1.stats.connection_failures >= 1
            assert b1.stats.superseded >= 3  # stale states dropped, not queued
    asyncio.run(main())


def test_bus_stops_within_a_second_when_a_publish_swallows_the_cancellation(
        broker: MosquittoBroker, monkeypatch: pytest.MonkeyPatch) -> None:
    """Python 3.11's asyncio.wait_for, which aiomqtt's publish waits through, can drop a
    cancellation that lands as the write completes; the bus must stop all the same."""
    real_publish = aiomqtt.Client.publish
    swallowed: list[float] = []

    async def racing_publish(self: aiomqtt.Client, topic: str, *args: object,
                             **kwargs: object) -> None:
        if topic.endswith("/state"):
            try:
                await asyncio.sleep(0.2)
            except asyncio.CancelledError:
                swallowed.append(time.monotonic())  # the write completed: no error raised
        await real_publish(self, topic, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(aiomqtt.Client, "publish", racing_publish)

    async def main() -> float:
        bus = _bus(broker, "uav1")
        task = asyncio.create_task(bus.run())
        await until(lambda: bus.connected)
        bus.publish_state(_state("uav1", 1))
        await asyncio.sleep(0.05)  # the send loop is inside the publish now
        t0 = time.monotonic()
        task.cancel()  # once, as a service stopping would
        done, _ = await asyncio.wait([task], timeout=5.0)
        assert done, "the bus did not stop"
        assert swallowed, "the publish did not see the cancellation"
        return time.monotonic() - t0

    assert asyncio.run(main()) < 1.0
