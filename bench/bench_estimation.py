"""Step cost (predict + update) of every estimator against FilterPy's UKF, same process.

The baseline is FilterPy 2.0's ``UnscentedKalmanFilter`` with
``MerweScaledSigmaPoints(4, 1, 0, 0)`` (the cubature rule) on the same
4-state model ``[n, e, psi, v]`` (exact straight-line step, the project's
process noise), the same detections (``paper-5.1``, observer orbiting the true
target, 10 Hz) and angle-aware mean/residual functions, as a FilterPy user
would write them. Each filter runs the same sequence; the best of several
repeats is reported, as microseconds per step and as a ratio to FilterPy.

A second table runs every estimator on a gimbal camera's lines of sight
(``companion eval estimation --sensor camera``'s, 100 m), with and without the
two line-of-sight bias states, against the same FilterPy baseline (its
range-bearing run, in the same repeats).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from companion.core.estimation import ESTIMATOR_NAMES, EstimatorConfig, make_estimator
from companion.core.estimation.ckf import ConstantVelocityModel
from companion.core.estimation.models import range_bearing
from companion.core.types import Detection, Measurement
from companion.eval import estimation

STEPS = 1500
REPEATS = 5


def _detections() -> list[Detection]:
    sc = replace(estimation.scenario("paper-5.1"), duration_s=STEPS / 10.0)
    truth = estimation.simulate_truth(sc)
    return estimation.run_detections(sc, truth, sensor_seed=12345)


def _filterpy_runner(dets: list[Detection], config: EstimatorConfig) -> Callable[[], None]:
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    model = ConstantVelocityModel(config.position_noise_m2_s, config.speed_noise_m2_s3,
                                  config.heading_noise_rad2_s)

    def fx(x: np.ndarray, dt: float) -> np.ndarray:
        return model.propagate(x[None, :], dt)[0]

    def hx(x: np.ndarray, on: float, oe: float) -> np.ndarray:
        return range_bearing(x[None, :], on, oe)[0]

    def x_mean(s: np.ndarray, w: np.ndarray) -> np.ndarray:
        x = w @ s
        x[2] = math.atan2(w @ np.sin(s[:, 2]), w @ np.cos(s[:, 2]))
        return x

    def z_mean(s: np.ndarray, w: np.ndarray) -> np.ndarray:
        z = w @ s
        z[1] = math.atan2(w @ np.sin(s[:, 1]), w @ np.cos(s[:, 1]))
        return z

    def res_x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = a - b
        d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
        return d

    def res_z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = a - b
        d[1] = (d[1] + math.pi) % (2 * math.pi) - math.pi
        return d

    init = make_estimator("ckf_cv", config).initialise(dets[0], speed_m_s=8.0,
                                                       heading_rad=math.pi / 4,
                                                       speed_sigma_m_s=2.0,
                                                       heading_sigma_rad=0.2)

    def run() -> None:
        ukf = UnscentedKalmanFilter(4, 2, 0.1, hx, fx, MerweScaledSigmaPoints(4, 1.0, 0.0, 0.0),
                                    x_mean_fn=x_mean, z_mean_fn=z_mean, residual_x=res_x,
                                    residual_z=res_z)
        ukf.x = init.x.copy()
        ukf.P = init.P.copy()
        t = dets[0].t_s
        for d in dets[1:]:
            dt = d.t_s - t
            ukf.Q = model.noise(dt)
            ukf.predict(dt=dt)
            ukf.update(np.array([d.range_m, d.bearing_rad]),
                       R=np.diag([d.sigma_range_m**2, d.sigma_bearing_rad**2]),
                       on=d.observer_north_m, oe=d.observer_east_m)
            t = d.t_s

    return run


def _sights() -> list[Measurement]:
    sc = replace(estimation.scenario("paper-5.1"), duration_s=STEPS / 10.0, sensor="camera")
    truth = estimation.simulate_truth(sc)
    return [m for m in estimation.run_measurements(sc, truth, sensor_seed=12345)
            if m is not None]


def _project_runner(name: str, dets: Sequence[Measurement],
                    config: EstimatorConfig) -> Callable[[], None]:
    est = make_estimator(name, config)
    init = est.initialise(dets[0], speed_m_s=8.0, heading_rad=math.pi / 4,
                          speed_sigma_m_s=2.0, heading_sigma_rad=0.2)

    def run() -> None:
        state = init
        for d in dets[1:]:
            res = est.update(state, d)  # update predicts to the detection's time itself
            state = res.state if res.accepted else est.predict(state, d.t_s)

    return run


def _best_us_per_step(runners: dict[str, Callable[[], None]], steps: int) -> dict[str, float]:
    """Best time per step of each runner; repeats interleave the runners so that drift
    in the machine's load (2 shared cores) hits the baseline and the filters alike."""
    best = dict.fromkeys(runners, math.inf)
    for _ in range(REPEATS):
        for name, run in runners.items():
            t0 = time.perf_counter()
            run()
            best[name] = min(best[name], time.perf_counter() - t0)
    return {name: b / steps * 1e6 for name, b in best.items()}


def main() -> int:
    config = EstimatorConfig()
    dets = _detections()
    steps = len(dets) - 1
    runners = {"filterpy_ukf": _filterpy_runner(dets, config)}
    runners.update({n: _project_runner(n, dets, config) for n in ESTIMATOR_NAMES})
    sights = _sights()
    biased = replace(config, los_bias_sigma_rad=math.radians(1.0))
    for n in ESTIMATOR_NAMES:
        runners[f"{n} camera"] = _project_runner(n, sights, config)
        runners[f"{n} camera+bias"] = _project_runner(n, sights, biased)
    cost = _best_us_per_step(runners, steps)
    base = cost["filterpy_ukf"]
    print(f"estimation step cost, predict + update, {steps} steps, best of {REPEATS}")
    print(f"{'filter':<22}{'us/step':>10}{'ratio':>8}")
    for name, us in cost.items():
        print(f"{name:<22}{us:>10.1f}{us / base:>8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
