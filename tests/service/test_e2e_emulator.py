"""End to end: the emulator (sim_bridge) and the service over real UDP loopback.

Both run in this process on the emulator's accelerated simulated clock (the
service is given ``emu.clock``; wall and simulated time are never mixed). The
vehicle starts in its own LOITER; the service auto-engages (ArduPlane GUIDED,
PX4 OFFBOARD after pre-streaming), as the demo does. Radial errors are taken
from the emulator's truth (aircraft and target), after the first capture of
the +-5 % band around R = 200 m, the window of the paper's "< 30 m" figure.
"""

from __future__ import annotations

import asyncio
import math
import random
import socket
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from companion.eval.closed_loop import capture_time_s, run
from companion.eval.guidance import Options, scenario_cases
from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict
from sim_bridge.endpoint import Emulator, EmulatorConfig
from tracking_dialect import mavlink

RADIUS_M = 200.0
SPEEDUP = 30.0
SEED = 1  # fixed before any run was looked at
FLIGHT_S = 200.0  # simulated seconds of the paper-5.3 flights
# The comparison with the offline evaluation is made on the settled orbit, from
# here on: the e2e flight starts from the autopilot's own loiter and engages at a
# time that varies by ~2 s with scheduling (PX4 seed 1: 4.9 or 6.9 s), and an
# early engagement turns in through the +-5 % band and undershoots to ~174 m,
# so its window "after capture" holds an entry transient (max 22-27 m) that the
# offline run, started on its fixed initial condition, does not have.
SETTLED_S = 100.0


def _settled(t_s: np.ndarray, range_m: np.ndarray) -> tuple[float, float]:
    err = range_m[t_s >= t_s[0] + SETTLED_S] - RADIUS_M
    return float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))


def _after_capture(t_s: np.ndarray, range_m: np.ndarray) -> tuple[float, float]:
    start = capture_time_s(t_s, range_m, RADIUS_M)
    assert start is not None, "never reached the standoff circle"
    err = range_m[t_s >= start] - RADIUS_M
    return float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))


class Flight:
    """One emulator + one service; samples the truth range every 0.1 s of simulated time."""

    def __init__(self, personality: str, speedup: float = SPEEDUP, seed: int = SEED,
                 listen: bool = False, scenario: Any = "paper-5.3",
                 **sections: dict[str, Any]) -> None:
        self.personality = personality
        self.listen_port = _free_udp_port() if listen else None
        self.cfg = EmulatorConfig(
            scenario=scenario, personality=personality,  # type: ignore[arg-type]
            speedup=speedup, seed=seed,
            listen=None if listen else "udpin://127.0.0.1:0",
            connect=f"udpout://127.0.0.1:{self.listen_port}" if listen else None)
        self.sections = sections
        self.samples: list[tuple[float, float]] = []
        self.ticks: list[tuple[float, str, int]] = []  # (t, supervisor state, commands sent)
        # (t, estimate N, E, truth N, E incl. gusts, source)
        self.winds: list[tuple[float, float, float, float, float, str]] = []

    async def fly(self, duration_s: float, script: Any = None) -> tuple[TrackingService, Any]:
        async with Emulator(self.cfg) as emu:
            if self.listen_port is None:
                host, port = emu.address(1)
                connection = f"udpout://{host}:{port}"
            else:  # the service listens, the autopilot sends to it (as with a router)
                connection = f"udpin://127.0.0.1:{self.listen_port}"
            data: dict[str, dict[str, Any]] = {
                "vehicle": {"connection": connection,
                            "personality": self.personality},
                "engage": {"auto_engage": True}}
            for k, v in self.sections.items():
                data.setdefault(k, {}).update(v)
            svc = TrackingService(settings_from_dict(data), emu.clock)
            def on_tick(t: float, rec: dict[str, Any]) -> None:
                self.ticks.append((t, rec["state"], svc.stats.commands_sent))
                if "wind" in rec:
                    w, truth = rec["wind"], emu.wind_ne_m_s
                    self.winds.append((t, w["north_m_s"], w["east_m_s"], truth[0], truth[1],
                                       w["source"]))

            svc.on_tick = on_tick
            task = asyncio.create_task(svc.run(duration_s))
            actions = asyncio.create_task(script(emu, svc)) if script else None
            while not task.done():
                await emu.clock.sleep(0.1)
                st, tg = emu.vehicles[1].state, emu.target_truth
                self.samples.append((emu.clock.now_s(),
                                     math.hypot(st.north_m - tg.north_m, st.east_m - tg.east_m)))
            await task
            if actions is not None:
                actions.cancel()
            await emu.clock.sleep(0.2)  # the emulator reads the last datagrams in flight
            self.emu_stats = emu.stats
            self.events = list(emu.vehicles[1].events)
            self.final_mode = emu.vehicles[1].mode_name
            return svc, emu

    def radial(self) -> tuple[float, float]:
        """After the first capture once the service is tracking: before that the
        autopilot's own loiter may cross the band (in an 8 m/s wind it does at
        4.5 s, 1.4 s before the service engaged, and the approach is counted)."""
        a = np.array(self.samples)
        engaged = next(t for t, state, _ in self.ticks if state == "tracking")
        a = a[a[:, 0] >= engaged]
        return _after_capture(a[:, 0], a[:, 1])

    def settled(self) -> tuple[float, float]:
        a = np.array(self.samples)
        return _settled(a[:, 0], a[:, 1])


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def offline() -> tuple[float, float]:
    """The offline evaluation of the same scenario and seed (no MAVLink, the same core),
    RMS and max radial error on the settled orbit (``SETTLED_S`` on).

    The service flies MCG by default (``tracking.guidance``), ``companion eval``'s
    ``mcg``.
    """
    return offline_settled()


