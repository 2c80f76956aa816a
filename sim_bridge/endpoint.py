"""The emulator: N MAVLink fixed-wing vehicles, a ground target, sensors and wind, under asyncio.

Contract with clients (the companion service, GCSs, MAVSDK):

- vehicle i (1-based) is system ``i``: autopilot component 1, target sensor
  component 100 (MAV_COMP_ID_CAMERA, own HEARTBEAT of type MAV_TYPE_CAMERA),
  which sends TARGET_RELATIVE detections (range/cross-range ``pos_std``; see
  :mod:`sim_bridge.autopilot.vehicle` for the exact encoding);
- each vehicle has its own socket: ``listen="udpin://HOST:PORT"`` puts
  vehicle i on PORT + i - 1 (PORT 0: each an ephemeral port, see
  :meth:`Emulator.address`); ``connect="udpout://HOST:PORT"`` sends vehicle i
  to PORT + i - 1 (or all to PORT with ``connect_same_port``, as a GCS wants);
- every stamp comes from the simulated clock: ``time_boot_ms`` = simulated ms
  since start, ``time_usec``/detection ``timestamp`` = ``epoch_s`` + simulated
  seconds, in microseconds.

Python API (tests and the one-process demo)::

    config = EmulatorConfig(scenario="paper-5.3", personality="ardupilot", speedup=20.0)
    async with Emulator(config) as emu:
        host, port = emu.address(1)          # vehicle 1's bound UDP address
        await emu.clock.sleep(5.0)           # 5 s of simulated time (0.25 s wall)
        emu.vehicles[1].set_mode("GUIDED")   # a pilot's RC switch (keys are sysids)
        emu.vehicles[1].state                # truth AircraftState
        emu.vehicles[1].sensor = None        # blind the target sensor (RangeBearingSensor)
        emu.target_truth                     # truth TargetTruth
        emu.stats.bad_frames, emu.stats.set_attitude_target[1]

With ``lockstep=True`` nothing moves until ``await emu.advance(dt_s)``;
``await emu.run_for(duration_s)`` works in every mode. A companion service in
the same process should take ``emu.clock`` (``now_s()``, ``await sleep(dt_s)``)
as its clock so both share simulated time.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_bridge.autopilot.core import Autopilot, Event, LoiterSpec, Personality
from sim_bridge.autopilot.params import ParamTable
from sim_bridge.autopilot.telemetry import DEFAULT_EPOCH_S
from sim_bridge.autopilot.vehicle import SimVehicle, VehicleStats
from sim_bridge.clock import ClockMode, SimClock
from sim_bridge.dynamics.fixed_wing import AircraftState
from sim_bridge.scenario import Scenario, VehicleSpec, load_scenario
from sim_bridge.transport import Link, LinkSpec, LinkStats, Peer, Signing, open_link
from sim_bridge.truth import TruthLog
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import TargetScript, TargetTruth, make_target
from sim_bridge.world.wind import GustState, initial_gust, step_gust, wind_ne_m_s

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """How to run the emulator (validated; units in the names)."""

    scenario: Scenario | str = "loiter"
    personality: Personality = "ardupilot"
    vehicles: int | None = None  # None: the scenario's own count
    speedup: float = 1.0  # simulated seconds per wall second (real time = 1)
    lockstep: bool = False  # time moves only with ``await emulator.advance(dt_s)``
    listen: str | None = "udpin://127.0.0.1:0"
    connect: str | None = None
    connect_same_port: bool = False
    seed: int = 0
    params: Mapping[str, float] = field(default_factory=dict)  # parameter overrides
    truth_path: str | None = None
    truth_rate_hz: float = 10.0
    physics_rate_hz: float = 50.0
    epoch_s: float = DEFAULT_EPOCH_S
    stream_rates_hz: Mapping[int, float] | None = None  # default telemetry rates by msg id
    legacy_params: bool = False  # ArduPlane before 4.5: LIM_ROLL_CD, no GUIDED_TIMEOUT (3 s)
    signing_key: bytes | None = None  # 32 bytes: MAVLink 2 signing on every link

    def __post_init__(self) -> None:
        if self.personality not in ("ardupilot", "px4"):
            raise ValueError(f"personality must be 'ardupilot' or 'px4', got {self.personality!r}")
        if not (math.isfinite(self.speedup) and 0.0 < self.speedup <= 1000.0):
            raise ValueError(f"speedup must be in (0, 1000], got {self.speedup}")
        if self.vehicles is not None and not 1 <= self.vehicles <= 250:
            raise ValueError("vehicles must be in 1..250")
        if self.listen is None and self.connect is None:
            raise ValueError("need a listen and/or a connect address")
        for url in (self.listen, self.connect):
            if url is not None:
                LinkSpec.parse(url)
        if not 1.0 <= self.physics_rate_hz <= 1000.0:
            raise ValueError("physics_rate_hz must be in [1, 1000]")
        if not 0.0 < self.truth_rate_hz <= self.physics_rate_hz:
            raise ValueError("truth_rate_hz must be in (0, physics_rate_hz]")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")


@dataclass(frozen=True, slots=True)
class EmulatorStats:
    """A snapshot of the counters (link totals over all vehicles; per-vehicle dicts by sysid)."""

    sim_time_s: float
    ticks: int
    datagrams_in: int
    bytes_in: int
    messages_in: int
    bad_frames: int
    unknown_ids: int
    crc_errors: int
    bad_signatures: int
    parse_exceptions: int
    messages_out: int
    commands: dict[int, int]
    set_attitude_target: dict[int, int]
    set_attitude_target_used: dict[int, int]
    detections: dict[int, int]


class EmulatedVehicle:
    """A test's handle on one vehicle: truth, pilot actions, counters."""

    def __init__(self, sim: SimVehicle, sensor: RangeBearingSensor | None,
                 now_s: Callable[[], float]) -> None:
        self.sim = sim
        self.sensor = sensor
        self.links: list[Link] = []
        self._now_s = now_s
        self.events_logged = 0

    @property
    def sysid(self) -> int:
        return self.sim.sysid

    @property
    def mode_name(self) -> str:
        return self.sim.mode_name

    @property
    def armed(self) -> bool:
        return self.sim.autopilot.armed

    @property
    def state(self) -> AircraftState:
        return self.sim.state

    @property
    def autopilot(self) -> Autopilot:
        return self.sim.autopilot

    @property
    def params(self) -> ParamTable:
        return self.sim.params

    @property
    def events(self) -> list[Event]:
        return self.sim.autopilot.events

    @property
    def stats(self) -> VehicleStats:
        return self.sim.stats

    def set_mode(self, name: str) -> int:
        """The pilot flips the mode switch (no MAVLink involved); returns a MAV_RESULT."""
        return self.sim.set_mode(name, self._now_s())

    def link_stats(self) -> list[LinkStats]:
        return [link.stats for link in self.links]


