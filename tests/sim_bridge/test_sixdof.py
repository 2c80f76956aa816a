"""The 6-DOF backend: the paper's UAV in JSBSim under the inner loops, real JSBSim, no mocks.

The figures each test measures are printed (``pytest -s`` shows them); the
bounds are the design's (trim inside the travel, a held turn, step responses
of the kind a real ArduPlane gives, a stall speed that follows from CLmax).
"""

from __future__ import annotations

import itertools
import math
import random
import time
from dataclasses import astuple, dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.dynamics import sixdof_loops as loops
from sim_bridge.dynamics.fixed_wing import GRAVITY_M_S2, AircraftState, AirframeParams, Controls
from sim_bridge.dynamics.sixdof import (
    SURFACE_TRAVEL_RAD,
    SixDofAircraft,
    SixDofParams,
    TrimError,
    params_for_airframe,
)
from sim_bridge.world.wind import WindModel, initial_gust, step_gust, wind_ne_m_s

DT_S = 0.02
START = AircraftState(t_s=0.0, north_m=0.0, east_m=0.0, alt_m=100.0, heading_rad=0.0,
                      airspeed_m_s=25.0)
ORIGIN_ALT_M = 488.0

# The airframe file's numbers: Beard and McLain (2012) Table E.2, geometry scaled
# to 28.875 kg at the Aerosonde's wing loading.
MASS_KG = 28.875
WING_AREA_M2 = 1.176389
SPAN_M = 4.234798
CL0, CL_ALPHA, CL_DE = 0.28, 3.45, -0.36
CM0, CM_ALPHA, CM_DE = -0.02338, -0.38, -0.5
BLEND_M, BLEND_ALPHA0_RAD = 50.0, 0.4712
CROLL_P, CROLL_DA = -0.26, 0.08


def _isa_density_kg_m3(alt_amsl_m: float) -> float:
    """ISA troposphere density (JSBSim's standard atmosphere)."""
    return float(1.225 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 4.25588)


def _lift_coefficient(alpha_rad: float) -> float:
    """Beard and McLain's lift (section 4.2.1): linear, blended into a flat plate past alpha0."""
    e1 = math.exp(-BLEND_M * (alpha_rad - BLEND_ALPHA0_RAD))
    e2 = math.exp(BLEND_M * (alpha_rad + BLEND_ALPHA0_RAD))
    sigma = (1.0 + e1 + e2) / ((1.0 + e1) * (1.0 + e2))
    flat = 2.0 * math.copysign(1.0, alpha_rad) * math.sin(alpha_rad) ** 2 * math.cos(alpha_rad)
    return (1.0 - sigma) * (CL0 + CL_ALPHA * alpha_rad) + sigma * flat


def _trimmed_clmax() -> tuple[float, float]:
    """(CLmax, alpha) with the elevator that zeroes the pitching moment (q = 0)."""
    best = (0.0, 0.0)
    for i in range(6000):
        alpha = i * 1e-4
        elevator = -(CM0 + CM_ALPHA * alpha) / CM_DE
        if abs(elevator) <= SURFACE_TRAVEL_RAD:
            best = max(best, (_lift_coefficient(alpha) + CL_DE * elevator, alpha))
    return best


@dataclass(frozen=True, slots=True)
class Sample:
    state: AircraftState
    alpha_rad: float
    beta_rad: float


def _fly(ac: SixDofAircraft, state: AircraftState, controls: Controls, seconds: float,
         wind: tuple[float, float] = (0.0, 0.0),
         record: list[Sample] | None = None) -> AircraftState:
    for _ in range(round(seconds / DT_S)):
        state = ac.step(state, controls, wind, DT_S)
        if record is not None:
            record.append(Sample(state, ac.alpha_rad, ac.beta_rad))
    return state


def _crossing_s(samples: list[Sample], t0_s: float, level_rad: float) -> float:
    """First time after ``t0_s`` the bank reaches ``level_rad`` (linear between samples)."""
    prev_t, prev_b = t0_s, 0.0
    for s in samples:
        t, b = s.state.t_s - t0_s, s.state.bank_rad
        if b >= level_rad:
            return prev_t + (t - prev_t) * (level_rad - prev_b) / (b - prev_b)
        prev_t, prev_b = t, b
    raise AssertionError(f"bank never reached {math.degrees(level_rad):.1f} deg")