def offline_settled() -> tuple[float, float]:
    case = scenario_cases("paper-5.3", Options(estimator="otsckf"))[0].config
    r = run(replace(case, seed=SEED, duration_s=FLIGHT_S, law="mcg"))
    return _settled(r.t_s, r.range_m)


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
async def test_paper_5_3_over_udp_close_to_the_offline_evaluation(
        personality: str, offline: tuple[float, float]) -> None:
    flight = Flight(personality)
    svc, _ = await flight.fly(FLIGHT_S)
    check_paper_flight(flight, svc, offline, personality)


def check_paper_flight(flight: Flight, svc: TrackingService, offline: tuple[float, float],
                       personality: str) -> None:
    """The paper-5.3 flight's bounds: every command arrived, the orbit as offline."""
    rms, worst = flight.radial()
    s_rms, s_worst = flight.settled()
    print(f"e2e {personality}: after capture RMS {rms:.2f} m, max {worst:.2f} m; from "
          f"{SETTLED_S:g} s RMS {s_rms:.2f} m, max {s_worst:.2f} m; offline from {SETTLED_S:g} s "
          f"RMS {offline[0]:.2f} m, max {offline[1]:.2f} m; commands {svc.stats.commands_sent}, "
          f"detections {svc.stats.detections_used}")
    stats = flight.emu_stats
    # Every command sent arrived (loopback loses nothing) and was flown, except PX4's
    # pre-stream before OFFBOARD, which PX4 only counts.
    assert stats.set_attitude_target[1] == svc.stats.commands_sent
    prestream = max(n for _, s, n in flight.ticks if s == "engaging")
    unused = svc.stats.commands_sent - stats.set_attitude_target_used[1]
    assert unused == 0 if personality == "ardupilot" else 20 <= unused <= prestream
    assert svc.stats.detections_used >= 0.95 * stats.detections[1]
    assert svc.stats.non_finite == 0
    assert svc.track.refused == {}  # no genuine detection refused as implausible
    assert s_rms <= 1.5 * offline[0] + 1.0 and s_worst <= 1.5 * offline[1] + 5.0
    # The acceptance bounds, after capture (radial RMS <= 10 m, max < 30 m).
    assert rms <= 10.0 and worst < 30.0


