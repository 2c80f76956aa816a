"""What a swarm link refuses: peers claiming our identity, too many peers, bad input.

The counters are ``SwarmLink.refused`` (the bus's own ``Counter``, by reason);
the service's object path is ``TrackingService.swarm.refused``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import time
from collections.abc import Callable, Iterator

import aiomqtt
import pytest

from companion.adapters.mqtt.broker import BrokerUnavailableError, MosquittoBroker
from companion.adapters.mqtt.payloads import PeerState, encode_state, encode_status
from companion.core.geometry import GeodeticOrigin
from companion.service.settings import settings_from_dict
from companion.service.swarm import SwarmLink
from tests.aio_helpers import running, until

USERS = {"uav1": "pw-1", "uav2": "pw-2", "uav3": "pw-3"}
ORIGIN = GeodeticOrigin(math.radians(47.397742), math.radians(8.545594), 488.0)
PREFIX = "companion/v1/swarm"


@pytest.fixture
def broker() -> Iterator[MosquittoBroker]:
    try:
        b = MosquittoBroker(USERS)
    except BrokerUnavailableError as exc:  # pragma: no cover - make test installs it
        pytest.skip(str(exc))
    with b:
        yield b


def _link(clock: Callable[[], float], broker: MosquittoBroker | None = None,
          **swarm: object) -> SwarmLink:
    s = settings_from_dict({"vehicle": {"sysid": 1}, "swarm": {
        "enabled": True, "uav_id": "uav1", "password": USERS["uav1"], "keepalive_s": 2,
        "reconnect_max_s": 0.5,
        **({"host": broker.host, "port": broker.port} if broker else {}), **swarm}})
    return SwarmLink(s, clock, lambda: ORIGIN)


def _state(uav: str, sysid: int, seq: int = 1) -> bytes:
    return encode_state(PeerState(uav, sysid, seq, 100.0 + seq, 0.5, 0.125, 200.0, 47.4, 8.5,
                                  500.0, 25.0, 25.0, False, True, None))


def test_peers_claiming_our_identity_and_one_too_many_are_refused_and_counted(
        broker: MosquittoBroker, caplog: pytest.LogCaptureFixture) -> None:
    async def main() -> SwarmLink:
        link = _link(time.monotonic, broker, max_peers=1)
        async with running(link):
            await until(lambda: link.connected)
            async with aiomqtt.Client(broker.host, broker.port, username="uav2",
                                      password=USERS["uav2"]) as uav2, \
                    aiomqtt.Client(broker.host, broker.port, username="uav3",
                                   password=USERS["uav3"]) as uav3, \
                    aiomqtt.Client(broker.host, broker.port, username="uav1",
                                   password=USERS["uav1"]) as leaked:
                topic2 = f"{PREFIX}/uav2/state"
                await uav2.publish(topic2, _state("uav1", 1), qos=1)  # our uav_id
                await uav2.publish(topic2, _state("uav2", 1), qos=1)  # our sysid
                await uav2.publish(f"{PREFIX}/uav2/status", encode_status("uav1", False), qos=1)
                await uav2.publish(topic2, _state("uav3", 3), qos=1)  # another's id
                # Our credentials elsewhere: a state on our topic that we never sent.
                await leaked.publish(f"{PREFIX}/uav1/state", _state("uav1", 1), qos=1)
                await uav2.publish(topic2, _state("uav2", 2), qos=1)  # genuine: the one peer
                await until(lambda: [r.uav_id for r in link.reports(time.monotonic())] == [2])
                await uav3.publish(f"{PREFIX}/uav3/state", _state("uav3", 3), qos=1)  # one more
                await until(lambda: sum(link.refused.values()) >= 6)
                await asyncio.sleep(0.2)
            assert link.connected
            assert [r.uav_id for r in link.reports(time.monotonic())] == [2]
        return link

    with caplog.at_level(logging.WARNING, logger="companion.mqtt"):
        link = asyncio.run(main())
    assert link.refused is link.bus.refused
    assert dict(link.refused) == {"own_identity": 4, "id_mismatch": 1, "too_many_peers": 1}
    assert link.peers.known() == 1
    lines = [r.getMessage() for r in caplog.records if "event=refused" in r.getMessage()]
    assert len(lines) == 3  # one per reason within the interval, four refusals in all
    assert all("uav=uav1 " in line for line in lines)


def test_refusal_warnings_follow_the_service_clock() -> None:
    """Simulated time: 100 malformed payloads a second for 30 s give three WARNING lines."""
    t = [0.0]
    link = _link(lambda: t[0])
    bad = json.dumps({"schema": "companion.peer_state", "version": 1}).encode()
    for k in range(3000):
        t[0] = 0.01 * k
        link.bus._dispatch(f"{PREFIX}/uav2/state", bad)
    assert link.refused == {"bad_payload": 3000}
    assert link.bus.refusal_lines == 3
    assert link.bus.stats.rejected == {"bad_type": 3000}  # the payload check's own reason


class _SimClock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def now_s(self) -> float:
        return self.t_s


def test_swarm_refusals_reach_the_pilot_and_the_record_beside_the_others() -> None:
    """The bus's refusals are the service's too: in ``refusals()``, warned of and counted."""
    from companion.service.loop import TrackingService

    clock = _SimClock()
    service = TrackingService(settings_from_dict({"status": {"rate_hz": 0.0}, "swarm": {
        "enabled": True, "uav_id": "uav1", "password": USERS["uav1"]}}), clock)
    assert service.swarm is not None
    bad = json.dumps({"schema": "companion.peer_state", "version": 1}).encode()
    for k in range(50):
        clock.t_s = 0.1 * k
        service.swarm.bus._dispatch(f"{PREFIX}/uav2/state", bad)
    assert service.refusals()["mqtt_bad_payload"] == 50
    warnings = service.health.close_window(10.0, service.refusals())
    assert [w.text for w in warnings] == ["TRK: refused 50 mqtt_bad_payload"]
    assert service.health.counters.refused == {"mqtt_bad_payload": 50}
