"""A gimbal camera with an on-board point tracker: geometry, gimbal, tracker and error model.

Sans-io: :class:`GimbalCamera` is driven by ``step`` (each physics tick: the
vehicle pose, the target truth, the autopilot's region of interest) and asked
for what is due (``frame``, ``gimbal_report``); the MAVLink side is
:mod:`sim_bridge.world.camera_payload`.

Frames (SI and radians throughout; degrees and MAVLink units only at the boundary):

- Local NED about the scenario origin. The camera sits at the aircraft's
  position (no lever arm): ``(north_m, east_m, -alt_m)``; the ground, and the
  target on it, is the plane down = 0 (altitude 0 above the origin).
- Camera frame: x forward along the optical axis, y right, z down (image rows).
- Gimbal angles (:class:`GimbalAngles`): ``roll_rad`` and ``pitch_rad`` relative
  to the horizon (the gimbal is roll- and pitch-stabilised; pitch negative
  looking down, 0..-90 deg), ``yaw_rad`` relative to the vehicle's yaw
  (heading; positive to the right). The camera-to-NED rotation is
  ``R = Rz(vehicle_yaw + yaw) Ry(pitch) Rx(roll)`` (aerospace ZYX), so the
  vehicle's bank and pitch never enter. As a quaternion (Hamilton, w x y z,
  rotating camera-frame vectors into the reference frame), the gimbal's own
  ``q = q(roll, pitch, yaw)`` is in MAVLink's gimbal "vehicle frame" (the earth
  frame turned by the vehicle's yaw), and ``q_earth = q_z(vehicle_yaw) * q``.

Pinhole model (:class:`PinholeCamera`): square pixels, principal point at the
image centre, no distortion. A normalised image point (u, v), u from the left
edge (0) to the right edge (1) and v from the top (0) to the bottom (1), is
the camera-frame ray ``(1, (u - 0.5) * 2 tan(hfov/2), (v - 0.5) * 2 tan(vfov/2))``,
with ``tan(vfov/2) = tan(hfov/2) * height_px / width_px`` (1280 x 720 at 60 deg
hfov: vfov = 35.98 deg). Projection is the exact inverse.

Gimbal: it points at the region of interest when the autopilot has one; else,
while the tracker holds the target, at the target's last measured direction
(earth frame), which re-centres it every frame; else at its neutral pose
(vehicle frame). Each axis slews at most ``slew_rate_rad_s`` toward its goal;
pitch stays in [pitch_min, pitch_max], yaw in [-yaw_limit, yaw_limit] without
wrapping through the limit (a target passing behind makes it swing round).

Tracker (one target, auto-lock): a frame finds the target when its TRUE image
point lies in the image (0 <= u, v <= 1, in front of the camera), the slant
range is at most ``max_range_m`` and the frame is not a dropout. Then the
status is ACTIVE and the point is the true point plus Gaussian pixel noise
(``pixel_sigma_px`` per axis, clipped to the image). A frame that misses a held
track is COASTING for up to ``coast_s`` after the last find: its point is a
prediction (the last point moved on at the last image velocity; NaN once that
leaves the image), never a measurement. After that the track is dropped (IDLE,
no point) and the gimbal goes back to neutral unless a region of interest is set.

Error model, all from the sensor's one seeded ``numpy.random.Generator``:

- pixel noise, white, ``pixel_sigma_px`` on each axis of the image point;
- gimbal attitude as REPORTED = true + a per-run constant bias (drawn once,
  ``attitude_bias_sigma_rad`` per axis: roll, pitch, yaw) + white noise
  (``attitude_noise_sigma_rad`` per axis, drawn per report). The image point is
  made with the TRUE attitude; only the reports carry the error;
- latency: a frame sent at ``t_s`` shows the world at ``t_s - latency_s`` (the
  image time). The state at the image time is the linear interpolation between
  the physics ticks around it (the yaw wrapped); the truth records carry those
  interpolated values, the ones the image was made of;
- dropouts with ``dropout_probability``; the range limit.
Every due frame draws the same numbers (1 uniform, 5 normals) whatever happens
to it, and every gimbal report 3 normals, so the noise sequence depends on the
seed and the schedule only.

Geolocation (``geolocate=True``): the measured ray turned by the camera's own
(REPORTED, at the image time) attitude, intersected with the ground plane. The
camera's claimed horizontal accuracy ``h_acc_m`` is optimistic on purpose, as
vendors' are: it propagates only the pixel noise and the white attitude noise,
``sigma_c = hypot(pixel_sigma_px * 2 tan(hfov/2) / width_px, attitude_noise_sigma_rad)``,
to the ground: ``h_acc = sigma_c * d * sqrt(1 + (d / h)^2)`` (d the slant
distance, h the height; the along-range part is ``sigma_c d^2 / h``, the
cross-range part ``sigma_c d``). It leaves out the attitude bias, which
dominates (1 deg of pitch bias is ``d^2 / h * 0.0175`` m along the range), and
the flat-ground assumption.
"""