async def test_pilot_switches_to_loiter_mid_run() -> None:
    # One order of events in this single-threaded process: every heartbeat the
    # autopilot sends, every SET_ATTITUDE_TARGET the service sends and every one the
    # autopilot handles (instrumented here; neither side's code is changed).
    order: list[tuple[str, int]] = []

    async def pilot(emu: Any, svc: TrackingService) -> None:
        await emu.clock.sleep(1.0)  # the service has opened its link (commands from ~4 s)
        vehicle = emu.vehicles[1]
        handle, link = vehicle.sim.handle, vehicle.links[0]
        broadcast = link.broadcast
        send = svc._send_fn

        def seen_by_autopilot(msg: Any, t_s: float) -> Any:
            if msg.get_type() == "SET_ATTITUDE_TARGET":
                order.append(("handled", 0))
            return handle(msg, t_s)

        def sent_by_autopilot(outgoing: Any) -> None:
            outgoing = list(outgoing)
            for compid, msg in outgoing:
                if compid == 1 and msg.get_type() == "HEARTBEAT":
                    order.append(("heartbeat", int(msg.custom_mode)))
            broadcast(outgoing)

        def sent_by_service(msg: Any) -> bool:
            if msg.get_type() == "SET_ATTITUDE_TARGET":
                order.append(("sent", 0))
            assert send is not None
            return send(msg)

        vehicle.sim.handle = seen_by_autopilot
        link.broadcast = sent_by_autopilot
        svc._send_fn = sent_by_service
        await emu.clock.sleep(59.0)
        vehicle.set_mode("LOITER")

    flight = Flight("ardupilot", speedup=30.0)
    svc, _ = await flight.fly(90.0, pilot)
    # The vehicle starts in LOITER: the heartbeat that counts follows the GUIDED ones.
    first = order.index(("heartbeat", 12), order.index(("heartbeat", 15)))
    sent_before = sum(1 for k, _ in order[:first] if k == "sent")
    sent_after = sum(1 for k, _ in order[first:] if k == "sent")
    handled_before = sum(1 for k, _ in order[:first] if k == "handled")
    handled_after = sum(1 for k, _ in order[first:] if k == "handled")
    print(f"LOITER: the service sent {sent_before} commands before the autopilot's first LOITER "
          f"heartbeat and {sent_after} after; the autopilot handled {handled_after} after it "
          f"(sent before it, in flight)")
    assert sent_before > 1000 and sent_after == 0
    # What the autopilot handled after its heartbeat had been sent before it (in flight).
    assert handled_after == sent_before - handled_before <= 1
    assert flight.emu_stats.set_attitude_target[1] == svc.stats.commands_sent == sent_before
    assert flight.final_mode == "LOITER"  # and the service never switched it back
    assert svc.stats.mode_requests == 1  # the single auto-engage at start
    t_seen = next(t for t, st, _ in flight.ticks if st == "override")
    assert 60.0 <= t_seen <= 61.1  # heartbeats are 1 Hz


async def test_detections_stop_coast_then_reposition() -> None:
    async def blind(emu: Any, svc: TrackingService) -> None:
        await emu.clock.sleep(40.0)
        emu.vehicles[1].sensor = None

    flight = Flight("ardupilot", speedup=30.0, tracking={"coast_time_s": 2.0,
                                                         "lost_time_s": 8.0})
    svc, _ = await flight.fly(60.0, blind)
    states = [(t, s) for t, s, _ in flight.ticks]
    coast = next(t for t, s in states if s == "coasting")
    lost = next(t for t, s in states if s == "lost")
    assert 41.5 <= coast <= 42.3 and 47.5 <= lost <= 48.3
    sent_at_lost = next(n for t, s, n in flight.ticks if s == "lost")
    assert sent_at_lost == svc.stats.commands_sent  # attitude commands stopped
    sent_at_coast = next(n for t, s, n in flight.ticks if s == "coasting")
    assert sent_at_lost - sent_at_coast > 20 * 5  # kept orbiting the prediction meanwhile
    repositions = [e for e in flight.events if e.kind == "reposition" and e.t_s > 45.0]
    assert len(repositions) == 1 and abs(repositions[0].t_s - lost) < 0.2
    assert flight.emu_stats.set_attitude_target[1] == svc.stats.commands_sent


async def test_heartbeats_stop_commands_stop() -> None:
    async def mute(emu: Any, svc: TrackingService) -> None:
        await emu.clock.sleep(40.0)
        emu.vehicles[1].sim.streams.set_interval_us(mavlink.MAVLINK_MSG_ID_HEARTBEAT, -1,
                                                    emu.clock.now_s())

    flight = Flight("ardupilot", speedup=30.0)
    svc, _ = await flight.fly(55.0, mute)
    wait = next(t for t, s, _ in flight.ticks if s == "wait_link" and t > 30.0)
    assert 42.0 <= wait <= 44.1  # the last heartbeat (<= 40 s) + 3 s
    sent_at_wait = next(n for t, s, n in flight.ticks if s == "wait_link" and t > 30.0)
    assert sent_at_wait == svc.stats.commands_sent == flight.emu_stats.set_attitude_target[1]


