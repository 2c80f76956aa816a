"""The one constant-turn arc: closed forms, and every user moving along it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.arc import constant_turn_arc, half_turn_and_chord
from companion.core.estimation.models import constant_turn
from companion.core.guidance import TargetKinematics, extrapolate_target

pos = st.floats(-1e4, 1e4)
heading = st.floats(-10.0, 10.0)
speed = st.floats(0.0, 60.0)
dt = st.floats(-30.0, 30.0)


@given(pos, pos, heading, speed, st.floats(-1.0, 1.0).filter(lambda w: abs(w) > 1e-2), dt)
def test_arc_is_the_closed_form_of_a_constant_turn(n: float, e: float, psi: float, v: float,
                                                   w: float, t: float) -> None:
    n1, e1, psi1 = constant_turn_arc(n, e, psi, v, w, t)
    assert psi1 == pytest.approx(psi + w * t, abs=1e-12)
    assert n1 - n == pytest.approx(v / w * (math.sin(psi1) - math.sin(psi)), abs=1e-8)
    assert e1 - e == pytest.approx(v / w * (math.cos(psi) - math.cos(psi1)), abs=1e-8)


@given(pos, pos, heading, speed, dt)
def test_no_turn_is_a_straight_line(n: float, e: float, psi: float, v: float, t: float) -> None:
    assert constant_turn_arc(n, e, psi, v, 0.0, t) == (
        n + v * t * math.cos(psi), e + v * t * math.sin(psi), psi)
    assert half_turn_and_chord(0.0, t) == (0.0, t)


@given(pos, pos, heading, speed, st.floats(-1.0, 1.0), st.floats(0.0, 30.0))
def test_back_along_the_arc_returns_to_the_start(n: float, e: float, psi: float, v: float,
                                                 w: float, t: float) -> None:
    n1, e1, psi1 = constant_turn_arc(n, e, psi, v, w, t)
    n0, e0, psi0 = constant_turn_arc(n1, e1, psi1, v, w, -t)
    assert (n0, e0, psi0) == (pytest.approx(n, abs=1e-6), pytest.approx(e, abs=1e-6),
                              pytest.approx(psi, abs=1e-9))


def test_the_filters_model_and_guidance_move_along_the_same_arc() -> None:
    rng = np.random.default_rng(3)
    X = np.column_stack((rng.normal(0.0, 100.0, (6, 2)), rng.uniform(-3.0, 3.0, 6),
                         rng.uniform(0.0, 20.0, 6), rng.normal(0.0, 0.2, 6)))
    per_row = constant_turn(X, X[:, 4], 2.5)
    shared = constant_turn(X, 0.1, 2.5)
    for row, a, b in zip(X, per_row, shared, strict=True):
        assert tuple(a[:3]) == constant_turn_arc(*row[:4], row[4], 2.5)
        assert tuple(b[:3]) == constant_turn_arc(*row[:4], 0.1, 2.5)
        assert a[4] == row[4]
        k = extrapolate_target(TargetKinematics(row[0], row[1], row[3] * math.cos(row[2]),
                                                row[3] * math.sin(row[2]), row[4]), 2.5)
        assert (k.north_m, k.east_m) == (pytest.approx(a[0], abs=1e-9),
                                         pytest.approx(a[1], abs=1e-9))
    assert constant_turn(np.empty((0, 4)), 0.1, 1.0).shape == (0, 4)
