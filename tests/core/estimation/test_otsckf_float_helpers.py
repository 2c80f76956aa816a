"""The OTSCKF's float-arithmetic moments equal the numpy cubature helpers they replace."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from companion.core.estimation.ckf import measurement_stats
from companion.core.estimation.cubature import cubature_offsets_from_factor, mean_and_deviations
from companion.core.estimation.models import HEADING, constant_turn
from companion.core.estimation.otsckf import _propagated_moments, _range_bearing_moments
from companion.core.types import Detection

factor_entries = st.floats(-3.0, 3.0, allow_nan=False)


def _factor(M: np.ndarray) -> np.ndarray:
    """A lower-triangular factor with a diagonal bounded away from zero, as Sbar's is."""
    S = np.tril(M)
    np.fill_diagonal(S, np.abs(np.diag(M)) + 0.1)
    return S


@settings(max_examples=80, deadline=None)
@given(arrays(np.float64, (4, 4), elements=factor_entries),
       st.floats(-500.0, 500.0), st.floats(-500.0, 500.0), st.floats(-4.0, 4.0),
       st.floats(-2.0, 20.0), st.floats(-0.5, 0.5), st.floats(0.01, 2.0))
def test_propagated_moments_match_constant_turn_and_mean_and_deviations(
        M: np.ndarray, n: float, e: float, psi: float, v: float, omega: float,
        dt: float) -> None:
    S = _factor(M)
    x = np.array([n, e, psi, v])
    m_ref, D_ref = mean_and_deviations(
        constant_turn(x + cubature_offsets_from_factor(S), omega, dt), HEADING)
    h = 0.5 * omega * dt
    m, D = _propagated_moments(x.tolist(), S.tolist(), h,
                               dt * (math.sin(h) / h if h != 0.0 else 1.0))
    # Angles agree modulo 2 pi (the means and the wrap's edge may land on either side).
    assert abs(_angle_diff(m[HEADING], m_ref[HEADING])).max() < 1e-9
    m_ref[HEADING] = m[HEADING]
    assert np.allclose(m, m_ref, rtol=1e-12, atol=1e-9)
    D_got = np.array(D).T
    assert abs(_angle_diff(D_got[:, HEADING], D_ref[:, HEADING])).max() < 1e-9
    D_got[:, HEADING] = D_ref[:, HEADING]
    assert np.allclose(D_got, D_ref, rtol=1e-9, atol=1e-9)


def _angle_diff(a: object, b: object) -> np.ndarray:
    return np.asarray(np.remainder(np.subtract(a, b) + math.pi, 2 * math.pi) - math.pi)


@settings(max_examples=80, deadline=None)
@given(arrays(np.float64, (4, 4), elements=factor_entries),
       st.floats(-300.0, 300.0), st.floats(-300.0, 300.0),
       st.floats(-math.pi, math.pi), st.floats(1.0, 400.0))
def test_range_bearing_moments_match_measurement_stats(
        M: np.ndarray, on: float, oe: float, bearing: float, range_m: float) -> None:
    S = _factor(M)
    x = np.array([on + 50.0, oe - 30.0, 0.3, 8.0])
    det = Detection(0.0, range_m, bearing, 2.0, 0.01, on, oe)
    _check_against_measurement_stats(x, S, det)


def test_range_bearing_moments_with_a_point_on_the_observer() -> None:
    # Point k = 0 sits exactly on the observer: its bearing is atan2(0, 0) = 0.
    S = np.diag([1.0, 1.0, 0.2, 1.0])
    x = np.array([-2.0, 0.0, 0.0, 5.0])
    _check_against_measurement_stats(x, S, Detection(0.0, 3.0, 0.1, 2.0, 0.01, 0.0, 0.0))


def _check_against_measurement_stats(x: np.ndarray, S: np.ndarray, det: Detection) -> None:
    ref = measurement_stats(x, None, det, offsets=cubature_offsets_from_factor(S))
    got = _range_bearing_moments(x.tolist(), S.tolist(), det)
    assert (got is None) == (ref is None)
    if ref is None or got is None:
        return
    nu_r, nu_p, p_rr, p_rp, p_pp, Dr, Dp = got
    assert abs(nu_r - ref.innovation[0]) < 1e-9
    assert abs(_angle_diff(nu_p, ref.innovation[1])) < 1e-9
    assert np.allclose([[p_rr, p_rp], [p_rp, p_pp]], ref.Pzz, rtol=1e-9, atol=1e-12)
    assert np.allclose(Dr, ref.z_dev[:, 0], rtol=1e-9, atol=1e-9)
    assert abs(_angle_diff(Dp, ref.z_dev[:, 1])).max() < 1e-9
