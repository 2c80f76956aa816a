"""The emulator: N MAVLink fixed-wing vehicles, a ground target, sensors and wind, under asyncio.

Contract with clients (the companion service, GCSs, MAVSDK):

- vehicle i (1-based) is system ``i``: autopilot component 1 and, by the
  scenario's ``SensorSpec.kind`` (:mod:`sim_bridge.scenario`):
  ``range_bearing`` (the default): target sensor component 100
  (MAV_COMP_ID_CAMERA, own HEARTBEAT of type MAV_TYPE_CAMERA), which sends
  TARGET_RELATIVE detections (range/cross-range ``pos_std``; see
  :mod:`sim_bridge.autopilot.vehicle` for the exact encoding);
  ``camera`` / ``geo``: a gimbal camera, component 100 (CAMERA_TRACKING_IMAGE_STATUS,
  and with geo CAMERA_TRACKING_GEO_STATUS) and gimbal device component 154
  (GIMBAL_DEVICE_ATTITUDE_STATUS), pointed by the autopilot's region of
  interest (see :mod:`sim_bridge.world.camera_payload`);
  ``cooperative``: no sensor component; the target is system
  ``SensorSpec.coop_sysid`` (200), whose HEARTBEAT and GLOBAL_POSITION_INT (or
  FOLLOW_TARGET) frames go out on every link of every vehicle, unchanged, as
  the vehicles' telemetry radios would relay them
  (:mod:`sim_bridge.world.cooperative`);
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
        emu.vehicles[1].camera               # the gimbal camera (kinds camera, geo), or None
        emu.cooperative                      # the target as a MAVLink system (cooperative)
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
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sim_bridge.clock import ClockMode, SimClock
from sim_bridge.config import EmulatorConfig
from sim_bridge.fleet import EmulatedVehicle, make_vehicle, seed_for
from sim_bridge.scenario import load_scenario
from sim_bridge.transport import LinkSpec, Peer, Signing, open_link
from sim_bridge.truth import (
    TruthLog,
    camera_frame_record,
    cooperative_record,
    detection_record,
    event_record,
    gimbal_record,
    header_record,
    state_record,
)
from sim_bridge.world.camera import TrackStatus
from sim_bridge.world.cooperative import CooperativeTarget, GnssReceiver
from sim_bridge.world.target import TargetScript, TargetTruth, make_target
from sim_bridge.world.wind import GustState, initial_gust, step_gust, wind_ne_m_s

# The components the emulator is on each system with the default (range-bearing) sensor: the
# autopilot and the target sensor; a gimbal camera adds 154 (EmulatedVehicle.components).
OWN_COMPONENTS = (1, 100)  # MAV_COMP_ID_AUTOPILOT1, MAV_COMP_ID_CAMERA


def _routed_on(msg: Any, sysid: int, own: tuple[int, ...] = OWN_COMPONENTS) -> bool:
    """Whether an autopilot forwards ``msg`` to its other channels.

    Everything except what is addressed to one of its own components ``own``:
    broadcasts (no target, or target system 0), and what is for another system
    or for another component of this one. A message that the vehicle itself
    sent (its own system and component, echoed back) is not forwarded.
    """
    if msg.get_srcSystem() == sysid and msg.get_srcComponent() in own:
        return False
    target = getattr(msg, "target_system", 0)
    if target == 0:
        return True
    if target != sysid:
        return True
    return getattr(msg, "target_component", 0) not in own


# Names other modules import from here.
__all__ = ["EmulatedVehicle", "Emulator", "EmulatorConfig", "EmulatorStats"]

log = logging.getLogger(__name__)

# How far (wall s) an accelerated run may fall behind its schedule before simulated
# time is slowed instead of being run as a burst to catch up.
MAX_LAG_WALL_S = 0.25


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


class Emulator:
    """The MAVLink server side: vehicles, links, world and the simulation task."""

    def __init__(self, config: EmulatorConfig) -> None:
        self.config = config
        scenario = (load_scenario(config.scenario) if isinstance(config.scenario, str)
                    else config.scenario)
        if config.vehicles is not None:
            scenario = scenario.with_vehicle_count(config.vehicles)
        if config.sensor_kind is not None:
            scenario = replace(scenario, sensor=replace(scenario.sensor, kind=config.sensor_kind))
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
        self._wind_rng = np.random.default_rng(seed_for(config.seed, 0))
        self._gust: GustState = initial_gust(scenario.wind, self._wind_rng)
        self.vehicles: dict[int, EmulatedVehicle] = {}
        for i, spec in enumerate(scenario.vehicles, start=1):
            self.vehicles[i] = make_vehicle(i, spec, config, scenario, self.clock.now_s)
        for handle in self.vehicles.values():
            if handle.camera is not None:
                handle.camera.prime(handle.pose(0.0), self._target)
        self.cooperative = self._make_cooperative()
        self.truth = TruthLog(None)  # opened by start(), so an unstarted emulator holds no file
        self._task: asyncio.Task[None] | None = None
        self._started = False

    def _make_cooperative(self) -> CooperativeTarget | None:
        sensor, cfg = self.scenario.sensor, self.config
        if sensor.kind != "cooperative":
            return None
        if sensor.coop_sysid in self.vehicles or sensor.coop_sysid == 255:
            raise ValueError(f"coop_sysid {sensor.coop_sysid} is a vehicle's or the GCS's; "
                             f"vehicles are 1..{len(self.vehicles)}")
        receiver = GnssReceiver(sensor.gnss_errors(), sensor.coop_rate_hz,
                                seed_for(cfg.seed, 256, sensor.coop_sysid))
        signing = (Signing(cfg.signing_key, epoch_s=cfg.epoch_s)
                   if cfg.signing_key is not None else None)
        return CooperativeTarget(sensor.coop_sysid, receiver, self.scenario.origin,
                                 "follow_target" if sensor.coop_message == "follow_target"
                                 else "global_position_int", signing)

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
        self.truth.write(header_record(self.scenario, cfg.personality, cfg.epoch_s,
                                       len(self.vehicles), cfg.dynamics))
        self._write_state()
        try:
            for sysid, handle in self.vehicles.items():
                specs = []
                if cfg.listen is not None:
                    specs.append(LinkSpec.parse(cfg.listen).with_offset(sysid - 1))
                if cfg.connect is not None:
                    c = LinkSpec.parse(cfg.connect)
                    specs.append(c if cfg.connect_same_port else c.with_offset(sysid - 1))
                if cfg.gcs is not None:
                    specs.append(LinkSpec.parse(cfg.gcs).with_offset(sysid - 1))
                signing = (Signing(cfg.signing_key, epoch_s=cfg.epoch_s)
                           if cfg.signing_key is not None else None)
                for index, spec in enumerate(specs):
                    handle.links.append(await open_link(spec, sysid, self._sink(handle, index),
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

    def _sink(self, handle: EmulatedVehicle, index: int) -> Callable[[list[Any], Peer], None]:
        """What link ``index`` of a vehicle does with what it receives.

        The vehicle handles each message; with more than one link, a message not
        addressed to one of the vehicle's own components is also forwarded, as
        received, to the peers of its other links, as the autopilots route between
        their MAVLink channels (a companion's STATUSTEXT reaches the ground station).
        """
        def sink(msgs: list[Any], peer: Peer) -> None:
            t_s = self.clock.now_s()
            routed = len(handle.links) > 1
            for msg in msgs:
                if routed and _routed_on(msg, handle.sysid, handle.components):
                    raw = bytes(msg.get_msgbuf())
                    for j, link in enumerate(handle.links):
                        if j != index:
                            link.forward(raw)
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
        for handle in self.vehicles.values():
            out = handle.sim.due(t1)
            out.extend(self._detections(handle, t1))
            out.extend(self._camera(handle, t1))
            if out:
                for link in handle.links:
                    link.broadcast(out)
            self._log_events(handle)
        self._cooperative_frames(t1)
        if self._ticks % self._truth_every == 0:
            self._write_state()

    def _detections(self, handle: EmulatedVehicle, t_s: float) -> list[Any]:
        """The TARGET_RELATIVE the vehicle's sensor sends at ``t_s`` (none, or one)."""
        sensor = handle.sensor
        if sensor is None:
            return []
        st = handle.sim.state
        det = sensor.measure(t_s, st.north_m, st.east_m, self._target)
        if det is None:
            return []
        down_target = 0.0  # the ground target is on the origin's level
        msg = handle.sim.detection_message(det, down_target + st.alt_m,
                                           self.scenario.sensor.sigma_down_m,
                                           self.scenario.target.target_id)
        if self.truth.enabled:
            self.truth.write(detection_record(t_s, handle.sysid, det))
        return [msg]

    def _camera(self, handle: EmulatedVehicle, t_s: float) -> list[Any]:
        """What the vehicle's gimbal camera sends at ``t_s`` (its gimbal moved up to then)."""
        payload = handle.camera
        if payload is None:
            return []
        roi = handle.sim.roi
        tick = payload.tick(t_s, self._dt_s, handle.pose(t_s), self._target,
                            roi.ned if roi is not None else None)
        handle.sim.stats.detections += sum(f.status is TrackStatus.ACTIVE for f in tick.frames)
        if self.truth.enabled:
            for report in tick.reports:
                self.truth.write(gimbal_record(handle.sysid, report))
            for frame in tick.frames:
                geo = None
                if frame.geo is not None and payload.geolocates:
                    geo = self.scenario.origin.to_geodetic(frame.geo.north_m, frame.geo.east_m,
                                                           -frame.geo.down_m)
                self.truth.write(camera_frame_record(handle.sysid, frame, geo))
        return tick.outgoing

    def _cooperative_frames(self, t_s: float) -> None:
        """The cooperative target's frames, relayed on every link of every vehicle."""
        coop = self.cooperative
        if coop is None:
            return
        frames, fixes = coop.tick(t_s, self._target)
        for frame in frames:
            for handle in self.vehicles.values():
                for link in handle.links:
                    link.forward(frame)
        if self.truth.enabled:
            for fix in fixes:
                self.truth.write(cooperative_record(coop.sysid, coop.message, fix))

    def _log_events(self, handle: EmulatedVehicle) -> None:
        events = handle.sim.autopilot.events
        while handle.events_logged < len(events):
            event = events[handle.events_logged]
            handle.events_logged += 1
            self.truth.write(event_record(handle.sysid, event))

    def _write_state(self) -> None:
        if self.truth.enabled:
            self.truth.write(state_record(self._ticks * self._dt_s, self._target,
                                          self.vehicles.values()))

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
        self.clock.pace.start(wall0, sim0)
        while True:
            t_phys = (self._ticks + 1) * self._dt_s
            t_event = min(t_phys, self.clock.next_deadline_s())
            now = loop.time()
            delay = wall0 + (t_event - sim0) / speedup - now
            if delay > 0:
                await asyncio.sleep(delay)
            else:
                if delay < -MAX_LAG_WALL_S:
                    # Overloaded: simulated time slows down rather than run a burst.
                    wall0 -= delay
                    if self.clock.pace.fell_behind(-delay, now):
                        log.warning(
                            "event=clock_behind speedup=%.1f achieved=%.2f slowed_wall_s=%.1f "
                            "(the process cannot keep up; simulated time slows down)",
                            speedup, self.clock.pace.achieved_speedup(now, self.clock.now_s()),
                            self.clock.pace.slowed_wall_s)
                # Behind schedule there is no wall sleep between events: let what the
                # last one woke run first (sleepers, their sends, the replies to them),
                # as lockstep does, so the order of events does not depend on the load.
                await asyncio.sleep(0)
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
