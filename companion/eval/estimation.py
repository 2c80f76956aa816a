"""``companion eval estimation``: the OTSCKF against its peers on the paper's scenario 5.1.

Frame: local NED, angles from north clockwise. Scenarios (paper section 5.1,
with the choices the paper leaves open fixed as the README states):

* ``paper-5.1``: target ``paper-5.1`` (start 500 m N, 500 m E, heading 45 deg,
  8 m/s, Table 1 / eq. 38 turn rates) for 400 s; detections at 10 Hz with
  sigma_r = 20 m, sigma_phi = 0.01 rad from an observer flying 25 m/s on a
  200 m circle about the TRUE target (as when tracking it). The observer path
  is kinematic: its phase about the true target advances at V/R = 0.125 rad/s
  (clockwise), starting due north of the target.
* ``paper-5.1-static``: the same target and sensor, observer fixed at the origin.
* ``paper-5.3``: the paper's section 5.3 weaving target (8 m/s north, the east
  velocity 4 pi cos(pi t / 250) m/s, so 8-15 m/s), the paper-5.1 observer
  orbiting it.
* ``stop-and-go``: sim_bridge's ``stop-and-go`` target (start 500 m N, 500 m E,
  heading 45 deg, 8 m/s; it brakes at 1 m/s^2 to a stop at 60, 180 and 280 s,
  stands 30, 15 and 45 s and leaves turned +90, 0 and -90 deg), the paper-5.1
  observer orbiting it; every sensor as above.

Sensors (``--sensor``; every kind measures on the same 10 Hz grid, each run
draws all its sensor errors from the run's sensor seed):

* ``range_bearing`` (default): the paper's sensor above.
* ``camera``: sim_bridge's :class:`~sim_bridge.world.camera.GimbalCamera`,
  driven sans-io on the observer at ``altitude_m`` (``--altitude``, default
  100 m) above flat ground at 0, its heading tangent to the orbit (the target
  abeam on the right; north for the static observer). Its region of interest
  is the TRUE target: in an open-loop estimator evaluation the pointing is
  assumed perfect (the gimbal starts on it and keeps it at the image centre;
  pointing through the estimate is the closed-loop service's and emulator's).
  Error model: 2 px of white pixel noise on a 1280 x 720 px, 60 deg image, and
  "1 deg of gimbal error" split as the emulator's :class:`CameraErrors`
  defaults split it: a per-run constant attitude bias of 1 deg per axis (roll,
  pitch, yaw; drawn from the run's seed) plus 0.1 deg of white attitude noise
  per axis per frame (``--gimbal-bias-deg``, ``--gimbal-noise-deg``); no
  latency (the image time is the grid time). Each ACTIVE frame becomes a
  :class:`LineOfSight` as the MAVLink adapter makes one, with the REPORTED
  gimbal attitude (its quaternion through :mod:`companion.core.camera`) and
  sigmas :func:`companion.core.camera.line_of_sight_sigmas` of 0.2 deg of gimbal
  and 2 px / 1280 px x 60 deg of image noise (the azimuth's image part over
  ``cos(depression)``), the white part (the service's ``sensor.sigma_gimbal_deg``
  and ``sigma_pixel`` defaults).
  The filters carry the bias as two line-of-sight bias states with a 1 deg prior
  (``EstimatorConfig.los_bias_sigma_rad``, the service's
  ``sensor.gimbal_bias_sigma_deg``; ``--gimbal-bias-prior-deg``). With that prior
  at 0 they carry none, and the stated sigma (``--gimbal-sigma-deg``) must then
  cover the bias as white noise (1 deg: the figures before the bias states).
* ``geo``: the same camera geolocating (its reported attitude, flat ground):
  a :class:`PositionFix` with sigma the camera's stated ``h_acc`` times 2 (the
  service's ``sensor.geo_accuracy_scale`` default).
* ``cooperative``: the target's own GNSS (sim_bridge's
  :class:`~sim_bridge.world.cooperative.GnssReceiver`: 3 m per axis of
  Gauss-Markov plus white error, 0.3 m/s of velocity noise) as a
  :class:`GnssFix` with those sigmas.

A frame in which the camera does not see the target (or cannot geolocate it)
gives no measurement: the filters predict through it and the summary counts
it (``sensor.missed_frames``).

Every filter of a run sees the same detections and the same prior: position
from the first detection (t = 0), speed and heading drawn about the truth with
sigma 2 m/s and 0.2 rad (the prior's own sigmas), turn rate 0 +- 0.05 rad/s.
Metrics are over all runs and every detection time after the first 10 s;
ANEES is over the 4-state mean ``[n, e, psi, v]`` with its 95 % chi-square band
(dof 4 x runs). The PCRLB (``companion.eval.pcrlb``) uses the estimators'
augmented model and process noise; its expectation is over the runs' true
trajectories, which for these scenarios are one deterministic trajectory. For
the other kinds its measurement information is ``H^T R^-1 H`` of run 0's
measurements (their own ``R``; ``H`` by central finite differences of the
kind's ``h`` at the true state): the bound of the sensor's white-noise model,
without the gimbal bias or the GNSS drift, which the figures may sit above.

Function API for other evaluations: :func:`scenario`, :func:`simulate_truth`,
:func:`run_detections` (range-bearing), :func:`run_measurements` (any ``--sensor``),
:func:`run_filter`, :func:`run_once`, :func:`evaluate`; the sensors one at a time (the
closed loop's, ``companion.eval.closed_loop``): :func:`camera_of`, :func:`frame_measurement`,
:func:`gnss_receiver`, :func:`gnss_measurement`.
:func:`run_task` is one Monte Carlo run reduced to its figures, as the worker
processes of ``--jobs`` and ``--scheduler`` run it (``companion.eval.parallel``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from companion.core.camera import (
    azimuth_depression,
    camera_ray,
    line_of_sight_sigmas,
    point_as_sight,
    quaternion_to_euler,
    rotate_to_ned,
)
from companion.core.estimation import ESTIMATOR_NAMES, EstimatorConfig, make_estimator
from companion.core.estimation.base import RejectionReason
from companion.core.estimation.ckf import TurnRateStateModel
from companion.core.estimation.config import sensor_error_config
from companion.core.estimation.divergence import DivergenceMonitor, restart
from companion.core.estimation.los_bias import LOS_BIAS_DIM
from companion.core.estimation.track_init import prior_kwargs, velocity_prior
from companion.core.geometry import FloatArray, wrap_angle
from companion.core.types import Detection, GnssFix, LineOfSight, Measurement, PositionFix
from companion.eval.metrics import anees_band, nees, rmse, state_errors
from companion.eval.parallel import ParallelError, iter_runs
from companion.eval.parallel import add_arguments as add_parallel_arguments
from companion.eval.pcrlb import (
    measurement_information,
    pcrlb_position,
    pcrlb_position_from_information,
)
from sim_bridge.world.camera import (
    CameraErrors,
    CameraFrame,
    GimbalCamera,
    PinholeCamera,
    TrackStatus,
    VehiclePose,
    aim,
)
from sim_bridge.world.cooperative import GnssErrors, GnssReceiver
from sim_bridge.world.cooperative import GnssFix as ReceiverFix
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import TargetTruth, make_target, sample

DEFAULT_FILTERS = ("otsckf", "otsckf_imm", "ckf_aug", "ckf_cv", "imm")
SensorKind = Literal["range_bearing", "camera", "geo", "cooperative"]
SENSORS: tuple[SensorKind, ...] = ("range_bearing", "camera", "geo", "cooperative")


@dataclass(frozen=True, slots=True)
class EstimationScenario:
    """One open-loop estimation scenario (units in the names)."""

    name: str
    target: str = "paper-5.1"
    duration_s: float = 400.0
    rate_hz: float = 10.0
    sigma_range_m: float = 20.0
    sigma_bearing_rad: float = 0.01
    observer: Literal["orbit", "static"] = "orbit"
    orbit_radius_m: float = 200.0
    orbit_speed_m_s: float = 25.0
    static_observer_north_m: float = 0.0
    static_observer_east_m: float = 0.0
    skip_s: float = 10.0
    # How a track starts: "cued" (speed and heading drawn about the truth, below),
    # "fit" (the service's: a velocity fitted to the first init_window_s of measurements)
    # or "cold" (the first measurement and the estimator's own prior, nothing else).
    init: Literal["cued", "fit", "cold"] = "cued"
    init_window_s: float = 3.0
    prior_speed_sigma_m_s: float = 2.0
    prior_heading_sigma_rad: float = 0.2
    prior_turn_rate_sigma_rad_s: float = 0.05
    target_kwargs: dict[str, Any] = field(default_factory=dict)
    # The sensor (module docstring); the range-bearing one is the paper's, above.
    sensor: SensorKind = "range_bearing"
    altitude_m: float = 100.0  # camera and geo: the observer above the flat ground at 0
    image_width_px: int = 1280
    image_height_px: int = 720
    hfov_rad: float = math.radians(60.0)
    pixel_sigma_px: float = 2.0
    gimbal_sigma_rad: float = math.radians(0.2)  # what the LineOfSight states (white part)
    gimbal_bias_prior_rad: float = math.radians(1.0)  # camera: the filters' bias prior; 0: none
    gimbal_bias_sigma_rad: float = math.radians(1.0)  # per axis, constant in a run
    gimbal_noise_sigma_rad: float = math.radians(0.1)  # per axis, white
    geo_accuracy_scale: float = 2.0
    geo_as_sight: bool = False  # geo: each point as the sight from the observer (bias states)
    max_range_m: float = math.inf  # camera and geo: slant range beyond which nothing is found
    gnss_sigma_m: float = 3.0
    gnss_sigma_velocity_m_s: float = 0.3
    # cooperative: the filters' GNSS error states (tau > 0; 0: none, the fix then states
    # gnss_sigma_m as white) and the white part the fix then states.
    gnss_error_tau_s: float = 60.0
    gnss_white_sigma_m: float = 1.0


SCENARIOS: dict[str, EstimationScenario] = {
    "paper-5.1": EstimationScenario("paper-5.1"),
    "paper-5.1-static": EstimationScenario("paper-5.1-static", observer="static"),
    "paper-5.3": EstimationScenario("paper-5.3", target="paper-5.3"),
    "stop-and-go": EstimationScenario("stop-and-go", target="stop-and-go"),
}


def scenario(name: str) -> EstimationScenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; choose one of "
                         f"{', '.join(SCENARIOS)}") from None


@dataclass(frozen=True, slots=True)
class Truth:
    """Time grid ``t_s (n,)``, truth ``(n, 5)`` = ``[n, e, psi, v, omega]``, observer ``(n, 2)``."""

    t_s: FloatArray
    state: FloatArray
    observer_ne_m: FloatArray


def simulate_truth(sc: EstimationScenario) -> Truth:
    """Target truth on the detection grid and the observer's path (see module docstring)."""
    script = make_target(sc.target, **sc.target_kwargs)
    traj = sample(script, 1.0 / sc.rate_hz, sc.duration_s)
    t = np.array([s.t_s for s in traj])
    x = np.array([[s.north_m, s.east_m, s.heading_rad, s.speed_m_s, s.turn_rate_rad_s]
                  for s in traj])
    if sc.observer == "orbit":
        phase = sc.orbit_speed_m_s / sc.orbit_radius_m * t
        obs = np.column_stack((x[:, 0] + sc.orbit_radius_m * np.cos(phase),
                               x[:, 1] + sc.orbit_radius_m * np.sin(phase)))
    else:
        obs = np.tile([sc.static_observer_north_m, sc.static_observer_east_m], (len(t), 1))
    return Truth(t, x, obs)


