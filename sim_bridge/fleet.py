"""The emulated vehicles of a scenario: each a SimVehicle with its target sensor and links.

Frame: local NED about the scenario origin (= home), altitude above it.

A vehicle starts where its :class:`~sim_bridge.scenario.VehicleSpec` says, in
its mode; starting in LOITER it is already on its loiter circle, in the steady
turn. The scenario's loiter radius becomes the autopilot's loiter-radius
parameter, the run's overrides apply after it.

The on-board sensor follows ``SensorSpec.kind``: ``range_bearing`` is
``EmulatedVehicle.sensor`` (a :class:`RangeBearingSensor`), which follows the
``SIM_TGT_*`` parameters: a change rebuilds it, keeping its noise stream;
``camera`` and ``geo`` are ``EmulatedVehicle.camera`` (a
:class:`~sim_bridge.world.camera_payload.CameraPayload`, components 100 and
154), whose frame rate follows SIM_TGT_RATE (0: no frames; the gimbal keeps
reporting); ``cooperative`` has no on-board sensor (and no component 100).
Each vehicle's sensor draws from its own stream, ``seed_for(seed, sysid)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from sim_bridge.autopilot.core import Autopilot, Event
from sim_bridge.autopilot.l1 import LoiterSpec
from sim_bridge.autopilot.params import ParamTable
from sim_bridge.autopilot.personality import personality_policy
from sim_bridge.autopilot.telemetry import TelemetryBuilder
from sim_bridge.autopilot.vehicle import (
    AUTOPILOT_COMPID,
    DEFAULT_AIRFRAME,
    SimVehicle,
    VehicleStats,
)
from sim_bridge.config import EmulatorConfig
from sim_bridge.dynamics.backend import Dynamics
from sim_bridge.dynamics.fixed_wing import GRAVITY_M_S2, AircraftState
from sim_bridge.scenario import Scenario, SensorSpec, VehicleSpec
from sim_bridge.transport import Link, LinkStats
from sim_bridge.world.camera import GimbalCamera, VehiclePose
from sim_bridge.world.camera_payload import CAMERA_COMPID, GIMBAL_COMPID, CameraPayload
from sim_bridge.world.sensor import RangeBearingSensor


class EmulatedVehicle:
    """A test's handle on one vehicle: truth, pilot actions, counters."""

    def __init__(self, sim: SimVehicle, sensor: RangeBearingSensor | None,
                 now_s: Callable[[], float], camera: CameraPayload | None = None) -> None:
        self.sim = sim
        self.sensor = sensor
        self.camera = camera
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
    def components(self) -> tuple[int, ...]:
        """The component ids the emulator is on this system."""
        comps = [AUTOPILOT_COMPID]
        if self.sim.sensor_component:
            comps.append(CAMERA_COMPID)
        if self.camera is not None:
            comps.append(GIMBAL_COMPID)
        return tuple(comps)

    def pose(self, t_s: float) -> VehiclePose:
        """The aircraft as the camera sees it at ``t_s`` (now; yaw as ATTITUDE reports it)."""
        return vehicle_pose(self.sim, t_s)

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
    def dynamics(self) -> Dynamics:
        return self.sim.dynamics

    @property
    def telemetry(self) -> TelemetryBuilder:
        return self.sim.telemetry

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


def seed_for(seed: int, *keys: int) -> int:
    """A seed of its own for each keyed stream of the run (0: wind, sysid: that vehicle's
    sensor, (256, sysid): the cooperative target's GNSS)."""
    return int(np.random.SeedSequence([seed, *keys]).generate_state(1)[0])


