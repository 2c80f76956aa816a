"""Invariants every estimate keeps, whatever it was fed (shared by the property tests)."""

from __future__ import annotations

import math

import numpy as np

from companion.core.types import TargetEstimate


def assert_estimate_invariants(e: TargetEstimate) -> None:
    """Finite, covariance symmetric positive definite, bias variance >= 0, heading wrapped."""
    P = e.covariance
    assert e.is_finite()
    assert np.allclose(P, P.T, rtol=0, atol=1e-9 * max(1.0, float(np.abs(P).max())))
    assert np.linalg.eigvalsh(P).min() > 0.0
    assert e.turn_rate_var >= 0.0
    assert -math.pi < e.heading_rad <= math.pi
