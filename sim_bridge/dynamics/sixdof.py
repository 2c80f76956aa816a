"""6-DOF fixed-wing backend: the paper's UAV flown by JSBSim under an autopilot's inner loops.

The same step interface as the kinematic model (``fixed_wing.step``): every
physics step the emulator's autopilot hands a ``Controls(bank, airspeed,
altitude)`` set-point; here the inner loops of ``sixdof_loops`` (roll, TECS,
pitch, yaw) turn it into surface and throttle commands for the JSBSim airframe
``aircraft/paper_uav/paper_uav.xml`` (Beard and McLain's Aerosonde scaled to
28.875 kg; see the file's header), and JSBSim integrates the rigid body.

Frames: the returned ``AircraftState`` is in the emulator's local NED, the
tangent plane at the origin (``GeoOrigin``): JSBSim's WGS-84 position is
converted exactly (``GeoOrigin.to_local``); velocities are rotated from the
aircraft's local north-east-down into the origin's axes, and the wind the
caller gives (in the origin's axes) into the aircraft's local axes before
JSBSim sees it. ``heading_rad`` is the direction of the air-relative velocity
and ``airspeed_m_s`` the true airspeed, so ``vel_north_m_s = airspeed
cos(heading) + wind`` is the ground velocity in level flight (in a climb at
flight-path angle gamma the horizontal air speed is airspeed cos(gamma)).
``climb_rate_m_s`` is d(alt_m)/dt, the velocity along the origin's up (-v_down
at the origin; the local vertical tilts 0.16 mrad per km away). JSBSim's units
are imperial; they are converted here, at the boundary, once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Literal

import jsbsim

from sim_bridge.angles import wrap_angle
from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams, Controls
from sim_bridge.dynamics.sixdof_loops import (
    PitchGains,
    PitchState,
    RollGains,
    RollState,
    TecsGains,
    TecsState,
    YawGains,
    YawState,
    pitch_loop,
    roll_loop,
    tecs,
    yaw_loop,
)

FT_M = 0.3048
AIRCRAFT_NAME = "paper_uav"
# The airframe's directory root: JSBSim looks for aircraft/<name>/<name>.xml under it.
_ROOT_DIR = Path(__file__).resolve().parent
# Travel of each surface in the airframe file (fcs/*-cmd-norm = 1 is this deflection).
SURFACE_TRAVEL_RAD = math.radians(25.0)


class TrimError(RuntimeError):
    """Straight and level trim found no solution inside the controls' travel."""