def _run_seeds(seed: int, run: int) -> tuple[int, np.random.Generator]:
    ss = np.random.SeedSequence([seed, run])
    sensor_seed, prior_seed = (int(v) for v in ss.generate_state(2))
    return sensor_seed, np.random.default_rng(prior_seed)


def run_detections(sc: EstimationScenario, truth: Truth, sensor_seed: int) -> list[Detection]:
    """The sensor's detections along the truth (one per grid time; none dropped here)."""
    sensor = RangeBearingSensor(sc.sigma_range_m, sc.sigma_bearing_rad, sc.rate_hz,
                                seed=sensor_seed, t0_s=float(truth.t_s[0]))
    out: list[Detection] = []
    for k, t in enumerate(truth.t_s):
        row = truth.state[k]
        target = TargetTruth(float(t), float(row[0]), float(row[1]), float(row[2]),
                             float(row[3]), float(row[4]))
        d = sensor.measure(float(t), float(truth.observer_ne_m[k, 0]),
                           float(truth.observer_ne_m[k, 1]), target)
        if d is None:
            raise RuntimeError(f"sensor gave no detection at t = {t}")
        out.append(Detection(d.t_s, d.range_m, d.bearing_rad, d.sigma_range_m,
                             d.sigma_bearing_rad, d.observer_north_m, d.observer_east_m))
    return out


