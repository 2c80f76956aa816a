"""The aircraft behind the emulator: the kinematic model or JSBSim's 6-DOF one.

Both take the autopilot's set-points (:class:`~sim_bridge.dynamics.fixed_wing.Controls`:
bank, airspeed, altitude) every physics step and return the new
:class:`~sim_bridge.dynamics.fixed_wing.AircraftState` in the local NED frame about
the scenario's origin, so the autopilot, telemetry and truth log do not know which
one flies:

- ``kinematic`` (default): a point mass turning at exactly ``g tan(bank) / V``
  (times the airframe's ``turn_rate_ratio``, 1 by default) behind first-order
  bank, airspeed and altitude lags (``fixed_wing``); cheap.
- ``jsbsim``: the paper's UAV as a JSBSim airframe (``sixdof``), flown by the
  inner loops an autopilot runs (roll, energy, yaw); roll and pitch dynamics,
  sideslip, actuator limits. Its state carries the body attitude and rates and
  its control-surface deflections are read from :attr:`Dynamics.surfaces`
  (``docs/sixdof.md``).
"""

from __future__ import annotations

import math
from typing import Literal, Protocol

from sim_bridge.dynamics.fixed_wing import (
    AircraftState,
    AirframeParams,
    Controls,
    check_turn_rate_ratio,
    step,
)

DynamicsName = Literal["kinematic", "jsbsim"]
DYNAMICS: tuple[DynamicsName, ...] = ("kinematic", "jsbsim")


class SurfaceDeflections(Protocol):
    """Actual control-surface deflections (rad, after the actuators) and throttle (0..1)."""

    @property
    def aileron_rad(self) -> float: ...
    @property
    def elevator_rad(self) -> float: ...
    @property
    def rudder_rad(self) -> float: ...
    @property
    def throttle(self) -> float: ...


class Dynamics(Protocol):
    """One aircraft's dynamics: the autopilot's set-points in, the new state out."""

    name: DynamicsName
    surface_travel_rad: float  # full travel of each control surface (NaN: none)

    def step(self, state: AircraftState, controls: Controls,
             wind_ne_m_s: tuple[float, float], dt_s: float) -> AircraftState: ...

    @property
    def surfaces(self) -> SurfaceDeflections | None: ...


class KinematicDynamics:
    """``fixed_wing.step`` with its airframe: no surfaces to report."""

    name: DynamicsName = "kinematic"
    surface_travel_rad = math.nan

    def __init__(self, airframe: AirframeParams) -> None:
        self.airframe = airframe

    def step(self, state: AircraftState, controls: Controls,
             wind_ne_m_s: tuple[float, float], dt_s: float) -> AircraftState:
        return step(state, controls, wind_ne_m_s, dt_s, self.airframe)

    @property
    def surfaces(self) -> SurfaceDeflections | None:
        return None


def check_dynamics_turn_rate_ratio(name: DynamicsName, turn_rate_ratio: float) -> None:
    """A ValueError unless ``turn_rate_ratio`` is valid and ``name``'s aircraft can fly it.

    Only the kinematic aircraft scales its turn; the 6-DOF one turns as its
    aerodynamics make it (sideslip included), so it takes no ratio but 1.
    """
    check_turn_rate_ratio(turn_rate_ratio)
    if name != "kinematic" and turn_rate_ratio != 1.0:
        raise ValueError("turn_rate_ratio applies to the kinematic aircraft only; the 6-DOF "
                         f"airframe turns as its physics says (got {turn_rate_ratio:g} with "
                         f"dynamics {name!r})")


def make_dynamics(name: DynamicsName, initial: AircraftState, airframe: AirframeParams,
                  origin_lat_deg: float, origin_lon_deg: float,
                  origin_alt_m: float) -> Dynamics:
    """The named dynamics starting from ``initial`` (JSBSim is imported only when asked for).

    ``airframe``'s bank and airspeed limits hold for both models; its lag time
    constants and ``turn_rate_ratio`` only for the kinematic one (the 6-DOF aircraft
    has its own dynamics: a ratio other than 1 with it is a ValueError).
    """
    check_dynamics_turn_rate_ratio(name, airframe.turn_rate_ratio)
    if name == "kinematic":
        return KinematicDynamics(airframe)
    if name == "jsbsim":
        from sim_bridge.dynamics.sixdof import SixDofAircraft, params_for_airframe

        return SixDofAircraft(initial, params_for_airframe(airframe),
                              origin_lat_deg=origin_lat_deg, origin_lon_deg=origin_lon_deg,
                              origin_alt_m=origin_alt_m)
    raise ValueError(f"dynamics {name!r} not in {DYNAMICS}")


__all__ = ["DYNAMICS", "Dynamics", "DynamicsName", "KinematicDynamics", "SurfaceDeflections",
           "check_dynamics_turn_rate_ratio", "make_dynamics"]
