"""Inner loops of a fixed-wing autopilot for the 6-DOF backend: roll, TECS, pitch, yaw.

Frames and signs: body axes (x forward, y right, z down), Euler angles
roll ``phi``, pitch ``theta``, yaw ``psi``; bank is positive right wing down.
Each law returns a *pilot-sense* deflection: positive aileron rolls right,
positive pitch-up elevator raises the nose, positive rudder yaws the nose
right; ``sixdof`` maps them to the airframe's surface signs. Angles in radians,
SI units.

Each loop is a pure function of its explicit state (a frozen record it returns
anew), its measurements, its frozen gains and the step ``dt_s``, in the shape
ArduPlane runs (``AP_RollController``, ``AP_PitchController``, ``AP_TECS``)
[ArduPilot, libraries/APM_Control and libraries/AP_TECS]:

- roll: bank error / time constant -> Euler roll-rate demand (limited) -> body
  roll-rate demand -> rate PI with feed-forward -> aileron, the integrator
  limited and frozen while the output saturates;
- TECS: specific total energy rate error -> throttle (feed-forward, damping,
  integrator), specific energy balance rate error -> pitch demand (damping,
  integrator), with the induced-drag increase of a turn fed to the throttle;
- pitch: pitch error (through cos(bank)) P + pitch-rate damping about the
  steady-turn pitch rate + the elevator a load factor 1/cos(bank) needs + a
  trim integrator + an angle-of-attack limiter;
- yaw: sideslip P (+ optional I, full coordination) + yaw damper about the
  coordinated yaw rate.

Gains are scheduled with airspeed the way ArduPlane's ``scaler`` does: a
deflection that opposes an aerodynamic moment scales with 1/q, i.e.
``(v_ref/v)^2``; the roll-rate feed-forward, which balances the roll damping
(proportional to v), with ``v_ref/v``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GRAVITY_M_S2 = 9.80665


def clamp(value: float, low: float, high: float) -> float:
    """``value`` limited to [low, high]."""
    return min(max(value, low), high)


def speed_scaler(airspeed_m_s: float, reference_m_s: float) -> float:
    """v_ref / v, the gain schedule's ratio (airspeed floored at 40 % of the reference)."""
    return reference_m_s / max(airspeed_m_s, 0.4 * reference_m_s)


def turn_rate_rad_s(bank_rad: float, airspeed_m_s: float) -> float:
    """Heading rate of a level coordinated turn, g tan(bank) / v."""
    return GRAVITY_M_S2 * math.tan(bank_rad) / max(airspeed_m_s, 1.0)


def integrate_limited(integrator: float, rate: float, dt_s: float, limit: float,
                      saturated_sign: float) -> float:
    """Integrator step with a limit, frozen when pushing further into a saturated output.

    ``saturated_sign`` is +1 (output at its upper limit), -1 (lower) or 0.
    """
    if rate * saturated_sign > 0.0:
        return integrator
    return clamp(integrator + rate * dt_s, -limit, limit)


def saturation_sign(unclipped: float, low: float, high: float) -> float:
    """+1 if ``unclipped`` is above ``high``, -1 if below ``low``, else 0."""
    if unclipped > high:
        return 1.0
    if unclipped < low:
        return -1.0
    return 0.0


