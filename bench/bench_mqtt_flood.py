"""A valid-credential peer floods the swarm: the bus's memory and CPU, against aiomqtt's default.

A private Mosquitto; a flooder process (plain paho) publishes ``FLOOD`` valid
states of uav2 as fast as it can; the receiver is either the swarm bus
(``MqttBus``: bounded fair queue, per-topic rate limit) or the baseline, a
plain ``aiomqtt.Client`` with its default unbounded queue and the same
decode-and-table consumer. Each receiver runs in its own process, so that its
RSS is its own. Reported: RSS growth (peak during the flood and after it, from
psutil), the receiver's CPU seconds from the start of the flood until it has
drained, the wall time of that, and the most messages that waited in the queue.

    python -m bench.bench_mqtt_flood [--flood N] [--broker-keeps-all]

Mosquitto's defaults drop QoS 0 messages a slow subscriber cannot take, so most
of the flood never reaches the receiver; ``--broker-keeps-all`` configures the
broker to queue everything, the worst case for the receiver.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import time
from typing import Any

FLOOD = 200_000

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
for k in range(n):
    c.publish("companion/v1/swarm/uav2/state", template % (k + 1), qos=0)
c.publish("companion/v1/swarm/uav2/status", b"{}", qos=1).wait_for_publish(120.0)
c.disconnect()
c.loop_stop()
"""

USERS = {"uav1": "pw-uav1", "uav2": "pw-uav2"}


async def _receiver(kind: str, host: str, port: int, flood: int) -> dict[str, Any]:
    import psutil

    from companion.adapters.mqtt.bus import MqttBus, MqttSettings
    from companion.adapters.mqtt.payloads import PayloadError, decode_state
    from companion.adapters.mqtt.peers import PeerTable

    proc = psutil.Process()
    table = PeerTable("uav1", timeout_s=60.0, own_sysid=1)
    heard = [0]
    queued = [0]
    ready = asyncio.Event()
    task: asyncio.Task[None]
    if kind == "bus":
        bus = MqttBus(MqttSettings("uav1", host=host, port=port, username="uav1",
                                   password=USERS["uav1"]), clock=time.monotonic,
                      on_state=lambda s, t: (heard.__setitem__(0, heard[0] + 1),
                                             table.on_state(s, t))[1])
        task = asyncio.create_task(bus.run())
        while not bus.connected:
            await asyncio.sleep(0.01)
        ready.set()
    else:
        import aiomqtt

        async def baseline() -> None:
            async with aiomqtt.Client(host, port, username="uav1",
                                      password=USERS["uav1"]) as client:
                await client.subscribe("companion/v1/swarm/+/state")
                ready.set()
                async for m in client.messages:
                    queued[0] = max(queued[0], len(client.messages) + 1)
                    try:
                        table.on_state(decode_state(bytes(m.payload), m.topic.value.split("/")[3]),  # type: ignore[arg-type]
                                       time.monotonic())
                        heard[0] += 1
                    except PayloadError:
                        pass
        task = asyncio.create_task(baseline())
        await ready.wait()
    rss0 = proc.memory_info().rss
    cpu0, t0 = time.process_time(), time.monotonic()
    flooder = await asyncio.create_subprocess_exec(
        sys.executable, "-c", _FLOODER, host, str(port), USERS["uav2"], str(flood))
    peak = rss0
    last_change, last_heard = time.monotonic(), -1
    while True:  # until the flooder is gone and nothing has arrived for 0.5 s
        await asyncio.sleep(0.05)
        peak = max(peak, proc.memory_info().rss)
        progress = heard[0] + (sum(bus.stats.inbound.dropped.values()) if kind == "bus" else 0)
        if progress != last_heard:
            last_heard, last_change = progress, time.monotonic()
        if flooder.returncode is None:
            with __import__("contextlib").suppress(asyncio.TimeoutError):
                await asyncio.wait_for(flooder.wait(), 0.001)
        elif time.monotonic() - last_change > 0.5:
            break
    cpu_s, wall_s = time.process_time() - cpu0, last_change - t0
    rss1 = proc.memory_info().rss
    out: dict[str, Any] = {
        "receiver": kind, "flood": flood, "decoded": heard[0],
        "rss_peak_growth_mb": round((peak - rss0) / 1e6, 1),
        "rss_after_growth_mb": round((rss1 - rss0) / 1e6, 1),
        "cpu_s": round(cpu_s, 2), "drain_wall_s": round(wall_s, 2),
        "queued_max": bus.stats.inbound.queued_max if kind == "bus" else queued[0],
    }
    if kind == "bus":
        out["dropped"] = dict(bus.stats.inbound.dropped)
        out["refusal_lines"] = bus.refusal_lines
    task.cancel()
    with __import__("contextlib").suppress(asyncio.CancelledError):
        await task
    return out


def _one(kind: str, host: str, port: int, flood: int) -> dict[str, Any]:
    out = subprocess.run([sys.executable, "-m", "bench.bench_mqtt_flood", "--one", kind,
                          "--host", host, "--port", str(port), "--flood", str(flood)],
                         capture_output=True, text=True, check=True)
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--flood", type=int, default=FLOOD)
    ap.add_argument("--one", choices=("bus", "baseline"))
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--broker-keeps-all", action="store_true",
                    help="worst case: the broker drops nothing for a slow subscriber")
    args = ap.parse_args(argv if argv is not None else [])
    if args.one:
        print(json.dumps(asyncio.run(_receiver(args.one, args.host, args.port, args.flood))))
        return 0
    from companion.adapters.mqtt.broker import BrokerUnavailableError, MosquittoBroker
    rows = []
    for kind in ("bus", "baseline"):  # a fresh broker each: nothing queued from the last run
        try:
            broker = MosquittoBroker(USERS)
        except BrokerUnavailableError as exc:
            print(f"skipped: {exc}")
            return 0
        if args.broker_keeps_all:  # a broker that queues everything for a slow client
            with broker.config_path.open("a") as conf:
                conf.write("max_queued_messages 0\nmax_queued_bytes 0\n")
        with broker:
            rows.append(_one(kind, broker.host, broker.port, args.flood))
        print(json.dumps(rows[-1]), flush=True)
    bus, base = rows
    print(f"peak RSS growth: bus {bus['rss_peak_growth_mb']} MB, aiomqtt default "
          f"{base['rss_peak_growth_mb']} MB; CPU: bus {bus['cpu_s']} s, default {base['cpu_s']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
