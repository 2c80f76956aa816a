"""Emulator + companion: CPU seconds per simulated second for one aircraft, idle figures.

The single demo's setup (``companion demo``: scenario ``paper-5.3``, ArduPilot,
seed 1, x10 on the emulator's simulated clock, one :class:`TrackingService`
over UDP loopback, all in this process), without its recorder and plot:
``time.process_time()`` over the flight divided by the simulated seconds flown
is what one aircraft costs, emulator and companion together, on one core. The
named baseline, run side by side, is the same emulator for the same simulated
time streaming its telemetry to a socket that only drains it (no companion:
nothing commands it), so the companion's own share shows as the difference and
as a ratio. The swarm target ("the swarm demo at most half a core at x10")
is 0.05 CPU s per simulated s for three aircraft, i.e. ~0.017 per aircraft.
"""

from __future__ import annotations

import asyncio
import socket
import time

from bench.bench_emulator import drain
from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict
from sim_bridge.endpoint import Emulator, EmulatorConfig

SIM_SECONDS = 40.0
SPEEDUP = 10.0
SWARM_TARGET_CPU_PER_AIRCRAFT = 0.05 / 3.0


async def _emulator_alone() -> tuple[float, float]:
    """(CPU s, simulated s): telemetry to a draining socket, no companion."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    port = sink.getsockname()[1]
    cfg = EmulatorConfig(scenario="paper-5.3", personality="ardupilot", speedup=SPEEDUP,
                         seed=1, listen=None, connect=f"udpout://127.0.0.1:{port}")
    async with Emulator(cfg) as emu:
        cpu0, t0 = time.process_time(), emu.clock.now_s()
        while emu.clock.now_s() < t0 + SIM_SECONDS:
            await emu.clock.sleep(0.1)
            drain(sink)
        cpu, sim = time.process_time() - cpu0, emu.clock.now_s() - t0
    sink.close()
    return cpu, sim


async def _with_companion() -> tuple[float, float, int]:
    """(CPU s, simulated s, commands sent): the single demo's flight."""
    cfg = EmulatorConfig(scenario="paper-5.3", personality="ardupilot", speedup=SPEEDUP, seed=1)
    async with Emulator(cfg) as emu:
        host, port = emu.address(1)
        settings = settings_from_dict({
            "vehicle": {"connection": f"udpout://{host}:{port}", "personality": "ardupilot"},
            "engage": {"auto_engage": True}})
        svc = TrackingService(settings, emu.clock)
        cpu0, t0 = time.process_time(), emu.clock.now_s()
        stats = await svc.run(SIM_SECONDS)
        cpu, sim = time.process_time() - cpu0, emu.clock.now_s() - t0
    return cpu, sim, stats.commands_sent


def main() -> int:
    base_cpu, base_sim = asyncio.run(_emulator_alone())
    cpu, sim, sent = asyncio.run(_with_companion())
    base, both = base_cpu / base_sim, cpu / sim
    print(f"one aircraft, paper-5.3, ArduPilot, {SIM_SECONDS:.0f} simulated s at x{SPEEDUP:.0f}")
    print(f"{'variant':44s} {'CPU s/sim s':>12s} {'x baseline':>10s}")
    print(f"{'emulator alone, telemetry drained (baseline)':44s} {base:12.4f} {1.0:10.1f}")
    print(f"{'emulator + companion':44s} {both:12.4f} {both / base:10.1f}")
    print(f"{'companion share (difference)':44s} {both - base:12.4f}")
    print(f"commands sent: {sent}; swarm target per aircraft {SWARM_TARGET_CPU_PER_AIRCRAFT:.4f} "
          f"CPU s/sim s: {'meets' if both <= SWARM_TARGET_CPU_PER_AIRCRAFT else 'misses'} "
          f"({both / SWARM_TARGET_CPU_PER_AIRCRAFT:.1f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
