"""Emulator as a whole: lockstep, shared clock, several vehicles, links, loiter, truth, wind."""

from __future__ import annotations

import asyncio
import itertools
import math
import socket
from pathlib import Path
from typing import Any

import pytest
from simbridge_client import MavClient

from sim_bridge.endpoint import Emulator, EmulatorConfig
from sim_bridge.scenario import PRESETS, Scenario, VehicleSpec
from sim_bridge.truth import read_truth
from sim_bridge.world.target import TargetTruth
from sim_bridge.world.wind import WindModel
from tracking_dialect import mavlink


def test_starts_airborne_in_loiter_on_a_real_circle() -> None:
    async def main() -> list[float]:
        async with Emulator(EmulatorConfig(lockstep=True)) as emu:
            v = emu.vehicles[1]
            lo = v.autopilot.loiter
            assert v.mode_name == "LOITER" and v.state.alt_m == 100.0
            radii = []
            for _ in range(240):
                await emu.advance(0.5)
                radii.append(math.hypot(v.state.north_m - lo.centre_north_m,
                                        v.state.east_m - lo.centre_east_m))
            assert lo.radius_m == 80.0
            return radii

    radii = asyncio.run(main())
    assert max(abs(r - 80.0) for r in radii) < 0.02 * 80.0


def test_lockstep_is_deterministic_and_needs_advance(tmp_path: Path) -> None:
    async def run(path: Path) -> float:
        config = EmulatorConfig(scenario="paper-5.3", lockstep=True, seed=7,
                                truth_path=str(path))
        async with Emulator(config) as emu:
            sleeper = asyncio.create_task(emu.clock.sleep(1.0))
            await asyncio.sleep(0.05)  # wall time passes, simulated time does not
            assert emu.clock.now_s() == 0.0 and not sleeper.done()
            await emu.advance(12.34)
            assert sleeper.done()
            assert emu.clock.now_s() == pytest.approx(12.34)
            return emu.vehicles[1].state.north_m

    a = asyncio.run(run(tmp_path / "a.jsonl"))
    b = asyncio.run(run(tmp_path / "b.jsonl"))
    assert a == b
    assert (tmp_path / "a.jsonl").read_text() == (tmp_path / "b.jsonl").read_text()


def test_a_service_in_the_same_process_shares_the_simulated_clock() -> None:
    async def main() -> tuple[list[float], float]:
        async with Emulator(EmulatorConfig(lockstep=True)) as emu:
            ticks: list[float] = []

            async def service_loop() -> None:  # a 20 Hz loop on the emulator's clock
                while len(ticks) < 100:
                    ticks.append(emu.clock.now_s())
                    await emu.clock.sleep(0.05)

            task = asyncio.create_task(service_loop())
            await emu.advance(6.0)
            await task
            return ticks, emu.clock.now_s()

    ticks, now = asyncio.run(main())
    assert len(ticks) == 100 and now == pytest.approx(6.0)
    steps = [b - a for a, b in itertools.pairwise(ticks)]
    assert all(s == pytest.approx(0.05, abs=1e-9) for s in steps)


def test_accelerated_clock_runs_speedup_times_wall_time() -> None:
    async def main() -> float:
        async with Emulator(EmulatorConfig(speedup=25.0)) as emu:
            loop = asyncio.get_running_loop()
            w0, s0 = loop.time(), emu.clock.now_s()
            await emu.clock.sleep(10.0)
            return (emu.clock.now_s() - s0) / (loop.time() - w0)

    ratio = asyncio.run(main())
    assert 20.0 < ratio <= 25.5

    async def not_lockstep() -> None:
        async with Emulator(EmulatorConfig(speedup=25.0)) as emu:
            with pytest.raises(RuntimeError):
                await emu.advance(1.0)

    asyncio.run(not_lockstep())


