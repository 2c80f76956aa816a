"""MAVSDK (4.x, the in-process binding) accepts the emulator as a vehicle.

MAVSDK runs its own threads and wall-clock timeouts (heartbeat ~3 s), so these
tests run at speedup 2: fast, but with heartbeats well inside MAVSDK's window.
Telemetry is matched against the truth log by simulated arrival time.
"""

from __future__ import annotations

import asyncio
import itertools
import math
from pathlib import Path
from typing import Any

import pytest

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.offboard import Attitude  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

from sim_bridge.endpoint import Emulator, EmulatorConfig  # noqa: E402
from sim_bridge.truth import read_truth  # noqa: E402


async def _connect(emu: Emulator) -> tuple[Any, Any]:
    _host, port = emu.address(1)
    cfg = mavsdk_asyncio.Configuration.create_with_component_type(
        mavsdk_asyncio.ComponentType.GROUND_STATION)
    m = mavsdk_asyncio.Mavsdk(cfg)
    await m.add_any_connection(f"udpout://127.0.0.1:{port}")
    system = await m.first_autopilot(timeout_s=10.0)
    assert system is not None, "MAVSDK found no autopilot"
    return m, system


async def _collect(gen: Any, emu: Emulator, n: int) -> list[tuple[float, Any]]:
    out = []
    async for item in gen:
        out.append((emu.clock.now_s(), item))
        if len(out) >= n:
            break
    await gen.aclose()
    return out


def _distance_to_recent_track_m(states: list[dict[str, Any]], t_s: float, lat_deg: float,
                                lon_deg: float) -> tuple[float, dict[str, Any]]:
    """Metres from (lat, lon) to vehicle 1's true track over ``[t_s - 1, t_s]``, and the
    truth record nearest to it."""
    recent = [s["vehicles"][0] for s in states if t_s - 1.0 <= s["t_s"] <= t_s + 1e-9]
    assert len(recent) >= 2, t_s
    m_per_deg_lat = 111_200.0
    m_per_deg_lon = m_per_deg_lat * math.cos(math.radians(lat_deg))

    def ne(v: dict[str, Any]) -> tuple[float, float]:
        return ((v["lat_deg"] - lat_deg) * m_per_deg_lat, (v["lon_deg"] - lon_deg) * m_per_deg_lon)

    best, nearest = math.inf, recent[-1]
    for a, b in itertools.pairwise(recent):
        (an, ae), (bn, be) = ne(a), ne(b)
        dn, de = bn - an, be - ae
        seg2 = dn * dn + de * de
        u = min(max(-(an * dn + ae * de) / seg2, 0.0), 1.0) if seg2 > 0.0 else 0.0
        d = math.hypot(an + u * dn, ae + u * de)
        if d < best:
            best, nearest = d, (a if u < 0.5 else b)
    return best, nearest


def test_mavsdk_finds_the_autopilot_and_reads_position_and_attitude(tmp_path: Path) -> None:
    truth_path = tmp_path / "truth.jsonl"

    async def main() -> tuple[list[tuple[float, Any]], list[tuple[float, Any]], Any]:
        config = EmulatorConfig(speedup=2.0, truth_path=str(truth_path), truth_rate_hz=50.0)
        async with Emulator(config) as emu:
            m, system = await _connect(emu)
            try:
                assert await system.get_system_id() == 1
                # The sensor's heartbeat may come a moment after the autopilot's.
                for _ in range(50):
                    if {1, 100} <= set(await system.component_ids()):
                        break
                    await emu.run_for(0.1)
                assert {1, 100} <= set(await system.component_ids())
                tel = TelemetryAsync(system)
                positions = await _collect(tel.subscribe_position(), emu, 20)
                attitudes = await _collect(tel.subscribe_attitude_euler(), emu, 20)
                modes = await _collect(tel.subscribe_flight_mode(), emu, 1)
                home = await _collect(tel.subscribe_home(), emu, 1)
                assert abs(home[0][1].latitude_deg - emu.scenario.origin.lat_deg) < 1e-6
            finally:
                m.destroy()
        return positions, attitudes, modes[0][1]

    positions, attitudes, mode = asyncio.run(main())
    assert mode == FlightMode.HOLD  # what MAVSDK calls ArduPlane's LOITER
    states = [r for r in read_truth(truth_path) if r["kind"] == "state"]
    for t, pos in positions:
        # MAVSDK hands a position over from its own thread a moment after the emulator
        # sent it (at x2, 10 ms late is 0.5 m of flight): it must lie on the true track
        # flown in the last simulated second, to the wire's 1e-7 deg resolution.
        gap_m, v = _distance_to_recent_track_m(states, t, pos.latitude_deg, pos.longitude_deg)
        assert gap_m < 0.1, (t, gap_m)
        assert abs(pos.relative_altitude_m - v["alt_m"]) < 0.1
    for t, att in attitudes:
        # As for positions: the attitude of some instant of the last simulated second.
        recent = [s["vehicles"][0] for s in states if t - 1.0 <= s["t_s"] <= t + 1e-9]
        err = min(math.hypot(att.roll_deg - math.degrees(v["roll_rad"]),
                             math.remainder(att.yaw_deg - math.degrees(v["heading_rad"]), 360.0))
                  for v in recent)
        assert err < 0.5, (t, err)


def test_mavsdk_offboard_attitude_against_the_px4_personality() -> None:
    async def main() -> tuple[str, float]:
        async with Emulator(EmulatorConfig(personality="px4", speedup=2.0)) as emu:
            m, system = await _connect(emu)
            try:
                off = OffboardAsync(system)
                await off.set_attitude(Attitude(-15.0, 0.0, 0.0, 0.6))
                await emu.run_for(0.5)  # MAVSDK streams the set-point before the switch
                await off.start()
                await emu.run_for(4.0)
                mode = emu.vehicles[1].mode_name
                bank = math.degrees(emu.vehicles[1].state.bank_rad)
                await off.stop()
            finally:
                m.destroy()
        return mode, bank

    mode, bank = asyncio.run(main())
    assert mode == "OFFBOARD"
    assert abs(bank + 15.0) < 1.0


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_mavsdk_param_plugin_reads_and_writes_both_encodings(personality: str) -> None:
    from mavsdk.asyncio.plugins.param import ParamAsync

    async def main() -> None:
        async with Emulator(EmulatorConfig(personality=personality, speedup=2.0)) as emu:  # type: ignore[arg-type]
            m, system = await _connect(emu)
            try:
                p = ParamAsync(system)
                v = emu.vehicles[1]
                if personality == "ardupilot":  # C-cast floats
                    assert await p.get_param_float("ROLL_LIMIT_DEG") == 45.0
                    assert await p.get_param_int("WP_LOITER_RAD") == 80
                    await p.set_param_float("GUIDED_TIMEOUT", 2.0)
                    assert v.params["GUIDED_TIMEOUT"] == 2.0
                else:  # PX4's byte-wise integers
                    assert await p.get_param_float("FW_R_LIM") == 50.0
                    assert await p.get_param_int("COM_OBL_RC_ACT") == 0
                    await p.set_param_int("COM_OBL_RC_ACT", 3)
                    assert v.params["COM_OBL_RC_ACT"] == 3
                allp = await p.get_all_params()
                assert len(allp.int_params) + len(allp.float_params) == len(v.params)
            finally:
                m.destroy()

    asyncio.run(main())