def _target_at(truth: Truth, k: int) -> TargetTruth:
    row = truth.state[k]
    return TargetTruth(float(truth.t_s[k]), float(row[0]), float(row[1]), float(row[2]),
                       float(row[3]), float(row[4]))


def observer_yaw(sc: EstimationScenario, truth: Truth) -> tuple[FloatArray, float]:
    """The observer's heading along its path and its yaw rate: tangent to the clockwise
    orbit (phase + pi/2, the target abeam on the right), north for a static observer."""
    if sc.observer == "orbit":
        rate = sc.orbit_speed_m_s / sc.orbit_radius_m
        yaw = np.array([wrap_angle(rate * float(t) + 0.5 * math.pi) for t in truth.t_s])
        return yaw, rate
    return np.zeros(len(truth.t_s)), 0.0


def camera_of(sc: EstimationScenario, sensor_seed: int, t0_s: float) -> GimbalCamera:
    """The run's gimbal camera (its bias drawn from ``sensor_seed``); no latency, no dropouts,
    no gimbal reports (each frame carries its reported attitude); slant range limit
    ``max_range_m`` (none by default)."""
    errors = CameraErrors(pixel_sigma_px=sc.pixel_sigma_px,
                          attitude_bias_sigma_rad=sc.gimbal_bias_sigma_rad,
                          attitude_noise_sigma_rad=sc.gimbal_noise_sigma_rad, latency_s=0.0,
                          max_range_m=sc.max_range_m)
    return GimbalCamera(camera=PinholeCamera(sc.image_width_px, sc.image_height_px, sc.hfov_rad),
                        errors=errors, rate_hz=sc.rate_hz, gimbal_rate_hz=0.0,
                        seed=sensor_seed, t0_s=t0_s, geolocate=sc.sensor == "geo")


def line_of_sight(sc: EstimationScenario, cam: GimbalCamera, f: CameraFrame) -> LineOfSight:
    """An ACTIVE frame as the MAVLink adapter reads it: the point's pinhole ray turned by the
    REPORTED gimbal attitude (its vehicle-frame quaternion, plus the vehicle's yaw)."""
    q = f.gimbal_reported.quaternion()
    roll, pitch, gimbal_yaw = quaternion_to_euler((q[0], q[1], q[2], q[3]))
    ray = rotate_to_ned(camera_ray(f.point_u, f.point_v, cam.camera.hfov_rad,
                                   cam.camera.vfov_rad), roll, pitch,
                        gimbal_yaw + f.vehicle_yaw_rad)
    azimuth, depression = azimuth_depression(ray)
    sigma_az, sigma_dep = line_of_sight_sigmas(
        depression, sc.gimbal_sigma_rad,
        sc.pixel_sigma_px / sc.image_width_px * cam.camera.hfov_rad)
    return LineOfSight(t_s=f.image_t_s, azimuth_rad=azimuth, depression_rad=depression,
                       sigma_azimuth_rad=sigma_az, sigma_depression_rad=sigma_dep,
                       camera_north_m=f.camera_north_m, camera_east_m=f.camera_east_m,
                       camera_height_m=f.camera_alt_m)


def _camera_measurements(sc: EstimationScenario, truth: Truth, sensor_seed: int
                         ) -> list[Measurement | None]:
    cam = camera_of(sc, sensor_seed, float(truth.t_s[0]))
    yaw, yaw_rate = observer_yaw(sc, truth)
    out: list[Measurement | None] = []
    for k, t in enumerate(truth.t_s):
        target = _target_at(truth, k)
        pose = VehiclePose(float(t), float(truth.observer_ne_m[k, 0]),
                           float(truth.observer_ne_m[k, 1]), sc.altitude_m, float(yaw[k]),
                           yaw_rate)
        roi = (target.north_m, target.east_m, 0.0)
        if k == 0:  # perfect pointing from the start
            cam.angles = cam.limits.clamp(aim(pose.camera_ned, roi, pose.yaw_rad))
        cam.step(pose, target, roi, float(t - truth.t_s[k - 1]) if k else 0.0)
        out.append(frame_measurement(sc, cam, cam.frame(float(t))))
    return out


def frame_measurement(sc: EstimationScenario, cam: GimbalCamera, f: CameraFrame | None
                      ) -> LineOfSight | PositionFix | None:
    """A camera frame as the service reads it: an ACTIVE one is a :class:`LineOfSight`
    (``camera``, :func:`line_of_sight`) or the geolocation's :class:`PositionFix` (``geo``,
    sigma its stated ``h_acc`` times ``geo_accuracy_scale``; with ``geo_as_sight`` the
    sight from the camera to that point, :func:`companion.core.camera.point_as_sight`);
    anything else is None."""
    if f is None or f.status is not TrackStatus.ACTIVE:
        return None
    if sc.sensor == "camera":
        return line_of_sight(sc, cam, f)
    if f.geo is None:
        return None
    sigma = f.geo.h_acc_m * sc.geo_accuracy_scale
    if sc.geo_as_sight:  # as the service's sensor.geo_as_sight takes it
        sight = point_as_sight(f.geo.north_m, f.geo.east_m, f.camera_north_m,
                               f.camera_east_m, f.camera_alt_m, sigma)
        if sight is None:
            return None
        return LineOfSight(f.image_t_s, *sight, f.camera_north_m, f.camera_east_m,
                           f.camera_alt_m)
    return PositionFix(t_s=f.image_t_s, north_m=f.geo.north_m, east_m=f.geo.east_m,
                       sigma_north_m=sigma, sigma_east_m=sigma)