def _turn_ratio(samples: list[Sample]) -> float:
    """Achieved heading rate over the samples / the mean g tan(bank) / V."""
    turned = sum(math.remainder(b.state.heading_rad - a.state.heading_rad, 2 * math.pi)
                 for a, b in itertools.pairwise(samples))
    rate = turned / (samples[-1].state.t_s - samples[0].state.t_s)
    bank = sum(s.state.bank_rad for s in samples) / len(samples)
    va = sum(s.state.airspeed_m_s for s in samples) / len(samples)
    return rate / (GRAVITY_M_S2 * math.tan(bank) / va)


@dataclass(frozen=True, slots=True)
class BankStep:
    """A bank step from straight and level at 25 m/s, 100 m, after 1 s of level flight."""

    bank_cmd_rad: float
    t0_s: float
    samples: list[Sample]


def _bank_step(bank_deg: float, seconds: float) -> BankStep:
    ac = SixDofAircraft(START)
    s = _fly(ac, START, Controls(0.0, 25.0, 100.0), 1.0)
    samples: list[Sample] = []
    _fly(ac, s, Controls(math.radians(bank_deg), 25.0, 100.0), seconds, record=samples)
    return BankStep(math.radians(bank_deg), s.t_s, samples)


@pytest.fixture(scope="module")
def turn_30() -> BankStep:
    return _bank_step(30.0, 25.0)


@pytest.fixture(scope="module")
def turn_45() -> BankStep:
    return _bank_step(45.0, 20.0)


# --- (a) trim and straight and level ---------------------------------------------------------


def test_airframe_file_lies_beside_the_module() -> None:
    import sim_bridge.dynamics.sixdof as sixdof

    xml = Path(sixdof.__file__).parent / "aircraft" / "paper_uav" / "paper_uav.xml"
    assert xml.is_file()
    assert "Beard" in xml.read_text()


def test_trim_straight_and_level_at_25_m_s_matches_the_coefficients() -> None:
    ac = SixDofAircraft(START)
    trim = ac.trim
    print(f"\ntrim at 25 m/s: alpha {math.degrees(trim.alpha_rad):.2f} deg, elevator "
          f"{math.degrees(trim.elevator_rad):.2f} deg, throttle {trim.throttle:.3f}")
    assert 0.05 < trim.throttle < 0.6
    assert abs(trim.elevator_rad) < SURFACE_TRAVEL_RAD
    assert math.radians(2.0) < trim.alpha_rad < math.radians(8.0)
    # The closed form of the linear model (lift = weight, zero pitching moment)
    # gives the same angles; thrust's lift share moves them by < 0.2 deg.
    q_pa = 0.5 * _isa_density_kg_m3(ORIGIN_ALT_M + 100.0) * 25.0**2
    cl = MASS_KG * GRAVITY_M_S2 / (q_pa * WING_AREA_M2)
    det = CL_ALPHA * CM_DE - CL_DE * CM_ALPHA
    alpha = ((cl - CL0) * CM_DE + CL_DE * CM0) / det
    elevator = (-CM0 * CL_ALPHA - CM_ALPHA * (cl - CL0)) / det
    print(f"closed form: CL {cl:.3f}, alpha {math.degrees(alpha):.2f} deg, elevator "
          f"{math.degrees(elevator):.2f} deg")
    assert trim.alpha_rad == pytest.approx(alpha, abs=math.radians(0.2))
    assert trim.elevator_rad == pytest.approx(elevator, abs=math.radians(0.3))


def test_thirty_seconds_of_constant_controls_hold_altitude_and_airspeed() -> None:
    ac = SixDofAircraft(START)
    samples: list[Sample] = []
    _fly(ac, START, Controls(0.0, 25.0, 100.0), 30.0, record=samples)
    alt_err = max(abs(s.state.alt_m - 100.0) for s in samples)
    va_err = max(abs(s.state.airspeed_m_s - 25.0) for s in samples)
    print(f"\n30 s level: altitude within {alt_err:.3f} m, airspeed within {va_err:.4f} m/s")
    assert alt_err < 2.0
    assert va_err < 0.5


# --- (b) a held turn --------------------------------------------------------------------------


