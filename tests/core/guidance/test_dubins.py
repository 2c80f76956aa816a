"""The Dubins CS bound against the closed-form common-tangent construction."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.core.geometry import wrap_two_pi
from companion.core.guidance import dubins_time_to_circle_s, min_turn_radius_m

V, R, BANK = 25.0, 200.0, math.radians(45.0)


def _cs_closed_form(own: tuple[float, float], psi0: float, target: tuple[float, float],
                    sign: float) -> float:
    """Tangent from the turn circle to the orbit: outer if both turn alike, else inner."""
    rho = min_turn_radius_m(V, BANK)
    best = math.inf
    for turn in (1.0, -1.0):
        c1 = (own[0] + turn * rho * -math.sin(psi0), own[1] + turn * rho * math.cos(psi0))
        dn, de = target[0] - c1[0], target[1] - c1[1]
        # C2 - C1 = L u + (sign R - turn rho) n, n the right normal of the line direction u.
        offset = sign * R - turn * rho
        dist2 = dn * dn + de * de
        if dist2 < offset * offset:
            continue
        length = math.sqrt(dist2 - offset * offset)
        psi_u = math.atan2(de, dn) - math.atan2(offset, length)
        arc = wrap_two_pi(turn * (psi_u - psi0))
        best = min(best, (arc * rho + length) / V)
    return best


def test_already_on_a_tangent_line_it_is_the_straight_distance() -> None:
    # Heading north at 200 m west of a target 1000 m north: the centre is on the right.
    t = dubins_time_to_circle_s((0.0, 0.0), 0.0, V, BANK, (1000.0, 200.0), R, 1.0)
    assert t == pytest.approx(1000.0 / V, rel=1e-9)


@settings(max_examples=60)
@given(st.floats(-3000.0, 3000.0), st.floats(-3000.0, 3000.0), st.floats(-math.pi, math.pi),
       st.sampled_from([1.0, -1.0]))
def test_matches_the_common_tangent_construction(tn: float, te: float, psi0: float,
                                                 sign: float) -> None:
    rho = min_turn_radius_m(V, BANK)
    assume(math.hypot(tn, te) > R + 2.0 * rho + 10.0)
    got = dubins_time_to_circle_s((0.0, 0.0), psi0, V, BANK, (tn, te), R, sign)
    assert got == pytest.approx(_cs_closed_form((0.0, 0.0), psi0, (tn, te), sign), rel=1e-6)


def test_paper_5_2_bound() -> None:
    t = dubins_time_to_circle_s((0.0, 0.0), 0.0, V, BANK, (600.0, 600.0), R, 1.0)
    assert t == pytest.approx(_cs_closed_form((0.0, 0.0), 0.0, (600.0, 600.0), 1.0))
    assert 600.0 * math.sqrt(2) / V - R / V < t < 60.0


def test_a_target_moving_away_takes_longer() -> None:
    static = dubins_time_to_circle_s((0.0, 0.0), 0.0, V, BANK, (1000.0, 200.0), R, 1.0)
    fleeing = dubins_time_to_circle_s((0.0, 0.0), 0.0, V, BANK, (1000.0, 200.0), R, 1.0,
                                      (8.0, 0.0))
    # Straight line still tangent in the relative frame: 1000 m closing at 17 m/s.
    assert fleeing == pytest.approx(1000.0 / 17.0, rel=1e-9)
    assert fleeing > static
