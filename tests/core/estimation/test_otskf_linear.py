"""The linear OTSKF equals the augmented-state Kalman filter (Hsieh & Chen 1999)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.core.estimation.otskf import LinearOTSKF


def _random_spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    M = rng.standard_normal((n, n))
    return scale * (M @ M.T + 0.1 * np.eye(n))


def _augmented_kf(F: np.ndarray, Q: np.ndarray, Hc: np.ndarray, R: np.ndarray,
                  z: np.ndarray, P: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The oracle: one textbook KF cycle on the augmented state [x; b]."""
    z = F @ z
    P = F @ P @ F.T + Q
    S = Hc @ P @ Hc.T + R
    K = P @ Hc.T @ np.linalg.inv(S)
    z = z + K @ (y - Hc @ z)
    P = (np.eye(len(z)) - K @ Hc) @ P
    return z, 0.5 * (P + P.T)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("n", "p", "m"), [(4, 1, 2), (5, 2, 3)])
def test_linear_otskf_equals_augmented_kf_over_200_steps(seed: int, n: int, p: int,
                                                         m: int) -> None:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))  # stable: spectral radius 0.95
    B = rng.standard_normal((n, p))
    H = rng.standard_normal((m, n))
    D = 0.5 * rng.standard_normal((m, p))
    Qa = _random_spd(rng, n + p, 0.05)  # full joint noise: Qxb != 0
    Qx, Qxb, Qb = Qa[:n, :n], Qa[:n, n:], Qa[n:, n:]
    R = _random_spd(rng, m, 0.2)
    Pa0 = _random_spd(rng, n + p, 1.0)  # correlated prior: Pxb0 != 0
    za0 = rng.standard_normal(n + p)

    filt = LinearOTSKF(A, B, H, D, Qx, Qb, Qxb, R)
    s = filt.initialise(za0[:n], Pa0[:n, :n], za0[n:], Pa0[n:, n:], Pa0[:n, n:])
    F = np.block([[A, B], [np.zeros((p, n)), np.eye(p)]])
    Hc = np.hstack([H, D])
    z, P = za0.copy(), Pa0.copy()
    truth = rng.multivariate_normal(za0, Pa0)
    worst = 0.0
    for _ in range(200):
        truth = F @ truth + rng.multivariate_normal(np.zeros(n + p), Qa)
        y = Hc @ truth + rng.multivariate_normal(np.zeros(m), R)
        z, P = _augmented_kf(F, Qa, Hc, R, z, P, y)
        s = filt.update(filt.predict(s), y)
        x, Px, b, Pb, Pxb = s.output()
        worst = max(worst, _rel(x, z[:n]), _rel(b, z[n:]), _rel(Px, P[:n, :n]),
                    _rel(Pb, P[n:, n:]), _rel(Pxb, P[:n, n:]))
    print(f"worst relative difference over 200 steps: {worst:.2e}")
    assert worst < 1e-9, worst
