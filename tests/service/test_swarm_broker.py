"""SwarmLink over a real Mosquitto (password file, ACL) on loopback, with offset clocks."""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable, Iterator

import aiomqtt
import pytest
from swarm_step import coordinate_link

from companion.adapters.mqtt.broker import BrokerUnavailableError, MosquittoBroker
from companion.adapters.mqtt.payloads import DetectionPayload, encode_detection
from companion.core.geometry import GeodeticOrigin
from companion.core.types import Detection, TargetEstimate, VehicleState
from companion.service.settings import settings_from_dict
from companion.service.swarm import SwarmLink
from tests.aio_helpers import running, until

USERS = {"uav1": "pw-1", "uav2": "pw-2", "uav3": "pw-3"}
ORIGIN = GeodeticOrigin(math.radians(47.397742), math.radians(8.545594), 488.0)


@pytest.fixture
def broker() -> Iterator[MosquittoBroker]:
    try:
        b = MosquittoBroker(USERS)
    except BrokerUnavailableError as exc:  # pragma: no cover - make test installs it
        pytest.skip(str(exc))
    with b:
        yield b


def _link(broker: MosquittoBroker, sysid: int, clock: Callable[[], float],
          dets: list[Detection] | None = None) -> SwarmLink:
    uav = f"uav{sysid}"
    s = settings_from_dict({"vehicle": {"sysid": sysid}, "swarm": {
        "enabled": True, "uav_id": uav, "host": broker.host, "port": broker.port,
        "password": USERS[uav], "keepalive_s": 2, "reconnect_max_s": 0.5}})
    return SwarmLink(s, clock, lambda: ORIGIN, lambda _t: (0.0, 0.0),
                     (lambda d, _t: dets.append(d)) if dets is not None else None)


def _vs(t: float, n: float, e: float) -> VehicleState:
    return VehicleState(t, n, e, 1000.0, 0.0, 25.0, 25.0, 0.0, 0.0, 25.0, 0.0, "GUIDED", True)


def _est(t: float) -> TargetEstimate:
    import numpy as np
    return TargetEstimate(t, np.array([200.0, 200.0, math.pi / 2, 8.0]),
                          np.diag([9.0, 9.0, 0.01, 0.25]))


async def _publish_for(links: list[tuple[SwarmLink, Callable[[], float], float]],
                       duration_s: float) -> None:
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        for link, clock, east in links:
            t = clock()
            link.after_tick(t, _vs(t, 0.0, east), _est(t), _est(t), True)
        await asyncio.sleep(0.05)


def test_peers_see_each_other_on_their_own_clocks(broker: MosquittoBroker) -> None:
    """Clocks 5000 s apart: each maps the other's stamps to within the network latency."""
    async def main() -> None:
        def clock_a() -> float:
            return time.monotonic()

        def clock_b() -> float:
            return time.monotonic() + 5000.0

        a, b = _link(broker, 1, clock_a), _link(broker, 2, clock_b)
        async with running(a, b):
            await until(lambda: a.connected and b.connected)
            await _publish_for([(a, clock_a, 0.0), (b, clock_b, 400.0)], 1.5)
            (ra,) = a.reports(clock_a())
            (rb,) = b.reports(clock_b())
            assert (ra.uav_id, rb.uav_id) == (2, 1)
            off_ab = a.peers.offset_s("uav2")
            assert off_ab is not None and -5000.0 <= off_ab < -5000.0 + 0.2
            assert 0.0 <= clock_a() - ra.t_s < 0.5 and 0.0 <= clock_b() - rb.t_s < 0.5
            assert ra.east_m == pytest.approx(400.0, abs=0.01)
            (pe,) = a.peer_estimates(clock_a())
            assert 0.0 <= clock_a() - pe.t_s < 0.5  # B's estimate stamp, on A's clock
            fused = a.guidance_estimate(clock_a(), _est(clock_a()))
            assert fused.covariance[0, 0] <= 9.0 + 1e-9
    asyncio.run(main())


