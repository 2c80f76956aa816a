"""pymavlink's mavutil (what MAVProxy is built on) as the client, in a thread beside the emulator.

mavutil blocks, so it runs in a worker thread while the emulator runs on the
event loop at speedup 10; its wall-clock timeouts are generous.
"""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
from pymavlink import mavutil

from sim_bridge.endpoint import Emulator, EmulatorConfig


def _session(port: int, personality: str) -> dict[str, Any]:
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 4)
        hb = conn.wait_heartbeat(timeout=5)
        assert hb is not None
        out: dict[str, Any] = {"mode_at_start": conn.flightmode}
        conn.param_fetch_all()
        count = None
        for _ in range(400):
            m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
            if m is not None:
                count = m.param_count
            if count is not None and len(conn.params) >= count:
                break
        out["params"] = dict(conn.params)
        out["param_count"] = count
        target = "GUIDED" if personality == "ardupilot" else "POSCTL"
        if personality == "px4":
            # mavutil.set_mode picks the dialect from the last HEARTBEAT of the system,
            # which may be the sensor component's (autopilot INVALID), as it would be with a
            # real camera on a PX4: call the PX4 form directly.
            conn.set_mode_px4(target, 0, 0)
        else:
            conn.set_mode(target)  # by name, as MAVProxy does
        for _ in range(200):
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.05)
            if m is not None and m.get_srcComponent() == 1 and conn.flightmode == target:
                break
        out["mode_after"] = conn.flightmode
        return out
    finally:
        conn.close()


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_mavutil_names_modes_fetches_params_and_sets_a_mode(personality: str) -> None:
    async def main() -> dict[str, Any]:
        cfg = EmulatorConfig(personality=personality, speedup=10.0)  # type: ignore[arg-type]
        async with Emulator(cfg) as emu:
            _, port = emu.address(1)
            result = await asyncio.to_thread(_session, port, personality)
            result["n_params"] = len(emu.vehicles[1].params)
            result["mode_emulator"] = emu.vehicles[1].mode_name
            return result

    r = asyncio.run(main())
    assert r["mode_at_start"] == "LOITER"
    assert r["param_count"] == r["n_params"] == len(r["params"])
    roll = "ROLL_LIMIT_DEG" if personality == "ardupilot" else "FW_R_LIM"
    assert r["params"][roll] == (45.0 if personality == "ardupilot" else 50.0)
    expected = "GUIDED" if personality == "ardupilot" else "POSCTL"
    assert r["mode_after"] == r["mode_emulator"] == expected
