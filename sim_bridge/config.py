"""How to run the emulator: :class:`EmulatorConfig` (validated; units in the names).

Positions and altitudes come from the scenario (local NED about its origin,
altitude above the origin); this is only how to run it: personality, dynamics,
clock, addresses, seeds, parameter overrides, logs and rates (and, to try
another sensor on a scenario, its sensor kind).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from sim_bridge.autopilot.personality import PERSONALITIES, Personality
from sim_bridge.autopilot.telemetry import DEFAULT_EPOCH_S
from sim_bridge.dynamics.backend import DYNAMICS, DynamicsName, check_dynamics_turn_rate_ratio
from sim_bridge.scenario import SENSOR_KINDS, Scenario
from sim_bridge.transport import LinkSpec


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
    gcs: str | None = None  # a ground station's link too (vehicle i on PORT + i - 1)
    seed: int = 0
    params: Mapping[str, float] = field(default_factory=dict)  # parameter overrides
    truth_path: str | None = None
    truth_rate_hz: float = 10.0
    physics_rate_hz: float = 50.0
    epoch_s: float = DEFAULT_EPOCH_S
    stream_rates_hz: Mapping[int, float] | None = None  # default telemetry rates by msg id
    legacy_params: bool = False  # ArduPlane before 4.5: LIM_ROLL_CD, no GUIDED_TIMEOUT (3 s)
    signing_key: bytes | None = None  # 32 bytes: MAVLink 2 signing on every link
    dynamics: DynamicsName = "kinematic"  # or "jsbsim": the 6-DOF aircraft
    # Heading rate flown per g tan(bank)/V by the kinematic aircraft (its AirframeParams'
    # turn_rate_ratio): 1 a coordinated turn, 0.7 an ArduPlane as measured; [0.3, 1.5],
    # and only 1 with dynamics "jsbsim", whose turn is physical.
    turn_rate_ratio: float = 1.0
    # None: the scenario's; else replaces its SensorSpec.kind (range_bearing, camera, geo,
    # cooperative), the other sensor fields staying the scenario's.
    sensor_kind: str | None = None

    def __post_init__(self) -> None:
        if self.personality not in PERSONALITIES:
            raise ValueError(f"personality must be 'ardupilot' or 'px4', got {self.personality!r}")
        if not (math.isfinite(self.speedup) and 0.0 < self.speedup <= 1000.0):
            raise ValueError(f"speedup must be in (0, 1000], got {self.speedup}")
        if self.vehicles is not None and not 1 <= self.vehicles <= 250:
            raise ValueError("vehicles must be in 1..250")
        if self.listen is None and self.connect is None:
            raise ValueError("need a listen and/or a connect address")
        for url in (self.listen, self.connect, self.gcs):
            if url is not None:
                LinkSpec.parse(url)
        if not 1.0 <= self.physics_rate_hz <= 1000.0:
            raise ValueError("physics_rate_hz must be in [1, 1000]")
        if not 0.0 < self.truth_rate_hz <= self.physics_rate_hz:
            raise ValueError("truth_rate_hz must be in (0, physics_rate_hz]")
        if self.dynamics not in DYNAMICS:
            raise ValueError(f"dynamics must be one of {DYNAMICS}, got {self.dynamics!r}")
        check_dynamics_turn_rate_ratio(self.dynamics, self.turn_rate_ratio)
        if self.sensor_kind is not None and self.sensor_kind not in SENSOR_KINDS:
            raise ValueError(f"sensor_kind must be one of {SENSOR_KINDS}, got {self.sensor_kind!r}")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")