def _gnss_measurements(sc: EstimationScenario, truth: Truth, sensor_seed: int
                       ) -> list[Measurement | None]:
    rx = gnss_receiver(sc, sensor_seed, float(truth.t_s[0]))
    out: list[Measurement | None] = []
    for k, t in enumerate(truth.t_s):
        out.append(gnss_measurement(sc, rx.fix(float(t), _target_at(truth, k))))
    return out


def gnss_receiver(sc: EstimationScenario, sensor_seed: int, t0_s: float) -> GnssReceiver:
    """The cooperative target's GNSS (``gnss_sigma_m`` per axis, ``gnss_sigma_velocity_m_s``),
    its fixes due on the grid ``t0_s + k / rate_hz``."""
    return GnssReceiver(GnssErrors(sigma_m=sc.gnss_sigma_m,
                                   sigma_velocity_m_s=sc.gnss_sigma_velocity_m_s),
                        rate_hz=sc.rate_hz, seed=sensor_seed, t0_s=t0_s)


def gnss_measurement(sc: EstimationScenario, fix: ReceiverFix | None) -> GnssFix | None:
    """A receiver's fix as the service reads it: a :class:`GnssFix` with the scenario's
    sigmas, its position's the white part when the filters carry the GNSS error states
    (None: no fix due)."""
    if fix is None:
        return None
    return GnssFix(t_s=fix.t_s, north_m=fix.north_m, east_m=fix.east_m,
                   vel_north_m_s=fix.vel_north_m_s, vel_east_m_s=fix.vel_east_m_s,
                   sigma_position_m=(sc.gnss_white_sigma_m if sc.gnss_error_tau_s > 0.0
                                     else sc.gnss_sigma_m),
                   sigma_velocity_m_s=sc.gnss_sigma_velocity_m_s)


def run_measurements(sc: EstimationScenario, truth: Truth, sensor_seed: int
                     ) -> list[Measurement | None]:
    """The scenario's sensor along the truth: one entry per grid time, None where a frame
    gave no measurement (range-bearing: :func:`run_detections`, none missing)."""
    if sc.sensor == "range_bearing":
        return list(run_detections(sc, truth, sensor_seed))
    if sc.sensor in ("camera", "geo"):
        return _camera_measurements(sc, truth, sensor_seed)
    if sc.sensor == "cooperative":
        return _gnss_measurements(sc, truth, sensor_seed)
    raise ValueError(f"unknown sensor {sc.sensor!r}; choose one of {', '.join(SENSORS)}")


@dataclass(frozen=True, slots=True)
class Track:
    """One filter's estimates at each detection time: mean ``(n, 4)``, covariance
    ``(n, 4, 4)``, turn rate and its variance ``(n,)``, rejection count by reason."""

    mean: FloatArray
    cov: FloatArray
    turn_rate_rad_s: FloatArray
    turn_rate_var: FloatArray
    rejected: dict[str, int]
    restarts: int = 0  # tracks restarted after a divergence (a run of gated measurements)


def run_filter(name: str, detections: Sequence[Measurement | None], prior: dict[str, float],
               config: EstimatorConfig | None = None,
               t_s: Sequence[float] | FloatArray | None = None) -> Track:
    """Initialise on the first detection with ``prior``, then update on every other one.

    A rejected detection leaves the state as it was; the estimate is then
    predicted to the detection's time so every row is at its grid time. A
    missing one (None; then ``t_s``, the grid, is needed) is predicted through.
    A run of gated detections that is a divergence (``DivergenceMonitor``: 10 or
    more over 3 s, none accepted) restarts the filter from that run, counted.
    """
    first = detections[0] if detections else None
    if first is None:
        raise ValueError("the first grid time needs a measurement to start the filter")
    if t_s is None and any(d is None for d in detections):
        raise ValueError("missing measurements need the grid times t_s")
    est = make_estimator(name, config)
    n = len(detections)
    mean = np.empty((n, 4))
    cov = np.empty((n, 4, 4))
    turn = np.empty(n)
    turn_var = np.empty(n)
    rejected: dict[str, int] = {}
    restarts = 0
    monitor = DivergenceMonitor()
    state = est.initialise(first, **prior)
    for k, det in enumerate(detections):
        if k and det is None:
            assert t_s is not None
            state = est.predict(state, float(t_s[k]))
        elif k and det is not None:
            res = est.update(state, det)
            if res.accepted:
                state = res.state
                monitor.accepted()
            else:
                assert res.rejection is not None
                key = res.rejection.reason.value
                rejected[key] = rejected.get(key, 0) + 1
                state = est.predict(state, det.t_s)
                if res.rejection.reason is RejectionReason.GATED and monitor.gated(det):
                    state = restart(est, list(monitor.run), state)
                    restarts += 1
                    monitor.accepted()
        e = est.estimate(state)
        mean[k] = e.mean
        cov[k] = e.covariance
        turn[k] = e.turn_rate_rad_s
        turn_var[k] = e.turn_rate_var
    return Track(mean, cov, turn, turn_var, rejected, restarts)


def draw_prior(sc: EstimationScenario, truth: Truth, rng: np.random.Generator,
               measurements: Sequence[Measurement | None] = ()) -> dict[str, float]:
    """The run's prior (same for every filter): speed and heading drawn about the truth
    (``cued``), fitted to the measurements of the first ``init_window_s`` (``fit``,
    :func:`companion.core.estimation.track_init.velocity_prior`, as the service starts a
    track) or none (``cold``: the estimator's own). The draws are made whichever it is,
    so the runs' other draws do not depend on it."""
    speed_draw, heading_draw = (float(v) for v in rng.standard_normal(2))
    if sc.init == "cold":
        return {}
    if sc.init == "fit":
        t0 = truth.t_s[0]
        window = [m for m in measurements if m is not None and m.t_s - t0 <= sc.init_window_s]
        return prior_kwargs(velocity_prior(window))
    return {
        "speed_m_s": float(truth.state[0, 3] + sc.prior_speed_sigma_m_s * speed_draw),
        "heading_rad": float(truth.state[0, 2] + sc.prior_heading_sigma_rad * heading_draw),
        "speed_sigma_m_s": sc.prior_speed_sigma_m_s,
        "heading_sigma_rad": sc.prior_heading_sigma_rad,
        "turn_rate_rad_s": 0.0,
        "turn_rate_sigma_rad_s": sc.prior_turn_rate_sigma_rad_s,
    }


