"""Phase-separation laws: ring geometry, stale peers, and bounded commands for any peer input."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.coordination import (
    CoordinationGains,
    PeerReport,
    airspeed_for_relative_speed,
    fresh_peers,
    improved_airspeed,
    paper_phase_accel,
    ring_gaps,
    ring_phase_errors_rad,
)
from companion.core.geometry import TWO_PI

G = CoordinationGains()
anything = st.floats(allow_nan=True, allow_infinity=True)
angle = st.floats(-10.0, 10.0)


@given(st.lists(angle, min_size=2, max_size=8), angle)
def test_ring_errors_are_wrapped_and_sum_to_zero(phases: list[float], shift: float) -> None:
    errs = ring_phase_errors_rad(phases)
    n = len(phases)
    assert len(errs) == n
    assert all(-TWO_PI / n - 1e-9 <= e <= TWO_PI - TWO_PI / n + 1e-9 for e in errs)
    assert sum(errs) == pytest.approx(0.0, abs=1e-9)
    # Rotating every phase (including through +-pi) changes nothing.
    shifted = sorted(ring_phase_errors_rad([p + shift for p in phases]))
    assert shifted == pytest.approx(sorted(errs), abs=1e-9)


def test_equal_spacing_has_zero_error_and_equal_gaps() -> None:
    phases = [0.3 + k * TWO_PI / 5 for k in range(5)]
    assert ring_phase_errors_rad(phases) == pytest.approx([0.0] * 5, abs=1e-12)
    ahead, behind = ring_gaps(phases[0], phases[1:])
    assert ahead == pytest.approx(TWO_PI / 5) and behind == pytest.approx(TWO_PI / 5)
    assert ring_gaps(1.0, []) == (TWO_PI, TWO_PI)


def test_stale_future_non_finite_and_own_reports_drop_out() -> None:
    peers = [PeerReport(1, 7.0, 0.1), PeerReport(2, 9.5, 0.2), PeerReport(3, 10.5, 0.3),
             PeerReport(4, 9.9, math.nan), PeerReport(0, 9.9, 0.0), PeerReport(2, 9.0, 1.0)]
    alive = fresh_peers(0, peers, 10.0, timeout_s=3.0)
    assert [(p.uav_id, p.t_s) for p in alive] == [(1, 7.0), (2, 9.5)]
    assert [p.uav_id for p in fresh_peers(0, peers, 10.0, timeout_s=1.0)] == [2]


def test_improved_law_speeds_up_into_a_larger_gap_ahead() -> None:
    # Static target, own phase 0, peers at +150 deg and -90 deg (cw orbit).
    peers = [PeerReport(1, 0.0, math.radians(150.0)), PeerReport(2, 0.0, math.radians(-90.0))]
    out = improved_airspeed(0, 0.0, peers, 0.0, G)
    assert out.alive == 3
    assert out.gap_ahead_rad == pytest.approx(math.radians(150.0))
    assert out.gap_behind_rad == pytest.approx(math.radians(90.0))
    expected = 25.0 + G.k_speed_1_s * 200.0 * 0.5 * math.radians(60.0)
    assert out.airspeed_m_s == pytest.approx(expected)
    # The mirror image for a ccw orbit gives the same command.
    ccw = CoordinationGains(direction_sign=-1.0)
    mirrored = [PeerReport(1, 0.0, math.radians(-150.0)), PeerReport(2, 0.0, math.radians(90.0))]
    assert improved_airspeed(0, 0.0, mirrored, 0.0, ccw).airspeed_m_s == pytest.approx(expected)


def test_survivors_re_space_to_the_remaining_number() -> None:
    # Three left of four: the consensus balances gaps among the fresh peers only.
    peers = [PeerReport(1, 99.0, math.radians(120.0)), PeerReport(2, 99.0, math.radians(-120.0)),
             PeerReport(3, 50.0, math.radians(60.0))]  # UAV 3 went silent 50 s ago
    out = improved_airspeed(0, 0.0, peers, 100.0, CoordinationGains(airspeed_lead_s=0.0))
    assert out.alive == 3
    assert out.airspeed_m_s == pytest.approx(25.0)  # already 120 deg apart


def test_relative_speed_airspeed_conversion() -> None:
    # At bearing 0 (north of the target) a cw orbit moves east; a target moving east
    # at 8 m/s needs 8 m/s less airspeed for the same relative speed.
    assert airspeed_for_relative_speed(25.0, 0.0, 1.0, (0.0, 8.0), (0.0, 0.0)) == \
        pytest.approx(33.0)
    assert airspeed_for_relative_speed(25.0, math.pi, 1.0, (0.0, 8.0), (0.0, 0.0)) == \
        pytest.approx(17.0)


def test_separation_guard_slows_the_follower() -> None:
    peers = [PeerReport(1, 0.0, 0.05, 0.0, 200.0, 30.0)]
    out = improved_airspeed(0, 0.0, peers, 0.0, G, 200.0, 0.0)
    assert out.separation_guard and out.airspeed_m_s == G.airspeed_min_m_s


def test_paper_law_chain_for_three() -> None:
    # ids 0, 1, 2: the reference is id 1 (the paper's UAV 2); id 0 holds -120 deg from it.
    peers = [PeerReport(1, 0.0, 0.0), PeerReport(2, 0.0, math.radians(120.0))]
    on_slot = paper_phase_accel(0, math.radians(-120.0), peers, 0.0, G)
    assert on_slot.neighbour_id == 1 and on_slot.lateral_accel_m_s2 == pytest.approx(0.0)
    lagging = paper_phase_accel(0, math.radians(-130.0), peers, 0.0, G)
    assert lagging.phase_error_rad == pytest.approx(math.radians(10.0))
    assert lagging.lateral_accel_m_s2 == pytest.approx(25.0 * G.k_phase_1_s * math.radians(10.0))
    ref = paper_phase_accel(1, 0.0, [PeerReport(0, 0.0, 1.0), PeerReport(2, 0.0, 2.0)], 0.0, G)
    assert ref.lateral_accel_m_s2 == 0.0 and ref.neighbour_id is None


peer = st.builds(PeerReport, st.integers(-3, 12), anything, anything, anything, anything,
                 anything)


@given(st.integers(0, 8), anything, st.lists(peer, max_size=10), anything,
       st.tuples(anything, anything), st.tuples(anything, anything), anything, anything,
       st.sampled_from([1.0, -1.0]))
def test_any_peer_input_gives_finite_bounded_commands(
        own_id: int, own_phase: float, peers: list[PeerReport], t: float,
        vt: tuple[float, float], wind: tuple[float, float], n: float, e: float,
        sign: float) -> None:
    gains = CoordinationGains(direction_sign=sign)
    out = improved_airspeed(own_id, own_phase, peers, t, gains, n, e, vt, wind)
    assert gains.airspeed_min_m_s <= out.airspeed_m_s <= gains.airspeed_max_m_s
    paper = paper_phase_accel(own_id, own_phase, peers, t, gains)
    assert math.isfinite(paper.lateral_accel_m_s2)
    # Bounded by V0 k pi: the phase error is wrapped.
    assert abs(paper.lateral_accel_m_s2) <= 25.0 * gains.k_phase_1_s * math.pi + 1e-12


def test_separation_turn_is_outwards_and_only_for_a_peer_inside() -> None:
    from companion.core.coordination import separation_avoidance

    # Flying east north of the target (cw orbit): inside is to the right (south).
    inner = [PeerReport(1, 0.0, 0.0, 0.0, 170.0, 0.0)]  # 30 m to the right
    outer = [PeerReport(1, 0.0, 0.0, 0.0, 230.0, 0.0)]  # 30 m to the left
    far = [PeerReport(1, 0.0, 0.0, 0.0, 0.0, 0.0)]
    limit = 9.8
    hit = separation_avoidance(200.0, 0.0, 0.0, 25.0, inner, 0.0, G, limit)
    assert (hit.lateral_accel_m_s2, hit.weight, hit.peer_id) == (-limit, 1.0, 1)
    assert separation_avoidance(200.0, 0.0, 0.0, 25.0, outer, 0.0, G, limit).weight == 0.0
    assert separation_avoidance(200.0, 0.0, 0.0, 25.0, far, 0.0, G, limit).weight == 0.0
    half = [PeerReport(1, 0.0, 0.0, 0.0, 125.0, 0.0)]  # 75 m: half way into the guard
    mid = separation_avoidance(200.0, 0.0, 0.0, 25.0, half, 0.0, G, limit)
    assert mid.weight == pytest.approx(0.5) and mid.lateral_accel_m_s2 == pytest.approx(-limit / 2)
    # The mirror image for a ccw orbit: inside is to the left, the turn is to the right.
    ccw = CoordinationGains(direction_sign=-1.0)
    assert separation_avoidance(200.0, 0.0, 0.0, 25.0, outer, 0.0, ccw, limit) \
        .lateral_accel_m_s2 == limit


@given(anything, anything, anything, anything, st.lists(peer, max_size=6), anything,
       st.sampled_from([1.0, -1.0]), anything)
def test_separation_turn_is_bounded_for_any_input(n: float, e: float, vn: float, ve: float,
                                                  peers: list[PeerReport], t: float,
                                                  sign: float, limit: float) -> None:
    from companion.core.coordination import separation_avoidance

    out = separation_avoidance(n, e, vn, ve, peers, t, CoordinationGains(direction_sign=sign),
                               limit)
    assert math.isfinite(out.lateral_accel_m_s2) and 0.0 <= out.weight <= 1.0
    if math.isfinite(limit):
        assert abs(out.lateral_accel_m_s2) <= abs(limit)


def _pair_min_distance(own_start: tuple[float, float, float],
                       peer_start: tuple[float, float, float], duration_s: float) -> float:
    """Two aircraft (north, east, heading) both flying straight plus predictive_avoidance."""
    from companion.core.coordination import predictive_avoidance
    from companion.core.geometry import GRAVITY_M_S2
    from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams, Controls, step

    params, dt, limit = AirframeParams(), 0.02, GRAVITY_M_S2
    acs = [AircraftState(0.0, n, e, 1000.0, h, 25.0) for n, e, h in (own_start, peer_start)]
    closest = math.inf
    for k in range(round(duration_s / dt)):
        t = k * dt
        reports = [PeerReport(i, t, 0.0, 0.0, a.north_m, a.east_m, a.vel_north_m_s,
                              a.vel_east_m_s) for i, a in enumerate(acs)]
        nxt = []
        for i, a in enumerate(acs):
            av = predictive_avoidance(i, a.north_m, a.east_m, a.vel_north_m_s, a.vel_east_m_s,
                                      0.0, reports, t, G, limit,
                                      GRAVITY_M_S2 * math.tan(a.bank_rad))
            bank = math.atan(av.lateral_accel_m_s2 / GRAVITY_M_S2)
            nxt.append(step(a, Controls(bank, 25.0, 1000.0), (0.0, 0.0), dt, params))
        acs = nxt
        closest = min(closest, math.hypot(acs[0].north_m - acs[1].north_m,
                                          acs[0].east_m - acs[1].east_m))
    return closest


@pytest.mark.parametrize(("name", "peer"), [
    ("head_on", (400.0, 0.0, math.pi)),
    ("crossing_90_deg", (200.0, -200.0, math.pi / 2)),
    ("head_on_offset_20_m", (400.0, 20.0, math.pi)),
])
def test_predictive_avoidance_keeps_a_pair_apart(name: str, peer: tuple[float, float, float]
                                                 ) -> None:
    # Straight flight would collide (or pass 20 m apart); with the look-ahead both
    # turn and the pair keep the minimum separation (fixed-wing model, 0.5 s bank lag).
    assert _pair_min_distance((0.0, 0.0, 0.0), peer, 25.0) >= G.min_separation_m


def test_predictive_avoidance_leaves_guidance_alone_without_a_conflict() -> None:
    from companion.core.coordination import predictive_avoidance

    # Flying abreast 100 m apart, same velocity: the predicted distance stays 100 m.
    abreast = [PeerReport(1, 0.0, 0.0, 0.0, 0.0, 100.0, 25.0, 0.0)]
    out = predictive_avoidance(0, 0.0, 0.0, 25.0, 0.0, 0.0, abreast, 0.0, G, 9.8)
    assert (out.weight, out.lateral_accel_m_s2, out.peer_id) == (0.0, 0.0, 1)
    assert out.distance_m == pytest.approx(100.0, abs=0.5)
    # The same peer, but we would turn right into it under guidance: avoidance acts,
    # and the turn it picks is not towards the peer.
    into = predictive_avoidance(0, 0.0, 0.0, 25.0, 0.0, 9.8, abreast, 0.0, G, 9.8)
    assert into.weight > 0.0 and into.lateral_accel_m_s2 < 9.8 * into.weight
    # A stale report of a peer on a collision course is ignored.
    stale = [PeerReport(1, -10.0, 0.0, 0.0, 200.0, 0.0, -25.0, 0.0)]
    assert predictive_avoidance(0, 0.0, 0.0, 25.0, 0.0, 0.0, stale, 0.0, G, 9.8).weight == 0.0


def test_predictive_avoidance_extrapolates_over_the_message_delay() -> None:
    from companion.core.coordination import predictive_avoidance

    # A report 2 s old of a peer 150 m ahead closing at 25 m/s is now 100 m away
    # head-on: a conflict. The same report read as current would be one too,
    # but a peer that was 150 m ahead moving away is none.
    closing = [PeerReport(1, -2.0, 0.0, 0.0, 150.0, 0.0, -25.0, 0.0)]
    leaving = [PeerReport(1, -2.0, 0.0, 0.0, 150.0, 0.0, 25.0, 0.0)]
    hit = predictive_avoidance(0, 0.0, 0.0, 25.0, 0.0, 0.0, closing, 0.0, G, 9.8)
    assert hit.weight == 1.0 and hit.distance_m < 10.0
    # No turn allowed (zero limit): the conflict is reported, the command stays 0.
    stuck = predictive_avoidance(0, 0.0, 0.0, 25.0, 0.0, 0.0, closing, 0.0, G, 0.0)
    assert (stuck.lateral_accel_m_s2, stuck.weight) == (0.0, 1.0)
    assert predictive_avoidance(0, 0.0, 0.0, 25.0, 0.0, 0.0, leaving, 0.0, G, 9.8).weight == 0.0


def test_peer_without_velocity_falls_back_to_the_reactive_rule() -> None:
    from companion.core.coordination import predictive_avoidance, separation_avoidance

    inner = [PeerReport(1, 0.0, 0.0, 0.0, 170.0, 0.0)]  # 30 m to the right, no velocity
    got = predictive_avoidance(0, 200.0, 0.0, 0.0, 25.0, 0.0, inner, 0.0, G, 9.8)
    assert got == separation_avoidance(200.0, 0.0, 0.0, 25.0, inner, 0.0, G, 9.8)
    assert got.weight == 1.0


peer_with_velocity = st.builds(PeerReport, st.integers(-3, 12), anything, anything, anything,
                               anything, anything, anything, anything)


@given(st.integers(0, 8), anything, anything, anything, anything, anything,
       st.lists(st.one_of(peer_with_velocity, peer), max_size=6), anything,
       st.sampled_from([1.0, -1.0]), anything, anything)
def test_predictive_avoidance_is_bounded_for_any_input(
        own_id: int, n: float, e: float, vn: float, ve: float, a_g: float,
        peers: list[PeerReport], t: float, sign: float, limit: float, a_now: float) -> None:
    from companion.core.coordination import predictive_avoidance

    out = predictive_avoidance(own_id, n, e, vn, ve, a_g, peers, t,
                               CoordinationGains(direction_sign=sign), limit, a_now)
    assert math.isfinite(out.lateral_accel_m_s2) and 0.0 <= out.weight <= 1.0
    if math.isfinite(limit):
        assert abs(out.lateral_accel_m_s2) <= abs(limit) + 1e-12


@given(st.floats(-500.0, 500.0), st.floats(-500.0, 500.0), st.floats(-30.0, 30.0),
       st.floats(-30.0, 30.0), st.floats(-10.0, 10.0),
       st.lists(st.builds(PeerReport, st.integers(1, 8), st.floats(-2.0, 0.0),
                          st.floats(-4.0, 4.0), st.just(0.0), st.floats(-500.0, 500.0),
                          st.floats(-500.0, 500.0), st.floats(-30.0, 30.0),
                          st.floats(-30.0, 30.0)), max_size=7))
def test_predictive_avoidance_is_bounded_for_plausible_input(
        n: float, e: float, vn: float, ve: float, a_g: float, peers: list[PeerReport]) -> None:
    from companion.core.coordination import predictive_avoidance

    out = predictive_avoidance(0, n, e, vn, ve, a_g, peers, 0.0, G, 9.8)
    assert math.isfinite(out.lateral_accel_m_s2) and 0.0 <= out.weight <= 1.0
    assert abs(out.lateral_accel_m_s2) <= 9.8 + 1e-12