def test_steady_30_deg_turn_holds_bank_and_altitude(turn_30: BankStep) -> None:
    settled = [s for s in turn_30.samples if s.state.t_s - turn_30.t0_s > 5.0]
    bank_err = max(abs(s.state.bank_rad - turn_30.bank_cmd_rad) for s in settled)
    alt_lost = 100.0 - min(s.state.alt_m for s in turn_30.samples)
    ratio = _turn_ratio(settled)
    beta = max(abs(s.beta_rad) for s in settled)
    print(f"\n30 deg turn: bank within {math.degrees(bank_err):.2f} deg, altitude lost "
          f"{alt_lost:.2f} m, turn rate / (g tan(bank)/V) = {ratio:.3f}, "
          f"|sideslip| <= {math.degrees(beta):.2f} deg")
    assert bank_err < math.radians(1.0)
    assert alt_lost < 5.0
    assert 0.6 < ratio < 1.05


# --- (c) step responses -----------------------------------------------------------------------


def test_bank_step_0_to_30_deg_rise_and_overshoot(turn_30: BankStep) -> None:
    cmd = turn_30.bank_cmd_rad
    rise = (_crossing_s(turn_30.samples, turn_30.t0_s, 0.9 * cmd)
            - _crossing_s(turn_30.samples, turn_30.t0_s, 0.1 * cmd))
    lag = _crossing_s(turn_30.samples, turn_30.t0_s, (1.0 - math.exp(-1.0)) * cmd)
    overshoot = max(0.0, max(s.state.bank_rad for s in turn_30.samples) - cmd) / cmd
    print(f"\nbank step 0 -> 30 deg: rise (10-90 %) {rise:.2f} s, 63 % at {lag:.2f} s, "
          f"overshoot {100 * overshoot:.1f} %")
    assert 0.3 < rise < 1.5
    assert overshoot < 0.15


def test_turn_entry_at_45_deg_loses_little_altitude(turn_45: BankStep) -> None:
    alt_lost = 100.0 - min(s.state.alt_m for s in turn_45.samples)
    settled = [s for s in turn_45.samples if s.state.t_s - turn_45.t0_s > 5.0]
    ratio = _turn_ratio(settled)
    bank_err = max(abs(s.state.bank_rad - turn_45.bank_cmd_rad) for s in settled)
    print(f"\n45 deg turn entry: altitude lost {alt_lost:.2f} m, bank within "
          f"{math.degrees(bank_err):.2f} deg, turn rate / (g tan(bank)/V) = {ratio:.3f}")
    assert alt_lost < 10.0
    assert bank_err < math.radians(1.0)
    assert 0.6 < ratio < 1.05


def test_airspeed_step_25_to_30_settles() -> None:
    ac = SixDofAircraft(START)
    samples: list[Sample] = []
    _fly(ac, START, Controls(0.0, 30.0, 100.0), 25.0, record=samples)
    outside = [s.state.t_s for s in samples if abs(s.state.airspeed_m_s - 30.0) > 0.5]
    settle = max(outside, default=0.0)
    overshoot = max(s.state.airspeed_m_s for s in samples) - 30.0
    alt_dev = max(abs(s.state.alt_m - 100.0) for s in samples)
    print(f"\nairspeed step 25 -> 30 m/s: within 0.5 m/s from {settle:.1f} s on, overshoot "
          f"{max(overshoot, 0.0):.2f} m/s, altitude within {alt_dev:.2f} m, end throttle "
          f"{ac.surfaces.throttle:.3f}")
    assert settle < 15.0
    assert abs(samples[-1].state.airspeed_m_s - 30.0) < 0.2
    assert alt_dev < 3.0


# --- (d) stall and roll authority -------------------------------------------------------------


def test_stall_speed_follows_from_clmax() -> None:
    clmax, alpha_max = _trimmed_clmax()
    rho = _isa_density_kg_m3(ORIGIN_ALT_M + 100.0)
    v_stall = math.sqrt(2.0 * MASS_KG * GRAVITY_M_S2 / (rho * WING_AREA_M2 * clmax))
    print(f"\ntrimmed CLmax {clmax:.3f} at alpha {math.degrees(alpha_max):.1f} deg: stall speed "
          f"{v_stall:.2f} m/s at {ORIGIN_ALT_M + 100.0:.0f} m AMSL")
    assert 13.0 < v_stall < 20.0
    above = SixDofAircraft(AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 1.05 * v_stall))
    assert above.trim.alpha_rad < alpha_max
    with pytest.raises(TrimError, match="no straight and level trim"):
        SixDofAircraft(AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 0.95 * v_stall))


