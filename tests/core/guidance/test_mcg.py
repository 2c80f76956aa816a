"""MCG (moving-circle guidance) and the bank-feasibility helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.geometry import GRAVITY_M_S2
from companion.core.guidance import (
    CommandLimits,
    McgGains,
    McgMemory,
    OwnKinematics,
    TargetKinematics,
    accel_round_circle_m_s2,
    make_command,
    mcg,
    orbit_feasibility,
    orbit_peak_accel_m_s2,
)
from companion.core.guidance.mcg import follow_target

R = 200.0
VA = 25.0
BANK = math.radians(45.0)


def _on_circle(direction: str, wind: tuple[float, float] = (0.0, 0.0),
               bearing_rad: float = 0.0) -> OwnKinematics:
    """On the circle about the origin at ``bearing_rad``, the air heading that keeps
    the ground track on the tangent (crabbed into the wind)."""
    sign = 1.0 if direction == "cw" else -1.0
    tn, te = -sign * math.sin(bearing_rad), sign * math.cos(bearing_rad)
    # Va h + w = Vg t: solve for Vg and h.
    w_along = wind[0] * tn + wind[1] * te
    w_across_n, w_across_e = wind[0] - w_along * tn, wind[1] - w_along * te
    across = math.hypot(w_across_n, w_across_e)
    vg = w_along + math.sqrt(VA * VA - across * across)
    hn, he = (vg * tn - wind[0]) / VA, (vg * te - wind[1]) / VA
    return OwnKinematics(R * math.cos(bearing_rad), R * math.sin(bearing_rad), vg * tn, vg * te,
                         VA, math.atan2(he, hn))


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_on_the_circle_of_a_static_target_the_demand_is_the_circle_turn(direction: str) -> None:
    sign = 1.0 if direction == "cw" else -1.0
    out = mcg(_on_circle(direction), TargetKinematics(0.0, 0.0), (0.0, 0.0),
              McgGains(R, direction), BANK, math.nan)  # type: ignore[arg-type]
    assert out.lateral_accel_m_s2 == pytest.approx(sign * VA * VA / R, rel=2e-3)
    assert out.radial_error_m == pytest.approx(0.0, abs=1e-9)
    assert not out.limited and not out.outrun


@pytest.mark.parametrize("bearing_deg", [0.0, 60.0, 90.0, 150.0, 180.0, 270.0])
def test_in_wind_the_feed_forward_is_the_turn_the_ground_track_needs(bearing_deg: float) -> None:
    """Where the aircraft is on the circle and on its tangent, the demand is
    Vg^2 / (R cos crab): the ground speed varying round the orbit, not V^2 / R."""
    wind = (0.0, 7.0)  # towards east
    own = _on_circle("cw", wind, math.radians(bearing_deg))
    out = mcg(own, TargetKinematics(0.0, 0.0), wind, McgGains(R, "cw"), BANK, math.nan)
    # Tangent at bearing lam (cw): (-sin lam, cos lam); angle from the wind direction.
    lam = math.radians(bearing_deg)
    beta = math.atan2(math.cos(lam), -math.sin(lam)) - math.atan2(7.0, 0.0)
    want = accel_round_circle_m_s2(VA, R, 7.0, beta)
    assert out.lateral_accel_m_s2 == pytest.approx(want, rel=5e-3)


def test_downwind_demand_is_the_feasibility_peak() -> None:
    wind = (0.0, 7.0)
    own = _on_circle("cw", wind, 0.0)  # north of the target, cw: flying east = downwind
    out = mcg(own, TargetKinematics(0.0, 0.0), wind, McgGains(R, "cw"), BANK, math.nan)
    assert out.lateral_accel_m_s2 == pytest.approx(orbit_peak_accel_m_s2(VA, R, 7.0), rel=5e-3)


@pytest.mark.parametrize("c", [0.0, 5.0, 12.0, 20.0, 24.0])
def test_peak_is_the_maximum_round_the_circle(c: float) -> None:
    grid = max(accel_round_circle_m_s2(VA, R, c, b) for b in np.linspace(-math.pi, math.pi, 3601))
    assert orbit_peak_accel_m_s2(VA, R, c) == pytest.approx(grid, rel=1e-6)


def test_min_radius_uses_exactly_the_usable_demand() -> None:
    f = orbit_feasibility(VA, R, 20.0, BANK, target_accel_m_s2=0.5, margin=0.85)
    assert not f.feasible
    assert orbit_peak_accel_m_s2(VA, f.min_radius_m, 20.0, 0.5) == pytest.approx(
        f.usable_accel_m_s2, rel=1e-12)
    assert orbit_feasibility(VA, R, 26.0, BANK).min_radius_m == math.inf  # outrun
    assert orbit_feasibility(VA, R, 5.0, BANK).feasible


def test_degrade_radius_flies_the_circle_that_fits_and_saturate_keeps_r() -> None:
    target = TargetKinematics(0.0, 0.0, 0.0, -14.0)  # into a 7 m/s wind: |c| = 21 m/s
    own = OwnKinematics(250.0, 0.0, 0.0, 25.0, VA, math.pi / 2)
    wind = (0.0, 7.0)
    sat = mcg(own, target, wind, McgGains(R, "cw"), BANK, 0.02)
    assert sat.limited and sat.radius_cmd_m == R
    rad = mcg(own, target, wind, McgGains(R, "cw", degrade="radius"), BANK, 0.02)
    fit = orbit_feasibility(VA, R, 21.0, BANK, margin=0.9)
    assert rad.limited and rad.radius_cmd_m == pytest.approx(fit.min_radius_m)
    # Moved towards a new wanted radius at radius_rate_m_s, not jumped.
    calm = mcg(own, TargetKinematics(0.0, 0.0), (0.0, 0.0), McgGains(R, "cw", degrade="radius"),
               BANK, 1.0, rad.memory)
    assert calm.radius_cmd_m == pytest.approx(fit.min_radius_m - 5.0)


def test_integral_builds_only_near_the_circle_unsaturated_and_stays_bounded() -> None:
    gains = McgGains(R, "cw")
    static = TargetKinematics(0.0, 0.0)
    own = OwnKinematics(R + 3.0, 0.0, 0.0, VA, VA, math.pi / 2)  # 3 m out, on the tangent
    mem = McgMemory()
    for _ in range(10):
        mem = mcg(own, static, (0.0, 0.0), gains, BANK, 1.0, mem).memory
    assert mem.integral_m == pytest.approx(3.0 * 10.0 / gains.integral_time_s)
    # Saturated (15 m out, on the tangent, asks for more than the bank limit): it holds.
    wide = OwnKinematics(R + 15.0, 0.0, 0.0, VA, VA, math.pi / 2)
    held = mcg(wide, static, (0.0, 0.0), gains, BANK, 1.0, mem)
    assert abs(held.lateral_accel_m_s2) > GRAVITY_M_S2 * math.tan(BANK)
    assert held.integral_m == mem.integral_m
    # Bounded.
    soft = McgGains(R, "cw", approach_length_m=300.0)
    near = mcg(own, static, (0.0, 0.0), soft, BANK, 1.0, McgMemory(integral_m=19.95))
    assert near.integral_m == soft.integral_limit_m
    # Far out it decays with T_i.
    far = OwnKinematics(R + 500.0, 0.0, 0.0, VA, VA, math.pi / 2)
    out = mcg(far, static, (0.0, 0.0), gains, BANK, 30.0, McgMemory(integral_m=10.0))
    assert out.integral_m == pytest.approx(10.0 * math.exp(-1.0))


def test_followed_target_has_no_lag_on_a_steady_turn_and_takes_a_new_track_at_once() -> None:
    gains = McgGains()
    w, v = 0.05, 12.0
    truth = [TargetKinematics(v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)),
                              v * math.cos(w * t), v * math.sin(w * t), w)
             for t in np.arange(0.0, 60.0, 0.05)]
    followed = truth[0]
    for k in truth[1:]:
        followed = follow_target(followed, k, 0.05, gains)
    last = truth[-1]
    assert math.hypot(followed.north_m - last.north_m, followed.east_m - last.east_m) < 1e-3
    jump = TargetKinematics(last.north_m + 500.0, last.east_m, 0.0, 0.0)
    assert follow_target(followed, jump, 0.05, gains) == jump


finite = st.floats(-5e3, 5e3)
speed = st.floats(0.0, 80.0)
angle = st.floats(-math.pi, math.pi)


@settings(max_examples=300, deadline=None)
@given(finite, finite, angle, st.floats(5.0, 40.0), speed, angle, st.floats(-0.5, 0.5),
       speed, angle, st.sampled_from(["cw", "ccw"]), st.sampled_from(["saturate", "radius"]),
       st.floats(0.0, 10.0))
def test_any_finite_input_gives_a_finite_limited_command(
        n: float, e: float, heading: float, va: float, vt: float, course_t: float,
        omega: float, w: float, wind_dir: float, direction: str, degrade: str,
        dt: float) -> None:
    """Targets faster than the aircraft and wind stronger than the airspeed included."""
    own = OwnKinematics(n, e, va * math.cos(heading) + w * math.cos(wind_dir),
                        va * math.sin(heading) + w * math.sin(wind_dir), va, heading)
    target = TargetKinematics(0.0, 0.0, vt * math.cos(course_t), vt * math.sin(course_t), omega)
    wind = (w * math.cos(wind_dir), w * math.sin(wind_dir))
    gains = McgGains(R, direction, degrade=degrade)  # type: ignore[arg-type]
    limits = CommandLimits()
    mem = McgMemory()
    for _ in range(3):
        out = mcg(own, target, wind, gains, limits.bank_limit_rad, dt, mem)
        mem = out.memory
        assert math.isfinite(out.lateral_accel_m_s2)
        assert math.isfinite(out.integral_m) and abs(out.integral_m) <= gains.integral_limit_m
        assert math.isfinite(out.radius_cmd_m) and out.radius_cmd_m >= R
        cmd = make_command(0.0, out.lateral_accel_m_s2, va, limits)
        assert cmd.is_finite() and abs(cmd.bank_rad) <= limits.bank_limit_rad
    # Outrun is judged on the target MCG flies about (low-passed, carried along its turn),
    # not on the input: a turning target's velocity there has rotated.
    flown = out.memory.target
    assert flown is not None
    c = math.hypot(wind[0] - flown.vel_north_m_s, wind[1] - flown.vel_east_m_s)
    if c < va * 0.999:
        assert not out.outrun


def test_outrun_flies_the_edge_of_the_reachable_cone() -> None:
    """Target at 40 m/s, aircraft at 25 m/s: the relative velocity can only point
    within asin(25/40) of -v_t; the law picks that cone's edge nearest u."""
    target = TargetKinematics(0.0, 0.0, 40.0, 0.0)
    own = OwnKinematics(-500.0, 0.0, 25.0, 0.0, VA, 0.0)  # behind it, flying after it
    out = mcg(own, target, (0.0, 0.0), McgGains(R, "cw"), BANK, math.nan)
    assert out.outrun
    va_n, va_e = VA * math.cos(out.heading_cmd_rad), VA * math.sin(out.heading_cmd_rad)
    rel = (va_n - 40.0, va_e)
    cone = math.degrees(math.asin(VA / 40.0))
    off = math.degrees(abs(math.atan2(rel[1], rel[0]) - math.pi) % (2 * math.pi))
    assert min(off, 360.0 - off) == pytest.approx(cone, abs=1e-6)