from __future__ import annotations

import bisect
import enum
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.angles import wrap_angle
from sim_bridge.autopilot.attitude import euler_to_quaternion
from sim_bridge.world.target import TargetTruth

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

_TIME_SLACK_S = 1e-9  # grid points are hit by accumulated floating-point time
_HISTORY_MARGIN_S = 1.0  # kept beyond the latency, for the image-time lookup


# --- rotations --------------------------------------------------------------------------------


def rotation_zyx(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Mat3:
    """``Rz(yaw) Ry(pitch) Rx(roll)``: frame vectors into the reference frame (rows)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def rotate(m: Mat3, v: Vec3) -> Vec3:
    """``m v``."""
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


def rotate_back(m: Mat3, v: Vec3) -> Vec3:
    """``m^T v`` (reference-frame vectors into the frame)."""
    return (m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2])


def azimuth_depression(ned: Vec3) -> tuple[float, float]:
    """Azimuth ``atan2(e, n)`` and depression ``atan2(d, hypot(n, e))`` of a NED vector."""
    n, e, d = ned
    return math.atan2(e, n), math.atan2(d, math.hypot(n, e))


def ground_intersection(camera_ned: Vec3, ray_ned: Vec3, ground_down_m: float = 0.0,
                        ) -> Vec3 | None:
    """Where the ray from the camera meets the plane down = ``ground_down_m`` (None: never)."""
    height_m = ground_down_m - camera_ned[2]
    if height_m <= 0.0 or ray_ned[2] <= 1e-9:
        return None
    s = height_m / ray_ned[2]
    return (camera_ned[0] + s * ray_ned[0], camera_ned[1] + s * ray_ned[1], ground_down_m)


# --- the camera and its gimbal ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PinholeCamera:
    """The image geometry (see the module docstring for the ray convention).

    ``width_px``/``height_px`` in 16..8192; ``hfov_rad`` in (0, 170 deg);
    ``pixel_pitch_mm`` (> 0) only sizes the sensor and focal length that
    CAMERA_INFORMATION reports (FOV = 2 atan(size / (2 f)) holds exactly).
    """

    width_px: int = 1280
    height_px: int = 720
    hfov_rad: float = math.radians(60.0)
    pixel_pitch_mm: float = 0.005

    def __post_init__(self) -> None:
        if not (16 <= self.width_px <= 8192 and 16 <= self.height_px <= 8192):
            raise ValueError("image size must be 16..8192 px each way")
        if not (math.isfinite(self.hfov_rad) and 0.0 < self.hfov_rad < math.radians(170.0)):
            raise ValueError("hfov_rad must be in (0, 170 deg)")
        if not (math.isfinite(self.pixel_pitch_mm) and self.pixel_pitch_mm > 0.0):
            raise ValueError("pixel_pitch_mm must be > 0")

    @property
    def tan_half_h(self) -> float:
        return math.tan(self.hfov_rad / 2.0)

    @property
    def tan_half_v(self) -> float:
        return self.tan_half_h * self.height_px / self.width_px

    @property
    def vfov_rad(self) -> float:
        return 2.0 * math.atan(self.tan_half_v)

    @property
    def sensor_width_mm(self) -> float:
        return self.width_px * self.pixel_pitch_mm

    @property
    def sensor_height_mm(self) -> float:
        return self.height_px * self.pixel_pitch_mm

    @property
    def focal_length_mm(self) -> float:
        return self.sensor_width_mm / (2.0 * self.tan_half_h)

    @property
    def pixel_angle_rad(self) -> float:
        """Angle of one pixel at the image centre (small-angle)."""
        return 2.0 * self.tan_half_h / self.width_px

    def ray(self, u: float, v: float) -> Vec3:
        """Camera-frame ray (not unit) through the normalised image point (u, v)."""
        return (1.0, (u - 0.5) * 2.0 * self.tan_half_h, (v - 0.5) * 2.0 * self.tan_half_v)

    def point(self, ray_cam: Vec3) -> tuple[float, float] | None:
        """Normalised image point of a camera-frame direction (None: behind the camera);
        outside [0, 1] when outside the image."""
        x, y, z = ray_cam
        if x <= 1e-9:
            return None
        return (0.5 + y / x / (2.0 * self.tan_half_h), 0.5 + z / x / (2.0 * self.tan_half_v))

    @staticmethod
    def contains(u: float, v: float) -> bool:
        return 0.0 <= u <= 1.0 and 0.0 <= v <= 1.0


@dataclass(frozen=True, slots=True)
class GimbalAngles:
    """Gimbal attitude: roll and pitch from the horizon, yaw from the vehicle's yaw (rad)."""

    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0

    def earth_rotation(self, vehicle_yaw_rad: float) -> Mat3:
        """Camera frame into NED."""
        return rotation_zyx(self.roll_rad, self.pitch_rad, vehicle_yaw_rad + self.yaw_rad)

    def quaternion(self) -> list[float]:
        """[w, x, y, z] in the gimbal vehicle frame (yaw relative to the vehicle)."""
        return euler_to_quaternion(self.roll_rad, self.pitch_rad, self.yaw_rad)

    def earth_quaternion(self, vehicle_yaw_rad: float) -> list[float]:
        """[w, x, y, z] in the earth frame (NED): ``q_z(vehicle_yaw) * quaternion()``."""
        return euler_to_quaternion(self.roll_rad, self.pitch_rad,
                                   wrap_angle(vehicle_yaw_rad + self.yaw_rad))

    def plus(self, roll_rad: float, pitch_rad: float, yaw_rad: float) -> GimbalAngles:
        return GimbalAngles(self.roll_rad + roll_rad, self.pitch_rad + pitch_rad,
                            self.yaw_rad + yaw_rad)


@dataclass(frozen=True, slots=True)
class GimbalLimits:
    """Mechanical limits: ``slew_rate_rad_s`` > 0 per axis; pitch_min <= pitch_max in
    [-pi/2, pi/2]; ``yaw_limit_rad`` in (0, pi] (either side of the vehicle's nose)."""

    slew_rate_rad_s: float = math.radians(60.0)
    pitch_min_rad: float = -math.pi / 2.0
    pitch_max_rad: float = 0.0
    yaw_limit_rad: float = math.pi

    def __post_init__(self) -> None:
        if not (math.isfinite(self.slew_rate_rad_s) and self.slew_rate_rad_s > 0.0):
            raise ValueError("gimbal slew rate must be > 0")
        if not -math.pi / 2 <= self.pitch_min_rad <= self.pitch_max_rad <= math.pi / 2:
            raise ValueError("gimbal pitch limits must satisfy -pi/2 <= min <= max <= pi/2")
        if not 0.0 < self.yaw_limit_rad <= math.pi:
            raise ValueError("gimbal yaw limit must be in (0, pi]")

    def clamp(self, a: GimbalAngles) -> GimbalAngles:
        return GimbalAngles(0.0, min(max(a.pitch_rad, self.pitch_min_rad), self.pitch_max_rad),
                            min(max(a.yaw_rad, -self.yaw_limit_rad), self.yaw_limit_rad))


def _toward(current: float, goal: float, max_step: float) -> float:
    return current + min(max(goal - current, -max_step), max_step)


def slew(current: GimbalAngles, goal: GimbalAngles, limits: GimbalLimits,
         dt_s: float) -> GimbalAngles:
    """One rate-limited step toward ``goal`` (clamped to the limits first).

    Yaw moves along the straight difference of two angles inside the limits, so
    it never wraps through them.
    """
    g = limits.clamp(goal)
    step = limits.slew_rate_rad_s * dt_s
    return GimbalAngles(_toward(current.roll_rad, g.roll_rad, step),
                        _toward(current.pitch_rad, g.pitch_rad, step),
                        _toward(current.yaw_rad, g.yaw_rad, step))


def aim(camera_ned: Vec3, point_ned: Vec3, vehicle_yaw_rad: float) -> GimbalAngles:
    """The (unclamped) angles that put ``point_ned`` at the image centre, roll level."""
    los = (point_ned[0] - camera_ned[0], point_ned[1] - camera_ned[1],
           point_ned[2] - camera_ned[2])
    az, dep = azimuth_depression(los)
    return direction_angles(az, dep, vehicle_yaw_rad)


def direction_angles(azimuth_rad: float, depression_rad: float,
                     vehicle_yaw_rad: float) -> GimbalAngles:
    """Gimbal angles looking along an earth-frame direction (roll level)."""
    return GimbalAngles(0.0, -depression_rad, wrap_angle(azimuth_rad - vehicle_yaw_rad))


# --- what the camera sees and says ------------------------------------------------------------


class TrackStatus(enum.IntEnum):
    """The tracker's state, numbered as MAVLink's CAMERA_TRACKING_STATUS_FLAGS."""

    IDLE = 0
    ACTIVE = 1
    COASTING = 8


@dataclass(frozen=True, slots=True)
class CameraErrors:
    """The error model (see the module docstring); sigmas >= 0, ``latency_s`` in [0, 1],
    ``dropout_probability`` in [0, 1), ``max_range_m`` > 0 (slant), ``coast_s`` >= 0."""

    pixel_sigma_px: float = 2.0
    attitude_bias_sigma_rad: float = math.radians(1.0)
    attitude_noise_sigma_rad: float = math.radians(0.1)
    latency_s: float = 0.05
    dropout_probability: float = 0.0
    max_range_m: float = math.inf
    coast_s: float = 1.0

    def __post_init__(self) -> None:
        sigmas = (self.pixel_sigma_px, self.attitude_bias_sigma_rad,
                  self.attitude_noise_sigma_rad)
        if not all(math.isfinite(s) and s >= 0.0 for s in sigmas):
            raise ValueError("camera error sigmas must be finite and >= 0")
        if not 0.0 <= self.latency_s <= 1.0:
            raise ValueError("latency_s must be in [0, 1]")
        if not 0.0 <= self.dropout_probability < 1.0:
            raise ValueError("dropout_probability must be in [0, 1)")
        if not self.max_range_m > 0.0:
            raise ValueError("max_range_m must be > 0")
        if not (math.isfinite(self.coast_s) and self.coast_s >= 0.0):
            raise ValueError("coast_s must be finite and >= 0")


@dataclass(frozen=True, slots=True)
class VehiclePose:
    """What the camera needs of the aircraft: position (alt above the origin) and yaw."""

    t_s: float
    north_m: float
    east_m: float
    alt_m: float
    yaw_rad: float
    yaw_rate_rad_s: float = 0.0

    @property
    def camera_ned(self) -> Vec3:
        return (self.north_m, self.east_m, -self.alt_m)


@dataclass(frozen=True, slots=True)
class GeoFix:
    """The camera's geolocation of its target (ground plane), and what it claims of it."""

    north_m: float
    east_m: float
    down_m: float
    h_acc_m: float
    dist_m: float


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One tracker frame: what goes out (status, point, geo) and the truth it was made of.

    ``point_u``/``point_v`` are the measured point (ACTIVE), the prediction
    (COASTING; NaN when it left the image) or NaN (IDLE). ``true_u``/``true_v``
    are NaN when the target is behind the camera. ``gimbal_reported`` is the
    camera's own estimate of its attitude at the image time (what geolocation
    uses); ``gimbal_true`` the attitude the image was made with.
    """

    t_s: float
    image_t_s: float
    status: TrackStatus
    point_u: float
    point_v: float
    in_image: bool
    true_u: float
    true_v: float
    true_azimuth_rad: float
    true_depression_rad: float
    slant_range_m: float
    camera_north_m: float
    camera_east_m: float
    camera_alt_m: float
    vehicle_yaw_rad: float
    gimbal_true: GimbalAngles
    gimbal_reported: GimbalAngles
    target_north_m: float
    target_east_m: float
    geo: GeoFix | None = None


@dataclass(frozen=True, slots=True)
class GimbalReport:
    """One gimbal attitude report: the true angles and the reported ones, at ``t_s``."""

    t_s: float
    true: GimbalAngles
    reported: GimbalAngles
    vehicle_yaw_rad: float
    vehicle_yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class _Snapshot:
    pose: VehiclePose
    angles: GimbalAngles
    target_north_m: float
    target_east_m: float


def _lerp(a: float, b: float, w: float) -> float:
    return a + (b - a) * w


def _interpolate(a: _Snapshot, b: _Snapshot, t_s: float) -> _Snapshot:
    span = b.pose.t_s - a.pose.t_s
    w = 0.0 if span <= 0.0 else min(max((t_s - a.pose.t_s) / span, 0.0), 1.0)
    pa, pb = a.pose, b.pose
    pose = VehiclePose(t_s, _lerp(pa.north_m, pb.north_m, w), _lerp(pa.east_m, pb.east_m, w),
                       _lerp(pa.alt_m, pb.alt_m, w),
                       wrap_angle(pa.yaw_rad + w * wrap_angle(pb.yaw_rad - pa.yaw_rad)),
                       _lerp(pa.yaw_rate_rad_s, pb.yaw_rate_rad_s, w))
    ga, gb = a.angles, b.angles
    angles = GimbalAngles(_lerp(ga.roll_rad, gb.roll_rad, w), _lerp(ga.pitch_rad, gb.pitch_rad, w),
                          _lerp(ga.yaw_rad, gb.yaw_rad, w))
    return _Snapshot(pose, angles, _lerp(a.target_north_m, b.target_north_m, w),
                     _lerp(a.target_east_m, b.target_east_m, w))


@dataclass(slots=True)
class Schedule:
    """Due times on the grid ``t0 + k / rate_hz`` (rate 0: never); a slow caller skips
    missed grid points instead of getting a burst (as the range-bearing sensor does)."""

    rate_hz: float
    t0_s: float = 0.0
    _next_index: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz >= 0.0):
            raise ValueError("rate_hz must be finite and >= 0")

    def take(self, t_s: float) -> bool:
        """True (and moves on to the next grid point after ``t_s``) when one is due."""
        if self.rate_hz <= 0.0:
            return False
        if t_s + _TIME_SLACK_S < self.t0_s + self._next_index / self.rate_hz:
            return False
        self._next_index = math.floor((t_s + _TIME_SLACK_S - self.t0_s) * self.rate_hz) + 1
        return True


@dataclass(slots=True)
class GimbalCamera:
    """The camera, its gimbal and its tracker (stateful: gimbal, track, schedules, RNG).

    ``rate_hz`` is the frame rate (tracking status messages), ``gimbal_rate_hz``
    that of the attitude reports, both in [0, 100] (0: off). ``neutral`` is the
    pose without a region of interest or a track (vehicle frame).
    """

    camera: PinholeCamera = field(default_factory=PinholeCamera)
    errors: CameraErrors = field(default_factory=CameraErrors)
    limits: GimbalLimits = field(default_factory=GimbalLimits)
    neutral: GimbalAngles = field(default_factory=lambda: GimbalAngles(0.0, math.radians(-45.0)))
    rate_hz: float = 10.0
    gimbal_rate_hz: float = 10.0
    seed: int = 0
    t0_s: float = 0.0
    geolocate: bool = False
    rng: np.random.Generator = field(init=False, repr=False)
    bias: GimbalAngles = field(init=False)
    angles: GimbalAngles = field(init=False)
    last_report: GimbalReport | None = field(init=False, default=None)
    _frames: Schedule = field(init=False, repr=False)
    _reports: Schedule = field(init=False, repr=False)
    _history: deque[_Snapshot] = field(init=False, repr=False)
    _locked: bool = field(init=False, default=False)
    _track_dir: tuple[float, float] | None = field(init=False, default=None)  # az, depression
    _points: deque[tuple[float, float, float]] = field(init=False, repr=False)  # t, u, v
    _last_find_s: float = field(init=False, default=-math.inf)

    def __post_init__(self) -> None:
        for rate in (self.rate_hz, self.gimbal_rate_hz):
            if not (math.isfinite(rate) and 0.0 <= rate <= 100.0):
                raise ValueError("camera rates must be in [0, 100] Hz")
        self.rng = np.random.default_rng(self.seed)
        b = self.rng.standard_normal(3) * self.errors.attitude_bias_sigma_rad
        self.bias = GimbalAngles(float(b[0]), float(b[1]), float(b[2]))
        self.angles = self.limits.clamp(self.neutral)
        self._frames = Schedule(self.rate_hz, self.t0_s)
        self._reports = Schedule(self.gimbal_rate_hz, self.t0_s)
        self._history = deque()
        self._points = deque(maxlen=2)

    # --- configuration ------------------------------------------------------------------------

    def set_rate(self, rate_hz: float, t_s: float) -> None:
        """A new frame rate from ``t_s`` on (0: no frames)."""
        self._frames = Schedule(rate_hz, t_s)
        self.rate_hz = rate_hz

    def set_gimbal_rate(self, rate_hz: float, t_s: float) -> None:
        self._reports = Schedule(rate_hz, t_s)
        self.gimbal_rate_hz = rate_hz

    # --- simulation ---------------------------------------------------------------------------

    @property
    def tracking(self) -> bool:
        """Whether the tracker holds the target (ACTIVE or COASTING)."""
        return self._locked

    def step(self, pose: VehiclePose, target: TargetTruth, roi_ned: Vec3 | None,
             dt_s: float) -> None:
        """The gimbal slews for ``dt_s`` up to ``pose.t_s``; the world then is recorded."""
        if roi_ned is not None:
            goal = aim(pose.camera_ned, roi_ned, pose.yaw_rad)
        elif self._locked and self._track_dir is not None:
            goal = direction_angles(*self._track_dir, pose.yaw_rad)
        else:
            goal = self.neutral
        self.angles = slew(self.angles, goal, self.limits, max(dt_s, 0.0))
        self._history.append(_Snapshot(pose, self.angles, target.north_m, target.east_m))
        horizon = pose.t_s - self.errors.latency_s - _HISTORY_MARGIN_S
        while len(self._history) > 2 and self._history[1].pose.t_s < horizon:
            self._history.popleft()

    def _at(self, t_s: float) -> _Snapshot | None:
        """The recorded world at ``t_s`` (interpolated); None before the first record."""
        h = self._history
        if not h or t_s < h[0].pose.t_s - _TIME_SLACK_S:
            return None
        times = [s.pose.t_s for s in h]
        i = bisect.bisect_right(times, t_s)
        if i >= len(h):
            return h[-1]  # no latency: the image is of now
        if i == 0:
            return h[0]
        return _interpolate(h[i - 1], h[i], t_s)

    def gimbal_report(self, t_s: float) -> GimbalReport | None:
        """The attitude report due at ``t_s`` (None when none is), of the gimbal now."""
        if not self._reports.take(t_s):
            return None
        n = self.rng.standard_normal(3) * self.errors.attitude_noise_sigma_rad
        snap = self._history[-1] if self._history else None
        true = self.angles
        reported = true.plus(self.bias.roll_rad + float(n[0]), self.bias.pitch_rad + float(n[1]),
                             self.bias.yaw_rad + float(n[2]))
        yaw, rate = (snap.pose.yaw_rad, snap.pose.yaw_rate_rad_s) if snap else (0.0, 0.0)
        self.last_report = GimbalReport(t_s, true, reported, yaw, rate)
        return self.last_report

    def frame(self, t_s: float) -> CameraFrame | None:
        """The tracker frame sent at ``t_s`` if one is due (None when none is, or before
        the camera has an image of the image time)."""
        if not self._frames.take(t_s):
            return None
        e = self.errors
        drop_u = float(self.rng.random())
        n = self.rng.standard_normal(5)
        t_img = t_s - e.latency_s
        snap = self._at(t_img)
        if snap is None:
            return None
        pose, true = snap.pose, snap.angles
        cam = pose.camera_ned
        los = (snap.target_north_m - cam[0], snap.target_east_m - cam[1], -cam[2])
        az, dep = azimuth_depression(los)
        slant = math.sqrt(los[0] ** 2 + los[1] ** 2 + los[2] ** 2)
        r_true = true.earth_rotation(pose.yaw_rad)
        pt = self.camera.point(rotate_back(r_true, los))
        in_image = pt is not None and self.camera.contains(*pt)
        reported = true.plus(self.bias.roll_rad + e.attitude_noise_sigma_rad * float(n[2]),
                             self.bias.pitch_rad + e.attitude_noise_sigma_rad * float(n[3]),
                             self.bias.yaw_rad + e.attitude_noise_sigma_rad * float(n[4]))
        geo: GeoFix | None = None
        if pt is not None and in_image and slant <= e.max_range_m \
                and drop_u >= e.dropout_probability:
            status = TrackStatus.ACTIVE
            u = min(max(pt[0] + e.pixel_sigma_px / self.camera.width_px * float(n[0]), 0.0), 1.0)
            v = min(max(pt[1] + e.pixel_sigma_px / self.camera.height_px * float(n[1]), 0.0),
                    1.0)
            self._locked = True
            self._last_find_s = t_img
            self._points.append((t_img, u, v))
            # The tracker re-centres in its own frame: the offset of the measured point,
            # applied to where the gimbal really is (its reporting bias cancels).
            self._track_dir = azimuth_depression(rotate(r_true, self.camera.ray(u, v)))
            if self.geolocate:
                geo = self._geolocate(cam, u, v, reported, pose.yaw_rad)
        elif self._locked and t_img - self._last_find_s <= e.coast_s + _TIME_SLACK_S:
            status = TrackStatus.COASTING
            u, v = self._predicted(t_img)
        else:
            status = TrackStatus.IDLE
            u = v = math.nan
            self._locked = False
            self._track_dir = None
            self._points.clear()
        true_u, true_v = pt if pt is not None else (math.nan, math.nan)
        return CameraFrame(
            t_s, t_img, status, u, v, in_image, true_u, true_v, az, dep, slant,
            pose.north_m, pose.east_m, pose.alt_m, pose.yaw_rad, true, reported,
            snap.target_north_m, snap.target_east_m, geo)

    def _predicted(self, t_img: float) -> tuple[float, float]:
        """The coasting tracker's point: the last one moved on at the last image velocity."""
        if not self._points:
            return math.nan, math.nan
        t1, u1, v1 = self._points[-1]
        du = dv = 0.0
        if len(self._points) == 2:
            t0, u0, v0 = self._points[0]
            if t1 > t0:
                du, dv = (u1 - u0) / (t1 - t0), (v1 - v0) / (t1 - t0)
        u, v = u1 + du * (t_img - t1), v1 + dv * (t_img - t1)
        return (u, v) if self.camera.contains(u, v) else (math.nan, math.nan)

    def _geolocate(self, cam: Vec3, u: float, v: float, reported: GimbalAngles,
                   vehicle_yaw_rad: float) -> GeoFix | None:
        ray = rotate(reported.earth_rotation(vehicle_yaw_rad), self.camera.ray(u, v))
        hit = ground_intersection(cam, ray)
        if hit is None:
            return None
        dist = math.dist(hit, cam)
        return GeoFix(hit[0], hit[1], hit[2], self.claimed_h_acc_m(dist, -cam[2]), dist)

    def claimed_h_acc_m(self, dist_m: float, height_m: float) -> float:
        """The camera's claimed horizontal accuracy (the optimistic vendor rule)."""
        e = self.errors
        sigma_c = math.hypot(e.pixel_sigma_px * self.camera.pixel_angle_rad,
                             e.attitude_noise_sigma_rad)
        return sigma_c * dist_m * math.sqrt(1.0 + (dist_m / max(height_m, 1e-3)) ** 2)

    def centre_ground_point(self, pose: VehiclePose) -> Vec3 | None:
        """Where the image centre meets the ground, by the camera's last reported attitude."""
        a = self.last_report.reported if self.last_report is not None else self.angles.plus(
            self.bias.roll_rad, self.bias.pitch_rad, self.bias.yaw_rad)
        return ground_intersection(pose.camera_ned,
                                   rotate(a.earth_rotation(pose.yaw_rad), (1.0, 0.0, 0.0)))