def _seed_for(seed: int, *keys: int) -> int:
    return int(np.random.SeedSequence([seed, *keys]).generate_state(1)[0])


def _initial_loiter(spec: VehicleSpec) -> LoiterSpec:
    """A circle the vehicle is already on: centre one radius to the side it turns towards."""
    direction = -1 if spec.loiter_ccw else 1
    side = spec.heading_rad + direction * math.pi / 2
    return LoiterSpec(spec.north_m + spec.loiter_radius_m * math.cos(side),
                      spec.east_m + spec.loiter_radius_m * math.sin(side),
                      spec.loiter_radius_m, direction, spec.alt_m)


class Emulator:
    """The MAVLink server side: vehicles, links, world and the simulation task."""

    def __init__(self, config: EmulatorConfig) -> None:
        self.config = config
        scenario = (load_scenario(config.scenario) if isinstance(config.scenario, str)
                    else config.scenario)
        if config.vehicles is not None:
            scenario = scenario.with_vehicle_count(config.vehicles)
        self.scenario = scenario
        mode = ClockMode.LOCKSTEP if config.lockstep else (
            ClockMode.REAL if config.speedup == 1.0 else ClockMode.ACCELERATED)
        self.clock = SimClock(mode, config.speedup)
        self._dt_s = 1.0 / config.physics_rate_hz
        self._ticks = 0
        self._truth_every = max(1, round(config.physics_rate_hz / config.truth_rate_hz))
        self._script: TargetScript = make_target(scenario.target.preset,
                                                 **dict(scenario.target.params))
        self._target: TargetTruth = self._script.initial()
        self._wind_rng = np.random.default_rng(_seed_for(config.seed, 0))
        self._gust: GustState = initial_gust(scenario.wind, self._wind_rng)
        self.vehicles: dict[int, EmulatedVehicle] = {}
        for i, spec in enumerate(scenario.vehicles, start=1):
            self.vehicles[i] = self._make_vehicle(i, spec)
        self.truth = TruthLog(None)  # opened by start(), so an unstarted emulator holds no file
        self._task: asyncio.Task[None] | None = None
        self._started = False

    # --- construction -------------------------------------------------------------------------

    def _make_vehicle(self, sysid: int, spec: VehicleSpec) -> EmulatedVehicle:
        cfg, sc = self.config, self.scenario
        # Starting on the loiter circle, the aircraft starts in its steady turn too.
        bank = (math.atan(spec.airspeed_m_s**2 / (9.80665 * spec.loiter_radius_m))
                * (-1.0 if spec.loiter_ccw else 1.0)) if spec.mode == "LOITER" else 0.0
        state = AircraftState(0.0, spec.north_m, spec.east_m, spec.alt_m, spec.heading_rad,
                              spec.airspeed_m_s, bank_rad=bank)
        overrides: dict[str, float] = {}
        if cfg.personality == "ardupilot":
            overrides["WP_LOITER_RAD"] = -spec.loiter_radius_m if spec.loiter_ccw \
                else spec.loiter_radius_m
        else:
            overrides["NAV_LOITER_RAD"] = spec.loiter_radius_m
        overrides.update(cfg.params)
        sim = SimVehicle(
            sysid, cfg.personality, state, origin=sc.origin, epoch_s=cfg.epoch_s, mode=spec.mode,
            initial_loiter=_initial_loiter(spec) if spec.mode == "LOITER" else None,
            param_overrides=overrides, sensor_sigma_range_m=sc.sensor.sigma_range_m,
            sensor_sigma_bearing_rad=sc.sensor.sigma_bearing_rad,
            sensor_rate_hz=sc.sensor.rate_hz,
            stream_rates_hz=dict(cfg.stream_rates_hz) if cfg.stream_rates_hz else None,
            legacy_params=cfg.legacy_params)
        handle = EmulatedVehicle(sim, None, self.clock.now_s)
        handle.sensor = self._make_sensor(sim, 0.0)
        def on_change(name: str, _value: float) -> None:
            self._on_param(handle, name)

        sim.params.on_change(on_change)
        return handle

    def _make_sensor(self, sim: SimVehicle, t0_s: float) -> RangeBearingSensor | None:
        rate = sim.params["SIM_TGT_RATE"]
        if rate <= 0.0:
            return None
        sc = self.scenario.sensor
        return RangeBearingSensor(
            sigma_range_m=sim.params["SIM_TGT_RNG_SD"],
            sigma_bearing_rad=sim.params["SIM_TGT_BRG_SD"], rate_hz=rate,
            max_range_m=sc.max_range_m, dropout_probability=sc.dropout_probability,
            seed=_seed_for(self.config.seed, sim.sysid), t0_s=t0_s, sensor_id=sim.sysid)

    def _on_param(self, handle: EmulatedVehicle, name: str) -> None:
        if not name.startswith("SIM_TGT_"):
            return
        old = handle.sensor
        new = self._make_sensor(handle.sim, self.clock.now_s())
        if old is not None and new is not None:
            new.rng = old.rng  # one noise stream per sensor for the whole run
        handle.sensor = new

    # --- lifecycle ----------------------------------------------------------------------------

    async def __aenter__(self) -> Emulator:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def start(self) -> None:
        if self._started:
            raise RuntimeError("emulator already started")
        self._started = True
        cfg = self.config
        self.truth = TruthLog(cfg.truth_path)
        self.truth.write({
            "kind": "header", "t_s": 0.0, "format": 1, "scenario": self.scenario.name,
            "personality": cfg.personality, "epoch_s": cfg.epoch_s,
            "origin": {"lat_deg": self.scenario.origin.lat_deg,
                       "lon_deg": self.scenario.origin.lon_deg,
                       "alt_m": self.scenario.origin.alt_m},
            "vehicles": len(self.vehicles), "target_id": self.scenario.target.target_id,
        })
        self._write_state()
        try:
            for sysid, handle in self.vehicles.items():
                specs = []
                if cfg.listen is not None:
                    specs.append(LinkSpec.parse(cfg.listen).with_offset(sysid - 1))
                if cfg.connect is not None:
                    c = LinkSpec.parse(cfg.connect)
                    specs.append(c if cfg.connect_same_port else c.with_offset(sysid - 1))
                signing = (Signing(cfg.signing_key, epoch_s=cfg.epoch_s)
                           if cfg.signing_key is not None else None)
                for spec in specs:
                    handle.links.append(await open_link(spec, sysid, self._sink(handle),
                                                        self.clock.now_s, signing))
        except BaseException:
            await self.close()
            raise
        if self.clock.mode is not ClockMode.LOCKSTEP:
            self._task = asyncio.create_task(self._run(), name="sim-bridge")

    async def close(self) -> None:
        """Stop the simulation and close every link; re-raises the simulation's own error."""
        task, self._task = self._task, None
        try:
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        finally:
            self.clock.cancel_all()
            for handle in self.vehicles.values():
                for link in handle.links:
                    link.close()
                handle.links.clear()
            self.truth.close()

    def address(self, sysid: int = 1) -> tuple[str, int]:
        """The bound local address of vehicle ``sysid``'s first link."""
        links = self.vehicles[sysid].links
        if not links:
            raise RuntimeError("emulator not started")
        return links[0].local_address

    # --- truth --------------------------------------------------------------------------------

    @property
    def target_truth(self) -> TargetTruth:
        return self._target

    @property
    def wind_ne_m_s(self) -> tuple[float, float]:
        return wind_ne_m_s(self.scenario.wind, self._gust)

    @property
    def stats(self) -> EmulatorStats:
        links = [link.stats for h in self.vehicles.values() for link in h.links]
        return EmulatorStats(
            sim_time_s=self.clock.now_s(), ticks=self._ticks,
            datagrams_in=sum(s.datagrams_in for s in links),
            bytes_in=sum(s.bytes_in for s in links),
            messages_in=sum(s.messages_in for s in links),
            bad_frames=sum(s.bad_frames for s in links),
            unknown_ids=sum(s.unknown_ids for s in links),
            crc_errors=sum(s.crc_errors for s in links),
            bad_signatures=sum(s.bad_signatures for s in links),
            parse_exceptions=sum(s.parse_exceptions for s in links),
            messages_out=sum(s.messages_out for s in links),
            commands={i: h.stats.commands for i, h in self.vehicles.items()},
            set_attitude_target={i: h.stats.set_attitude_target for i, h in self.vehicles.items()},
            set_attitude_target_used={i: h.stats.set_attitude_target_used
                                      for i, h in self.vehicles.items()},
            detections={i: h.stats.detections for i, h in self.vehicles.items()},
        )

    # --- messages in --------------------------------------------------------------------------

    def _sink(self, handle: EmulatedVehicle) -> Callable[[list[Any], Peer], None]:
        def sink(msgs: list[Any], peer: Peer) -> None:
            t_s = self.clock.now_s()
            for msg in msgs:
                try:
                    replies = handle.sim.handle(msg, t_s)
                except Exception:  # one odd message must not stop the vehicle
                    log.exception("vehicle %d failed on %s", handle.sysid, msg.get_type())
                    continue
                if replies:
                    for link in handle.links:
                        link.broadcast(replies)
        return sink

    # --- simulation ---------------------------------------------------------------------------

    def _physics_tick(self) -> None:
        dt = self._dt_s
        t0 = self._ticks * dt
        wind = self.wind_ne_m_s
        for handle in self.vehicles.values():
            handle.sim.step(t0, dt, wind)
        self._target = self._script.advance(self._target, dt)
        self._gust = step_gust(self.scenario.wind, self._gust, dt, self._wind_rng)
        self._ticks += 1
        t1 = self._ticks * dt
        self.clock.advance_to(max(t1, self.clock.now_s()))
        down_target = 0.0  # the ground target is on the origin's level
        for handle in self.vehicles.values():
            out = handle.sim.due(t1)
            sensor = handle.sensor
            if sensor is not None:
                st = handle.sim.state
                det = sensor.measure(t1, st.north_m, st.east_m, self._target)
                if det is not None:
                    out.append(handle.sim.detection_message(
                        det, down_target + st.alt_m, self.scenario.sensor.sigma_down_m,
                        self.scenario.target.target_id))
                    if self.truth.enabled:
                        self.truth.write({
                            "kind": "detection", "t_s": t1, "sysid": handle.sysid,
                            "range_m": det.range_m, "bearing_rad": det.bearing_rad,
                            "sigma_range_m": det.sigma_range_m,
                            "sigma_bearing_rad": det.sigma_bearing_rad,
                            "observer_north_m": det.observer_north_m,
                            "observer_east_m": det.observer_east_m})
            if out:
                for link in handle.links:
                    link.broadcast(out)
            self._log_events(handle)
        if self._ticks % self._truth_every == 0:
            self._write_state()

    def _log_events(self, handle: EmulatedVehicle) -> None:
        events = handle.sim.autopilot.events
        while handle.events_logged < len(events):
            ev = events[handle.events_logged]
            handle.events_logged += 1
            self.truth.write({"kind": "event", "t_s": ev.t_s, "sysid": handle.sysid,
                              "event": ev.kind, "detail": ev.detail})

    def _write_state(self) -> None:
        if not self.truth.enabled:
            return
        tgt = self._target
        vehicles = []
        for handle in self.vehicles.values():
            s = handle.sim.state
            lat, lon, alt = handle.sim.telemetry.geodetic(s)
            vehicles.append({
                "sysid": handle.sysid, "north_m": s.north_m, "east_m": s.east_m,
                "alt_m": s.alt_m, "lat_deg": lat, "lon_deg": lon, "alt_amsl_m": alt,
                "heading_rad": s.heading_rad, "course_rad": s.course_rad,
                "airspeed_m_s": s.airspeed_m_s, "groundspeed_m_s": s.groundspeed_m_s,
                "roll_rad": s.bank_rad, "pitch_rad": handle.sim.telemetry.pitch_rad(s),
                "climb_rate_m_s": s.climb_rate_m_s, "mode": handle.mode_name,
                "armed": handle.armed})
        self.truth.write({
            "kind": "state", "t_s": self._ticks * self._dt_s,
            "target": {"north_m": tgt.north_m, "east_m": tgt.east_m,
                       "heading_rad": tgt.heading_rad, "speed_m_s": tgt.speed_m_s,
                       "turn_rate_rad_s": tgt.turn_rate_rad_s},
            "vehicles": vehicles})

    def _step_event(self, t_limit_s: float) -> bool:
        """Advance to the next event (physics tick or sleeper deadline) not after ``t_limit_s``."""
        t_phys = (self._ticks + 1) * self._dt_s
        t_event = min(t_phys, self.clock.next_deadline_s())
        if t_event > t_limit_s + 1e-12:
            return False
        if t_event >= t_phys - 1e-12:
            self._physics_tick()
        else:
            self.clock.advance_to(max(t_event, self.clock.now_s()))
        return True

    async def _run(self) -> None:
        try:
            await self._run_clock()
        except Exception as exc:  # CancelledError is a BaseException: it passes through
            # Waiters on the simulated clock must fail loudly, not hang.
            log.exception("simulation task failed")
            self.clock.fail(exc)
            raise

    async def _run_clock(self) -> None:
        loop = asyncio.get_running_loop()
        speedup = self.clock.speedup
        wall0 = loop.time()
        sim0 = self.clock.now_s()
        while True:
            t_phys = (self._ticks + 1) * self._dt_s
            t_event = min(t_phys, self.clock.next_deadline_s())
            delay = wall0 + (t_event - sim0) / speedup - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            elif delay < -0.25:
                # Overloaded: let simulated time fall behind rather than run a burst.
                wall0 -= delay
            self._step_event(t_event)
            await asyncio.sleep(0)

    async def advance(self, dt_s: float) -> None:
        """Lockstep: run ``dt_s`` of simulated time now, as fast as possible."""
        if self.clock.mode is not ClockMode.LOCKSTEP:
            raise RuntimeError("advance() is for lockstep mode; use run_for() or clock.sleep()")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        t_end = self.clock.now_s() + dt_s
        while self._step_event(t_end):
            # Let woken sleepers, socket reads and their replies run before the next event.
            await asyncio.sleep(0)
            await asyncio.sleep(0)
        if t_end > self.clock.now_s():
            self.clock.advance_to(t_end)
        await asyncio.sleep(0)

    async def run_for(self, duration_s: float) -> None:
        """Let ``duration_s`` of simulated time pass (any clock mode)."""
        if self.clock.mode is ClockMode.LOCKSTEP:
            await self.advance(duration_s)
        else:
            await self.clock.sleep(duration_s)

    async def wait_for(self, predicate: Callable[[], bool], timeout_s: float,
                       poll_s: float = 0.05) -> bool:
        """Wait (simulated time, any mode) until ``predicate()``; False on timeout."""
        t_end = self.clock.now_s() + timeout_s
        while not predicate():
            if self.clock.now_s() >= t_end:
                return False
            await self.run_for(min(poll_s, t_end - self.clock.now_s()))
        return True
