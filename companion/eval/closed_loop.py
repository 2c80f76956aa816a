"""The offline closed-loop simulator: sim_bridge's world and dynamics, companion's laws.

One run, fixed step (50 Hz by default), seeded, no sockets and no clock: at each
step the target script gives the truth, the sensor (when an estimator is in the
loop) may give a measurement of it from the aircraft's true pose, which is
converted to a :data:`companion.core.types.Measurement` and fed to the estimator
(predict to its time, update); the guidance law sees own kinematics (simulator truth, as
an AHRS/GNSS would give them), the target (truth, or the estimate predicted to
now) and the wind estimate (the mean wind: an autopilot's wind estimate does
not see gusts); its lateral acceleration goes through the limited command
(bank clamp and bank-rate limiter) to the fixed-wing model as a bank set-point.

Sensors (``ClosedLoopConfig.sensor_kind``; each draws its errors from the run's
sensor seed, and its measurements are made as ``companion eval estimation
--sensor`` makes them, with that module's functions):

- ``range_bearing`` (default): sim_bridge's :class:`RangeBearingSensor` with
  :class:`SensorConfig` (the paper's: 20 m, 0.01 rad, 10 Hz) as a ``Detection``.
- ``camera``: sim_bridge's :class:`~sim_bridge.world.camera.GimbalCamera` on
  the aircraft (its true position, altitude and yaw; the ground, and the target
  on it, at altitude 0), frames at ``SensorConfig.rate_hz``, slant range limit
  ``SensorConfig.max_range_m``, no latency. The track is handed over with the
  gimbal on the target; from then on no region of interest is set: the
  camera's own tracker re-centres the gimbal on each frame's measured point (60
  deg/s slew), and after 1 s without a find it drops the track and the gimbal
  goes back to its neutral pose. Error model: 2 px pixel noise on a 1280 x 720
  px, 60 deg image; the reported gimbal attitude off by a per-run constant bias
  (``gimbal_bias_sigma_rad``, 1 deg per axis) plus white noise
  (``gimbal_noise_sigma_rad``, 0.1 deg). An ACTIVE frame is a ``LineOfSight``
  (the reported attitude, sigma hypot(0.2 deg, 2 px), the filters estimating
  the bias: ``companion eval estimation``'s defaults); a frame without the
  target in the image, or beyond the range, is none.
- ``geo``: the same camera's geolocation (flat ground), a ``PositionFix`` with
  sigma twice its stated ``h_acc``.
- ``cooperative``: the target's own GNSS (sim_bridge's
  :class:`~sim_bridge.world.cooperative.GnssReceiver`, 3 m per axis
  Gauss-Markov plus white, 0.3 m/s) at ``gnss_rate_hz`` (5 Hz, the emulator's),
  a ``GnssFix`` with those sigmas.

With a camera (camera, geo), ``ClosedLoopResult.in_view_fraction`` is the
fraction of its frames with the target inside the image. The kinds and their
figures: docs/sensors.md, "In the closed loop: `companion eval guidance --sensor`".

Frame: local NED, angles from north clockwise, bank positive right-wing-down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol

import numpy as np
import numpy.typing as npt

from companion.core.estimation import ESTIMATOR_NAMES
from companion.core.geometry import GRAVITY_M_S2, FloatArray
from companion.core.guidance import (
    CommandLimits,
    IclglGains,
    L1LoiterGains,
    LvfgGains,
    McgGains,
    OwnKinematics,
    TargetKinematics,
    extrapolate_target,
    is_saturated,
    make_command,
    target_from_estimate,
)
from companion.core.step import StepConfig, StepInputs, StepMemory, decide
from companion.core.types import Detection, GuidanceCommand, Measurement
from companion.eval.estimation import (
    SENSORS,
    EstimationScenario,
    SensorKind,
    camera_of,
    filter_config,
    frame_measurement,
    gnss_measurement,
    gnss_receiver,
)
from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.dynamics.backend import DYNAMICS, DynamicsName, make_dynamics
from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams, Controls
from sim_bridge.fleet import pose_of
from sim_bridge.world.camera import GimbalCamera, aim
from sim_bridge.world.cooperative import GnssReceiver
from sim_bridge.world.sensor import RangeBearingSensor, SensorDetection
from sim_bridge.world.target import TargetScript, TargetTruth
from sim_bridge.world.wind import WindModel, initial_gust, step_gust, wind_ne_m_s

# iclgl: the paper's eq. 21; iclgl_sym: the same with the symmetric inside branch
# (IclglGains.inside = "symmetric", this project's variant); mcg: moving-circle
# guidance (companion.core.guidance.mcg, this project's law).
LawName = Literal["mcg", "iclgl", "iclgl_sym", "lvfg", "l1"]
TrackInit = Literal["cued", "cold"]
# A cued track (hand-over from an operator or another sensor): the first detection
# plus a speed and heading prior this far from the truth (1 sigma, drawn per run).
CUED_SPEED_SIGMA_M_S = 3.0
CUED_HEADING_SIGMA_RAD = 0.3
LAWS: tuple[LawName, ...] = ("mcg", "iclgl", "iclgl_sym", "lvfg", "l1")
ESTIMATORS = ("truth", *ESTIMATOR_NAMES)
CAMERA_SENSORS: tuple[SensorKind, ...] = ("camera", "geo")
MAX_GIMBAL_SIGMA_RAD = math.radians(30.0)


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """The paper's sensor (section 5.1): sigma_r 20 m, sigma_phi 0.01 rad, 10 Hz.

    ``rate_hz`` and ``max_range_m`` are also the camera's frame rate and slant
    range limit (``ClosedLoopConfig.sensor_kind`` camera or geo).
    """

    sigma_range_m: float = 20.0
    sigma_bearing_rad: float = 0.01
    rate_hz: float = 10.0
    max_range_m: float = math.inf
    dropout_probability: float = 0.0


@dataclass(frozen=True, slots=True)
class ClosedLoopConfig:
    """Everything one closed-loop run needs; ``seed`` drives the sensor and the gusts.

    ``sensor_kind`` (one of ``SENSORS``; other than range_bearing only with an
    estimator) picks what measures the target (module docstring); ``alt_m`` (> 0
    with a camera) is then the camera's height above the ground.
    ``gimbal_bias_sigma_rad`` and ``gimbal_noise_sigma_rad`` (camera, geo; each in
    [0, 30 deg]) are the reported gimbal attitude's per-run constant bias and
    white noise per axis; ``gnss_rate_hz`` (cooperative, in (0, 100]) the rate of
    the target's GNSS fixes.
    """

    law: LawName
    target: TargetScript
    duration_s: float
    own_north_m: float = 0.0
    own_east_m: float = 0.0
    own_heading_rad: float = 0.0
    airspeed_m_s: float = 25.0
    alt_m: float = 100.0
    dt_s: float = 0.02
    iclgl_gains: IclglGains = field(default_factory=IclglGains)
    mcg_gains: McgGains = field(default_factory=McgGains)
    lvfg_gains: LvfgGains = field(default_factory=LvfgGains)
    l1_gains: L1LoiterGains = field(default_factory=L1LoiterGains)
    limits: CommandLimits = field(default_factory=CommandLimits)
    airframe: AirframeParams = field(default_factory=AirframeParams)
    wind: WindModel = field(default_factory=WindModel)
    estimator: str = "truth"
    track_init: TrackInit = "cued"
    estimator_config: Any = None  # an EstimatorConfig; None = the estimator's defaults
    sensor: SensorConfig = field(default_factory=SensorConfig)
    sensor_kind: SensorKind = "range_bearing"
    gimbal_bias_sigma_rad: float = math.radians(1.0)
    gimbal_noise_sigma_rad: float = math.radians(0.1)
    gnss_rate_hz: float = 5.0
    seed: int = 0
    dynamics: DynamicsName = "kinematic"  # or "jsbsim": the 6-DOF aircraft and its loops

    def __post_init__(self) -> None:
        if self.dynamics not in DYNAMICS:
            raise ValueError(f"dynamics {self.dynamics!r} not in {DYNAMICS}")
        if self.law not in LAWS:
            raise ValueError(f"law {self.law!r} not in {LAWS}")
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator {self.estimator!r} not in {ESTIMATORS}")
        if self.track_init not in ("cued", "cold"):
            raise ValueError(f"track_init {self.track_init!r} not 'cued' or 'cold'")
        if not (self.dt_s > 0.0 and self.duration_s > 0.0):
            raise ValueError("dt_s and duration_s must be > 0")
        if self.sensor_kind not in SENSORS:
            raise ValueError(f"sensor_kind {self.sensor_kind!r} not in {SENSORS}")
        if self.sensor_kind != "range_bearing" and self.estimator == "truth":
            raise ValueError(f"sensor_kind {self.sensor_kind!r} needs an estimator in the "
                             "loop (with 'truth' guidance sees the target itself)")
        if not all(math.isfinite(s) and 0.0 <= s <= MAX_GIMBAL_SIGMA_RAD
                   for s in (self.gimbal_bias_sigma_rad, self.gimbal_noise_sigma_rad)):
            raise ValueError("gimbal_bias_sigma_rad and gimbal_noise_sigma_rad must be in "
                             "[0, 30 deg]")
        if not (math.isfinite(self.gnss_rate_hz) and 0.0 < self.gnss_rate_hz <= 100.0):
            raise ValueError("gnss_rate_hz must be in (0, 100]")
        if self.sensor_kind in CAMERA_SENSORS and not self.alt_m > 0.0:
            raise ValueError("a camera needs alt_m > 0 (its height above the ground)")

    @property
    def step_config(self) -> StepConfig:
        """The law as the service flies it (``iclgl_sym``: ICLGL, symmetric inside branch)."""
        iclgl = (replace(self.iclgl_gains, inside="symmetric") if self.law == "iclgl_sym"
                 else self.iclgl_gains)
        return StepConfig(guidance="iclgl" if self.law == "iclgl_sym" else self.law,
                          iclgl=iclgl, mcg=self.mcg_gains, lvfg=self.lvfg_gains,
                          l1=self.l1_gains, limits=self.limits)

    @property
    def radius_m(self) -> float:
        return self.step_config.radius_m


@dataclass(frozen=True)
class ClosedLoopResult:
    """Time series of one run (one row per step, after the step's command)."""

    config: ClosedLoopConfig
    t_s: FloatArray
    own_ne_m: FloatArray  # (n, 2)
    target_ne_m: FloatArray  # (n, 2), truth
    estimate_ne_m: FloatArray  # (n, 2), what guidance saw
    range_m: FloatArray  # true range to the target
    accel_demand_m_s2: FloatArray  # the law's output before limits
    bank_cmd_rad: FloatArray
    bank_rad: FloatArray
    roll_rate_rad_s: FloatArray
    saturated: npt.NDArray[np.bool_]  # demand at or beyond the bank limit
    detections: int = 0
    rejected: int = 0
    # Actual aileron deflection, rad (after the actuator); NaN with the kinematic model.
    aileron_rad: FloatArray = field(default_factory=lambda: np.empty(0))
    # Fraction of the camera's frames (the estimator loop's whole run) with the target
    # inside the image; NaN without a camera.
    in_view_fraction: float = math.nan


def to_detection(d: SensorDetection) -> Detection:
    """sim_bridge's sensor record to the core's Detection (sim_bridge cannot import companion)."""
    return Detection(d.t_s, d.range_m, d.bearing_rad, d.sigma_range_m, d.sigma_bearing_rad,
                     d.observer_north_m, d.observer_east_m, d.sensor_id)


def _truth_kinematics(truth: TargetTruth) -> TargetKinematics:
    return TargetKinematics(truth.north_m, truth.east_m, truth.vel_north_m_s,
                            truth.vel_east_m_s, truth.turn_rate_rad_s)


class EstimatorLoop:
    """Predict/update bookkeeping around a registry estimator.

    The filter runs at the sensor's rate (predict to the measurement's time, then
    update; any kind of measurement); between measurements guidance gets the last
    posterior mean moved along the filter's own constant-turn model
    (:func:`extrapolate_target`), which is the filter's predicted mean without the
    cost of its covariance.
    """

    def __init__(self, name: str, init: TrackInit, init_rng: np.random.Generator,
                 config: Any = None) -> None:
        from companion.core.estimation import make_estimator

        self.est: Any = make_estimator(name, config)
        self.init = init
        self.init_rng = init_rng
        self.state: Any = None
        self.posterior: TargetKinematics | None = None
        self.detections = 0
        self.rejected = 0

    def feed(self, det: Measurement, truth: TargetTruth) -> None:
        """Start the track on the first measurement (its ground position; the cued prior's
        speed and heading about ``truth``, which a GNSS velocity replaces), else update."""
        self.detections += 1
        if self.state is None:
            if self.init == "cued":
                speed = truth.speed_m_s + CUED_SPEED_SIGMA_M_S * float(self.init_rng.normal())
                heading = truth.heading_rad + CUED_HEADING_SIGMA_RAD * float(
                    self.init_rng.normal())
                self.state = self.est.initialise(det, speed_m_s=speed, heading_rad=heading,
                                                 speed_sigma_m_s=CUED_SPEED_SIGMA_M_S,
                                                 heading_sigma_rad=CUED_HEADING_SIGMA_RAD)
            else:
                self.state = self.est.initialise(det)
        else:
            result = self.est.update(self.est.predict(self.state, det.t_s), det)
            self.state = result.state
            if not result.accepted:
                self.rejected += 1
        self.posterior = target_from_estimate(self.est.estimate(self.state))

    def kinematics_at(self, t_s: float) -> TargetKinematics | None:
        if self.posterior is None:
            return None
        return extrapolate_target(self.posterior, t_s - float(self.state.t_s))


def _sensor(s: SensorConfig, seed: int, t0_s: float) -> RangeBearingSensor:
    return RangeBearingSensor(sigma_range_m=s.sigma_range_m,
                              sigma_bearing_rad=s.sigma_bearing_rad, rate_hz=s.rate_hz,
                              max_range_m=s.max_range_m,
                              dropout_probability=s.dropout_probability, seed=seed, t0_s=t0_s)


class OnboardSensor(Protocol):
    """The run's sensor, sans-io: asked once per step, with the truth of that step."""

    @property
    def in_view_fraction(self) -> float:
        """Fraction of the frames with the target in the image; NaN without a camera."""
        ...

    def measure(self, t_s: float, ac: AircraftState, truth: TargetTruth
                ) -> Measurement | None: ...


class _RangeBearing:
    def __init__(self, s: SensorConfig, seed: int, t0_s: float) -> None:
        self.sensor = _sensor(s, seed, t0_s)
        self.in_view_fraction = math.nan

    def measure(self, t_s: float, ac: AircraftState, truth: TargetTruth) -> Detection | None:
        det = self.sensor.measure(t_s, ac.north_m, ac.east_m, truth)
        return None if det is None else to_detection(det)


class _Camera:
    """The gimbal camera on the aircraft, its gimbal stepped every physics step."""

    def __init__(self, spec: EstimationScenario, seed: int, t0_s: float, dt_s: float) -> None:
        self.spec = spec
        self.camera: GimbalCamera = camera_of(spec, seed, t0_s)
        self.dt_s = dt_s
        self.frames = 0
        self.frames_in_view = 0
        self.started = False

    @property
    def in_view_fraction(self) -> float:
        return self.frames_in_view / self.frames if self.frames else math.nan

    def measure(self, t_s: float, ac: AircraftState, truth: TargetTruth
                ) -> Measurement | None:
        cam = self.camera
        pose = pose_of(ac, t_s)
        if not self.started:  # the track is handed over with the gimbal on the target
            cam.angles = cam.limits.clamp(aim(pose.camera_ned, (truth.north_m, truth.east_m,
                                                                0.0), pose.yaw_rad))
        # No region of interest: the camera's tracker keeps the gimbal on the target.
        cam.step(pose, truth, None, self.dt_s if self.started else 0.0)
        self.started = True
        f = cam.frame(t_s)
        if f is not None:
            self.frames += 1
            self.frames_in_view += f.in_image
        return frame_measurement(self.spec, cam, f)


class _Gnss:
    def __init__(self, spec: EstimationScenario, seed: int, t0_s: float) -> None:
        self.spec = spec
        self.receiver: GnssReceiver = gnss_receiver(spec, seed, t0_s)
        self.in_view_fraction = math.nan

    def measure(self, t_s: float, ac: AircraftState, truth: TargetTruth
                ) -> Measurement | None:
        return gnss_measurement(self.spec, self.receiver.fix(t_s, truth))


def sensor_scenario(cfg: ClosedLoopConfig) -> EstimationScenario:
    """``cfg``'s sensor as ``companion eval estimation`` describes one (only its sensor
    fields count: kind, rate, the camera's and the GNSS's error models)."""
    rate = cfg.gnss_rate_hz if cfg.sensor_kind == "cooperative" else cfg.sensor.rate_hz
    return EstimationScenario("closed-loop", sensor=cfg.sensor_kind, rate_hz=rate,
                              altitude_m=cfg.alt_m,
                              gimbal_bias_sigma_rad=cfg.gimbal_bias_sigma_rad,
                              gimbal_noise_sigma_rad=cfg.gimbal_noise_sigma_rad,
                              max_range_m=cfg.sensor.max_range_m)


def onboard_sensor(cfg: ClosedLoopConfig, seed: int, t0_s: float) -> OnboardSensor:
    """The sensor of ``cfg.sensor_kind`` (module docstring), seeded ``seed``, from ``t0_s``."""
    if cfg.sensor_kind == "range_bearing":
        return _RangeBearing(cfg.sensor, seed, t0_s)
    if cfg.sensor_kind == "cooperative":
        return _Gnss(sensor_scenario(cfg), seed, t0_s)
    return _Camera(sensor_scenario(cfg), seed, t0_s, cfg.dt_s)


def _command(cfg: ClosedLoopConfig, step_cfg: StepConfig, t_s: float, ac: AircraftState,
             seen: TargetKinematics | None, wind_est: tuple[float, float], prev_bank: float,
             memory: StepMemory) -> tuple[GuidanceCommand, float, StepMemory]:
    """The service's step on the simulator's truth (own) and what guidance sees (target)."""
    if seen is None:  # no track yet: wings level
        return make_command(t_s, 0.0, ac.airspeed_m_s, cfg.limits, prev_bank, cfg.dt_s), \
            0.0, memory
    own = OwnKinematics(ac.north_m, ac.east_m, ac.vel_north_m_s, ac.vel_east_m_s,
                        ac.airspeed_m_s, ac.heading_rad)
    out = decide(step_cfg, StepInputs(t_s, own, seen, wind_est, ac.bank_rad, prev_bank,
                                      cfg.dt_s), memory)
    # A non-finite demand: the service would send nothing; here wings level.
    cmd = out.command or make_command(t_s, out.accel_m_s2, ac.airspeed_m_s, cfg.limits,
                                      prev_bank, cfg.dt_s)
    return cmd, out.accel_m_s2, out.memory


def run(config: ClosedLoopConfig) -> ClosedLoopResult:
    """Fly one closed-loop run and return its time series."""
    cfg = config
    rng = np.random.default_rng(cfg.seed)
    gust_rng = np.random.default_rng(rng.integers(2**63))
    sensor_seed = int(rng.integers(2**63))
    init_rng = np.random.default_rng(rng.integers(2**63))
    gust = initial_gust(cfg.wind, gust_rng)
    wind_est = cfg.wind.mean_ne_m_s
    truth = cfg.target.initial()
    t0 = truth.t_s
    ac = AircraftState(t0, cfg.own_north_m, cfg.own_east_m, cfg.alt_m, cfg.own_heading_rad,
                       cfg.airspeed_m_s, wind_north_m_s=wind_ne_m_s(cfg.wind, gust)[0],
                       wind_east_m_s=wind_ne_m_s(cfg.wind, gust)[1])
    origin = GeoOrigin()
    dynamics = make_dynamics(cfg.dynamics, ac, cfg.airframe, origin.lat_deg, origin.lon_deg,
                             origin.alt_m)
    estimator = None if cfg.estimator == "truth" else EstimatorLoop(
        cfg.estimator, cfg.track_init, init_rng,
        filter_config(sensor_scenario(cfg), cfg.estimator_config))
    sensor = onboard_sensor(cfg, sensor_seed, t0) if estimator is not None else None
    n = round(cfg.duration_s / cfg.dt_s)
    cols = np.empty((n, 13))
    sat = np.zeros(n, dtype=bool)
    prev_bank = math.nan
    step_cfg = cfg.step_config
    memory = StepMemory()
    controls_speed, controls_alt = cfg.airspeed_m_s, cfg.alt_m
    for i in range(n):
        t = t0 + i * cfg.dt_s
        if estimator is not None and sensor is not None:
            measurement = sensor.measure(t, ac, truth)
            if measurement is not None:
                estimator.feed(measurement, truth)
            seen = estimator.kinematics_at(t)
        else:
            seen = _truth_kinematics(truth)
        cmd, demand, memory = _command(cfg, step_cfg, t, ac, seen, wind_est, prev_bank, memory)
        seen_ne = (seen.north_m, seen.east_m) if seen is not None else (math.nan, math.nan)
        prev_bank = cmd.bank_rad
        sat[i] = is_saturated(demand, cfg.limits)
        gust = step_gust(cfg.wind, gust, cfg.dt_s, gust_rng)
        ac = dynamics.step(ac, Controls(cmd.bank_rad, controls_speed, controls_alt),
                           wind_ne_m_s(cfg.wind, gust), cfg.dt_s)
        surfaces = dynamics.surfaces
        truth = cfg.target.advance(truth, cfg.dt_s)
        cols[i] = (ac.t_s, ac.north_m, ac.east_m, truth.north_m, truth.east_m, seen_ne[0],
                   seen_ne[1], math.hypot(ac.north_m - truth.north_m, ac.east_m - truth.east_m),
                   demand, cmd.bank_rad, ac.bank_rad, ac.roll_rate_rad_s,
                   surfaces.aileron_rad if surfaces is not None else math.nan)
    return ClosedLoopResult(
        config=cfg, t_s=cols[:, 0].copy(), own_ne_m=cols[:, 1:3].copy(),
        target_ne_m=cols[:, 3:5].copy(), estimate_ne_m=cols[:, 5:7].copy(),
        range_m=cols[:, 7].copy(), accel_demand_m_s2=cols[:, 8].copy(),
        bank_cmd_rad=cols[:, 9].copy(), bank_rad=cols[:, 10].copy(),
        roll_rate_rad_s=cols[:, 11].copy(), saturated=sat,
        detections=0 if estimator is None else estimator.detections,
        rejected=0 if estimator is None else estimator.rejected,
        aileron_rad=cols[:, 12].copy(),
        in_view_fraction=math.nan if sensor is None else sensor.in_view_fraction)


def converge_time_s(t_s: FloatArray, range_m: FloatArray, radius_m: float,
                    band: float = 0.05) -> float | None:
    """First time from which |r - R| stays within ``band * R`` to the end; None if never."""
    outside = np.flatnonzero(np.abs(range_m - radius_m) > band * radius_m)
    if outside.size == 0:
        return float(t_s[0])
    last = int(outside[-1])
    if last == len(t_s) - 1:
        return None
    return float(t_s[last + 1])


def capture_time_s(t_s: FloatArray, range_m: FloatArray, radius_m: float,
                   band: float = 0.05) -> float | None:
    """First time |r - R| is within ``band * R``; None if never."""
    inside = np.flatnonzero(np.abs(range_m - radius_m) <= band * radius_m)
    return float(t_s[inside[0]]) if inside.size else None


def metrics(result: ClosedLoopResult, band: float = 0.05) -> dict[str, float | bool | None]:
    """The guidance metrics of one run.

    Radial errors (r - R, true range) are taken after convergence (from which
    |r - R| stays within the band; so their max is at most band * R by
    construction), or over the second half of the run when it never converges
    (``converged`` false). The ``*_after_capture_m`` figures are taken from the
    first entry into the band instead: how far the orbit wanders once reached,
    which is the figure that can exceed the band (the paper's "< 30 m");
    ``radial_error_min_after_capture_m`` is the most negative of them (the
    overshoot inside the circle).
    Bank, roll-rate and saturation figures cover the whole run; the ``*_steady``
    ones the same window as the radial errors. ``bank_rate_rms_deg_s`` is the RMS
    of the commanded bank's rate (first difference over ``dt``, deg/s) over the
    whole run, ``bank_rate_rms_after_capture_deg_s`` the same from capture on.
    ``target_in_view_fraction``: the run's ``in_view_fraction`` (None without a camera).
    """
    r = result.config.radius_m
    t = result.t_s
    tc = converge_time_s(t, result.range_m, r, band)
    tcap = capture_time_s(t, result.range_m, r, band)
    start = int(np.searchsorted(t, tc)) if tc is not None else len(t) // 2
    cap = int(np.searchsorted(t, tcap)) if tcap is not None else len(t) // 2
    err = result.range_m[start:] - r
    err_cap = result.range_m[cap:] - r
    bank_deg = np.degrees(result.bank_cmd_rad)
    roll_deg_s = np.degrees(np.abs(result.roll_rate_rad_s))
    dt = result.config.dt_s
    accel_cmd = GRAVITY_M_S2 * np.tan(result.bank_cmd_rad)
    return {
        "converged": tc is not None,
        "converge_time_s": tc,
        "radial_error_rms_m": float(np.sqrt(np.mean(err**2))),
        "radial_error_max_m": float(np.max(np.abs(err))),
        "radial_error_mean_m": float(np.mean(err)),
        "capture_time_s": tcap,
        "radial_error_rms_after_capture_m": float(np.sqrt(np.mean(err_cap**2))),
        "radial_error_max_after_capture_m": float(np.max(np.abs(err_cap))),
        "radial_error_mean_after_capture_m": float(np.mean(err_cap)),
        "radial_error_min_after_capture_m": float(np.min(err_cap)),
        "bank_max_deg": float(np.max(np.abs(bank_deg))),
        "bank_rms_deg": float(np.sqrt(np.mean(bank_deg**2))),
        "bank_rms_steady_deg": float(np.sqrt(np.mean(bank_deg[start:] ** 2))),
        "bank_rate_rms_deg_s": _rms_rate(bank_deg, dt),
        "bank_rate_rms_after_capture_deg_s": _rms_rate(bank_deg[cap:], dt),
        "roll_rate_p99_deg_s": float(np.percentile(roll_deg_s, 99)),
        "roll_rate_p99_steady_deg_s": float(np.percentile(roll_deg_s[start:], 99)),
        "saturated_fraction": float(np.mean(result.saturated)),
        "accel_sq_integral_m2_s3": float(np.sum(accel_cmd**2) * dt),
        **_aileron_metrics(result.aileron_rad, cap),
        "target_in_view_fraction": (float(result.in_view_fraction)
                                    if math.isfinite(result.in_view_fraction) else None),
    }


def _rms_rate(values: FloatArray, dt_s: float) -> float | None:
    """RMS of the first difference over ``dt_s`` (unit of ``values`` per s); None under 2."""
    if values.size < 2:
        return None
    return float(np.sqrt(np.mean((np.diff(values) / dt_s) ** 2)))


def _aileron_metrics(aileron_rad: FloatArray, cap: int) -> dict[str, float | None]:
    """Aileron deflection RMS and max (deg) after capture; None without surfaces."""
    after = np.degrees(aileron_rad[cap:])
    if not after.size or not np.all(np.isfinite(after)):
        return {"aileron_rms_deg": None, "aileron_max_deg": None}
    return {"aileron_rms_deg": float(np.sqrt(np.mean(after**2))),
            "aileron_max_deg": float(np.max(np.abs(after)))}