async def test_garbage_flood_on_the_link_the_service_keeps_control() -> None:
    rng = random.Random(11)
    sent = [0]

    async def flood(emu: Any, svc: TrackingService) -> None:
        await emu.clock.sleep(30.0)
        assert svc.link is not None and svc.link.local_address is not None
        addr = ("127.0.0.1", svc.link.local_address[1])
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        mav = mavlink.MAVLink(None, 1, 1)
        try:
            while True:
                for _ in range(20):
                    kind = rng.random()
                    if kind < 0.6:
                        junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
                    elif kind < 0.8:  # a good-looking frame with a broken CRC
                        frame = bytearray(mavlink.MAVLink_heartbeat_message(
                            1, 3, 0, 12, 4, 3).pack(mav))
                        frame[-2] ^= 0x5A
                        junk = bytes(frame)
                    else:  # a truncated frame
                        frame = mavlink.MAVLink_global_position_int_message(
                            0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)
                        junk = bytes(frame[: rng.randint(1, len(frame) - 1)])
                    try:
                        sock.sendto(junk, addr)
                        sent[0] += 1
                    except BlockingIOError:
                        pass
                await asyncio.sleep(0.002)  # wall time: several thousand datagrams/s
        finally:
            sock.close()

    # The service listens (udpin), so the flood reaches its socket; a udpout socket is
    # connected and the kernel would drop datagrams from any other source.
    flight = Flight("ardupilot", speedup=20.0, listen=True)
    svc, _ = await flight.fly(90.0, flood)
    assert svc.link is None and svc.link_stats is not None  # closed at the end of run()
    a = np.array(flight.samples)
    late = a[a[:, 0] >= 60.0, 1] - RADIUS_M
    rms, worst = float(np.sqrt(np.mean(late**2))), float(np.max(np.abs(late)))
    print(f"flood: {sent[0]} garbage datagrams; radial RMS {rms:.2f} m, max {worst:.2f} m "
          f"from 60 s; commands {svc.stats.commands_sent}")
    assert sent[0] > 10_000
    assert svc.link_stats.rx_errors > 0.5 * sent[0]  # counted, and nothing else
    assert worst < 60.0  # still orbiting the target, not drifting off
    during = [n for t, s, n in flight.ticks if t >= 35.0]
    assert during[-1] - during[0] >= 19 * 55  # commands kept flowing at about 20 Hz
    assert flight.emu_stats.set_attitude_target[1] == svc.stats.commands_sent


async def test_px4_body_rate_setpoints_fly_the_orbit(offline: tuple[float, float]) -> None:
    flight = Flight("px4", speedup=30.0, command={"mode": "body_rate"})
    svc, _ = await flight.fly(150.0)
    rms, worst = flight.radial()
    s_rms, s_worst = flight.settled()
    print(f"e2e px4 body rates: after capture RMS {rms:.2f} m, max {worst:.2f} m; from "
          f"{SETTLED_S:g} s RMS {s_rms:.2f} m, max {s_worst:.2f} m")
    assert flight.emu_stats.set_attitude_target[1] == svc.stats.commands_sent
    # One 150 s flight (accelerated time is not deterministic): the claim is that
    # the rate path flies the orbit at all.
    assert s_rms <= 2.0 * offline[0] + 1.0 and s_worst <= 2.0 * offline[1] + 5.0


async def test_signed_link_with_the_emulator() -> None:
    from companion.adapters.mavlink.connection import signing_key_from_passphrase

    flight = Flight("ardupilot", speedup=30.0, vehicle={"signing_passphrase": "tracking"})
    flight.cfg = replace(flight.cfg, signing_key=signing_key_from_passphrase("tracking"))
    svc, _ = await flight.fly(20.0)
    assert flight.final_mode == "GUIDED" and svc.stats.commands_sent > 200
    assert flight.emu_stats.set_attitude_target_used[1] == svc.stats.commands_sent
    # Without the key the autopilot refuses everything: no mode change, nothing flown.
    unsigned = Flight("ardupilot", speedup=30.0)
    unsigned.cfg = replace(unsigned.cfg, signing_key=signing_key_from_passphrase("tracking"))
    await unsigned.fly(20.0)
    assert unsigned.final_mode == "LOITER"
    assert unsigned.emu_stats.set_attitude_target_used[1] == 0