@dataclass(frozen=True, slots=True)
class RunResult:
    truth: Truth
    detections: list[Measurement | None]  # one per grid time, of the scenario's sensor
    tracks: dict[str, Track]

    @property
    def missed(self) -> int:
        """Grid times without a measurement (frames that did not see the target)."""
        return sum(d is None for d in self.detections)


def run_once(sc: EstimationScenario, filters: Sequence[str], seed: int, run: int = 0,
             config: EstimatorConfig | None = None, truth: Truth | None = None) -> RunResult:
    """One seeded Monte Carlo run of every filter on the same detections and prior."""
    truth = truth if truth is not None else simulate_truth(sc)
    sensor_seed, prior_rng = _run_seeds(seed, run)
    dets = run_measurements(sc, truth, sensor_seed)
    prior = draw_prior(sc, truth, prior_rng, dets)
    cfg = filter_config(sc, config)
    return RunResult(truth, dets,
                     {f: run_filter(f, dets, prior, cfg, truth.t_s) for f in filters})


def filter_config(sc: EstimationScenario, config: EstimatorConfig | None
                  ) -> EstimatorConfig | None:
    """The filters' settings for the scenario's sensor: sights' (a camera, or a geolocation
    taken as sights) with the line-of-sight bias states (prior ``gimbal_bias_prior_rad``,
    when above 0), a cooperative target's with the GNSS error states (``gnss_error_tau_s``
    above 0), any other as given."""
    return sensor_error_config(config, sc.sensor, sights_bias_sigma_rad=sc.gimbal_bias_prior_rad,
                               geo_as_sight=sc.geo_as_sight, gnss_sigma_m=sc.gnss_sigma_m,
                               gnss_white_sigma_m=sc.gnss_white_sigma_m,
                               gnss_error_tau_s=sc.gnss_error_tau_s)


@dataclass(frozen=True, slots=True)
class RunFigures:
    """One filter's share of the Monte Carlo figures from one run (``keep``: after skip_s).

    What a worker sends back instead of the run's tracks: the squared position
    error and NEES at every grid time, and the sums the summary needs.
    """

    pos_sq: FloatArray
    nees: FloatArray
    speed_sq: float
    heading_sq: float
    turn_sq: float
    count: int
    rejected: dict[str, int]
    rmse_m: float
    lost: bool
    restarts: int = 0

    @classmethod
    def of(cls, track: Track, truth: Truth, keep: npt.NDArray[np.bool_]) -> RunFigures:
        err = state_errors(track.mean, truth.state[:, :4])
        pos_sq = err[keep, 0] ** 2 + err[keep, 1] ** 2
        return cls(
            pos_sq=err[:, 0] ** 2 + err[:, 1] ** 2,
            nees=nees(err, track.cov),
            speed_sq=float(np.sum(err[keep, 3] ** 2)),
            heading_sq=float(np.sum(err[keep, 2] ** 2)),
            turn_sq=float(np.sum((track.turn_rate_rad_s[keep] - truth.state[keep, 4]) ** 2)),
            count=int(keep.sum()),
            rejected=dict(track.rejected),
            rmse_m=math.sqrt(float(np.mean(pos_sq))),
            # A run has lost the track when the gate turns away more than a tenth of
            # its detections (a consistent filter rejects 0.1 %).
            lost=sum(track.rejected.values()) > 0.1 * len(track.mean),
            restarts=track.restarts,
        )


@dataclass(frozen=True, slots=True)
class RunTask:
    """One Monte Carlo run as a worker gets it; its seed is (``seed``, ``run``)."""

    sc: EstimationScenario
    filters: tuple[str, ...]
    seed: int
    run: int
    config: EstimatorConfig | None = None
    keep_run: bool = False  # send the whole run back (run 0: the plot and the bound)


@dataclass(frozen=True, slots=True)
class RunOutcome:
    """One run's figures per filter, and the whole run when its task asked for it."""

    figures: dict[str, RunFigures]
    run: RunResult | None
    missed: int = 0  # grid times without a measurement


# The truth is a deterministic function of the scenario: each process computes it once.
_TRUTHS: dict[str, Truth] = {}


def _truth_of(sc: EstimationScenario) -> Truth:
    key = repr(sc)
    if key not in _TRUTHS:
        _TRUTHS.clear()
        _TRUTHS[key] = simulate_truth(sc)
    return _TRUTHS[key]


def run_task(task: RunTask) -> RunOutcome:
    """One run of every filter, reduced to its figures (in whichever process runs it)."""
    truth = _truth_of(task.sc)
    res = run_once(task.sc, task.filters, task.seed, task.run, task.config, truth)
    keep = truth.t_s > task.sc.skip_s
    return RunOutcome({f: RunFigures.of(res.tracks[f], truth, keep) for f in task.filters},
                      res if task.keep_run else None, res.missed)


