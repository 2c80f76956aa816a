"""The same bounds on a busy computer: two busy-loop processes load both cores meanwhile.

A companion computer runs a video pipeline and a detector beside this service.
This module starts one busy-loop process per core before its tests and ends them
after, then flies the single-UAV end-to-end case (paper-5.3 over UDP against the
emulator) and the swarm's broker-restart case (three companions, Mosquitto
killed at 85 s and back at 110 s) with the bounds they have on an idle machine.
The simulated clock slows when the process falls behind (sim_bridge.clock), so
the figures do not depend on how much CPU is left, only the wall time does.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator

import pytest
from test_e2e_emulator import FLIGHT_S, Flight, check_paper_flight, offline_settled
from test_swarm_e2e import fly_broker_restart_and_check

from companion.adapters.mqtt.broker import MosquittoBroker

BUSY = "while True: pass"


@pytest.fixture(scope="module")
def busy_cores() -> Iterator[int]:
    """One busy loop per core (at least two), for as long as the module's tests run."""
    n = max(2, os.cpu_count() or 2)
    procs = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(n)]
    try:
        yield n
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


async def test_single_uav_over_udp_holds_the_orbit_with_both_cores_busy(
        busy_cores: int) -> None:
    offline = offline_settled()  # before the flight: its CPU is not the flight's
    flight = Flight("ardupilot")
    svc, _ = await flight.fly(FLIGHT_S)
    h = svc.stats.health
    print(f"\nunder load ({busy_cores} busy loops): detections late {h.late}, stale "
          f"{h.stale}, dropped {h.dropped} of {h.detections}; ticks late {h.ticks_late} of "
          f"{h.ticks}, longest gap {h.max_tick_gap_s:.2f} s")
    check_paper_flight(flight, svc, offline, "ardupilot")


def test_swarm_broker_restart_with_both_cores_busy(busy_cores: int,
                                                   demo_broker: MosquittoBroker) -> None:
    fly_broker_restart_and_check(demo_broker, f"broker, {busy_cores} busy loops")
