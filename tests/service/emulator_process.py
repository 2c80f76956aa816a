"""The emulator in a process of its own, for tests of a real daemon: a pilot and counts.

``python emulator_process.py PORT`` runs sim_bridge's paper-5.3 scenario
(ArduPlane, starting in its own LOITER, real time) listening on
``udpin://127.0.0.1:PORT``. It reads commands on stdin, one a line:
``pilot MODE`` is the pilot's RC mode switch. It writes events on stdout, one
a line and flushed: ``ready``, ``mode NAME`` on every mode change the
autopilot makes, and ``mode_request TYPE SYSID COMPID CUSTOM_MODE`` for every
DO_SET_MODE (COMMAND_LONG) or SET_MODE that reaches the autopilot, whoever
sent it. Stdin closed: the process ends.
"""

from __future__ import annotations

import asyncio
import sys
import threading
from typing import Any

from sim_bridge.endpoint import Emulator, EmulatorConfig
from tracking_dialect import mavlink


def _say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


async def main(port: int) -> None:
    loop = asyncio.get_running_loop()
    commands: asyncio.Queue[str] = asyncio.Queue()

    def read_stdin() -> None:
        for line in sys.stdin:
            loop.call_soon_threadsafe(commands.put_nowait, line.strip())
        loop.call_soon_threadsafe(commands.put_nowait, "")

    cfg = EmulatorConfig(scenario="paper-5.3", personality="ardupilot", speedup=1.0, seed=3,
                         listen=f"udpin://127.0.0.1:{port}")
    async with Emulator(cfg) as emu:
        vehicle = emu.vehicles[1]
        handle = vehicle.sim.handle

        def counted(msg: Any, t_s: float) -> Any:
            mtype = msg.get_type()
            if mtype == "SET_MODE" or (mtype == "COMMAND_LONG"
                                       and msg.command == mavlink.MAV_CMD_DO_SET_MODE):
                custom = msg.custom_mode if mtype == "SET_MODE" else msg.param2
                _say(f"mode_request {mtype} {msg.get_srcSystem()} {msg.get_srcComponent()} "
                     f"{int(custom)}")
            return handle(msg, t_s)

        vehicle.sim.handle = counted
        threading.Thread(target=read_stdin, daemon=True).start()
        mode = vehicle.mode_name
        _say("ready")
        _say(f"mode {mode}")
        while True:
            try:
                command = await asyncio.wait_for(commands.get(), 0.05)
            except TimeoutError:
                command = None
            if command == "":
                break
            if command is not None and command.startswith("pilot "):
                vehicle.set_mode(command.split()[1])
            if vehicle.mode_name != mode:
                mode = vehicle.mode_name
                _say(f"mode {mode}")


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1])))
