"""MAVSDK (4.x) flies the emulator: its mission plugin uploads and starts a mission in AUTO
on both personalities, and its action plugin's do_orbit orbits on PX4.

MAVSDK keeps wall-clock timeouts of its own, so these run at a moderate speedup
(8): fast flights, with replies well inside MAVSDK's retry windows.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync  # noqa: E402
from mavsdk.plugins.action import OrbitYawBehavior  # noqa: E402
from mavsdk.plugins.mission import MissionItem, MissionPlan  # noqa: E402
from test_mavsdk import _connect  # noqa: E402  (MAVSDK as a ground station on vehicle 1)

from sim_bridge.endpoint import Emulator, EmulatorConfig  # noqa: E402

SPEEDUP = 8.0


def _item(lat_deg: float, lon_deg: float, alt_m: float) -> Any:
    nan = math.nan
    return MissionItem(lat_deg, lon_deg, alt_m, nan, True, nan, nan,
                       MissionItem.CameraAction.NONE, nan, nan, nan, nan, nan,
                       MissionItem.VehicleAction.NONE)


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_mavsdk_uploads_a_mission_and_flies_it_in_auto(personality: str) -> None:
    async def main() -> tuple[list[str], list[Any]]:
        config = EmulatorConfig(personality=personality, speedup=SPEEDUP)  # type: ignore[arg-type]
        async with Emulator(config) as emu:
            m, system = await _connect(emu)
            try:
                v = emu.vehicles[1]
                o = v.sim.origin
                st = v.state
                points = [(st.north_m + 400.0, st.east_m), (st.north_m + 400.0, st.east_m + 400.0)]
                # MAVSDK sends the plan as it is: ArduPilot takes item 0 as the home slot
                # (never flown), so ArduPilot users put a placeholder first.
                items = [_item(o.lat_deg, o.lon_deg, 0.0)] if personality == "ardupilot" else []
                for n, e in points:
                    lat, lon, _ = o.to_geodetic(n, e, 0.0)
                    items.append(_item(lat, lon, 100.0))
                mission = MissionAsync(system)
                await mission.upload_mission(MissionPlan(items))
                await mission.start_mission()
                for _ in range(120):
                    await emu.run_for(1.0)
                    if await mission.is_mission_finished():
                        break
                assert await mission.is_mission_finished()
                modes = [e.detail for e in v.autopilot.events if e.kind == "mode"]
                assert v.autopilot.mission.finished
                return modes, v.sim.missions.items(0)
            finally:
                m.destroy()

    modes, stored = asyncio.run(main())
    if personality == "ardupilot":
        # AUTO, then RTL at the end ("Mission complete, changing mode to RTL").
        assert len(stored) == 3
        assert modes[0].startswith("LOITER->AUTO") and modes[-1].startswith("AUTO->RTL")
    else:
        assert len(stored) == 2
        assert modes[0].startswith("LOITER->MISSION")


def test_mavsdk_do_orbit_on_px4() -> None:
    async def main() -> list[float]:
        async with Emulator(EmulatorConfig(personality="px4", speedup=SPEEDUP)) as emu:
            m, system = await _connect(emu)
            try:
                v = emu.vehicles[1]
                o = v.sim.origin
                cn, ce = v.state.north_m + 200.0, v.state.east_m
                lat, lon, alt = o.to_geodetic(cn, ce, 100.0)
                await ActionAsync(system).do_orbit(
                    120.0, 20.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon, alt)
                assert v.mode_name == "ORBIT"
                await emu.run_for(35.0)
                errs = []
                for _ in range(12):
                    await emu.run_for(0.5)
                    errs.append(math.hypot(v.state.north_m - cn, v.state.east_m - ce) - 120.0)
                return errs
            finally:
                m.destroy()

    errs = asyncio.run(main())
    assert max(abs(e) for e in errs) < 5.0, errs