def test_roll_rate_at_full_aileron() -> None:
    ac = SixDofAircraft(START)
    trim = ac.trim
    s = START
    peak = 0.0
    for _ in range(40):
        s = ac.step_surfaces(s, SURFACE_TRAVEL_RAD, trim.elevator_rad, 0.0, trim.throttle,
                             (0.0, 0.0), DT_S)
        peak = max(peak, ac.body_rates_rad_s[0])
    damping_only = -CROLL_DA / CROLL_P * SURFACE_TRAVEL_RAD * 2.0 * 25.0 / SPAN_M
    print(f"\nfull aileron at 25 m/s: peak roll rate {math.degrees(peak):.0f} deg/s "
          f"(pb/2V {peak * SPAN_M / 50.0:.3f}); the roll damping alone predicts "
          f"{math.degrees(damping_only):.0f} deg/s")
    assert math.radians(60.0) < peak < math.radians(200.0)
    assert 0.8 < peak / damping_only < 1.6
    # Back under the loops, the aircraft rolls out of the upset and levels again.
    s = _fly(ac, s, Controls(0.0, 25.0, 100.0), 10.0)
    assert abs(s.bank_rad) < math.radians(2.0)
    assert abs(s.alt_m - 100.0) < 10.0


# --- (e) the step interface -------------------------------------------------------------------


def test_crosswind_7_m_s_ground_velocity_is_air_velocity_plus_wind() -> None:
    wind = (0.0, 7.0)
    ac = SixDofAircraft(START, wind_ne_m_s=wind)
    assert ac.state.airspeed_m_s == pytest.approx(25.0, abs=1e-6)
    s = ac.state
    worst = 0.0
    for _ in range(round(20.0 / DT_S)):
        prev = s
        s = ac.step(s, Controls(0.0, 25.0, 100.0), wind, DT_S)
        vn = (s.north_m - prev.north_m) / DT_S
        ve = (s.east_m - prev.east_m) / DT_S
        worst = max(worst, math.hypot(vn - s.vel_north_m_s, ve - s.vel_east_m_s))
        assert (s.wind_north_m_s, s.wind_east_m_s) == wind
    print(f"\n7 m/s crosswind: |ground velocity - (air velocity + wind)| <= {worst:.4f} m/s, "
          f"sideslip {math.degrees(ac.beta_rad):.3f} deg, crab "
          f"{math.degrees(s.course_rad - s.heading_rad):.1f} deg")
    assert worst < 0.1
    assert abs(s.course_rad - s.heading_rad) == pytest.approx(math.atan2(7.0, 25.0), abs=0.01)


def test_twenty_km_from_the_origin_the_frames_stay_consistent() -> None:
    """Position, velocity, wind and climb all in the origin's tangent plane, not the local one."""
    wind = (4.0, 3.0)
    initial = AircraftState(0.0, 20_000.0, 20_000.0, 150.0, math.radians(90.0), 25.0)
    ac = SixDofAircraft(initial, wind_ne_m_s=wind)
    s = ac.state
    assert s.heading_rad == pytest.approx(math.radians(90.0), abs=1e-9)
    assert abs(s.climb_rate_m_s) < 1e-6
    worst_v = worst_climb = 0.0
    for _ in range(round(10.0 / DT_S)):
        prev = s
        s = ac.step(s, Controls(0.0, 25.0, 150.0), wind, DT_S)
        vn = (s.north_m - prev.north_m) / DT_S
        ve = (s.east_m - prev.east_m) / DT_S
        worst_v = max(worst_v, math.hypot(vn - s.vel_north_m_s, ve - s.vel_east_m_s))
        worst_climb = max(worst_climb, abs((s.alt_m - prev.alt_m) / DT_S - s.climb_rate_m_s))
    assert worst_v < 0.1
    assert worst_climb < 0.01
    assert abs(s.alt_m - 150.0) < 0.5


