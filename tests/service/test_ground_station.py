"""What a ground station on the autopilot's other link sees of the service.

The emulator routes between a vehicle's links as the autopilots route between
their MAVLink channels (``sim-bridge --gcs``): the companion's heartbeat and its
STATUSTEXT reach a ground station on the GCS link, and what is addressed to the
autopilot stays there. The stations are the real ones: MAVSDK (its telemetry
plugin's status texts) and a pymavlink connection, as MAVProxy opens one.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

import pytest
from pymavlink import mavutil

from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict
from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.transport import LinkSpec

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.telemetry import StatusTextType  # noqa: E402

SPEEDUP = 8.0  # MAVSDK keeps wall-clock timeouts of its own


def _service(emu: Emulator) -> TrackingService:
    host, port = emu.address(1)  # the first link: the companion's
    return TrackingService(settings_from_dict({
        "vehicle": {"connection": f"udpout://{host}:{port}"},
        "engage": {"auto_engage": True}}), emu.clock)


def _gcs_port(emu: Emulator) -> int:
    return int(emu.vehicles[1].links[1].local_address[1])


def test_mavsdk_on_the_gcs_link_sees_the_service_statustext() -> None:
    async def main() -> list[Any]:
        cfg = EmulatorConfig(scenario="paper-5.3", speedup=SPEEDUP,
                             gcs="tcpin://127.0.0.1:0")
        async with Emulator(cfg) as emu:
            m = mavsdk_asyncio.Mavsdk(mavsdk_asyncio.Configuration.create_with_component_type(
                mavsdk_asyncio.ComponentType.GROUND_STATION))
            try:
                await m.add_any_connection(f"tcpout://127.0.0.1:{_gcs_port(emu)}")
                system = await m.first_autopilot(timeout_s=10.0)
                assert system is not None, "MAVSDK found no autopilot on the GCS link"
                texts: list[Any] = []

                async def collect() -> None:
                    async for st in TelemetryAsync(system).subscribe_status_text():
                        texts.append(st)

                reader = asyncio.create_task(collect())
                svc = _service(emu)
                await svc.run(40.0)
                await emu.clock.sleep(1.0)  # the last texts through both links
                reader.cancel()
                return texts
            finally:
                m.destroy()

    texts = asyncio.run(main())
    got = [(StatusTextType(t.type), t.text) for t in texts]
    # The service engaged and said so, at its severity
    # (docs/mavlink.md, "Operator messages: `STATUSTEXT`").
    assert any(text.startswith("TRK: tracking, orbit R 200 m") and kind is StatusTextType.NOTICE
               for kind, text in got), got


def test_routing_forwards_the_companion_and_keeps_what_is_for_the_autopilot() -> None:
    async def main() -> tuple[dict[str, set[int]], int, int]:
        cfg = EmulatorConfig(scenario="paper-5.3", speedup=20.0, gcs="tcpin://127.0.0.1:0")
        async with Emulator(cfg) as emu:
            gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{_gcs_port(emu)}",
                                             source_system=255, source_component=190)
            try:
                svc = _service(emu)
                await svc.run(20.0)
                seen: dict[str, set[int]] = {}
                end = time.monotonic() + 2.0
                while time.monotonic() < end:
                    msg = gcs.recv_match(blocking=True, timeout=0.1)
                    if msg is None:
                        await asyncio.sleep(0.01)
                        continue
                    if msg.get_srcSystem() == 1:
                        seen.setdefault(msg.get_type(), set()).add(msg.get_srcComponent())
                used = emu.stats.set_attitude_target_used[1]
                return seen, used, svc.stats.commands_sent
            finally:
                gcs.close()

    seen, used, sent = asyncio.run(main())
    assert 191 in seen.get("HEARTBEAT", set()), seen  # MAV_COMP_ID_ONBOARD_COMPUTER
    assert 191 in seen.get("STATUSTEXT", set()), seen
    assert 1 in seen.get("HEARTBEAT", set())  # and the autopilot's own
    # The attitude targets are for the autopilot: flown, not forwarded to the station.
    assert sent > 100 and used > 100
    assert "SET_ATTITUDE_TARGET" not in seen, seen


def test_a_gcs_link_parses_each_form_and_offsets_per_vehicle() -> None:
    for url in ("tcpin://0.0.0.0:5760", "udpin://0.0.0.0:14560", "udpout://10.0.0.9:14550"):
        EmulatorConfig(gcs=url)
        assert LinkSpec.parse(url).with_offset(2).port == LinkSpec.parse(url).port + 2
    with pytest.raises(ValueError, match=r"tcpout://127\.0\.0\.1:5760"):
        EmulatorConfig(gcs="tcp:127.0.0.1:5760")
