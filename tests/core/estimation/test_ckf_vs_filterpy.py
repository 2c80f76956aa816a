"""The project's plain CKFs equal FilterPy's UKF with Merwe(n, 1, 0, 0) points (the cubature rule).

FilterPy 2.0's UKF redraws its points from the predicted covariance before the
update, as the CKF does; the angle-aware mean and residual functions given to
it are the textbook ones (circular mean, wrapped residual).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from companion.core.estimation.ckf import CKFState, augmented_ckf, cv_ckf
from companion.core.estimation.config import EstimatorConfig
from companion.core.estimation.models import constant_turn, range_bearing
from tests.core.estimation._scenario import orbit_detections


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _x_mean(sigmas: np.ndarray, Wm: np.ndarray) -> np.ndarray:
    x = Wm @ sigmas
    x[2] = math.atan2(Wm @ np.sin(sigmas[:, 2]), Wm @ np.cos(sigmas[:, 2]))
    return x


def _z_mean(sigmas: np.ndarray, Wm: np.ndarray) -> np.ndarray:
    z = Wm @ sigmas
    z[1] = math.atan2(Wm @ np.sin(sigmas[:, 1]), Wm @ np.cos(sigmas[:, 1]))
    return z


def _residual_x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    d[2] = _wrap(d[2])
    return d


def _residual_z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    d[1] = _wrap(d[1])
    return d


def _state_add(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    y = x + dx
    y[2] = math.atan2(math.sin(y[2]), math.cos(y[2]))
    return y


# The CV filter cannot follow F2's tight turn (it would end with its speed negative
# and be re-parametrised, which FilterPy does not do), so it is compared up to 180 s.
@pytest.mark.parametrize(("which", "duration_s"), [("ckf_aug", 160.0), ("ckf_cv", 90.0)])
def test_ckf_equals_filterpy_ukf_merwe_1_0_0(which: str, duration_s: float) -> None:
    # A gate that never fires, so both filters see every detection.
    cfg = replace(EstimatorConfig(), gate_probability=1.0 - 1e-15)
    filt = augmented_ckf(cfg) if which == "ckf_aug" else cv_ckf(cfg)
    n = filt.model.dim
    # From t = 90 s: through the F1 turn (and F2 for ckf_aug), the observer sweeping
    # the bearing through +-pi several times.
    data = orbit_detections(seed=11, duration_s=duration_s, t_start_s=90.0)
    truth0, det0 = data[0]
    state = filt.initialise(det0, speed_m_s=7.0, heading_rad=truth0.heading_rad + 0.1,
                            speed_sigma_m_s=2.0, heading_sigma_rad=0.2)
    assert isinstance(state, CKFState)

    def fx(x: np.ndarray, dt: float) -> np.ndarray:
        return filt.model.propagate(x[None, :], dt)[0]

    def hx(x: np.ndarray, on: float, oe: float) -> np.ndarray:
        return range_bearing(x[None, :], on, oe)[0]

    points = MerweScaledSigmaPoints(n, alpha=1.0, beta=0.0, kappa=0.0)
    ukf = UnscentedKalmanFilter(dim_x=n, dim_z=2, dt=0.1, hx=hx, fx=fx, points=points,
                                x_mean_fn=_x_mean, z_mean_fn=_z_mean, residual_x=_residual_x,
                                residual_z=_residual_z, state_add=_state_add)
    ukf.x = state.x.copy()
    ukf.P = state.P.copy()
    t = det0.t_s
    worst = 0.0
    for _, det in data[1:]:
        ukf.Q = filt.model.noise(det.t_s - t)
        ukf.predict(dt=det.t_s - t)
        ukf.update(np.array([det.range_m, det.bearing_rad]),
                   R=np.diag([det.sigma_range_m**2, det.sigma_bearing_rad**2]),
                   on=det.observer_north_m, oe=det.observer_east_m)
        t = det.t_s
        res = filt.update(state, det)
        assert res.accepted, res.rejection
        state = res.state
        assert state.x[3] > 0.0
        dx = _residual_x(state.x, ukf.x)
        worst = max(worst,
                    float(np.linalg.norm(dx) / np.linalg.norm(ukf.x)),
                    float(np.linalg.norm(state.P - ukf.P) / np.linalg.norm(ukf.P)))
    print(f"{which}: worst relative difference to FilterPy over {len(data) - 1} steps: "
          f"{worst:.2e}")
    assert worst < 1e-9
    # Not a vacuous comparison: the filters moved far from their prior.
    assert np.linalg.norm(state.x[:2] - det0.observer_north_m) > 100.0


def test_constant_turn_model_is_used_by_the_augmented_filter() -> None:
    x = np.array([[0.0, 0.0, 0.0, 10.0, 0.1]])
    y = augmented_ckf().model.propagate(x, 1.0)
    assert np.allclose(y, constant_turn(x, 0.1, 1.0))
    assert y[0, 1] > 0.0  # positive turn rate turns clockwise (towards east from north)