def test_random_commands_in_gusty_wind_for_60_s_stay_finite() -> None:
    rng = random.Random(20240611)
    gen = np.random.default_rng(7)
    # The emulator's own wind: 5.8 m/s mean, Dryden-like gusts of 2 m/s.
    model = WindModel(mean_north_m_s=3.0, mean_east_m_s=-5.0, gust_sigma_m_s=2.0)
    gust = initial_gust(model, gen)
    params = SixDofParams()
    ac = SixDofAircraft(START, params, wind_ne_m_s=wind_ne_m_s(model, gust))
    s = ac.state
    controls = Controls(0.0, 25.0, 100.0)
    max_alpha = 0.0
    for i in range(round(60.0 / DT_S)):
        if i % 75 == 0:
            bank = rng.choice([math.radians(rng.uniform(-60.0, 60.0)), math.nan, math.inf])
            controls = Controls(bank, rng.uniform(18.0, 32.0), rng.uniform(80.0, 120.0))
        gust = step_gust(model, gust, DT_S, gen)
        s = ac.step(s, controls, wind_ne_m_s(model, gust), DT_S)
        max_alpha = max(max_alpha, ac.alpha_rad)
        values = (s.north_m, s.east_m, s.alt_m, s.heading_rad, s.airspeed_m_s, s.bank_rad,
                  s.climb_rate_m_s, s.roll_rate_rad_s, s.pitch_rad, s.yaw_rad,
                  s.pitch_rate_rad_s, s.yaw_rate_rad_s, ac.alpha_rad, ac.beta_rad,
                  ac.load_factor, *astuple(ac.surfaces))
        assert all(math.isfinite(v) for v in values), s
        assert abs(s.bank_rad) < params.bank_limit_rad + math.radians(5.0)
    print(f"\n60 s of random commands in gusts: max alpha {math.degrees(max_alpha):.1f} deg, "
          f"end altitude {s.alt_m:.1f} m")
    assert max_alpha < math.radians(21.0)
    assert 40.0 < s.alt_m < 160.0


def test_non_finite_commands_hold_the_last_value() -> None:
    ac = SixDofAircraft(START)
    s = _fly(ac, START, Controls(math.radians(20.0), 27.0, 110.0), 12.0)
    s = _fly(ac, s, Controls(math.nan, math.inf, -math.inf), 8.0)
    assert ac.commands == Controls(math.radians(20.0), 27.0, 110.0)
    assert s.bank_rad == pytest.approx(math.radians(20.0), abs=math.radians(1.0))
    assert s.airspeed_m_s == pytest.approx(27.0, abs=0.5)
    assert s.alt_m == pytest.approx(110.0, abs=2.0)


def test_commands_are_clamped_like_the_kinematic_model() -> None:
    params = SixDofParams(bank_limit_rad=math.radians(40.0))
    ac = SixDofAircraft(START, params)
    s = ac.step(START, Controls(math.radians(80.0), 50.0, 100.0), (0.0, 0.0), DT_S)
    assert ac.commands.bank_rad == pytest.approx(math.radians(40.0))
    assert ac.commands.airspeed_m_s == 35.0
    s = _fly(ac, s, Controls(-math.radians(80.0), 5.0, 100.0), 6.0)
    assert ac.commands.bank_rad == pytest.approx(-math.radians(40.0))
    assert ac.commands.airspeed_m_s == 15.0
    assert abs(s.bank_rad) < math.radians(41.0)


def test_step_advances_time_and_reports_the_body() -> None:
    initial = AircraftState(t_s=12.5, north_m=300.0, east_m=-200.0, alt_m=80.0,
                            heading_rad=math.radians(-120.0), airspeed_m_s=22.0)
    ac = SixDofAircraft(initial, wind_ne_m_s=(1.0, 2.0))
    s = ac.state
    assert (s.north_m, s.east_m, s.alt_m) == pytest.approx((300.0, -200.0, 80.0), abs=1e-3)
    assert s.heading_rad == pytest.approx(math.radians(-120.0), abs=1e-6)
    assert s.airspeed_m_s == pytest.approx(22.0, abs=1e-6)
    for dt in (0.01, 0.02, 0.05):
        s = ac.step(s, Controls(0.0, 22.0, 80.0), (1.0, 2.0), dt)
    assert s.t_s == pytest.approx(12.5 + 0.08)
    assert s.heading_rad == pytest.approx(math.radians(-120.0), abs=math.radians(0.5))
    roll, pitch, yaw = ac.attitude_rad
    assert (s.bank_rad, s.pitch_rad) == (roll, pitch)
    assert s.yaw_rad == pytest.approx(yaw - 2 * math.pi, abs=1e-4)
    assert ac.body_rates_rad_s[0] == s.roll_rate_rad_s
    assert ac.load_factor == pytest.approx(1.0, abs=0.05)
    assert ac.surfaces.throttle == pytest.approx(ac.surfaces.throttle_cmd, abs=0.05)
    with pytest.raises(ValueError, match="dt_s"):
        ac.step(s, Controls(0.0, 22.0, 80.0), (0.0, 0.0), 0.0)