@dataclass(frozen=True, slots=True)
class SixDofParams:
    """Inner-loop gains and limits of the 6-DOF backend (units in the names).

    A gain "at the reference airspeed" (25 m/s) is scheduled with (v_ref/v)^2
    (v_ref/v for the roll feed-forward), ArduPlane's speed scaler. The gains were
    set from measurements on the airframe (open-loop responses and steady
    turns at 25 m/s); tests/sim_bridge/test_sixdof.py checks the closed-loop
    responses they give.

    Limits: bank_limit_rad (0, 80 deg]; roll_rate_limit_rad_s > 0 (Euler roll-rate
    demand); airspeed_min_m_s < airspeed_max_m_s (commands are clamped to them;
    the airframe stalls at ~15.4 m/s at 588 m AMSL, and the pitch limit and the
    alpha limiter keep it above that); climb_rate_limit_m_s > 0; jsbsim_rate_hz in
    [60, 1000] (JSBSim runs dt_s / ceil(dt_s * rate) sub-steps, i.e. at least this
    rate: 3 sub-steps of 6.7 ms per 50 Hz physics step at the default). The loops
    run at every sub-step.

    Roll (ArduPlane RLL2SRV_*), aileron in rad: roll_time_constant_s [s], bank
    error / tau = Euler roll-rate demand; roll_rate_ff_s [rad per rad/s]: the
    aileron of a steady roll rate, measured 4.99 rad/s per rad of aileron (0.20;
    the roll-damping estimate -Clp/Clda b/(2v) alone gives 0.275, the proverse
    aileron yaw and the dihedral add roll); roll_rate_p_s [rad per rad/s];
    roll_rate_i [rad per rad of integrated rate error]; roll_integrator_limit_rad
    (the held aileron of a steep turn against the dihedral and the rudder's roll,
    Cldr: 2 deg at 60 deg bank with the default yaw loop, 7 deg with full
    coordination).
    Yaw, rudder in rad (pilot sense): yaw_sideslip_p [rad per rad of sideslip],
    yaw_sideslip_i_1_s [rad per rad s], yaw_damper_s [rad per rad/s of yaw rate
    above the coordinated rate]. The default is ArduPlane's shape with the slip
    integrator off (YAW2SRV_INT 0): the turn keeps ~1 deg of sideslip and turns at
    0.93-0.95 of g tan(bank)/v; yaw_sideslip_i_1_s = 1 coordinates fully (beta -> 0,
    but this airframe's rudder side force then turns it at 1.02-1.03 and its
    rudder roll, Cldr > Clda, costs aileron).
    Pitch, pitch-up elevator in rad: pitch_p [rad per rad], pitch_rate_damping_s
    [rad per rad/s], pitch_i_1_s [rad per rad s]; pitch_load_factor_ff_rad [rad
    per unit of n - 1]: 0.14 leaves the integrator < 1.5 deg of work in 30-60 deg
    turns; pitch_alpha_max_rad (18 deg, CL ~1.45 of the trimmed CLmax 1.76 at
    23.7 deg) and pitch_alpha_limit_gain [rad per rad]; pitch demand limits
    pitch_min_rad < 0 < pitch_max_rad.
    TECS: tecs_height_gain_1_s [1/s] and tecs_speed_gain_1_s [1/s] (climb rate and
    acceleration demanded per error: the inverses of the kinematic model's 5 s
    and 3 s), tecs_vert_accel_limit_m_s2 (slew of the climb-rate demand),
    tecs_accel_limit_m_s2, tecs_throttle_per_ste_rate_s3_m2 [throttle per
    m^2/s^3] = m / P with P the airframe's 2.5 kW thrust power (exact above
    16.7 m/s); tecs_throttle_damping and tecs_pitch_damping [dimensionless];
    tecs_throttle_i_1_s and tecs_pitch_i_1_s [1/s]; tecs_turn_ste_rate_m2_s3
    [m^2/s^3 per (n^2 - 1)], induced-drag power per kilogram (2.6-3.0 measured
    from the throttle of 30-60 deg turns at 25 m/s); tecs_speed_weight in [0, 2].
    """

    bank_limit_rad: float = math.radians(45.0)
    roll_time_constant_s: float = 0.5
    roll_rate_limit_rad_s: float = math.radians(60.0)
    roll_rate_ff_s: float = 0.20
    roll_rate_p_s: float = 0.3
    roll_rate_i: float = 1.0
    roll_integrator_limit_rad: float = math.radians(10.0)
    yaw_sideslip_p: float = 1.0
    yaw_sideslip_i_1_s: float = 0.0
    yaw_damper_s: float = 0.1
    pitch_p: float = 1.0
    pitch_rate_damping_s: float = 0.2
    pitch_i_1_s: float = 0.5
    pitch_load_factor_ff_rad: float = 0.14
    pitch_alpha_max_rad: float = math.radians(18.0)
    pitch_alpha_limit_gain: float = 2.0
    pitch_min_rad: float = math.radians(-15.0)
    pitch_max_rad: float = math.radians(20.0)
    tecs_height_gain_1_s: float = 0.2
    tecs_speed_gain_1_s: float = 1.0 / 3.0
    tecs_vert_accel_limit_m_s2: float = 2.0
    tecs_accel_limit_m_s2: float = 1.0
    tecs_throttle_per_ste_rate_s3_m2: float = 28.875 / 2500.0
    tecs_throttle_damping: float = 0.5
    tecs_throttle_i_1_s: float = 0.5
    tecs_turn_ste_rate_m2_s3: float = 2.9
    tecs_pitch_damping: float = 0.5
    tecs_pitch_i_1_s: float = 1.0
    tecs_speed_weight: float = 1.0
    airspeed_min_m_s: float = 15.0
    airspeed_max_m_s: float = 35.0
    climb_rate_limit_m_s: float = 5.0
    reference_airspeed_m_s: float = 25.0
    jsbsim_rate_hz: float = 150.0

    def __post_init__(self) -> None:
        if not 0.0 < self.bank_limit_rad <= math.radians(80.0):
            raise ValueError(f"bank_limit_rad {self.bank_limit_rad} not in (0, 80 deg]")
        if not 0.0 < self.airspeed_min_m_s < self.airspeed_max_m_s:
            raise ValueError("need 0 < airspeed_min_m_s < airspeed_max_m_s")
        for name in ("climb_rate_limit_m_s", "reference_airspeed_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if not 60.0 <= self.jsbsim_rate_hz <= 1000.0:
            raise ValueError(f"jsbsim_rate_hz {self.jsbsim_rate_hz} not in [60, 1000]")
        for f in fields(self):
            if not math.isfinite(getattr(self, f.name)):
                raise ValueError(f"{f.name} must be finite")
        # The loops' own records check the rest (signs, time constants, pitch limits).
        self.roll_gains()
        self.yaw_gains()
        self.pitch_gains()
        self.tecs_gains()

    @classmethod
    def from_airframe(cls, airframe: AirframeParams, **overrides: Any) -> SixDofParams:
        """The 6-DOF parameters under the kinematic airframe's limits; ``overrides`` win.

        Takes the bank limit, roll-rate limit, airspeed range and climb-rate limit;
        not the kinematic lags' time constants: the 6-DOF aircraft has its own
        dynamics and the loops their measured gains.
        """
        base: dict[str, Any] = {
            "bank_limit_rad": airframe.bank_limit_rad,
            "roll_rate_limit_rad_s": airframe.roll_rate_limit_rad_s,
            "airspeed_min_m_s": airframe.airspeed_min_m_s,
            "airspeed_max_m_s": airframe.airspeed_max_m_s,
            "climb_rate_limit_m_s": airframe.climb_rate_limit_m_s,
        }
        base.update(overrides)
        return cls(**base)

    def roll_gains(self) -> RollGains:
        return RollGains(self.roll_time_constant_s, self.roll_rate_limit_rad_s,
                         self.roll_rate_ff_s, self.roll_rate_p_s, self.roll_rate_i,
                         self.roll_integrator_limit_rad, SURFACE_TRAVEL_RAD,
                         self.reference_airspeed_m_s)

    def yaw_gains(self) -> YawGains:
        return YawGains(self.yaw_sideslip_p, self.yaw_sideslip_i_1_s, self.yaw_damper_s,
                        SURFACE_TRAVEL_RAD, SURFACE_TRAVEL_RAD, self.reference_airspeed_m_s)

    def pitch_gains(self) -> PitchGains:
        return PitchGains(self.pitch_p, self.pitch_rate_damping_s, self.pitch_i_1_s,
                          self.pitch_load_factor_ff_rad, self.pitch_alpha_max_rad,
                          self.pitch_alpha_limit_gain, SURFACE_TRAVEL_RAD,
                          SURFACE_TRAVEL_RAD, self.reference_airspeed_m_s)

    def tecs_gains(self) -> TecsGains:
        return TecsGains(self.tecs_height_gain_1_s, self.tecs_speed_gain_1_s,
                         self.climb_rate_limit_m_s, self.tecs_vert_accel_limit_m_s2,
                         self.tecs_accel_limit_m_s2,
                         self.tecs_throttle_per_ste_rate_s3_m2, self.tecs_throttle_damping,
                         self.tecs_throttle_i_1_s, self.tecs_turn_ste_rate_m2_s3,
                         self.tecs_pitch_damping, self.tecs_pitch_i_1_s, self.pitch_min_rad,
                         self.pitch_max_rad, self.tecs_speed_weight)


def params_for_airframe(airframe: AirframeParams, **overrides: Any) -> SixDofParams:
    """``SixDofParams.from_airframe``: the emulator's airframe limits for the 6-DOF loops."""
    return SixDofParams.from_airframe(airframe, **overrides)


@dataclass(frozen=True, slots=True)
class SurfaceState:
    """Control surfaces and throttle: actual positions (after the servos) and the commands.

    Signs are the airframe's (Beard and McLain's): aileron > 0 rolls right,
    elevator > 0 is trailing edge down (nose down), rudder > 0 yaws the nose left.
    """

    aileron_rad: float
    elevator_rad: float
    rudder_rad: float
    throttle: float
    aileron_cmd_rad: float
    elevator_cmd_rad: float
    rudder_cmd_rad: float
    throttle_cmd: float


@dataclass(frozen=True, slots=True)
class TrimResult:
    """Straight and level trim: angle of attack (= pitch), elevator (airframe sign), throttle."""

    airspeed_m_s: float
    alpha_rad: float
    elevator_rad: float
    throttle: float


# --- frames -----------------------------------------------------------------------------------


Vec3 = tuple[float, float, float]


def ned_axes_ecef(lat_rad: float, lon_rad: float) -> tuple[Vec3, Vec3, Vec3]:
    """North, east and down unit vectors in ECEF at a geodetic latitude and longitude."""
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    so, co = math.sin(lon_rad), math.cos(lon_rad)
    return ((-sl * co, -sl * so, cl), (-so, co, 0.0), (-cl * co, -cl * so, -sl))


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _combine(axes: tuple[Vec3, Vec3, Vec3], v: Vec3) -> Vec3:
    """sum_i v_i axes_i: components in the ``axes`` frame to ECEF."""
    n, e, d = axes
    return (v[0] * n[0] + v[1] * e[0] + v[2] * d[0],
            v[0] * n[1] + v[1] * e[1] + v[2] * d[1],
            v[0] * n[2] + v[1] * e[2] + v[2] * d[2])


def _project(axes: tuple[Vec3, Vec3, Vec3], v_ecef: Vec3) -> Vec3:
    """ECEF vector to components in the ``axes`` frame."""
    return _dot(axes[0], v_ecef), _dot(axes[1], v_ecef), _dot(axes[2], v_ecef)


# --- JSBSim plumbing --------------------------------------------------------------------------


class _QuietLogger(jsbsim.FGLogger):
    """Keeps JSBSim's banner and reports off stdout; warnings and errors are kept for errors."""

    def __init__(self) -> None:
        super().__init__()
        self._level = jsbsim.LogLevel.BULK
        self._parts: list[str] = []
        self.problems: list[str] = []

    def set_level(self, level: jsbsim.LogLevel) -> None:
        self._level = level
        self._parts = []

    def file_location(self, filename: str, line: int) -> None:
        self._parts.append(f"{filename}:{line}: ")

    def message(self, message: str) -> None:
        self._parts.append(message)

    def format(self, format: jsbsim.LogFormat) -> None:
        pass

    def flush(self) -> None:
        if jsbsim.LogLevel.WARN <= self._level <= jsbsim.LogLevel.FATAL:
            self.problems.append("".join(self._parts).strip())
        self._parts = []


class _Props:
    """The JSBSim properties the backend reads and writes, as nodes (no name lookup per call)."""

    def __init__(self, fdm: jsbsim.FGFDMExec) -> None:
        pm = fdm.get_property_manager()

        def node(name: str) -> jsbsim.FGPropertyNode:
            n = pm.get_node(name)
            if n is None:
                raise RuntimeError(f"JSBSim property {name} missing from {AIRCRAFT_NAME}")
            return n

        self.phi = node("attitude/phi-rad")
        self.theta = node("attitude/theta-rad")
        self.psi = node("attitude/psi-rad")
        self.p = node("velocities/p-rad_sec")
        self.q = node("velocities/q-rad_sec")
        self.r = node("velocities/r-rad_sec")
        self.alpha = node("aero/alpha-rad")
        self.beta = node("aero/beta-rad")
        self.vt_fps = node("velocities/vt-fps")
        self.vn_fps = node("velocities/v-north-fps")
        self.ve_fps = node("velocities/v-east-fps")
        self.vd_fps = node("velocities/v-down-fps")
        self.lat_deg = node("position/lat-geod-deg")
        self.lon_deg = node("position/long-gc-deg")
        self.alt_ft = node("position/geod-alt-ft")
        self.nz = node("accelerations/Nz")
        self.wind_n_fps = node("atmosphere/wind-north-fps")
        self.wind_e_fps = node("atmosphere/wind-east-fps")
        self.wind_d_fps = node("atmosphere/wind-down-fps")
        self.aileron_cmd = node("fcs/aileron-cmd-norm")
        self.elevator_cmd = node("fcs/elevator-cmd-norm")
        self.rudder_cmd = node("fcs/rudder-cmd-norm")
        self.throttle_cmd = node("fcs/throttle-cmd")
        self.aileron_pos = node("fcs/aileron-pos-rad")
        self.elevator_pos = node("fcs/elevator-pos-rad")
        self.rudder_pos = node("fcs/rudder-pos-rad")
        self.throttle_pos = node("fcs/throttle-pos")
        self.udot = node("accelerations/udot-ft_sec2")
        self.wdot = node("accelerations/wdot-ft_sec2")
        self.qdot = node("accelerations/qdot-rad_sec2")


def _load_fdm(logger: _QuietLogger) -> jsbsim.FGFDMExec:
    previous = jsbsim.get_logger()
    jsbsim.set_logger(logger)
    try:
        fdm = jsbsim.FGFDMExec(str(_ROOT_DIR), None)
        fdm.set_debug_level(0)
        fdm.set_aircraft_path("aircraft")
        if not fdm.load_model(AIRCRAFT_NAME):
            raise RuntimeError(f"JSBSim could not load {AIRCRAFT_NAME} from {_ROOT_DIR}: "
                               + "; ".join(logger.problems))
    finally:
        jsbsim.set_logger(previous)
    return fdm


# Newton trim: the residual accelerations and where they count as zero.
_TRIM_TOL = (1e-6, 1e-6, 1e-7)  # udot, wdot [m/s^2], qdot [rad/s^2]
_TRIM_MAX_ITER = 30
_TRIM_ALPHA_RANGE_RAD = (math.radians(-10.0), math.radians(30.0))


# --- the aircraft -----------------------------------------------------------------------------


class SixDofAircraft:
    """One JSBSim aircraft and its inner loops behind the kinematic model's step interface.

    ``initial`` sets the position (local NED about the origin), altitude above
    the origin, air-relative heading and airspeed; the aircraft starts wings
    level in straight and level trim (``TrimError`` if there is none) in the
    steady wind ``wind_ne_m_s``. ``step`` then flies ``Controls``.
    """

    name: Literal["kinematic", "jsbsim"] = "jsbsim"  # backend.DynamicsName
    surface_travel_rad = SURFACE_TRAVEL_RAD

    def __init__(
        self,
        initial: AircraftState,
        params: SixDofParams | None = None,
        *,
        origin_lat_deg: float = 47.397742,
        origin_lon_deg: float = 8.545594,
        origin_alt_m: float = 488.0,
        wind_ne_m_s: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        for name in ("north_m", "east_m", "alt_m", "heading_rad", "airspeed_m_s"):
            if not math.isfinite(getattr(initial, name)):
                raise ValueError(f"initial {name} must be finite")
        if not all(math.isfinite(w) for w in wind_ne_m_s):
            raise ValueError("wind must be finite")
        self.params = params or SixDofParams()
        self.origin = GeoOrigin(origin_lat_deg, origin_lon_deg, origin_alt_m)
        self._axes0 = ned_axes_ecef(math.radians(origin_lat_deg), math.radians(origin_lon_deg))
        self._roll_gains = self.params.roll_gains()
        self._yaw_gains = self.params.yaw_gains()
        self._pitch_gains = self.params.pitch_gains()
        self._tecs_gains = self.params.tecs_gains()
        self._logger = _QuietLogger()
        self._fdm = _load_fdm(self._logger)
        self._p = _Props(self._fdm)
        self._dt_s = 0.0
        self._set_dt(1.0 / self.params.jsbsim_rate_hz)

        lat, lon, alt_amsl = self.origin.to_geodetic(initial.north_m, initial.east_m,
                                                      initial.alt_m)
        self._fdm["ic/terrain-elevation-ft"] = origin_alt_m / FT_M
        self._fdm["ic/lat-geod-deg"] = lat
        self._fdm["ic/long-gc-deg"] = lon
        self._h_sl_ft = alt_amsl / FT_M
        # Trim mode: the servos reach their commands at once in run_ic.
        self._fdm.set_trim_status(True)
        try:
            self.trim = self._trim(initial.airspeed_m_s, initial.heading_rad, alt_amsl)
            self._start(initial, wind_ne_m_s)
        finally:
            self._fdm.set_trim_status(False)

        self._bank_cmd_rad = 0.0
        self._airspeed_cmd_m_s = self._clamp_airspeed(initial.airspeed_m_s)
        self._alt_cmd_m = initial.alt_m
        self._closed_loop = True
        self._state = self._read_state(initial.t_s, wind_ne_m_s)
        self._reset_loops()

    # --- set-up ---------------------------------------------------------------------------------

    def _set_dt(self, dt_s: float) -> None:
        if dt_s != self._dt_s:
            self._fdm.set_dt(dt_s)
            self._dt_s = dt_s

    def _run_ic(self) -> None:
        self._logger.problems.clear()
        previous = jsbsim.get_logger()
        jsbsim.set_logger(self._logger)
        try:
            if not self._fdm.run_ic():
                raise RuntimeError("JSBSim rejected the initial conditions: "
                                   + "; ".join(self._logger.problems))
        finally:
            jsbsim.set_logger(previous)

    def _residual(self, x: tuple[float, float, float], airspeed_m_s: float,
                  heading_rad: float) -> tuple[float, float, float]:
        """(udot, wdot [m/s^2], qdot [rad/s^2]) of level flight at alpha, elevator, throttle."""
        alpha, elevator_norm, throttle = x
        f = self._fdm
        f["ic/h-sl-ft"] = self._h_sl_ft
        f["ic/psi-true-rad"] = heading_rad
        f["ic/phi-rad"] = 0.0
        f["ic/beta-rad"] = 0.0
        f["ic/gamma-rad"] = 0.0
        f["ic/alpha-rad"] = alpha
        f["ic/vt-fps"] = airspeed_m_s / FT_M
        self._p.aileron_cmd.set_double_value(0.0)
        self._p.rudder_cmd.set_double_value(0.0)
        self._p.elevator_cmd.set_double_value(elevator_norm)
        self._p.throttle_cmd.set_double_value(throttle)
        self._run_ic()
        return (self._p.udot.get_double_value() * FT_M, self._p.wdot.get_double_value() * FT_M,
                self._p.qdot.get_double_value())

    def _trim(self, airspeed_m_s: float, heading_rad: float, alt_amsl_m: float) -> TrimResult:
        """Straight and level trim by Newton's method on (alpha, elevator, throttle).

        JSBSim's own trim adjusts engine throttles, and this airframe's thrust is
        an external force, so the three longitudinal accelerations of
        ``run_ic`` are zeroed here; the symmetric airframe needs no lateral trim.
        """
        if not airspeed_m_s > 0.0:
            raise TrimError(f"cannot trim at airspeed {airspeed_m_s} m/s")
        # JSBSim's sea-level altitude differs from the WGS-84 height by millimetres: match it.
        self._residual((0.1, 0.0, 0.3), airspeed_m_s, heading_rad)
        self._h_sl_ft += alt_amsl_m / FT_M - self._p.alt_ft.get_double_value()

        x = [0.1, -0.25, 0.3]
        steps = (1e-6, 1e-6, 1e-6)
        lo = (_TRIM_ALPHA_RANGE_RAD[0], -1.5, -0.5)
        hi = (_TRIM_ALPHA_RANGE_RAD[1], 1.5, 1.5)
        r = self._residual((x[0], x[1], x[2]), airspeed_m_s, heading_rad)
        for _ in range(_TRIM_MAX_ITER):
            if all(abs(ri) < tol for ri, tol in zip(r, _TRIM_TOL, strict=True)):
                break
            jac = [[0.0] * 3 for _ in range(3)]
            for j in range(3):
                xp = list(x)
                xp[j] += steps[j]
                rp = self._residual((xp[0], xp[1], xp[2]), airspeed_m_s, heading_rad)
                for i in range(3):
                    jac[i][j] = (rp[i] - r[i]) / steps[j]
            dx = _solve3(jac, [-ri for ri in r])
            if dx is None:
                break
            x = [min(max(xi + dxi, lo_i), hi_i)
                 for xi, dxi, lo_i, hi_i in zip(x, dx, lo, hi, strict=True)]
            r = self._residual((x[0], x[1], x[2]), airspeed_m_s, heading_rad)
        converged = all(abs(ri) < tol for ri, tol in zip(r, _TRIM_TOL, strict=True))
        if not converged or not -1.0 <= x[1] <= 1.0 or not 0.0 <= x[2] <= 1.0:
            raise TrimError(
                f"no straight and level trim at {airspeed_m_s:.2f} m/s, "
                f"{alt_amsl_m:.0f} m AMSL: alpha {math.degrees(x[0]):.2f} deg, elevator "
                f"{math.degrees(x[1] * SURFACE_TRAVEL_RAD):.2f} deg (travel +-25), throttle "
                f"{x[2]:.3f} (0..1), residual udot {r[0]:.2e} m/s^2, wdot {r[1]:.2e} m/s^2, "
                f"qdot {r[2]:.2e} rad/s^2 (below the stall speed, or beyond the controls' "
                "travel)")
        return TrimResult(airspeed_m_s, x[0], x[1] * SURFACE_TRAVEL_RAD, x[2])

    def _start(self, initial: AircraftState, wind_ne_m_s: tuple[float, float]) -> None:
        """Initial conditions from the trim, in the wind: ground velocity = air + wind."""
        f = self._fdm
        trim = self.trim
        lat_rad = math.radians(f["ic/lat-geod-deg"])
        lon_rad = math.radians(f["ic/long-gc-deg"])
        axes = ned_axes_ecef(lat_rad, lon_rad)
        va = trim.airspeed_m_s
        air_local = _project(axes, _combine(self._axes0, (
            va * math.cos(initial.heading_rad), va * math.sin(initial.heading_rad), 0.0)))
        wind_local = self._wind_local(axes, wind_ne_m_s)
        heading_local = math.atan2(air_local[1], air_local[0])
        f["ic/h-sl-ft"] = self._h_sl_ft
        f["ic/phi-rad"] = 0.0
        f["ic/theta-rad"] = trim.alpha_rad
        f["ic/psi-true-rad"] = heading_local % (2.0 * math.pi)
        f["ic/vn-fps"] = (air_local[0] + wind_local[0]) / FT_M
        f["ic/ve-fps"] = (air_local[1] + wind_local[1]) / FT_M
        f["ic/vd-fps"] = (air_local[2] + wind_local[2]) / FT_M
        self._p.aileron_cmd.set_double_value(0.0)
        self._p.rudder_cmd.set_double_value(0.0)
        self._p.elevator_cmd.set_double_value(trim.elevator_rad / SURFACE_TRAVEL_RAD)
        self._p.throttle_cmd.set_double_value(trim.throttle)
        self._run_ic()
        # run_ic resets the wind to the IC's (whose setters keep the airspeed, not the
        # ground velocity): set it afterwards and let one frozen pass (dt = 0)
        # recompute the air-relative quantities.
        self._set_wind(axes, wind_ne_m_s)
        self._wind_ne_m_s = wind_ne_m_s
        f.suspend_integration()
        try:
            f.run()
        finally:
            f.resume_integration()

    def _wind_local(self, axes: tuple[Vec3, Vec3, Vec3],
                    wind_ne_m_s: tuple[float, float]) -> Vec3:
        """The origin-frame horizontal wind in the aircraft's local north-east-down."""
        return _project(axes, _combine(self._axes0, (wind_ne_m_s[0], wind_ne_m_s[1], 0.0)))

    def _set_wind(self, axes: tuple[Vec3, Vec3, Vec3], wind_ne_m_s: tuple[float, float]) -> None:
        w = self._wind_local(axes, wind_ne_m_s)
        self._p.wind_n_fps.set_double_value(w[0] / FT_M)
        self._p.wind_e_fps.set_double_value(w[1] / FT_M)
        self._p.wind_d_fps.set_double_value(w[2] / FT_M)

    def _reset_loops(self) -> None:
        """Loop states from the current surfaces and attitude (bumpless start or hand-back)."""
        p = self._p
        # Roll and yaw trim at zero (a symmetric airframe): their integrators start empty.
        self._roll = RollState()
        self._yaw = YawState()
        lim = self._pitch_gains.integrator_limit_rad
        self._pitch = PitchState(min(max(-p.elevator_pos.get_double_value(), -lim), lim))
        self._tecs = TecsState(p.throttle_pos.get_double_value(), p.theta.get_double_value(),
                               self._state.airspeed_m_s,
                               climb_rate_dem_m_s=self._state.climb_rate_m_s)

    # --- flight ---------------------------------------------------------------------------------

    def _clamp_airspeed(self, airspeed_m_s: float) -> float:
        return min(max(airspeed_m_s, self.params.airspeed_min_m_s), self.params.airspeed_max_m_s)

    def _accept(self, controls: Controls) -> None:
        """New set-points; a non-finite one holds the last."""
        lim = self.params.bank_limit_rad
        if math.isfinite(controls.bank_rad):
            self._bank_cmd_rad = min(max(controls.bank_rad, -lim), lim)
        if math.isfinite(controls.airspeed_m_s):
            self._airspeed_cmd_m_s = self._clamp_airspeed(controls.airspeed_m_s)
        if math.isfinite(controls.alt_m):
            self._alt_cmd_m = controls.alt_m

    def _substeps(self, dt_s: float) -> int:
        if not dt_s > 0.0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        n = max(1, math.ceil(dt_s * self.params.jsbsim_rate_hz - 1e-9))
        self._set_dt(dt_s / n)
        return n

    def _prepare_wind(self, wind_ne_m_s: tuple[float, float]) -> tuple[Vec3, Vec3, Vec3]:
        """Sets the wind in the aircraft's local axes; returns those axes (for this step)."""
        wn, we = wind_ne_m_s
        if not (math.isfinite(wn) and math.isfinite(we)):
            raise ValueError(f"wind must be finite, got {wind_ne_m_s}")
        lat_rad = math.radians(self._p.lat_deg.get_double_value())
        lon_rad = math.radians(self._p.lon_deg.get_double_value())
        axes = ned_axes_ecef(lat_rad, lon_rad)
        self._set_wind(axes, wind_ne_m_s)
        self._wind_ne_m_s = wind_ne_m_s
        return axes

    def _climb_rate_m_s(self, axes: tuple[Vec3, Vec3, Vec3]) -> float:
        """Climb rate along the origin's up: d(alt_m)/dt (-v_down at the origin itself)."""
        p = self._p
        v_ecef = _combine(axes, (p.vn_fps.get_double_value() * FT_M,
                                 p.ve_fps.get_double_value() * FT_M,
                                 p.vd_fps.get_double_value() * FT_M))
        return -_dot(self._axes0[2], v_ecef)

    def step(self, state: AircraftState, controls: Controls, wind_ne_m_s: tuple[float, float],
             dt_s: float) -> AircraftState:
        """Fly ``dt_s`` under ``controls`` and the wind: the new state, as ``fixed_wing.step``.

        ``state`` is the state last returned; only its ``t_s`` is used.
        """
        n = self._substeps(dt_s)
        self._accept(controls)
        axes = self._prepare_wind(wind_ne_m_s)
        if not self._closed_loop:
            self._reset_loops()
            self._closed_loop = True
        alt_ref_m = self._state.alt_m
        h_ref_ft = self._p.alt_ft.get_double_value()
        for _ in range(n):
            # Within a step the tangent-plane height moves as the geodetic one (to ~mm).
            self._run_loops(alt_ref_m + (self._p.alt_ft.get_double_value() - h_ref_ft) * FT_M,
                            self._climb_rate_m_s(axes))
            self._fdm.run()
        self._state = self._read_state(state.t_s + dt_s, wind_ne_m_s)
        return self._state

    def step_surfaces(self, state: AircraftState, aileron_rad: float, elevator_rad: float,
                      rudder_rad: float, throttle: float, wind_ne_m_s: tuple[float, float],
                      dt_s: float) -> AircraftState:
        """Fly ``dt_s`` open loop on surface commands (airframe signs, see ``SurfaceState``).

        For identification and tests (full-aileron roll rate, stall); the next
        ``step`` restarts the loops from the surfaces then.
        """
        n = self._substeps(dt_s)
        self._prepare_wind(wind_ne_m_s)
        self._closed_loop = False
        p = self._p
        p.aileron_cmd.set_double_value(aileron_rad / SURFACE_TRAVEL_RAD)
        p.elevator_cmd.set_double_value(elevator_rad / SURFACE_TRAVEL_RAD)
        p.rudder_cmd.set_double_value(rudder_rad / SURFACE_TRAVEL_RAD)
        p.throttle_cmd.set_double_value(min(max(throttle, 0.0), 1.0))
        for _ in range(n):
            self._fdm.run()
        self._state = self._read_state(state.t_s + dt_s, wind_ne_m_s)
        return self._state

    def _run_loops(self, alt_m: float, climb_m_s: float) -> None:
        """One pass of the inner loops on JSBSim's current state; writes the commands."""
        p = self._p
        dt = self._dt_s
        phi = p.phi.get_double_value()
        theta = p.theta.get_double_value()
        pr = p.p.get_double_value()
        qr = p.q.get_double_value()
        rr = p.r.get_double_value()
        va = p.vt_fps.get_double_value() * FT_M
        self._roll, aileron = roll_loop(self._roll, self._bank_cmd_rad, phi, theta, pr, qr, rr,
                                        va, dt, self._roll_gains)
        self._yaw, rudder_right = yaw_loop(self._yaw, p.beta.get_double_value(), phi, theta, rr,
                                           va, dt, self._yaw_gains)
        self._tecs, energy = tecs(self._tecs, alt_m, climb_m_s, va, phi, self._alt_cmd_m,
                                  self._airspeed_cmd_m_s, dt, self._tecs_gains)
        self._pitch, elevator_up = pitch_loop(self._pitch, energy.pitch_dem_rad, phi, theta, qr,
                                              p.alpha.get_double_value(), va, dt,
                                              self._pitch_gains)
        p.aileron_cmd.set_double_value(aileron / SURFACE_TRAVEL_RAD)
        p.elevator_cmd.set_double_value(-elevator_up / SURFACE_TRAVEL_RAD)
        p.rudder_cmd.set_double_value(-rudder_right / SURFACE_TRAVEL_RAD)
        p.throttle_cmd.set_double_value(energy.throttle)

    def _read_state(self, t_s: float, wind_ne_m_s: tuple[float, float]) -> AircraftState:
        p = self._p
        lat_deg = p.lat_deg.get_double_value()
        lon_deg = p.lon_deg.get_double_value()
        north, east, alt = self.origin.to_local(lat_deg, lon_deg,
                                                p.alt_ft.get_double_value() * FT_M)
        axes = ned_axes_ecef(math.radians(lat_deg), math.radians(lon_deg))
        v_ecef = _combine(axes, (p.vn_fps.get_double_value() * FT_M,
                                 p.ve_fps.get_double_value() * FT_M,
                                 p.vd_fps.get_double_value() * FT_M))
        vn, ve, vd = _project(self._axes0, v_ecef)
        # The aircraft's local north seen in the origin's axes (meridian convergence).
        north_local = _project(self._axes0, axes[0])
        convergence = math.atan2(north_local[1], north_local[0])
        wn, we = wind_ne_m_s
        return AircraftState(
            t_s=t_s,
            north_m=north,
            east_m=east,
            alt_m=alt,
            heading_rad=wrap_angle(math.atan2(ve - we, vn - wn)),
            airspeed_m_s=p.vt_fps.get_double_value() * FT_M,
            bank_rad=p.phi.get_double_value(),
            climb_rate_m_s=-vd,
            roll_rate_rad_s=p.p.get_double_value(),
            wind_north_m_s=wn,
            wind_east_m_s=we,
            pitch_rad=p.theta.get_double_value(),
            yaw_rad=wrap_angle(p.psi.get_double_value() + convergence),
            pitch_rate_rad_s=p.q.get_double_value(),
            yaw_rate_rad_s=p.r.get_double_value(),
        )

    # --- telemetry ------------------------------------------------------------------------------

    @property
    def state(self) -> AircraftState:
        """The state last returned by ``step`` (or the initial one)."""
        return self._state

    @property
    def attitude_rad(self) -> tuple[float, float, float]:
        """Body Euler angles (roll, pitch, yaw) about the aircraft's local north-east-down."""
        p = self._p
        return p.phi.get_double_value(), p.theta.get_double_value(), p.psi.get_double_value()

    @property
    def body_rates_rad_s(self) -> tuple[float, float, float]:
        """Body angular rates (p, q, r)."""
        p = self._p
        return p.p.get_double_value(), p.q.get_double_value(), p.r.get_double_value()

    @property
    def surfaces(self) -> SurfaceState:
        p = self._p
        t = SURFACE_TRAVEL_RAD
        return SurfaceState(
            aileron_rad=p.aileron_pos.get_double_value(),
            elevator_rad=p.elevator_pos.get_double_value(),
            rudder_rad=p.rudder_pos.get_double_value(),
            throttle=p.throttle_pos.get_double_value(),
            aileron_cmd_rad=p.aileron_cmd.get_double_value() * t,
            elevator_cmd_rad=p.elevator_cmd.get_double_value() * t,
            rudder_cmd_rad=p.rudder_cmd.get_double_value() * t,
            throttle_cmd=p.throttle_cmd.get_double_value(),
        )

    @property
    def alpha_rad(self) -> float:
        return float(self._p.alpha.get_double_value())

    @property
    def beta_rad(self) -> float:
        return float(self._p.beta.get_double_value())

    @property
    def load_factor(self) -> float:
        """Normal load factor (lift direction, g; 1 in level flight)."""
        return float(self._p.nz.get_double_value())

    @property
    def commands(self) -> Controls:
        """The set-points the loops are flying (clamped, non-finite ones held)."""
        return Controls(self._bank_cmd_rad, self._airspeed_cmd_m_s, self._alt_cmd_m)


def _solve3(a: list[list[float]], b: list[float]) -> list[float] | None:
    """x with a x = b for a 3x3 system (Cramer's rule), None if singular."""
    def det(m: list[list[float]]) -> float:
        return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))

    d = det(a)
    if not math.isfinite(d) or abs(d) < 1e-300:
        return None
    out = []
    for j in range(3):
        m = [row[:] for row in a]
        for i in range(3):
            m[i][j] = b[i]
        out.append(det(m) / d)
    return out