@dataclass(slots=True)
class _Accumulator:
    n_steps: int
    pos_sq: FloatArray = field(init=False)
    nees: FloatArray = field(init=False)
    speed_sq: float = 0.0
    heading_sq: float = 0.0
    turn_sq: float = 0.0
    count: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    run_rmse: list[float] = field(default_factory=list)
    lost_runs: int = 0
    restarts: int = 0
    restarted_runs: int = 0

    def __post_init__(self) -> None:
        self.pos_sq = np.zeros(self.n_steps)
        self.nees = np.zeros(self.n_steps)

    def add(self, fig: RunFigures) -> None:
        """Add one run's figures; runs are added in run order, whoever computed them."""
        self.pos_sq += fig.pos_sq
        self.nees += fig.nees
        self.speed_sq += fig.speed_sq
        self.heading_sq += fig.heading_sq
        self.turn_sq += fig.turn_sq
        self.count += fig.count
        for k, v in fig.rejected.items():
            self.rejected[k] = self.rejected.get(k, 0) + v
        self.run_rmse.append(fig.rmse_m)
        if fig.lost:
            self.lost_runs += 1
        self.restarts += fig.restarts
        self.restarted_runs += fig.restarts > 0

    def summary(self, runs: int, keep: npt.NDArray[np.bool_],
                band: tuple[float, float]) -> dict[str, Any]:
        """One filter's figures over the runs (after ``skip_s``: ``keep``)."""
        mean_nees = self.nees / runs
        return {
            "position_rmse_m": math.sqrt(float(np.sum(self.pos_sq[keep])) / self.count),
            "speed_rmse_m_s": math.sqrt(self.speed_sq / self.count),
            "heading_rmse_rad": math.sqrt(self.heading_sq / self.count),
            "turn_rate_rmse_rad_s": math.sqrt(self.turn_sq / self.count),
            "anees": float(np.mean(mean_nees[keep])),
            "nees_in_band_fraction": float(np.mean(
                (mean_nees[keep] >= band[0]) & (mean_nees[keep] <= band[1]))),
            "rejected": int(sum(self.rejected.values())),
            "rejected_by_reason": dict(sorted(self.rejected.items())),
            "position_rmse_median_run_m": float(np.median(self.run_rmse)),
            "position_rmse_worst_run_m": float(np.max(self.run_rmse)),
            "lost_runs": self.lost_runs,
            "track_restarts": self.restarts,
            "restarted_runs": self.restarted_runs,
        }


def _bound(sc: EstimationScenario, truth: Truth, track0: Track,
           config: EstimatorConfig | None,
           measurements: Sequence[Measurement | None] = ()) -> np.ndarray:
    """The position PCRLB along the truth, from the first filter's initial covariance.

    Range-bearing: the analytic bound of the scenario's sigmas. Other kinds: the
    information of ``measurements`` (run 0's, each with its own ``R``) at the
    true state (:func:`companion.eval.pcrlb.measurement_information`); with the
    filters' line-of-sight bias states (a camera), those two constants with their
    prior in the state too.
    """
    cfg = filter_config(sc, config) or EstimatorConfig()
    model = TurnRateStateModel(cfg.position_noise_m2_s, cfg.speed_noise_m2_s3,
                               cfg.turn_rate_noise_rad2_s3)
    d = 5 + (LOS_BIAS_DIM if cfg.los_bias else 0)
    prior_cov = np.zeros((d, d))
    prior_cov[:4, :4] = track0.cov[0]
    prior_cov[4, 4] = sc.prior_turn_rate_sigma_rad_s**2
    for i in range(5, d):
        prior_cov[i, i] = cfg.los_bias_sigma_rad**2
    # The truth is one deterministic trajectory in every run, so the Monte Carlo
    # expectation over true trajectories is the value along it.
    if sc.sensor == "range_bearing":
        return pcrlb_position([truth.state], [truth.observer_ne_m], truth.t_s, model,
                              prior_cov, sc.sigma_range_m, sc.sigma_bearing_rad)
    states = np.zeros((len(truth.t_s), d))  # the biases' H does not depend on their value
    states[:, :5] = truth.state
    info = np.zeros((len(truth.t_s), d, d))
    for k, m in enumerate(measurements):
        if k and m is not None:
            info[k] = measurement_information(m, states[k], los_bias=cfg.los_bias)
    return pcrlb_position_from_information([states], [info], truth.t_s, model, prior_cov)


def sensor_summary(sc: EstimationScenario, measurements: int, missed: int) -> dict[str, Any]:
    """The JSON's ``sensor``: the kind, its error model, and the grid times it missed."""
    out: dict[str, Any] = {"kind": sc.sensor}
    if sc.sensor == "range_bearing":
        out |= {"sigma_range_m": sc.sigma_range_m, "sigma_bearing_rad": sc.sigma_bearing_rad}
    elif sc.sensor in ("camera", "geo"):
        out |= {"altitude_m": sc.altitude_m, "image_width_px": sc.image_width_px,
                "image_height_px": sc.image_height_px, "hfov_deg": math.degrees(sc.hfov_rad),
                "pixel_sigma_px": sc.pixel_sigma_px,
                "gimbal_sigma_deg": math.degrees(sc.gimbal_sigma_rad),
                "gimbal_bias_prior_deg": (math.degrees(sc.gimbal_bias_prior_rad)
                                          if (filter_config(sc, None) or EstimatorConfig()).los_bias
                                          else 0.0),
                "gimbal_bias_sigma_deg": math.degrees(sc.gimbal_bias_sigma_rad),
                "gimbal_noise_sigma_deg": math.degrees(sc.gimbal_noise_sigma_rad),
                "pointing": "perfect (region of interest at the true target)"}
        if sc.sensor == "geo":
            out["geo_accuracy_scale"] = sc.geo_accuracy_scale
            out["geo_as_sight"] = sc.geo_as_sight
    else:
        out |= {"gnss_sigma_m": sc.gnss_sigma_m,
                "gnss_sigma_velocity_m_s": sc.gnss_sigma_velocity_m_s,
                "gnss_error_tau_s": sc.gnss_error_tau_s,
                "gnss_white_sigma_m": sc.gnss_white_sigma_m}
    out |= {"measurements": measurements, "missed_frames": missed}
    return out


def sensor_label(sensor: dict[str, Any]) -> str:
    """``camera at 100 m``, ``range_bearing``: the sensor as the report names it."""
    kind = str(sensor["kind"])
    if "altitude_m" in sensor:
        return f"{kind} at {sensor['altitude_m']:g} m"
    return kind


