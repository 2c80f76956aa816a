"""Kinematic fixed-wing model with inner-loop lags (paper eq. 1 plus autopilot).

Frame: local NED. ``heading_rad`` is the air-relative heading (from north,
clockwise); the ground velocity is airspeed along the heading plus the wind.
Bank is positive right-wing-down; a coordinated turn gives
``heading' = g tan(bank) / airspeed`` and the model flies
``heading' = turn_rate_ratio g tan(bank) / airspeed`` (1 by default; a real
ArduPlane was measured at about 0.7: sideslip, imperfect coordination). The
inner loops an autopilot closes are modelled as first-order lags: bank (time
constant ``bank_time_constant_s``, rate- and angle-limited), airspeed and altitude.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from sim_bridge.angles import wrap_angle

GRAVITY_M_S2 = 9.80665
TURN_RATE_RATIO_MIN = 0.3
TURN_RATE_RATIO_MAX = 1.5


def check_turn_rate_ratio(turn_rate_ratio: float) -> float:
    """``turn_rate_ratio`` itself when finite and in [0.3, 1.5], else a ValueError."""
    if not (math.isfinite(turn_rate_ratio)
            and TURN_RATE_RATIO_MIN <= turn_rate_ratio <= TURN_RATE_RATIO_MAX):
        raise ValueError(f"turn_rate_ratio must be finite and in [{TURN_RATE_RATIO_MIN:g}, "
                         f"{TURN_RATE_RATIO_MAX:g}], got {turn_rate_ratio}")
    return turn_rate_ratio


def turn_ratio_arg(text: str) -> float:
    """A ``--turn-ratio`` command-line value (every command that has one): the
    kinematic aircraft's turn_rate_ratio, or argparse's error."""
    try:
        return check_turn_rate_ratio(float(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


@dataclass(frozen=True, slots=True)
class AirframeParams:
    """Airframe and inner-loop parameters (units in the names, ranges checked)."""

    bank_time_constant_s: float = 0.5  # (0, 5]
    bank_limit_rad: float = math.radians(45.0)  # (0, 80 deg]
    roll_rate_limit_rad_s: float = math.radians(60.0)  # > 0
    airspeed_time_constant_s: float = 3.0  # > 0
    airspeed_min_m_s: float = 15.0
    airspeed_max_m_s: float = 35.0
    altitude_time_constant_s: float = 5.0  # > 0
    climb_rate_limit_m_s: float = 5.0  # > 0
    # Heading rate achieved per g tan(bank)/V; 1 is a coordinated turn, 0.7 what an
    # ArduPlane was measured to fly. Dimensionless, finite, in [0.3, 1.5]; the bank is
    # flown as commanded, only the heading rate it gives is scaled.
    turn_rate_ratio: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.bank_time_constant_s <= 5.0:
            raise ValueError(f"bank_time_constant_s {self.bank_time_constant_s} not in (0, 5]")
        if not 0.0 < self.bank_limit_rad <= math.radians(80.0):
            raise ValueError(f"bank_limit_rad {self.bank_limit_rad} not in (0, 80 deg]")
        for name in (
            "roll_rate_limit_rad_s",
            "airspeed_time_constant_s",
            "altitude_time_constant_s",
            "climb_rate_limit_m_s",
        ):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if not 0.0 < self.airspeed_min_m_s < self.airspeed_max_m_s:
            raise ValueError("need 0 < airspeed_min_m_s < airspeed_max_m_s")
        check_turn_rate_ratio(self.turn_rate_ratio)


@dataclass(frozen=True, slots=True)
class AircraftState:
    """Truth state of one aircraft."""

    t_s: float
    north_m: float
    east_m: float
    alt_m: float
    heading_rad: float
    airspeed_m_s: float
    bank_rad: float = 0.0
    climb_rate_m_s: float = 0.0
    roll_rate_rad_s: float = 0.0
    wind_north_m_s: float = 0.0
    wind_east_m_s: float = 0.0
    # Body attitude and rates where the dynamics have them (the 6-DOF model); NaN in
    # the kinematic model, whose telemetry derives pitch from the climb and the yaw
    # from the air-relative heading and the turn it flies (heading_rate_rad_s).
    pitch_rad: float = math.nan
    yaw_rad: float = math.nan
    pitch_rate_rad_s: float = math.nan
    yaw_rate_rad_s: float = math.nan
    # The airframe's turn_rate_ratio (heading rate flown per g tan(bank)/V, in
    # [0.3, 1.5]; the kinematic model's step sets it), so the state knows its turn.
    turn_rate_ratio: float = 1.0

    @property
    def vel_north_m_s(self) -> float:
        return self.airspeed_m_s * math.cos(self.heading_rad) + self.wind_north_m_s

    @property
    def vel_east_m_s(self) -> float:
        return self.airspeed_m_s * math.sin(self.heading_rad) + self.wind_east_m_s

    @property
    def groundspeed_m_s(self) -> float:
        return math.hypot(self.vel_north_m_s, self.vel_east_m_s)

    @property
    def course_rad(self) -> float:
        return math.atan2(self.vel_east_m_s, self.vel_north_m_s)

    @property
    def heading_rate_rad_s(self) -> float:
        """Heading rate flown at the current bank and airspeed (rad/s, clockwise
        positive): ``turn_rate_ratio g tan(bank) / V``, the coordinated turn at ratio 1."""
        return (self.turn_rate_ratio * GRAVITY_M_S2 * math.tan(self.bank_rad)
                / max(self.airspeed_m_s, 1.0))


@dataclass(frozen=True, slots=True)
class Controls:
    """Inner-loop set-points: bank, airspeed and altitude."""

    bank_rad: float
    airspeed_m_s: float
    alt_m: float


def step(
    state: AircraftState,
    controls: Controls,
    wind_ne_m_s: tuple[float, float],
    dt_s: float,
    params: AirframeParams,
) -> AircraftState:
    """Advance the aircraft by ``dt_s`` under ``controls`` and the given wind.

    Bank follows the (clamped) command through a rate-limited first-order lag;
    heading integrates ``params.turn_rate_ratio`` times the coordinated-turn rate
    exactly over the step (constant turn rate), so the path is a circular arc rather
    than a chord. The new state carries the ratio (``AircraftState.turn_rate_ratio``).
    """
    if dt_s <= 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    bank = _bank_after(state.bank_rad, controls.bank_rad, dt_s, params)
    va = _airspeed_after(state.airspeed_m_s, controls.airspeed_m_s, dt_s, params)
    climb = _climb_rate(state.alt_m, controls.alt_m, params)
    # The turn over the step at the mean airspeed and mean bank.
    va_mid = 0.5 * (va + state.airspeed_m_s)
    ratio = params.turn_rate_ratio
    omega = ratio * GRAVITY_M_S2 * math.tan(0.5 * (bank + state.bank_rad)) / max(va_mid, 1.0)
    dn_air, de_air = _arc_displacement(va_mid, omega, state.heading_rad, dt_s)
    wn, we = wind_ne_m_s
    # The constructor, not dataclasses.replace: every field is new, and replace()
    # re-reads the class's fields on each of the physics' 50 steps per second.
    return AircraftState(
        t_s=state.t_s + dt_s,
        north_m=state.north_m + dn_air + wn * dt_s,
        east_m=state.east_m + de_air + we * dt_s,
        alt_m=state.alt_m + climb * dt_s,
        heading_rad=wrap_angle(state.heading_rad + omega * dt_s),
        airspeed_m_s=va,
        bank_rad=bank,
        climb_rate_m_s=climb,
        roll_rate_rad_s=(bank - state.bank_rad) / dt_s,
        wind_north_m_s=wn,
        wind_east_m_s=we,
        turn_rate_ratio=ratio,
    )


def _bank_after(bank_rad: float, bank_cmd_rad: float, dt_s: float,
                params: AirframeParams) -> float:
    """Bank after the rate-limited first-order lag towards the clamped command."""
    bank_cmd = min(max(bank_cmd_rad, -params.bank_limit_rad), params.bank_limit_rad)
    if not math.isfinite(bank_cmd):
        bank_cmd = bank_rad
    roll_rate = (bank_cmd - bank_rad) / params.bank_time_constant_s
    roll_rate = min(max(roll_rate, -params.roll_rate_limit_rad_s), params.roll_rate_limit_rad_s)
    bank = bank_rad + roll_rate * dt_s
    # Never overshoot the command through the discrete step.
    if (bank - bank_cmd) * (bank_rad - bank_cmd) < 0.0:
        bank = bank_cmd
    return min(max(bank, -params.bank_limit_rad), params.bank_limit_rad)


def _airspeed_after(airspeed_m_s: float, airspeed_cmd_m_s: float, dt_s: float,
                    params: AirframeParams) -> float:
    """Airspeed after the first-order lag (exact over the step) towards the clamped command."""
    va_cmd = min(max(airspeed_cmd_m_s, params.airspeed_min_m_s), params.airspeed_max_m_s)
    if not math.isfinite(va_cmd):
        va_cmd = airspeed_m_s
    alpha_v = 1.0 - math.exp(-dt_s / params.airspeed_time_constant_s)
    return airspeed_m_s + alpha_v * (va_cmd - airspeed_m_s)


def _climb_rate(alt_m: float, alt_cmd_m: float, params: AirframeParams) -> float:
    """Climb rate of the altitude loop (first order, rate-limited)."""
    alt_cmd = alt_cmd_m if math.isfinite(alt_cmd_m) else alt_m
    climb = (alt_cmd - alt_m) / params.altitude_time_constant_s
    return min(max(climb, -params.climb_rate_limit_m_s), params.climb_rate_limit_m_s)


def _arc_displacement(airspeed_m_s: float, turn_rate_rad_s: float, heading_rad: float,
                      dt_s: float) -> tuple[float, float]:
    """(north, east) air-relative displacement of a constant-rate turn, integrated exactly."""
    psi0 = heading_rad
    psi1 = psi0 + turn_rate_rad_s * dt_s
    if abs(turn_rate_rad_s * dt_s) > 1e-9:
        return (airspeed_m_s / turn_rate_rad_s * (math.sin(psi1) - math.sin(psi0)),
                airspeed_m_s / turn_rate_rad_s * (math.cos(psi0) - math.cos(psi1)))
    # Straight flight: the arc formula divides by a vanishing turn rate.
    return airspeed_m_s * dt_s * math.cos(psi0), airspeed_m_s * dt_s * math.sin(psi0)
