"""Deviation wraps and the circular mean of companion.core.geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.geometry import circular_mean, wrap_angle, wrap_deviation, wrap_deviations

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@given(finite)
def test_wrap_deviation_is_wrap_angle_mirrored_and_matches_the_vectorised_one(a: float) -> None:
    d = wrap_deviation(a)
    assert -math.pi <= d < math.pi
    assert d == -wrap_angle(-a)
    assert math.isclose(math.sin(d), math.sin(a), abs_tol=1e-6)
    assert abs(math.remainder(d - float(wrap_deviations(np.array([a]))[0]), 2 * math.pi)) < 1e-9


def test_wrap_deviation_maps_pi_to_minus_pi_and_keeps_values_in_range() -> None:
    assert wrap_deviation(math.pi) == -math.pi
    assert wrap_deviation(-math.pi) == -math.pi
    assert wrap_deviation(0.3) == 0.3
    assert wrap_angle(0.3) == 0.3


def test_circular_mean_across_pi_equal_and_given_weights() -> None:
    a = np.array([math.pi - 0.1, -math.pi + 0.1, math.pi - 0.3])
    m = circular_mean(a)
    assert abs(abs(m) - (math.pi - 0.1)) < 0.2 and abs(m) > 3.0
    assert circular_mean(a, np.full(3, 1.0 / 3.0)) == pytest.approx(m, abs=1e-12)
    assert circular_mean(np.array([0.0, 1.0]), np.array([1.0, 0.0])) == 0.0