def test_perception_detections_arrive_and_bad_payloads_are_refused_and_counted(
        broker: MosquittoBroker) -> None:
    async def main() -> None:
        dets: list[Detection] = []
        a = _link(broker, 1, time.monotonic, dets)
        async with running(a):
            await until(lambda: a.connected)
            # The perception pipeline on uav1's companion, with uav1's credentials.
            async with aiomqtt.Client(broker.host, broker.port, username="uav1",
                                      password=USERS["uav1"]) as cam:
                for k in range(3):
                    det = DetectionPayload("uav1", 1.7e9 + 0.1 * k, 1, 150.0, 120.0 + k, 1000.0,
                                           (5.0, 15.0, 1.0))
                    await cam.publish("companion/v1/swarm/uav1/detections",
                                      encode_detection(det), qos=1)
            async with aiomqtt.Client(broker.host, broker.port, username="uav3",
                                      password=USERS["uav3"]) as rogue:
                good = json.loads(encode_detection(DetectionPayload(
                    "uav3", 1.0, 1, 1.0, 1.0, 1.0, (1.0, 1.0, 1.0))))
                # Unauthorised: uav3 writing into uav1's topics is dropped by the ACL.
                await rogue.publish("companion/v1/swarm/uav1/detections",
                                    encode_detection(DetectionPayload(
                                        "uav1", 1.7e9 + 5, 1, 1e5, 0.0, 0.0, (1.0, 1.0, 1.0))),
                                    qos=1)
                # Malformed on its own topics: refused by the payload checks, counted.
                await rogue.publish("companion/v1/swarm/uav3/state", b"\xff\xfe", qos=1)
                await rogue.publish("companion/v1/swarm/uav3/state",
                                    json.dumps({**good, "schema": "companion.peer_state",
                                                "version": 2}).encode(), qos=1)
                await rogue.publish("companion/v1/swarm/uav3/detections",
                                    json.dumps({**good, "x_m": math.nan}).encode(), qos=1)
                await rogue.publish("companion/v1/swarm/uav3/state", b"[1, 2]", qos=1)
            await until(lambda: sum(a.bus.stats.rejected.values()) >= 4)
            await asyncio.sleep(0.3)
            assert a.connected  # nothing a peer sends takes the link down
        assert [round(d.range_m, 3) for d in dets] == [
            round(math.hypot(150.0, 120.0 + k), 3) for k in range(3)]
        assert all(d.bearing_rad == pytest.approx(math.atan2(120.0 + k, 150.0))
                   for k, d in enumerate(dets))
        assert dict(a.bus.stats.rejected) == {"bad_json": 2, "unsupported_version": 1,
                                              "non_finite": 1}
        assert a.stats.detections_in == 3 and a.stats.detections_rejected == {}
    asyncio.run(main())


def test_broker_down_each_companion_alone_then_reconnects(broker: MosquittoBroker) -> None:
    async def main() -> None:
        a, b = _link(broker, 1, time.monotonic), _link(broker, 2, time.monotonic)
        async with running(a, b):
            await until(lambda: a.connected and b.connected)
            await _publish_for([(a, time.monotonic, 0.0), (b, time.monotonic, 400.0)], 0.5)
            vs, est = _vs(time.monotonic(), 0.0, 0.0), _est(time.monotonic())
            assert coordinate_link(a, time.monotonic(), vs, est, 10.0).alive == 2
            broker.kill()
            await until(lambda: not a.connected and not b.connected)
            await _publish_for([(a, time.monotonic, 0.0), (b, time.monotonic, 400.0)], 3.2)
            # Past the peer timeout (3 s): alone, on its own orbit.
            out = coordinate_link(a, time.monotonic(), _vs(time.monotonic(), 0.0, 0.0),
                               _est(time.monotonic()), 10.0)
            assert out.alive == 1 and out.extra_accel_m_s2 == 0.0 and out.avoid_weight == 0.0
            broker.start()
            await until(lambda: a.connected and b.connected, timeout_s=15.0)
            await _publish_for([(a, time.monotonic, 0.0), (b, time.monotonic, 400.0)], 0.5)
            assert coordinate_link(a, time.monotonic(), _vs(time.monotonic(), 0.0, 0.0),
                                _est(time.monotonic()), 10.0).alive == 2
            assert a.bus.stats.connects >= 2
    asyncio.run(main())


def test_a_crashed_companion_is_dropped_on_its_last_will(broker: MosquittoBroker) -> None:
    """Connection cut without DISCONNECT (a crash): the broker's last will drops it at once."""
    async def main() -> None:
        a, b = _link(broker, 1, time.monotonic), _link(broker, 2, time.monotonic)
        task_b = asyncio.create_task(b.run())
        async with running(a):
            await until(lambda: a.connected and b.connected)
            await _publish_for([(a, time.monotonic, 0.0), (b, time.monotonic, 400.0)], 0.5)
            assert [r.uav_id for r in a.reports(time.monotonic())] == [2]
            t_crash = time.monotonic()
            b.bus.abort()
            await asyncio.wait_for(task_b, 5.0)  # it stops by itself, and says no goodbye
            assert b.bus.stopped and not b.connected
            # Well before the 3 s peer timeout and the 3 s keep-alive expiry.
            await until(lambda: not a.reports(time.monotonic()), timeout_s=2.0)
            assert time.monotonic() - t_crash < 1.5
        log = (broker.workdir / "mosquitto.log").read_text()
        assert "companion-swarm-uav2 closed its connection" in log  # not "disconnected."
        assert "companion-swarm-uav2 disconnected." not in log
    asyncio.run(main())