def test_params_are_validated_and_take_the_airframe_limits() -> None:
    with pytest.raises(ValueError, match="bank_limit_rad"):
        SixDofParams(bank_limit_rad=0.0)
    with pytest.raises(ValueError, match="airspeed"):
        SixDofParams(airspeed_min_m_s=30.0, airspeed_max_m_s=20.0)
    with pytest.raises(ValueError, match="jsbsim_rate_hz"):
        SixDofParams(jsbsim_rate_hz=10.0)
    with pytest.raises(ValueError, match="roll time_constant_s"):
        SixDofParams(roll_time_constant_s=-1.0)
    airframe = AirframeParams(bank_limit_rad=math.radians(65.0), airspeed_min_m_s=18.0)
    params = params_for_airframe(airframe, roll_rate_p_s=0.25)
    assert params.bank_limit_rad == airframe.bank_limit_rad
    assert params.airspeed_min_m_s == 18.0
    assert params.roll_rate_p_s == 0.25


# --- the loops alone --------------------------------------------------------------------------


finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
angle = st.floats(min_value=-3.0, max_value=3.0)


@given(angle, angle, st.floats(-1.4, 1.4), finite, finite, finite,
       st.floats(1.0, 60.0), st.floats(1e-3, 0.1))
def test_roll_and_yaw_loops_stay_inside_the_travel(cmd: float, phi: float, theta: float,
                                                   p: float, q: float, r: float, va: float,
                                                   dt: float) -> None:
    params = SixDofParams()
    state, aileron = loops.roll_loop(loops.RollState(), cmd, phi, theta, p, q, r, va, dt,
                                     params.roll_gains())
    assert abs(aileron) <= SURFACE_TRAVEL_RAD
    assert abs(state.integrator_rad) <= params.roll_integrator_limit_rad
    ystate, rudder = loops.yaw_loop(loops.YawState(), phi / 3, phi, theta, r, va, dt,
                                    params.yaw_gains())
    assert abs(rudder) <= SURFACE_TRAVEL_RAD
    assert math.isfinite(ystate.integrator_rad)


@given(finite, st.floats(-50.0, 50.0), st.floats(1.0, 60.0), angle, finite,
       st.floats(1e-3, 0.1), angle, angle)
def test_tecs_and_pitch_loop_stay_inside_their_limits(alt: float, climb: float, va: float,
                                                      bank: float, alt_cmd: float, dt: float,
                                                      theta: float, alpha: float) -> None:
    params = SixDofParams()
    tg = params.tecs_gains()
    state, out = loops.tecs(loops.TecsState(0.3, 0.05, 25.0), alt, climb, va, bank, alt_cmd,
                            25.0, dt, tg)
    assert 0.0 <= out.throttle <= 1.0
    assert tg.pitch_min_rad <= out.pitch_dem_rad <= tg.pitch_max_rad
    assert math.isfinite(state.airspeed_rate_m_s2)
    pstate, elevator = loops.pitch_loop(loops.PitchState(0.1), out.pitch_dem_rad, bank, theta,
                                        climb / 10, alpha, va, dt, params.pitch_gains())
    assert abs(elevator) <= SURFACE_TRAVEL_RAD
    assert abs(pstate.integrator_rad) <= SURFACE_TRAVEL_RAD


# --- (f) the cost -----------------------------------------------------------------------------


def test_cost_of_60_simulated_seconds() -> None:
    t0 = time.process_time()
    ac = SixDofAircraft(START)
    init_s = time.process_time() - t0
    s = ac.state
    t1 = time.process_time()
    for i in range(round(60.0 / DT_S)):
        bank = math.radians(30.0) if (i // 500) % 2 else -math.radians(30.0)
        s = ac.step(s, Controls(bank, 25.0, 100.0), (3.0, -2.0), DT_S)
    cpu_s = time.process_time() - t1
    print(f"\ncost: load + trim {1e3 * init_s:.1f} ms CPU; {cpu_s / 60.0:.4f} CPU s per "
          f"simulated s ({60.0 / cpu_s:.0f}x real time) at 50 Hz steps, "
          f"{SixDofParams().jsbsim_rate_hz:.0f} Hz JSBSim")
    assert s.t_s == pytest.approx(60.0)
