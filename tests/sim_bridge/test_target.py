"""Target scripts: exact kinematics, step-size independence, the paper's presets."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sim_bridge.world.target import (
    ManoeuvringTarget,
    TargetScript,
    TargetTruth,
    TurnSegment,
    WeavingTarget,
    make_target,
    paper_5_1_target,
    sample,
)


def _ode_reference(script: ManoeuvringTarget, t_end_s: float) -> tuple[float, float, float]:
    """Independent oracle: integrate n' = v cos psi, e' = v sin psi, psi' = omega(t)."""
    def rhs(t: float, y: list[float]) -> list[float]:
        return [script.speed_m_s * math.cos(y[2]), script.speed_m_s * math.sin(y[2]),
                script.turn_rate_at(t)]

    breaks = [0.0, 100.0, 150.0, 180.0, 250.0, 300.0, 380.0, t_end_s]
    y = [script.start_north_m, script.start_east_m, script.start_heading_rad]
    for a, b in itertools.pairwise(breaks):
        if b <= a:
            continue
        sol = solve_ivp(rhs, (a, min(b, t_end_s)), y, rtol=1e-12, atol=1e-10, method="DOP853")
        y = [float(v) for v in sol.y[:, -1]]
        if b >= t_end_s:
            break
    return y[0], y[1], y[2]


def test_paper_5_1_matches_an_ode_integration_over_400_s() -> None:
    script = paper_5_1_target()
    end = script.state_at(400.0)
    n, e, psi = _ode_reference(script, 400.0)
    assert math.hypot(end.north_m - n, end.east_m - e) < 1e-6
    assert abs(math.remainder(end.heading_rad - psi, 2 * math.pi)) < 1e-9


def test_paper_5_1_turn_rate_law() -> None:
    script = paper_5_1_target()
    assert script.turn_rate_at(50.0) == 0.0
    assert script.turn_rate_at(120.0) == pytest.approx(-0.0349)
    assert script.turn_rate_at(200.0) == pytest.approx(0.005 * 20.0)
    assert script.turn_rate_at(310.0) == pytest.approx(0.08 * math.sin(0.04 * math.pi * 10.0))
    assert script.turn_rate_at(390.0) == 0.0
    s0 = script.initial()
    assert (s0.north_m, s0.east_m, s0.speed_m_s) == (500.0, 500.0, 8.0)
    assert s0.heading_rad == pytest.approx(math.pi / 4)
    # Straight for the first 100 s at 45 degrees.
    s = script.state_at(100.0)
    assert s.north_m == pytest.approx(500.0 + 800.0 / math.sqrt(2.0), abs=1e-9)
    assert s.east_m == pytest.approx(500.0 + 800.0 / math.sqrt(2.0), abs=1e-9)


@settings(max_examples=25, deadline=None)
def _steps_agree_with_state_at(script: TargetScript, steps: list[float]) -> None:
    """Advancing by arbitrary steps lands where ``state_at`` says (to 1e-8 m)."""
    truth = script.initial()
    for dt in steps:
        truth = script.advance(truth, dt)
    ref = script.state_at(truth.t_s)
    assert math.hypot(truth.north_m - ref.north_m, truth.east_m - ref.east_m) < 1e-8
    assert abs(math.remainder(truth.heading_rad - ref.heading_rad, 2 * math.pi)) < 1e-12
    assert truth.turn_rate_rad_s == ref.turn_rate_rad_s


@given(st.lists(st.floats(0.01, 7.0), min_size=1, max_size=60))
def test_arbitrary_steps_agree_with_state_at(steps: list[float]) -> None:
    _steps_agree_with_state_at(paper_5_1_target(), steps)


def test_constant_turn_closes_its_circle() -> None:
    rate = 2 * math.pi / 100.0
    script = ManoeuvringTarget(0.0, 0.0, 0.3, 5.0, (TurnSegment(0.0, 1000.0, rate_rad_s=rate),))
    end = script.state_at(100.0)
    assert math.hypot(end.north_m, end.east_m) < 1e-9
    quarter = script.state_at(25.0)
    radius = 5.0 / rate
    assert math.hypot(quarter.north_m, quarter.east_m) == pytest.approx(radius * math.sqrt(2))