def make_vehicle(sysid: int, spec: VehicleSpec, config: EmulatorConfig, scenario: Scenario,
                 now_s: Callable[[], float]) -> EmulatedVehicle:
    """Vehicle ``sysid`` of the scenario, its sensor following its SIM_TGT_* parameters."""
    names = personality_policy(config.personality).generation(config.legacy_params).names
    overrides = {names.loiter_radius_m: names.loiter_radius_value(spec.loiter_radius_m,
                                                                  spec.loiter_ccw)}
    overrides.update(config.params)
    sensor = scenario.sensor
    sim = SimVehicle(
        sysid, config.personality, initial_state(spec, config.turn_rate_ratio),
        airframe=replace(DEFAULT_AIRFRAME, turn_rate_ratio=config.turn_rate_ratio),
        origin=scenario.origin,
        epoch_s=config.epoch_s, mode=spec.mode,
        initial_loiter=initial_loiter(spec) if spec.mode == "LOITER" else None,
        param_overrides=overrides, sensor_sigma_range_m=sensor.sigma_range_m,
        sensor_sigma_bearing_rad=sensor.sigma_bearing_rad, sensor_rate_hz=sensor.rate_hz,
        stream_rates_hz=dict(config.stream_rates_hz) if config.stream_rates_hz else None,
        legacy_params=config.legacy_params, dynamics=config.dynamics,
        sensor_component=sensor.kind != "cooperative")
    if sensor.kind != "range_bearing":
        camera = (make_camera(sim, sensor, config.seed, scenario)
                  if sensor.kind in ("camera", "geo") else None)
        chandle = EmulatedVehicle(sim, None, now_s, camera)
        if camera is not None:
            sim.payloads[CAMERA_COMPID] = camera.camera_command
            sim.payloads[GIMBAL_COMPID] = camera.gimbal_command

            def on_rate(name: str, value: float) -> None:
                if name == "SIM_TGT_RATE" and chandle.camera is not None:
                    chandle.camera.camera.set_rate(value, now_s())

            sim.params.on_change(on_rate)
        return chandle
    handle = EmulatedVehicle(sim, make_sensor(sim, sensor, config.seed, 0.0), now_s)

    def on_change(name: str, _value: float) -> None:
        if not name.startswith("SIM_TGT_"):
            return
        old = handle.sensor
        new = make_sensor(sim, sensor, config.seed, now_s())
        if old is not None and new is not None:
            new.rng = old.rng  # one noise stream per sensor for the whole run
        handle.sensor = new

    sim.params.on_change(on_change)
    return handle


def make_sensor(sim: SimVehicle, spec: SensorSpec, seed: int,
                t0_s: float) -> RangeBearingSensor | None:
    """The vehicle's target sensor as its SIM_TGT_* parameters set it (None: rate 0, off)."""
    rate = sim.params["SIM_TGT_RATE"]
    if rate <= 0.0:
        return None
    return RangeBearingSensor(
        sigma_range_m=sim.params["SIM_TGT_RNG_SD"],
        sigma_bearing_rad=sim.params["SIM_TGT_BRG_SD"], rate_hz=rate,
        max_range_m=spec.max_range_m, dropout_probability=spec.dropout_probability,
        seed=seed_for(seed, sim.sysid), t0_s=t0_s, sensor_id=sim.sysid)


def make_camera(sim: SimVehicle, spec: SensorSpec, seed: int,
                scenario: Scenario) -> CameraPayload:
    """The vehicle's gimbal camera (``kind`` camera or geo), seeded ``seed_for(seed, sysid)``."""
    camera, errors, limits, neutral = spec.camera_parts()
    model = GimbalCamera(camera, errors, limits, neutral, rate_hz=sim.params["SIM_TGT_RATE"],
                         gimbal_rate_hz=spec.gimbal_rate_hz, seed=seed_for(seed, sim.sysid),
                         geolocate=spec.kind == "geo")
    payload = CameraPayload(sim.sysid, model, scenario.origin)
    payload.default_rate_hz = spec.rate_hz
    return payload


def vehicle_pose(sim: SimVehicle, t_s: float) -> VehiclePose:
    """Position and yaw (as ATTITUDE reports it) of the aircraft now, stamped ``t_s``."""
    return pose_of(sim.state, t_s)


def pose_of(s: AircraftState, t_s: float) -> VehiclePose:
    """The camera's view of an aircraft state: position, yaw (as ATTITUDE reports it) and
    yaw rate (the body's where the dynamics have it, else the heading rate flown)."""
    rate = s.yaw_rate_rad_s if math.isfinite(s.yaw_rate_rad_s) else s.heading_rate_rad_s
    return VehiclePose(t_s, s.north_m, s.east_m, s.alt_m, TelemetryBuilder.yaw_rad(s), rate)


def initial_state(spec: VehicleSpec, turn_rate_ratio: float = 1.0) -> AircraftState:
    """The aircraft at t = 0; starting on its loiter circle, it is in the steady turn too
    (the bank that turns at V / R with the airframe's ``turn_rate_ratio``)."""
    bank = (math.atan(spec.airspeed_m_s**2
                      / (GRAVITY_M_S2 * spec.loiter_radius_m * turn_rate_ratio))
            * (-1.0 if spec.loiter_ccw else 1.0)) if spec.mode == "LOITER" else 0.0
    return AircraftState(0.0, spec.north_m, spec.east_m, spec.alt_m, spec.heading_rad,
                         spec.airspeed_m_s, bank_rad=bank, turn_rate_ratio=turn_rate_ratio)


def initial_loiter(spec: VehicleSpec) -> LoiterSpec:
    """A circle the vehicle is already on: centre one radius to the side it turns towards."""
    direction = -1 if spec.loiter_ccw else 1
    side = spec.heading_rad + direction * math.pi / 2
    return LoiterSpec(spec.north_m + spec.loiter_radius_m * math.cos(side),
                      spec.east_m + spec.loiter_radius_m * math.sin(side),
                      spec.loiter_radius_m, direction, spec.alt_m)
