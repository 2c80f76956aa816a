"""Metrics shared by the evaluations: errors, RMSE, NEES and its chi-square band, settling.

Frame: local NED; estimate and truth vectors ``[n, e, psi, v]`` (heading errors
wrapped). NEES follows Bar-Shalom, Li & Kirubarajan (2001), section 5.4: with
``N`` Monte Carlo runs of a consistent ``d``-state filter, ``N`` times the
run-averaged NEES is chi-square with ``d N`` degrees of freedom; the two-sided
95 % band of the average is ``chi2.ppf([0.025, 0.975], d N) / N``.
"""

from __future__ import annotations

import math

import numpy as np

from companion.core.geometry import FloatArray, wrap_angles


def state_errors(est: FloatArray, truth: FloatArray) -> FloatArray:
    """Rows ``est - truth`` of ``[n, e, psi, v]`` with the heading error wrapped."""
    err = np.asarray(est, dtype=np.float64) - np.asarray(truth, dtype=np.float64)
    err[..., 2] = wrap_angles(err[..., 2])
    return err


def nees(err: FloatArray, cov: FloatArray) -> FloatArray:
    """Normalised estimation error squared per row: ``e^T P^-1 e``."""
    sol = np.linalg.solve(cov, err[..., None])[..., 0]
    return np.asarray(np.einsum("...i,...i->...", err, sol), dtype=np.float64)


def rmse(values: FloatArray) -> float:
    """Root mean square of all entries (``nan`` for none)."""
    v = np.asarray(values, dtype=np.float64)
    return math.sqrt(float(np.mean(v * v))) if v.size else math.nan


def anees_band(dof: int, runs: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the run-averaged NEES of a consistent filter."""
    from scipy.stats import chi2  # here: scipy.stats costs ~1.5 s to import (the demos)

    lo, hi = chi2.ppf([(1.0 - probability) / 2.0, (1.0 + probability) / 2.0], dof * runs)
    return float(lo) / runs, float(hi) / runs


def settle_index(err: np.ndarray, start: int, stop: int, band: float) -> int | None:
    """Index from which ``err[start:stop]`` stays within ``band``; None if it ends outside."""
    outside = np.flatnonzero(err[start:stop] > band)
    if outside.size == 0:
        return start
    last = int(outside[-1]) + start
    return None if last >= stop - 1 else last + 1