def test_weave_matches_its_velocity_law() -> None:
    script = WeavingTarget()
    for t in (0.0, 37.0, 125.0, 250.0, 333.3):
        s = script.state_at(t)
        assert s.vel_north_m_s == pytest.approx(8.0)
        assert s.vel_east_m_s == pytest.approx(4 * math.pi * math.cos(math.pi * t / 250.0))
    # Position by central difference equals the velocity law.
    h = 1e-3
    a, b = script.state_at(60.0 - h), script.state_at(60.0 + h)
    assert (b.east_m - a.east_m) / (2 * h) == pytest.approx(
        4 * math.pi * math.cos(math.pi * 60.0 / 250.0), rel=1e-6)
    psi_a, psi_b = a.heading_rad, b.heading_rad
    assert (psi_b - psi_a) / (2 * h) == pytest.approx(script.state_at(60.0).turn_rate_rad_s,
                                                      rel=1e-5)
    assert script.initial().north_m == 200.0 and script.initial().east_m == 200.0


def test_static_and_straight_presets() -> None:
    st0 = make_target("static", north_m=600.0, east_m=600.0)
    assert st0.state_at(123.0).north_m == 600.0
    line = make_target("straight", heading_rad=math.pi / 2, speed_m_s=10.0)
    s = line.state_at(10.0)
    assert s.east_m == pytest.approx(100.0) and abs(s.north_m) < 1e-9


def test_random_target_is_seeded_and_bounded() -> None:
    a = make_target("random", seed=3).state_at(300.0)
    b = make_target("random", seed=3).state_at(300.0)
    c = make_target("random", seed=4).state_at(300.0)
    assert a == b
    assert a != c
    traj = sample(make_target("random", seed=3, max_turn_rate_rad_s=0.05), 1.0, 300.0)
    assert max(abs(t.turn_rate_rad_s) for t in traj) <= 0.05
    assert all(t.speed_m_s == 8.0 for t in traj)


def test_sample_hits_the_grid_and_unknown_preset_fails() -> None:
    traj = sample(paper_5_1_target(), 0.1, 400.0)
    assert len(traj) == 4001
    assert traj[-1].t_s == pytest.approx(400.0, abs=1e-9)
    assert isinstance(traj[0], TargetTruth)
    with pytest.raises(ValueError, match="unknown target preset"):
        make_target("nope")
    with pytest.raises(ValueError):
        paper_5_1_target().advance(traj[0], -1.0)


def test_heading_is_wrapped_but_continuous_in_vector_form() -> None:
    traj = sample(paper_5_1_target(), 0.5, 400.0)
    psi = np.array([t.heading_rad for t in traj])
    assert np.all(psi > -math.pi) and np.all(psi <= math.pi)
    d = np.abs(np.angle(np.exp(1j * np.diff(psi))))
    assert d.max() < 0.5 * 0.36 + 1e-9  # max turn rate 0.35 rad/s over 0.5 s


def _battery_leg_kinds(script: ManoeuvringTarget, duration_s: float) -> set[str]:
    kinds = {"turn" if s.sine_amplitude_rad_s == 0.0 else "s-turn" for s in script.segments}
    covered = sum(min(s.t_end_s, duration_s) - s.t_start_s for s in script.segments)
    if covered < duration_s - 1e-9:
        kinds.add("straight")
    return kinds


def test_battery_target_is_seeded_and_its_turn_rate_bounded() -> None:
    a = make_target("battery", seed=5, speed_m_s=12.0, max_turn_rate_rad_s=0.08)
    assert a == make_target("battery", seed=5, speed_m_s=12.0, max_turn_rate_rad_s=0.08)
    assert a.state_at(250.0) != make_target("battery", seed=6, speed_m_s=12.0,
                                            max_turn_rate_rad_s=0.08).state_at(250.0)
    assert isinstance(a, ManoeuvringTarget) and a.name == "battery"
    for seed in range(20):
        script = make_target("battery", seed=seed, max_turn_rate_rad_s=0.08)
        assert isinstance(script, ManoeuvringTarget)
        t = np.arange(0.0, 300.0, 0.05)
        assert max(abs(script.turn_rate_at(float(x))) for x in t) <= 0.08
        assert all(s.t_end_s - s.t_start_s >= 5.0 for s in script.segments)
        for s in script.segments:
            if s.sine_amplitude_rad_s != 0.0:
                assert 20.0 <= 2 * math.pi / s.sine_frequency_rad_s <= 60.0
    with pytest.raises(ValueError, match="needs seed"):
        make_target("battery")


def test_battery_target_has_straight_legs_turns_and_s_turns() -> None:
    kinds = [_battery_leg_kinds(make_target("battery", seed=s), 300.0)  # type: ignore[arg-type]
             for s in range(10)]
    assert any(k == {"straight", "turn", "s-turn"} for k in kinds)


