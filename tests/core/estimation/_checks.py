"""Invariants every estimate keeps, whatever it was fed (shared by the property tests)."""

from __future__ import annotations

import math
from typing import Any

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


def states_equal(a: Any, b: Any) -> bool:
    """Two filter states field by field, arrays exactly, states within states alike."""
    for f in a.__dataclass_fields__:
        va, vb = getattr(a, f), getattr(b, f)
        if isinstance(va, np.ndarray):
            if not np.array_equal(va, vb):
                return False
        elif hasattr(va, "__dataclass_fields__"):
            if not states_equal(va, vb):
                return False
        elif va != vb:
            return False
    return True