def test_paper_5_4_three_vehicles_have_their_own_sysid_port_and_sensor() -> None:
    async def main() -> None:
        async with Emulator(EmulatorConfig(scenario="paper-5.4", speedup=40.0)) as emu:
            assert sorted(emu.vehicles) == [1, 2, 3]
            assert len({emu.address(i) for i in (1, 2, 3)}) == 3
            clients = [await MavClient.open(emu, i) for i in (1, 2, 3)]
            for c in clients:
                c.hello()
            await emu.run_for(3.0)
            for i, c in enumerate(clients, start=1):
                srcs = {(m.get_srcSystem(), m.get_srcComponent()) for _, m in c.received}
                assert srcs == {(i, 1), (i, 100)}
                assert c.of_type("TARGET_RELATIVE", 100)
                c.close()
            starts = [(h.state.alt_m) for h in emu.vehicles.values()]
            assert starts == [pytest.approx(1000.0, abs=1.0)] * 3

    asyncio.run(main())
    more = PRESETS["paper-5.4"].with_vehicle_count(5)
    assert [v.east_m for v in more.vehicles] == [0.0, 100.0, -100.0, 200.0, -200.0]


def test_udpout_sends_without_being_asked_and_answers_on_the_same_socket() -> None:
    async def main() -> None:
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(("127.0.0.1", 0))
        sink.setblocking(False)
        port = sink.getsockname()[1]
        mav = mavlink.MAVLink(None, 255, 190)
        mav.robust_parsing = True
        cfg = EmulatorConfig(listen=None, connect=f"udpout://127.0.0.1:{port}", speedup=40.0)
        async with Emulator(cfg) as emu:
            await emu.run_for(2.0)
            msgs: list[Any] = []
            addr = None
            while True:
                try:
                    data, addr = sink.recvfrom(65536)
                except BlockingIOError:
                    break
                msgs += mav.parse_buffer(data) or ()
            assert {"HEARTBEAT", "ATTITUDE"} <= {m.get_type() for m in msgs}
            assert addr is not None
            sink.sendto(mav.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav), addr)
            await emu.run_for(0.5)
            got = []
            while True:
                try:
                    got += mav.parse_buffer(sink.recv(65536)) or ()
                except BlockingIOError:
                    break
            assert any(m.get_type() == "COMMAND_ACK" and m.command == 520 for m in got)
        sink.close()

    asyncio.run(main())


def test_tcp_listen_link_serves_a_client() -> None:
    async def main() -> set[str]:
        cfg = EmulatorConfig(listen="tcpin://127.0.0.1:0", speedup=40.0)
        async with Emulator(cfg) as emu:
            host, port = emu.address(1)
            reader, writer = await asyncio.open_connection(host, port)
            mav = mavlink.MAVLink(None, 255, 190)
            mav.robust_parsing = True
            writer.write(mav.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))
            await writer.drain()
            seen: set[str] = set()
            for _ in range(100):
                await emu.run_for(0.05)
                try:
                    data = await asyncio.wait_for(reader.read(65536), 0.2)
                except TimeoutError:
                    continue
                seen |= {m.get_type() for m in mav.parse_buffer(data) or ()}
                if {"COMMAND_ACK", "AUTOPILOT_VERSION", "HEARTBEAT"} <= seen:
                    break
            writer.close()
            return seen

    assert {"COMMAND_ACK", "AUTOPILOT_VERSION", "HEARTBEAT"} <= asyncio.run(main())