def test_battery_target_matches_an_ode_integration() -> None:
    script = make_target("battery", seed=4, speed_m_s=14.0, max_turn_rate_rad_s=0.1)
    assert isinstance(script, ManoeuvringTarget)
    assert any(s.sine_amplitude_rad_s != 0.0 for s in script.segments)

    def rhs(t: float, y: list[float]) -> list[float]:
        return [14.0 * math.cos(y[2]), 14.0 * math.sin(y[2]), script.turn_rate_at(t)]

    cuts = sorted({0.0, 300.0} | {b for s in script.segments for b in (s.t_start_s, s.t_end_s)
                                  if b < 300.0})
    y = [0.0, 0.0, script.start_heading_rad]
    for a, b in itertools.pairwise(cuts):
        sol = solve_ivp(rhs, (a, b), y, rtol=1e-12, atol=1e-10, method="DOP853")
        y = [float(v) for v in sol.y[:, -1]]
    end = script.state_at(300.0)
    assert math.hypot(end.north_m - y[0], end.east_m - y[1]) < 1e-6
    assert abs(math.remainder(end.heading_rad - y[2], 2 * math.pi)) < 1e-9


def test_battery_target_shorter_duration_is_a_prefix() -> None:
    long = make_target("battery", seed=2, duration_s=300.0)
    short = make_target("battery", seed=2, duration_s=100.0)
    assert short.state_at(90.0) == long.state_at(90.0)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31), st.lists(st.floats(0.01, 7.0), min_size=1, max_size=60))
def test_battery_target_arbitrary_steps_agree_with_state_at(seed: int,
                                                            steps: list[float]) -> None:
    _steps_agree_with_state_at(
        make_target("battery", seed=seed, speed_m_s=15.0, max_turn_rate_rad_s=0.1), steps)


def test_stop_and_go_brakes_stands_turns_and_leaves_with_a_continuous_velocity() -> None:
    from sim_bridge.world.target import StopAndGoTarget

    script = make_target("stop-and-go")
    assert isinstance(script, StopAndGoTarget)
    dt = 0.01
    states = [script.state_at(k * dt) for k in range(40001)]  # 400 s
    n = np.array([s.north_m for s in states])
    e = np.array([s.east_m for s in states])
    speed = np.array([s.speed_m_s for s in states])
    heading = np.array([s.heading_rad for s in states])
    # The position's rate is the stated velocity (central differences, constant-accel legs).
    vn = np.gradient(n, dt)[1:-1]
    ve = np.gradient(e, dt)[1:-1]
    assert np.allclose(vn, (speed * np.cos(heading))[1:-1], atol=2e-2)
    assert np.allclose(ve, (speed * np.sin(heading))[1:-1], atol=2e-2)
    # Continuous: no jump in position or velocity anywhere (the heading turns at rest).
    assert np.max(np.hypot(np.diff(n), np.diff(e))) <= 8.0 * dt + 1e-9
    assert np.max(np.abs(np.diff(speed))) <= 1.0 * dt + 1e-9
    # The first stop: brakes at 60 s for 8 s, stands 30 s, leaves turned 90 deg right.
    assert script.state_at(59.0).speed_m_s == 8.0
    assert script.state_at(64.0).speed_m_s == pytest.approx(4.0)
    stand = [script.state_at(t) for t in (68.5, 80.0, 97.5)]
    assert all(s.speed_m_s == 0.0 for s in stand)
    assert len({(round(s.north_m, 9), round(s.east_m, 9)) for s in stand}) == 1
    after = script.state_at(120.0)
    assert after.speed_m_s == 8.0
    assert after.heading_rad == pytest.approx(math.pi / 4 + math.pi / 2)
    assert after.turn_rate_rad_s == 0.0
    # It leaves at 98 s at 1 m/s^2: at 100 s, 2 m/s and 2 m from where it stood.
    start = script.initial()
    at_100 = script.state_at(100.0)
    assert at_100.speed_m_s == pytest.approx(2.0)
    assert math.hypot(at_100.north_m - stand[0].north_m,
                      at_100.east_m - stand[0].east_m) == pytest.approx(0.5 * 1.0 * 2.0**2)
    assert start.speed_m_s == 8.0


def test_stop_and_go_refuses_overlapping_stops_and_bad_values() -> None:
    from sim_bridge.world.target import StopAndGoTarget

    with pytest.raises(ValueError, match="time order"):
        StopAndGoTarget(stops=((60.0, 30.0, 0.0), (70.0, 5.0, 0.0)))  # 60 + 16 + 30 > 70
    with pytest.raises(ValueError, match="> 0"):
        StopAndGoTarget(accel_m_s2=0.0)
    with pytest.raises(ValueError, match="finite"):
        StopAndGoTarget(cruise_m_s=math.nan)
    with pytest.raises(ValueError, match="before"):
        StopAndGoTarget().state_at(-1.0)