@pytest.mark.parametrize("eta", [0.7, 1.0, 1.2])
def test_turn_ratio_estimate_finds_the_turn_the_bank_gives(eta: float) -> None:
    """An aircraft at 25 deg bank in calm air whose course turns at eta g tan(bank) / V."""
    from companion.core.guidance.mcg import TurnRatio

    gains = McgGains()
    bank, dt = math.radians(25.0), 0.05
    rate = eta * GRAVITY_M_S2 * math.tan(bank) / VA
    est = TurnRatio()
    for k in range(int(60.0 / dt)):
        course = rate * k * dt
        own = OwnKinematics(0.0, 0.0, VA * math.cos(course), VA * math.sin(course), VA, course)
        est = est.update(own, bank, (0.0, 0.0), dt, gains)
    assert est.ratio(gains) == pytest.approx(eta, abs=0.015)
    # Off: the coordinated turn is assumed.
    assert est.ratio(McgGains(turn_ratio_time_s=0.0)) == 1.0


def test_turn_ratio_takes_no_evidence_flying_straight_or_without_a_roll() -> None:
    from companion.core.guidance.mcg import TurnRatio

    gains = McgGains()
    est = TurnRatio()
    for k in range(200):
        own = OwnKinematics(0.0, 0.0, VA, 0.0, VA, 0.0)
        est = est.update(own, 0.0 if k % 2 else math.nan, (0.0, 0.0), 0.05, gains)
    assert (est.xy, est.xx) == (0.0, 0.0) and est.ratio(gains) == 1.0


def test_the_command_is_the_wanted_accel_over_the_estimated_ratio() -> None:
    from companion.core.guidance.mcg import TurnRatio

    own, target = _on_circle("cw"), TargetKinematics(0.0, 0.0)
    base = mcg(own, target, (0.0, 0.0), McgGains(R, "cw"), BANK, math.nan)
    from companion.core.guidance.mcg import _RATIO_PRIOR as PRIOR

    low = McgMemory(turn=TurnRatio(xy=0.7 * (10.0 + PRIOR) - PRIOR, xx=10.0))  # ratio 0.7
    out = mcg(own, target, (0.0, 0.0), McgGains(R, "cw"), BANK, math.nan, low)
    assert out.turn_ratio == pytest.approx(0.7)
    assert out.lateral_accel_m_s2 == pytest.approx(base.lateral_accel_m_s2 / 0.7, rel=1e-9)