# --- roll -------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RollGains:
    """Roll-angle and roll-rate loop (ArduPlane RLL2SRV_TCONST, _RMAX, _FF, _P, _I, _IMAX).

    time_constant_s: bank error -> Euler roll-rate demand, (0, 5] s.
    rate_limit_rad_s: roll-rate demand limit, > 0.
    ff_s: aileron [rad] per body roll-rate demand [rad/s] at the reference airspeed, >= 0.
    p_s: aileron [rad] per roll-rate error [rad/s] at the reference airspeed, >= 0.
    i: aileron [rad] per integrated roll-rate error [rad], >= 0.
    integrator_limit_rad: the integrator's share of the aileron, >= 0.
    deflection_limit_rad: aileron travel, > 0.
    reference_airspeed_m_s: where the gains hold as given, > 0.
    """

    time_constant_s: float
    rate_limit_rad_s: float
    ff_s: float
    p_s: float
    i: float
    integrator_limit_rad: float
    deflection_limit_rad: float
    reference_airspeed_m_s: float

    def __post_init__(self) -> None:
        if not 0.0 < self.time_constant_s <= 5.0:
            raise ValueError(f"roll time_constant_s {self.time_constant_s} not in (0, 5]")
        for name in ("rate_limit_rad_s", "deflection_limit_rad", "reference_airspeed_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"roll {name} must be > 0")
        for name in ("ff_s", "p_s", "i", "integrator_limit_rad"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"roll {name} must be >= 0")


@dataclass(frozen=True, slots=True)
class RollState:
    """The roll-rate integrator (aileron, rad)."""

    integrator_rad: float = 0.0


def roll_loop(state: RollState, bank_cmd_rad: float, phi_rad: float, theta_rad: float,
              p_rad_s: float, q_rad_s: float, r_rad_s: float, airspeed_m_s: float,
              dt_s: float, gains: RollGains) -> tuple[RollState, float]:
    """(new state, aileron [rad, positive rolls right]) for the bank command.

    The Euler roll-rate demand (phi_cmd - phi) / tau becomes a body rate through
    phi' = p + tan(theta) (q sin(phi) + r cos(phi)), so a steady turn (whose body
    p is -psi' sin(theta)) asks for no bank change.
    """
    phi_rate_dem = clamp((bank_cmd_rad - phi_rad) / gains.time_constant_s,
                         -gains.rate_limit_rad_s, gains.rate_limit_rad_s)
    p_dem = phi_rate_dem - math.tan(theta_rad) * (q_rad_s * math.sin(phi_rad)
                                                  + r_rad_s * math.cos(phi_rad))
    s = speed_scaler(airspeed_m_s, gains.reference_airspeed_m_s)
    error = p_dem - p_rad_s
    lim = gains.deflection_limit_rad
    unclipped = s * gains.ff_s * p_dem + s * s * gains.p_s * error + state.integrator_rad
    integ = integrate_limited(state.integrator_rad, s * s * gains.i * error, dt_s,
                              gains.integrator_limit_rad, saturation_sign(unclipped, -lim, lim))
    return RollState(integ), clamp(unclipped, -lim, lim)


# --- yaw --------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class YawGains:
    """Sideslip and yaw-damper loop (ArduPlane YAW2SRV_SLIP, _INT, _DAMP; PX4 FW_YR_*).

    sideslip_p: rudder [rad] per sideslip [rad], >= 0.
    sideslip_i_1_s: rudder [rad] per integrated sideslip [rad s], >= 0.
    damper_s: rudder [rad] per yaw-rate excess over the coordinated rate [rad/s], >= 0.
    integrator_limit_rad: the integrator's share of the rudder, >= 0.
    deflection_limit_rad: rudder travel, > 0.
    reference_airspeed_m_s: where the gains hold as given, > 0.
    """

    sideslip_p: float
    sideslip_i_1_s: float
    damper_s: float
    integrator_limit_rad: float
    deflection_limit_rad: float
    reference_airspeed_m_s: float

    def __post_init__(self) -> None:
        for name in ("sideslip_p", "sideslip_i_1_s", "damper_s", "integrator_limit_rad"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"yaw {name} must be >= 0")
        for name in ("deflection_limit_rad", "reference_airspeed_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"yaw {name} must be > 0")


@dataclass(frozen=True, slots=True)
class YawState:
    """The sideslip integrator (rudder, rad)."""

    integrator_rad: float = 0.0


def yaw_loop(state: YawState, beta_rad: float, phi_rad: float, theta_rad: float,
             r_rad_s: float, airspeed_m_s: float, dt_s: float,
             gains: YawGains) -> tuple[YawState, float]:
    """(new state, rudder [rad, positive yaws the nose right]).

    Sideslip beta > 0 is air from the right: the nose must go right. The damper
    acts on r - (g/v) sin(phi) cos(theta), the body yaw rate of a coordinated
    level turn, so it damps the Dutch roll without opposing the turn.
    """
    s = speed_scaler(airspeed_m_s, gains.reference_airspeed_m_s)
    r_coord = GRAVITY_M_S2 / max(airspeed_m_s, 1.0) * math.sin(phi_rad) * math.cos(theta_rad)
    lim = gains.deflection_limit_rad
    unclipped = (s * s * gains.sideslip_p * beta_rad + state.integrator_rad
                 - s * s * gains.damper_s * (r_rad_s - r_coord))
    integ = integrate_limited(state.integrator_rad, s * s * gains.sideslip_i_1_s * beta_rad,
                              dt_s, gains.integrator_limit_rad,
                              saturation_sign(unclipped, -lim, lim))
    return YawState(integ), clamp(unclipped, -lim, lim)


# --- TECS -------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TecsGains:
    """Total energy control (ArduPlane AP_TECS; Lambregts' TECS).

    height_gain_1_s: climb-rate demand per height error, 1/s (> 0).
    speed_gain_1_s: acceleration demand per airspeed error, 1/s (> 0).
    climb_rate_limit_m_s: climb and sink demand limit, > 0.
    vert_accel_limit_m_s2: how fast the climb-rate demand may change, m/s^2 (> 0;
        ArduPlane TECS_VERT_ACC), so a new height does not jerk the pitch demand.
    accel_limit_m_s2: acceleration demand limit, > 0.
    throttle_per_ste_rate_s3_m2: throttle per specific total energy rate [m^2/s^3],
        the inverse of the airframe's specific excess power per unit throttle, > 0.
    throttle_damping: throttle's extra gain on the energy-rate error, dimensionless, >= 0.
    throttle_i_1_s: throttle integrator gain on the energy-rate error, 1/s (>= 0).
    turn_ste_rate_m2_s3: induced-drag power per unit mass per (n^2 - 1) of a turn,
        m^2/s^3, fed forward to the throttle (ArduPlane TECS_RLL2THR), >= 0.
    pitch_damping: pitch demand's extra gain on the balance-rate error, >= 0.
    pitch_i_1_s: pitch integrator gain on the balance-rate error, 1/s (>= 0).
    pitch_min_rad, pitch_max_rad: pitch demand limits, pitch_min < 0 < pitch_max.
    speed_weight: 0 (pitch holds height only) .. 2 (speed only); 1 balances them.
    """

    height_gain_1_s: float
    speed_gain_1_s: float
    climb_rate_limit_m_s: float
    vert_accel_limit_m_s2: float
    accel_limit_m_s2: float
    throttle_per_ste_rate_s3_m2: float
    throttle_damping: float
    throttle_i_1_s: float
    turn_ste_rate_m2_s3: float
    pitch_damping: float
    pitch_i_1_s: float
    pitch_min_rad: float
    pitch_max_rad: float
    speed_weight: float = 1.0

    def __post_init__(self) -> None:
        for name in ("height_gain_1_s", "speed_gain_1_s", "climb_rate_limit_m_s",
                     "vert_accel_limit_m_s2", "accel_limit_m_s2",
                     "throttle_per_ste_rate_s3_m2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"TECS {name} must be > 0")
        for name in ("throttle_damping", "throttle_i_1_s", "turn_ste_rate_m2_s3",
                     "pitch_damping", "pitch_i_1_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"TECS {name} must be >= 0")
        if not self.pitch_min_rad < 0.0 < self.pitch_max_rad <= math.radians(45.0):
            raise ValueError("TECS needs pitch_min_rad < 0 < pitch_max_rad <= 45 deg")
        if not 0.0 <= self.speed_weight <= 2.0:
            raise ValueError(f"TECS speed_weight {self.speed_weight} not in [0, 2]")


@dataclass(frozen=True, slots=True)
class TecsState:
    """Throttle and pitch integrators, the slewed climb-rate demand, the airspeed-rate estimate."""

    throttle_integrator: float
    pitch_integrator_rad: float
    airspeed_m_s: float
    airspeed_rate_m_s2: float = 0.0
    climb_rate_dem_m_s: float = 0.0


@dataclass(frozen=True, slots=True)
class TecsOutput:
    """Throttle in [0, 1] and the pitch-attitude demand."""

    throttle: float
    pitch_dem_rad: float


# Time constant of the first-order filter on the differentiated airspeed.
_AIRSPEED_RATE_TAU_S = 0.1


def tecs(state: TecsState, alt_m: float, climb_rate_m_s: float, airspeed_m_s: float,
         bank_rad: float, alt_cmd_m: float, airspeed_cmd_m_s: float, dt_s: float,
         gains: TecsGains) -> tuple[TecsState, TecsOutput]:
    """(new state, throttle and pitch demand) holding ``alt_cmd_m`` and ``airspeed_cmd_m_s``.

    Specific energies: potential g h, kinetic v^2/2. Demands: h' = k_h (h_cmd - h),
    v' = k_v (v_cmd - v), each limited, h' also in its rate of change. Throttle
    follows the total energy rate E' = g h' + v v' (feed-forward of the demand,
    damping and integral of its error, plus the induced drag of the load factor
    n = 1/cos(bank)); pitch follows the balance rate B' = (2 - w) g h' - w v v' through
    theta = (B'_dem + k_d (B'_dem - B') ) / (g v) + integrator [Lambregts 1983;
    ArduPlane AP_TECS::_update_pitch].
    """
    g = GRAVITY_M_S2
    v = max(airspeed_m_s, 1.0)
    a = 1.0 - math.exp(-dt_s / _AIRSPEED_RATE_TAU_S)
    vdot = state.airspeed_rate_m_s2 + a * ((airspeed_m_s - state.airspeed_m_s) / dt_s
                                           - state.airspeed_rate_m_s2)
    hdot_target = clamp(gains.height_gain_1_s * (alt_cmd_m - alt_m),
                        -gains.climb_rate_limit_m_s, gains.climb_rate_limit_m_s)
    dh = gains.vert_accel_limit_m_s2 * dt_s
    hdot_dem = clamp(hdot_target, state.climb_rate_dem_m_s - dh, state.climb_rate_dem_m_s + dh)
    vdot_dem = clamp(gains.speed_gain_1_s * (airspeed_cmd_m_s - airspeed_m_s),
                     -gains.accel_limit_m_s2, gains.accel_limit_m_s2)
    ste_rate_dem = g * hdot_dem + v * vdot_dem
    ste_rate_err = ste_rate_dem - (g * climb_rate_m_s + v * vdot)
    cos_bank = max(math.cos(bank_rad), 0.2)
    turn_drag = gains.turn_ste_rate_m2_s3 * (1.0 / (cos_bank * cos_bank) - 1.0)
    k_thr = gains.throttle_per_ste_rate_s3_m2
    thr_unclipped = (state.throttle_integrator
                     + k_thr * (ste_rate_dem + turn_drag + gains.throttle_damping * ste_rate_err))
    thr_integ = integrate_limited(state.throttle_integrator,
                                  k_thr * gains.throttle_i_1_s * ste_rate_err, dt_s, 1.0,
                                  saturation_sign(thr_unclipped, 0.0, 1.0))

    w = gains.speed_weight
    seb_rate_dem = (2.0 - w) * g * hdot_dem - w * v * vdot_dem
    seb_rate_err = seb_rate_dem - ((2.0 - w) * g * climb_rate_m_s - w * v * vdot)
    pitch_unclipped = (state.pitch_integrator_rad
                       + (seb_rate_dem + gains.pitch_damping * seb_rate_err) / (g * v))
    pitch_integ = integrate_limited(
        state.pitch_integrator_rad, gains.pitch_i_1_s * seb_rate_err / (g * v), dt_s,
        gains.pitch_max_rad - gains.pitch_min_rad,
        saturation_sign(pitch_unclipped, gains.pitch_min_rad, gains.pitch_max_rad))
    new_state = TecsState(thr_integ, pitch_integ, airspeed_m_s, vdot, hdot_dem)
    return new_state, TecsOutput(clamp(thr_unclipped, 0.0, 1.0),
                                 clamp(pitch_unclipped, gains.pitch_min_rad, gains.pitch_max_rad))


# --- pitch ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PitchGains:
    """Pitch-attitude loop with rate damping, load-factor feed-forward and an alpha limiter.

    p: pitch-up elevator [rad] per pitch error [rad] at the reference airspeed, >= 0.
    rate_damping_s: elevator [rad] per pitch-rate excess over the turn's [rad/s], >= 0.
    i_1_s: elevator [rad] per integrated pitch error [rad s], >= 0.
    load_factor_ff_rad: elevator per unit of (n - 1) at the reference airspeed,
        n = 1/cos(bank) (the extra angle of attack a turn needs, times -Cm_alpha/Cm_de), >= 0.
    alpha_max_rad: angle of attack above which the limiter pushes, in (0, 30 deg].
    alpha_limit_gain: nose-down elevator [rad] per rad of alpha above alpha_max_rad, >= 0.
    integrator_limit_rad: the integrator's range (it also holds the trim), > 0.
    deflection_limit_rad: elevator travel, > 0.
    reference_airspeed_m_s: where the gains hold as given, > 0.
    """

    p: float
    rate_damping_s: float
    i_1_s: float
    load_factor_ff_rad: float
    alpha_max_rad: float
    alpha_limit_gain: float
    integrator_limit_rad: float
    deflection_limit_rad: float
    reference_airspeed_m_s: float

    def __post_init__(self) -> None:
        for name in ("p", "rate_damping_s", "i_1_s", "load_factor_ff_rad", "alpha_limit_gain"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"pitch {name} must be >= 0")
        for name in ("integrator_limit_rad", "deflection_limit_rad", "reference_airspeed_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"pitch {name} must be > 0")
        if not 0.0 < self.alpha_max_rad <= math.radians(30.0):
            raise ValueError(f"pitch alpha_max_rad {self.alpha_max_rad} not in (0, 30 deg]")


@dataclass(frozen=True, slots=True)
class PitchState:
    """The pitch integrator: the pitch-up elevator that trims the aircraft (rad)."""

    integrator_rad: float


def pitch_loop(state: PitchState, pitch_dem_rad: float, phi_rad: float, theta_rad: float,
               q_rad_s: float, alpha_rad: float, airspeed_m_s: float, dt_s: float,
               gains: PitchGains) -> tuple[PitchState, float]:
    """(new state, pitch-up elevator [rad]) for the pitch demand.

    In a level turn at bank phi the body pitch rate is q = (g/v) tan(phi) sin(phi)
    cos(theta) and the load factor 1/cos(phi): the damper acts on q minus that
    rate and the feed-forward adds the elevator of the extra lift. Pitch error
    acts through cos(phi), as a body pitch rate changes theta only by
    theta' = q cos(phi) - r sin(phi) (ArduPlane's pitch controller does the
    same): in a steep bank a pitch error must not become a pull into the stall.
    Above ``alpha_max_rad`` the limiter pushes and the integrator stops pulling.
    """
    s = speed_scaler(airspeed_m_s, gains.reference_airspeed_m_s)
    cos_phi = math.cos(phi_rad)
    q_turn = turn_rate_rad_s(phi_rad, airspeed_m_s) * math.sin(phi_rad) * math.cos(theta_rad)
    error = (pitch_dem_rad - theta_rad) * max(cos_phi, 0.0)
    alpha_excess = max(alpha_rad - gains.alpha_max_rad, 0.0)
    lim = gains.deflection_limit_rad
    unclipped = (state.integrator_rad
                 + s * s * (gains.p * error - gains.rate_damping_s * (q_rad_s - q_turn)
                            + gains.load_factor_ff_rad * (1.0 / max(cos_phi, 0.2) - 1.0)
                            - gains.alpha_limit_gain * alpha_excess))
    sat = saturation_sign(unclipped, -lim, lim)
    if alpha_excess > 0.0:
        sat = 1.0  # no more integrated pull while the limiter acts
    integ = integrate_limited(state.integrator_rad, s * s * gains.i_1_s * error, dt_s,
                              gains.integrator_limit_rad, sat)
    return PitchState(integ), clamp(unclipped, -lim, lim)