def test_truth_log_detections_match_the_target_and_telemetry_stamps(tmp_path: Path) -> None:
    path = tmp_path / "truth.jsonl"

    async def main() -> list[tuple[float, Any]]:
        # Lockstep: arrival times are not blurred by wall-clock jitter times a speedup.
        cfg = EmulatorConfig(scenario="paper-5.3", lockstep=True, truth_path=str(path),
                             truth_rate_hz=50.0)
        async with Emulator(cfg) as emu:
            c = await MavClient.open(emu)
            c.hello()
            await emu.run_for(20.0)
            c.close()
            return c.received

    received = asyncio.run(main())
    records = read_truth(path)
    states = {round(r["t_s"] * 50): r for r in records if r["kind"] == "state"}
    dets = [r for r in records if r["kind"] == "detection"]
    assert len(dets) >= 190  # 10 Hz for 20 s
    # Detection noise is the paper's: range and bearing residuals against the truth.
    res_r, res_b = [], []
    for d in dets:
        s = states[round(d["t_s"] * 50)]
        tgt, veh = s["target"], s["vehicles"][0]
        dn, de = tgt["north_m"] - veh["north_m"], tgt["east_m"] - veh["east_m"]
        res_r.append(d["range_m"] - math.hypot(dn, de))
        res_b.append(math.remainder(d["bearing_rad"] - math.atan2(de, dn), 2 * math.pi))
    sd_r = math.sqrt(sum(x * x for x in res_r) / len(res_r))
    sd_b = math.sqrt(sum(x * x for x in res_b) / len(res_b))
    assert 15.0 < sd_r < 25.0 and 0.0075 < sd_b < 0.0125
    # time_boot_ms and the detection timestamps are simulated time.
    # Stamps are never ahead of the arrival and are typically within one 20 ms step of it
    # (loopback delivery can lag by a few steps when the kernel defers it).
    epoch = records[0]["epoch_s"]
    for mtype, stamp in (("ATTITUDE", lambda m: m.time_boot_ms / 1000.0),
                         ("TARGET_RELATIVE", lambda m: m.timestamp * 1e-6 - epoch)):
        lags = sorted(t_arr - stamp(m) for t_arr, m in received if m.get_type() == mtype)
        assert len(lags) > 150
        assert lags[0] >= -1e-9 and lags[len(lags) // 2] <= 0.021 and lags[-1] < 0.5


def test_wind_from_the_scenario_drifts_the_ground_velocity() -> None:
    sc = Scenario(vehicles=(VehicleSpec(mode="FBWA"),),
                  wind=WindModel(mean_north_m_s=0.0, mean_east_m_s=6.0))

    async def main() -> tuple[float, float]:
        async with Emulator(EmulatorConfig(scenario=sc, lockstep=True)) as emu:
            await emu.advance(10.0)
            s = emu.vehicles[1].state
            return s.vel_east_m_s, s.groundspeed_m_s

    ve, gs = asyncio.run(main())
    assert ve == pytest.approx(6.0, abs=1e-6)
    assert gs == pytest.approx(math.hypot(25.0, 6.0), rel=1e-3)


def test_target_truth_follows_the_scenario_script() -> None:
    async def main() -> TargetTruth:
        async with Emulator(EmulatorConfig(scenario="paper-5.4", lockstep=True)) as emu:
            await emu.advance(10.0)
            return emu.target_truth

    t = asyncio.run(main())
    assert t.north_m == pytest.approx(200.0, abs=1e-6)
    assert t.east_m == pytest.approx(280.0, abs=1e-6)


def test_a_failing_simulation_wakes_its_sleepers_with_an_error(
        caplog: pytest.LogCaptureFixture) -> None:
    async def main() -> None:
        emu = Emulator(EmulatorConfig(speedup=40.0))
        await emu.start()

        def broken(*_args: object) -> None:
            raise ZeroDivisionError("physics")

        emu.vehicles[1].sim.step = broken  # type: ignore[method-assign]
        with pytest.raises(RuntimeError, match="simulation stopped"):
            await emu.clock.sleep(1.0)
        with pytest.raises(RuntimeError, match="simulation stopped"):
            await emu.clock.sleep(1.0)  # and later sleeps too
        with pytest.raises(ZeroDivisionError):
            await emu.close()  # the task's own error surfaces on close

    asyncio.run(main())
    assert any("simulation task failed" in r.message for r in caplog.records)
