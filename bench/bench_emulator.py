"""Emulator cost: CPU seconds per simulated second for N vehicles at default telemetry rates.

Target: 20 vehicles in real time on one core, i.e. < 1.0 CPU s per
simulated s; the per-vehicle column is that divided by the 20 (what one
aircraft of a swarm demo costs the emulator). The emulator runs in lockstep (as fast as it can), so
``time.process_time()`` over the run divided by the simulated time is its cost
on one core. Telemetry goes out over real UDP (udpout) to a loopback socket
that the bench drains; the ``guided`` variant also feeds every vehicle a
20 Hz SET_ATTITUDE_TARGET stream, as the companion does. The named baseline
is the physics alone (no MAVLink), run side by side, so the MAVLink share of
the cost shows as a ratio.
"""

from __future__ import annotations

import asyncio
import math
import socket
import time

from sim_bridge.autopilot.core import euler_to_quaternion
from sim_bridge.endpoint import Emulator, EmulatorConfig
from tracking_dialect import mavlink

SIM_SECONDS = 30.0
VEHICLES = 20


def drain(sock: socket.socket) -> int:
    """Read every datagram waiting on a non-blocking socket; how many there were."""
    n = 0
    while True:
        try:
            sock.recv(65536)
            n += 1
        except BlockingIOError:
            return n


async def _run(vehicles: int, guided: bool, mavlink_on: bool) -> tuple[float, float, int, int]:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    port = sink.getsockname()[1]
    config = EmulatorConfig(vehicles=vehicles, lockstep=True, listen="udpin://127.0.0.1:0",
                            connect=f"udpout://127.0.0.1:{port}", connect_same_port=True)
    received = 0
    async with Emulator(config) as emu:
        if not mavlink_on:
            for h in emu.vehicles.values():
                for link in h.links:
                    link.close()
                h.links.clear()
        feeder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        feeder.setblocking(False)
        mav = mavlink.MAVLink(None, 255, 191)
        frames = {}
        for sysid, h in emu.vehicles.items():
            if guided:
                h.set_mode("GUIDED")
            q = euler_to_quaternion(math.radians(10.0), 0.0, 0.0)
            frames[sysid] = mav.set_attitude_target_encode(0, sysid, 1, 198, q, 0, 0, 0, 0.5)
        addrs = {s: emu.address(s) for s in emu.vehicles} if mavlink_on else {}
        cpu0, wall0 = time.process_time(), time.perf_counter()
        t = 0.0
        while t < SIM_SECONDS - 1e-9:
            if guided and mavlink_on:
                for sysid, msg in frames.items():
                    feeder.sendto(msg.pack(mav), addrs[sysid])
            await emu.advance(0.05)
            t += 0.05
            received += drain(sink)
        cpu = time.process_time() - cpu0
        wall = time.perf_counter() - wall0
        used = sum(emu.stats.set_attitude_target_used.values())
        feeder.close()
    sink.close()
    return cpu / SIM_SECONDS, wall / SIM_SECONDS, received, used


def main() -> int:
    rows = []
    for name, guided, on in (("physics only (baseline)", False, False),
                             ("telemetry, LOITER", False, True),
                             ("telemetry + 20 Hz roll targets, GUIDED", True, True)):
        cpu, wall, rx, used = asyncio.run(_run(VEHICLES, guided, on))
        rows.append((name, cpu, wall, rx, used))
    base = rows[0][1]
    print(f"{VEHICLES} vehicles, {SIM_SECONDS:.0f} simulated s, lockstep, default rates")
    print(f"{'variant':42s} {'CPU s/sim s':>12s} {'per vehicle':>12s} {'wall s/sim s':>13s} "
          f"{'x baseline':>10s} {'datagrams out':>14s} {'targets used':>12s}")
    for name, cpu, wall, rx, used in rows:
        print(f"{name:42s} {cpu:12.3f} {cpu / VEHICLES:12.4f} {wall:13.3f} {cpu / base:10.1f} "
              f"{rx:14d} {used:12d}")
    worst = max(r[1] for r in rows)
    verdict = "meets" if worst < 1.0 else "MISSES"
    print(f"worst {worst:.3f} CPU s per simulated s: {verdict} the real-time-on-one-core target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
