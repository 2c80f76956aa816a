"""Cubature helpers: the rule's moments, Tria, circular means and wrapped deviations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from companion.core.estimation.cubature import (
    cubature_offsets,
    cubature_offsets_from_factor,
    mean_and_deviations,
    solve_lower,
    tria,
)
from companion.core.geometry import wrap_deviations

finite = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (5, 11), elements=finite), st.integers(1, 5))
def test_tria_is_a_lower_triangular_square_root(A: np.ndarray, n: int) -> None:
    B = A[:n]
    S = tria(B)
    assert S.shape == (n, n)
    assert np.allclose(np.triu(S, 1), 0.0)
    assert np.allclose(S @ S.T, B @ B.T, atol=1e-9 * max(1.0, float(np.abs(B).max()) ** 2))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (5, 5), elements=finite))
def test_cubature_points_reproduce_mean_and_covariance(M: np.ndarray) -> None:
    P = M @ M.T + 0.5 * np.eye(5)
    for offs in (cubature_offsets(P), cubature_offsets_from_factor(np.linalg.cholesky(P))):
        assert offs.shape == (10, 5)
        assert np.allclose(offs.mean(axis=0), 0.0, atol=1e-9)
        assert np.allclose(offs.T @ offs / 10, P)


def test_circular_mean_and_wrapped_deviations_across_pi() -> None:
    Y = np.array([[0.0, math.pi - 0.1], [0.0, -math.pi + 0.1], [2.0, math.pi - 0.05],
                  [2.0, -math.pi + 0.05]])
    mean, D = mean_and_deviations(Y, 1)
    assert abs(abs(mean[1]) - math.pi) < 1e-12
    assert mean[0] == 1.0
    assert np.allclose(np.sort(np.abs(D[:, 1])), [0.05, 0.05, 0.1, 0.1])
    assert np.allclose(wrap_deviations(np.array([3 * math.pi, -3.5 * math.pi])),
                       [-math.pi, 0.5 * math.pi])


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (5, 5), elements=finite), arrays(np.float64, 5, elements=finite),
       st.integers(1, 5))
def test_solve_lower_matches_numpy_solve(M: np.ndarray, v: np.ndarray, n: int) -> None:
    # A Cholesky factor, as the square-root filter's Sbar is (well conditioned here).
    L = np.linalg.cholesky(M[:n, :n] @ M[:n, :n].T + 0.5 * np.eye(n))
    w = solve_lower(L.tolist(), v[:n].tolist())
    assert np.allclose(w, np.linalg.solve(L, v[:n]), rtol=1e-10, atol=1e-10)
    assert np.allclose(L @ np.array(w), v[:n], atol=1e-9)


def test_solve_lower_rejects_a_singular_factor() -> None:
    with pytest.raises(np.linalg.LinAlgError):
        solve_lower([[1.0, 0.0], [2.0, 0.0]], [1.0, 1.0])


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (5, 11), elements=finite))
def test_tria_lead_is_the_factor_of_the_schur_complement(A: np.ndarray) -> None:
    P = A @ A.T + 0.5 * np.eye(5)
    S = tria(np.hstack((A, math.sqrt(0.5) * np.eye(5))), lead=1)
    schur = P[1:, 1:] - np.outer(P[1:, 0], P[0, 1:]) / P[0, 0]
    assert S.shape == (4, 4)
    assert np.allclose(np.triu(S, 1), 0.0)
    assert np.allclose(S @ S.T, schur, atol=1e-9 * max(1.0, float(np.abs(P).max())))