def evaluate(sc: EstimationScenario, filters: Sequence[str], runs: int, seed: int,
             config: EstimatorConfig | None = None, progress: bool = True, jobs: int = 1,
             scheduler: str | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Monte Carlo over ``runs``; returns (JSON summary, series for plots).

    Run ``i`` draws from ``SeedSequence([seed, i])`` alone, and the runs are
    reduced in run order, so ``jobs`` (worker processes, 0: one per CPU) and
    ``scheduler`` (a Dask scheduler's address) change the time, not the figures.
    """
    if runs < 1:
        raise ValueError("runs must be >= 1")
    truth = _truth_of(sc)
    keep = truth.t_s > sc.skip_s
    acc = {f: _Accumulator(len(truth.t_s)) for f in filters}
    first: RunResult | None = None
    missed = 0
    tasks = [RunTask(sc, tuple(filters), seed, run, config, keep_run=run == 0)
             for run in range(runs)]
    for outcome in iter_runs(run_task, tasks, jobs, scheduler, "estimation", progress):
        if first is None:
            first = outcome.run
        missed += outcome.missed
        for f in filters:
            acc[f].add(outcome.figures[f])
    assert first is not None
    bound = _bound(sc, truth, first.tracks[filters[0]], config, first.detections)
    band = anees_band(4, runs)
    summary: dict[str, Any] = {
        "scenario": sc.name,
        "sensor": sensor_summary(sc, runs * len(truth.t_s) - missed, missed),
        "runs": runs,
        "seed": seed,
        "pcrlb_position_m": rmse(bound[keep]),
        "anees_band_95": list(band),
        "skip_s": sc.skip_s,
        "filters": {},
    }
    series: dict[str, Any] = {"t_s": truth.t_s, "pcrlb_m": bound, "truth": truth,
                              "first": first, "position_rms_m": {}, "nees_mean": {}}
    for f in filters:
        summary["filters"][f] = acc[f].summary(runs, keep, band)
        series["position_rms_m"][f] = np.sqrt(acc[f].pos_sq / runs)
        series["nees_mean"][f] = acc[f].nees / runs
    return summary, series


def markdown_report(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table (one row per filter, then the bound)."""
    lo, hi = summary["anees_band_95"]
    sensor = summary.get("sensor", {"kind": "range_bearing"})
    lines = [
        f"## Estimation: `{summary['scenario']}`, sensor `{sensor_label(sensor)}`, "
        f"{summary['runs']} runs, seed {summary['seed']}",
        "",
        f"RMSE over all runs and detection times after the first {summary['skip_s']:g} s; "
        f"ANEES of [n, e, psi, v], 95 % band [{lo:.3f}, {hi:.3f}] (chi-square, "
        f"dof 4 x {summary['runs']}).",
        "",
        "| filter | position RMSE (m) | median run (m) | speed RMSE (m/s) "
        "| heading RMSE (rad) | turn-rate RMSE (rad/s) | ANEES | in band | rejected "
        "| lost runs | restarts (runs) |",
        "|---|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|",
    ]
    for name, m in summary["filters"].items():
        inside = "yes" if lo <= m["anees"] <= hi else "no"
        lines.append(
            f"| {name} | {m['position_rmse_m']:.2f} | {m['position_rmse_median_run_m']:.2f} "
            f"| {m['speed_rmse_m_s']:.3f} | {m['heading_rmse_rad']:.4f} "
            f"| {m['turn_rate_rmse_rad_s']:.4f} | {m['anees']:.2f} | {inside} "
            f"| {m['rejected']} | {m['lost_runs']} "
            f"| {m['track_restarts']} ({m['restarted_runs']}) |")
    lines.append(f"| PCRLB (model bound) | {summary['pcrlb_position_m']:.2f} "
                 "| | | | | | | | | |")
    lines += [
        "",
        "Median run: the median over runs of each run's position RMSE. Lost runs: runs in "
        "which the gate rejected more than 10 % of the detections. Restarts: a run of 10 or "
        "more gated detections over 3 s with none accepted (a diverged track) restarts the "
        "filter from them (`companion.core.estimation.divergence`). The PCRLB is the bound "
        "for a target that moves as the filters' random-walk model says; the scenario's "
        "truth is smoother (straight legs and scripted turns), so a filter can beat it.",
    ]
    if sensor["kind"] != "range_bearing":
        bias_states = sensor.get("gimbal_bias_prior_deg", 0.0) > 0.0
        lines += [
            "",
            f"Sensor `{sensor['kind']}`: {sensor.get('measurements', 0)} measurements, "
            f"{sensor.get('missed_frames', 0)} grid times without one (not seen). The bound "
            "is that of the sensor's white-noise model (each measurement's stated R, H by "
            "central finite differences at the true state)" + (
                ", with the two line-of-sight bias states the filters carry (constants with "
                "their prior); the GNSS's Gauss-Markov drift is not in it." if bias_states
                else "; a constant gimbal bias (camera, geo) and the GNSS's Gauss-Markov "
                "drift are not in it, so the figures may sit above it for that reason."),
        ]
        if sensor["kind"] in ("camera", "geo"):
            lines.append(
                f"Camera pointing is perfect (region of interest at the true target); gimbal "
                f"error {sensor['gimbal_bias_sigma_deg']:g} deg constant bias + "
                f"{sensor['gimbal_noise_sigma_deg']:g} deg white noise per axis, "
                f"{sensor['pixel_sigma_px']:g} px pixel noise on {sensor['image_width_px']} px "
                f"at {sensor['hfov_deg']:g} deg; " + (
                    "each geolocated point is taken as the sight to it, its stated accuracy "
                    "as angles." if sensor.get("geo_as_sight") else
                    "each geolocated point states its h_acc times "
                    f"{sensor.get('geo_accuracy_scale', 1.0):g}." if sensor["kind"] == "geo"
                    else f"each line of sight states {sensor['gimbal_sigma_deg']:g} deg.") + (
                    f" The filters estimate the bias (two line-of-sight bias states, "
                    f"{sensor['gimbal_bias_prior_deg']:g} deg prior)."
                    if sensor.get("gimbal_bias_prior_deg", 0.0) > 0.0 else ""))
    return "\n".join(lines) + "\n"


def plot(series: dict[str, Any], filters: Sequence[str], path: Path, title: str) -> None:
    """PNG: paths, position error vs the PCRLB, turn rate and speed of run 0 vs truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth: Truth = series["truth"]
    first: RunResult = series["first"]
    t = series["t_s"]
    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ax = axes[0, 0]
    ax.plot(truth.state[:, 1], truth.state[:, 0], "k-", lw=2, label="target (truth)")
    ax.plot(truth.observer_ne_m[:, 1], truth.observer_ne_m[:, 0], color="0.7", lw=0.5,
            label="observer")
    for f in filters:
        m = first.tracks[f].mean
        ax.plot(m[:, 1], m[:, 0], lw=0.8, label=f"{f} (run 0)")
    ax.set(xlabel="east (m)", ylabel="north (m)", title="paths")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for f in filters:
        ax.plot(t, series["position_rms_m"][f], lw=0.8, label=f)
    ax.plot(t, series["pcrlb_m"], "k--", lw=1.2, label="PCRLB")
    ax.set(xlabel="t (s)", ylabel="position error RMS over runs (m)",
           title="position error", yscale="log")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.plot(t, truth.state[:, 4], "k-", lw=2, label="truth")
    for f in filters:
        ax.plot(t, first.tracks[f].turn_rate_rad_s, lw=0.8, label=f)
    ax.set(xlabel="t (s)", ylabel="turn rate (rad/s)", title="turn rate (run 0)")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    ax.plot(t, truth.state[:, 3], "k-", lw=2, label="truth")
    for f in filters:
        ax.plot(t, first.tracks[f].mean[:, 3], lw=0.8, label=f)
    ax.set(xlabel="t (s)", ylabel="speed (m/s)", title="speed (run 0)")
    ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper-5.1", choices=sorted(SCENARIOS),
                        help="scenario (default paper-5.1)")
    parser.add_argument("--runs", type=int, default=100, help="Monte Carlo runs (default 100)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("--filters", default=",".join(DEFAULT_FILTERS),
                        help=f"comma-separated subset of {','.join(ESTIMATOR_NAMES)}")
    parser.add_argument("--sensor", default="range_bearing", choices=SENSORS,
                        help="measurement kind (default range_bearing, the paper's)")
    parser.add_argument("--altitude", type=float, default=100.0,
                        help="camera and geo: the observer's height above the ground, m "
                             "(default 100)")
    parser.add_argument("--gimbal-bias-deg", type=float, default=1.0,
                        help="camera and geo: per-run constant gimbal bias sigma per axis, "
                             "deg (default 1)")
    parser.add_argument("--gimbal-noise-deg", type=float, default=0.1,
                        help="camera and geo: white gimbal noise sigma per axis, deg "
                             "(default 0.1)")
    parser.add_argument("--gimbal-sigma-deg", type=float, default=0.2,
                        help="camera: the gimbal attitude sigma a line of sight states, deg "
                             "(default 0.2: the white part, beside the bias states)")
    parser.add_argument("--gimbal-bias-prior-deg", type=float, default=1.0,
                        help="camera: the filters' line-of-sight bias prior sigma, deg "
                             "(default 1; 0: no bias states)")
    parser.add_argument("--geo-as-sight", action="store_true",
                        help="geo: each geolocated point as the line of sight from the "
                             "observer to it, the bias estimated (sensor.geo_as_sight)")
    parser.add_argument("--init", choices=("cued", "fit", "cold"), default="cued",
                        help="how a track starts: cued (speed and heading about the truth, "
                             "default), fit (a velocity fitted to the first 3 s, as the "
                             "service does) or cold (the first measurement alone)")
    parser.add_argument("--gnss-error-tau", type=float, default=60.0,
                        help="cooperative: the filters' GNSS error time constant, s (default "
                             "60; 0: no error states, the fix's 3 m taken as white)")
    parser.add_argument("--json", type=Path, default=None, help="write the JSON summary here")
    parser.add_argument("--report", type=Path, default=None, help="write a Markdown table here")
    parser.add_argument("--plot", type=Path, default=None, help="write a PNG plot here")
    add_parallel_arguments(parser)


def main(args: argparse.Namespace) -> int:
    filters = [f.strip() for f in str(args.filters).split(",") if f.strip()]
    unknown = [f for f in filters if f not in ESTIMATOR_NAMES]
    if unknown or not filters:
        print(f"companion eval estimation: unknown filters {unknown}; choose from "
              f"{','.join(ESTIMATOR_NAMES)}", file=sys.stderr)
        return 2
    if args.runs < 1:
        print("companion eval estimation: --runs must be >= 1", file=sys.stderr)
        return 2
    if not (math.isfinite(args.altitude) and args.altitude > 0.0):
        print("companion eval estimation: --altitude must be > 0", file=sys.stderr)
        return 2
    if not all(math.isfinite(v) and 0.0 <= v <= 30.0
               for v in (args.gimbal_bias_deg, args.gimbal_noise_deg,
                         args.gimbal_bias_prior_deg)):
        print("companion eval estimation: --gimbal-bias-deg, --gimbal-noise-deg and "
              "--gimbal-bias-prior-deg must be in [0, 30]", file=sys.stderr)
        return 2
    if not (math.isfinite(args.gimbal_sigma_deg) and 0.0 < args.gimbal_sigma_deg <= 30.0):
        print("companion eval estimation: --gimbal-sigma-deg must be in (0, 30]",
              file=sys.stderr)
        return 2
    if not (math.isfinite(args.gnss_error_tau) and args.gnss_error_tau >= 0.0):
        print("companion eval estimation: --gnss-error-tau must be >= 0", file=sys.stderr)
        return 2
    sc = replace(scenario(args.scenario), init=args.init)
    if args.sensor != "range_bearing":
        sc = replace(sc, sensor=args.sensor, altitude_m=args.altitude,
                     gimbal_bias_sigma_rad=math.radians(args.gimbal_bias_deg),
                     gimbal_noise_sigma_rad=math.radians(args.gimbal_noise_deg),
                     gimbal_sigma_rad=math.radians(args.gimbal_sigma_deg),
                     gimbal_bias_prior_rad=math.radians(args.gimbal_bias_prior_deg),
                     geo_as_sight=bool(args.geo_as_sight),
                     gnss_error_tau_s=float(args.gnss_error_tau))
    try:
        summary, series = evaluate(sc, filters, args.runs, args.seed,
                                   progress=not args.no_progress, jobs=args.jobs,
                                   scheduler=args.scheduler)
    except ParallelError as exc:
        print(f"companion eval estimation: {exc}", file=sys.stderr)
        return 2
    report = markdown_report(summary)
    print(report)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    if args.report is not None:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(report)
    if args.plot is not None:
        plot(series, filters, args.plot,
             f"{sc.name}, {sensor_label(summary['sensor'])}: {args.runs} runs, seed {args.seed}")
    return 0