async def test_tcp_link_as_to_sitl_port_5760() -> None:
    cfg = EmulatorConfig(scenario="paper-5.3", speedup=30.0, seed=SEED,
                         listen="tcpin://127.0.0.1:0")
    async with Emulator(cfg) as emu:
        host, port = emu.address(1)
        svc = TrackingService(settings_from_dict({
            "vehicle": {"connection": f"tcpout://{host}:{port}"},
            "engage": {"auto_engage": True}}), emu.clock)
        await svc.run(20.0)
        await emu.clock.sleep(0.2)
        assert emu.vehicles[1].mode_name == "GUIDED"
        assert svc.stats.commands_sent > 200
        assert emu.stats.set_attitude_target_used[1] == svc.stats.commands_sent


async def test_crosswind_8_m_s_wind_estimated_from_telemetry() -> None:
    # paper-5.3 in an 8 m/s wind from the west (toward east) with 1.5 m/s gusts
    # (5 s time constant). The estimate comes from GLOBAL_POSITION_INT - VFR_HUD
    # airspeed along ATTITUDE yaw (the emulator sends no WIND_COV), reaches the
    # laws and the tick records, and follows the mean wind through the gusts.
    from sim_bridge.scenario import load_scenario

    base = load_scenario("paper-5.3")
    scenario = replace(base, wind=replace(base.wind, mean_north_m_s=0.0, mean_east_m_s=8.0,
                                          gust_sigma_m_s=1.5))
    flight = Flight("ardupilot", scenario=scenario)
    svc, _ = await flight.fly(150.0)
    rms, worst = flight.radial()
    w = np.array([row[:5] for row in flight.winds if row[5] == "telemetry"])
    late = w[w[:, 0] >= w[0, 0] + 60.0]
    err = np.hypot(late[:, 1], late[:, 2] - 8.0)
    err_now = np.hypot(late[:, 1] - late[:, 3], late[:, 2] - late[:, 4])
    gust = np.hypot(late[:, 3], late[:, 4] - 8.0)
    s_rms, s_worst = flight.settled()
    print(f"crosswind 8 m/s: from 60 s after it is ready, wind estimate - mean wind RMS "
          f"{float(np.sqrt(np.mean(err**2))):.2f} m/s, max {float(err.max()):.2f} m/s; - the "
          f"gusting wind RMS {float(np.sqrt(np.mean(err_now**2))):.2f} m/s (gust itself "
          f"{float(np.sqrt(np.mean(gust**2))):.2f} m/s); radial after capture RMS {rms:.2f} m, "
          f"max {worst:.2f} m, from {SETTLED_S:g} s RMS {s_rms:.2f} m, max {s_worst:.2f} m")
    assert w[0, 0] - flight.ticks[0][0] < 60.0  # ready within a minute of flight
    # The 20 s low-pass follows the gusts' slow part (calm air would be 8 m/s off).
    assert float(np.sqrt(np.mean(err**2))) < 2.0 and float(err.max()) < 4.0
    assert svc.stats.non_finite == 0
    assert svc.track.refused == {}  # no genuine detection refused as implausible
    # On the settled orbit only: this flight engages while the autopilot's loiter
    # crosses the band flying downwind, and runs out to ~400 m before turning back
    # (the same with the estimate off: ICLGL flies on the ATTITUDE yaw and needs
    # no wind), so its "after capture" window holds that entry.
    assert s_rms <= 10.0 and s_worst < 30.0


async def test_crosswind_8_m_s_lvfg_flies_on_the_wind_estimate() -> None:
    # LVFG builds its desired ground velocity from the air-relative geometry, so it
    # is the law that needs the wind (ICLGL flies on the ATTITUDE yaw). Steady 8 m/s
    # toward east; settled orbit (from 100 s) with the estimate and with calm assumed.
    from sim_bridge.scenario import load_scenario

    base = load_scenario("paper-5.3")
    scenario = replace(base, wind=replace(base.wind, mean_east_m_s=8.0))
    settled = {}
    for estimate in (True, False):
        flight = Flight("ardupilot", scenario=scenario,
                        tracking={"guidance": "lvfg", "wind_estimate": estimate})
        svc, _ = await flight.fly(150.0)
        assert svc.stats.non_finite == 0
        assert svc.track.refused == {}  # no genuine detection refused as implausible
        settled[estimate] = flight.settled()
    print(f"crosswind 8 m/s, LVFG from {SETTLED_S:g} s: with the wind estimate RMS "
          f"{settled[True][0]:.2f} m, max {settled[True][1]:.2f} m; calm assumed RMS "
          f"{settled[False][0]:.2f} m, max {settled[False][1]:.2f} m")
    assert settled[True][0] <= 10.0 and settled[True][1] < 30.0
    assert settled[True][0] < 0.5 * settled[False][0]
