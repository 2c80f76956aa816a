"""Ground-target motion scripts (truth for the emulator and the evaluations).

Frame: local NED, ``north_m``/``east_m``; heading from north, clockwise positive,
wrapped to (-pi, pi]; turn rate positive clockwise (seen from above).

Every script is pure and deterministic: ``initial()`` gives the truth at its
start time and ``advance(truth, dt_s)`` the truth ``dt_s`` later, for any step
size, so a fixed-step simulation and an emulator that advances time in
arbitrary steps see the same target (to ~1e-9 m). ``state_at(t_s)`` is the
same thing from the start. Heading is a closed-form integral of the turn-rate
law; position is integrated from the velocity in closed form where one exists
(constant turn, the paper-5.3 weave) and otherwise by 8-point Gauss-Legendre
quadrature on panels of at most 1 s split at the law's breakpoints (its error
is below 1e-9 m for every preset here).

Presets (``make_target``): ``static``, ``straight``, ``paper-5.1`` (paper
section 5.1, Table 1 / eq. 38), ``paper-5.3`` (section 5.3 weave),
``random`` (seeded piecewise-constant-turn manoeuvres) and ``battery``
(seeded straight legs alternating with constant turns and S-turns, the
guidance scenario battery's target, :func:`battery_target`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from sim_bridge.angles import wrap_angle

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
_MAX_PANEL_S = 1.0


@dataclass(frozen=True, slots=True)
class TargetTruth:
    """True ground-target kinematics at ``t_s``."""

    t_s: float
    north_m: float
    east_m: float
    heading_rad: float
    speed_m_s: float
    turn_rate_rad_s: float

    @property
    def vel_north_m_s(self) -> float:
        return self.speed_m_s * math.cos(self.heading_rad)

    @property
    def vel_east_m_s(self) -> float:
        return self.speed_m_s * math.sin(self.heading_rad)


@runtime_checkable
class TargetScript(Protocol):
    """A deterministic target motion law."""

    @property
    def name(self) -> str: ...

    def initial(self) -> TargetTruth: ...

    def advance(self, truth: TargetTruth, dt_s: float) -> TargetTruth: ...

    def state_at(self, t_s: float) -> TargetTruth: ...


def _check_dt(dt_s: float) -> None:
    if not (math.isfinite(dt_s) and dt_s >= 0.0):
        raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")


# --- turn-rate laws ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TurnSegment:
    """Turn rate on ``[t_start_s, t_end_s)``: ``rate + slope (t - t0) + amp sin(freq (t - t0))``.

    ``t0 = t_start_s``. Units: rad/s, rad/s^2, rad/s, rad/s (angular frequency).
    """

    t_start_s: float
    t_end_s: float
    rate_rad_s: float = 0.0
    slope_rad_s2: float = 0.0
    sine_amplitude_rad_s: float = 0.0
    sine_frequency_rad_s: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.t_start_s, self.t_end_s, self.rate_rad_s, self.slope_rad_s2,
                self.sine_amplitude_rad_s, self.sine_frequency_rad_s)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("TurnSegment fields must be finite")
        if not self.t_end_s > self.t_start_s:
            raise ValueError("TurnSegment needs t_end_s > t_start_s")

    def rate_at(self, t_s: float) -> float:
        tau = t_s - self.t_start_s
        return (self.rate_rad_s + self.slope_rad_s2 * tau
                + self.sine_amplitude_rad_s * math.sin(self.sine_frequency_rad_s * tau))

    def integral_to(self, t_s: float) -> float:
        """Heading change accumulated by this segment from its start up to ``t_s``."""
        tau = min(max(t_s, self.t_start_s), self.t_end_s) - self.t_start_s
        out = self.rate_rad_s * tau + 0.5 * self.slope_rad_s2 * tau * tau
        if self.sine_amplitude_rad_s != 0.0 and self.sine_frequency_rad_s != 0.0:
            w = self.sine_frequency_rad_s
            out += self.sine_amplitude_rad_s / w * (1.0 - math.cos(w * tau))
        return out

    @property
    def is_constant(self) -> bool:
        return self.slope_rad_s2 == 0.0 and self.sine_amplitude_rad_s == 0.0


@dataclass(frozen=True, slots=True)
class ManoeuvringTarget:
    """Constant speed, turn rate from non-overlapping segments (zero outside them).

    ``t0_s`` is the start time; the heading at ``t`` is
    ``heading0 + sum(segment integrals up to t)``.
    """

    start_north_m: float
    start_east_m: float
    start_heading_rad: float
    speed_m_s: float
    segments: tuple[TurnSegment, ...] = ()
    t0_s: float = 0.0
    name: str = "manoeuvring"
    _breaks: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        vals = (self.start_north_m, self.start_east_m, self.start_heading_rad, self.speed_m_s,
                self.t0_s)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("ManoeuvringTarget fields must be finite")
        if self.speed_m_s < 0.0:
            raise ValueError("speed_m_s must be >= 0")
        segs = sorted(self.segments, key=lambda s: s.t_start_s)
        for a, b in itertools.pairwise(segs):
            if b.t_start_s < a.t_end_s:
                raise ValueError("turn segments overlap")
        object.__setattr__(self, "segments", tuple(segs))
        breaks = sorted({s.t_start_s for s in segs} | {s.t_end_s for s in segs})
        object.__setattr__(self, "_breaks", tuple(breaks))

    def turn_rate_at(self, t_s: float) -> float:
        for s in self.segments:
            if s.t_start_s <= t_s < s.t_end_s:
                return s.rate_at(t_s)
        return 0.0

    def heading_unwrapped_at(self, t_s: float) -> float:
        total = self.start_heading_rad
        for s in self.segments:
            if t_s <= s.t_start_s:
                break
            total += s.integral_to(t_s)
        return total

    def _heading_array(self, t_s: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        out = np.full_like(t_s, self.start_heading_rad)
        for s in self.segments:
            tau = np.clip(t_s, s.t_start_s, s.t_end_s) - s.t_start_s
            out += s.rate_rad_s * tau + 0.5 * s.slope_rad_s2 * tau * tau
            if s.sine_amplitude_rad_s != 0.0 and s.sine_frequency_rad_s != 0.0:
                w = s.sine_frequency_rad_s
                out += s.sine_amplitude_rad_s / w * (1.0 - np.cos(w * tau))
        return out

    def _segment_over(self, t_a: float, t_b: float) -> TurnSegment | None:
        for s in self.segments:
            if s.t_start_s <= t_a and t_b <= s.t_end_s:
                return s
        return None

    def _displacement(self, t_a: float, t_b: float) -> tuple[float, float]:
        """Exact (constant turn) or Gauss-Legendre displacement over ``[t_a, t_b]``."""
        if self.speed_m_s == 0.0 or t_b <= t_a:
            return 0.0, 0.0
        cuts = [t_a, *[b for b in self._breaks if t_a < b < t_b], t_b]
        dn = de = 0.0
        quad_lo: list[float] = []
        quad_hi: list[float] = []
        for a, b in itertools.pairwise(cuts):
            seg = self._segment_over(a, b)
            if seg is None or seg.is_constant:
                rate = 0.0 if seg is None else seg.rate_rad_s
                d_n, d_e = _constant_turn_displacement(
                    self.heading_unwrapped_at(a), self.speed_m_s, rate, b - a)
                dn += d_n
                de += d_e
            else:
                n_panels = max(1, math.ceil((b - a) / _MAX_PANEL_S))
                edges = np.linspace(a, b, n_panels + 1)
                quad_lo.extend(edges[:-1].tolist())
                quad_hi.extend(edges[1:].tolist())
        if quad_lo:
            lo = np.array(quad_lo)
            hi = np.array(quad_hi)
            half = 0.5 * (hi - lo)
            mid = 0.5 * (hi + lo)
            t_nodes = mid[:, None] + half[:, None] * _GL_NODES[None, :]
            psi = self._heading_array(t_nodes)
            w = half[:, None] * _GL_WEIGHTS[None, :]
            dn += float(self.speed_m_s * np.sum(w * np.cos(psi)))
            de += float(self.speed_m_s * np.sum(w * np.sin(psi)))
        return dn, de

    def initial(self) -> TargetTruth:
        return TargetTruth(self.t0_s, self.start_north_m, self.start_east_m,
                           wrap_angle(self.start_heading_rad), self.speed_m_s,
                           self.turn_rate_at(self.t0_s))

    def advance(self, truth: TargetTruth, dt_s: float) -> TargetTruth:
        _check_dt(dt_s)
        t_b = truth.t_s + dt_s
        dn, de = self._displacement(truth.t_s, t_b)
        return TargetTruth(t_b, truth.north_m + dn, truth.east_m + de,
                           wrap_angle(self.heading_unwrapped_at(t_b)), self.speed_m_s,
                           self.turn_rate_at(t_b))

    def state_at(self, t_s: float) -> TargetTruth:
        if t_s < self.t0_s:
            raise ValueError(f"t_s {t_s} before the script's start {self.t0_s}")
        return self.advance(self.initial(), t_s - self.t0_s)


def _constant_turn_displacement(psi0_rad: float, speed_m_s: float, rate_rad_s: float,
                                dt_s: float) -> tuple[float, float]:
    wt = rate_rad_s * dt_s
    if abs(wt) < 1e-6:
        # Series of the exact expression; the closed form cancels for small w T.
        mid = psi0_rad + 0.5 * wt
        scale = speed_m_s * dt_s * (1.0 - wt * wt / 24.0)
        return scale * math.cos(mid), scale * math.sin(mid)
    r = speed_m_s / rate_rad_s
    return (r * (math.sin(psi0_rad + wt) - math.sin(psi0_rad)),
            r * (math.cos(psi0_rad) - math.cos(psi0_rad + wt)))


@dataclass(frozen=True, slots=True)
class WeavingTarget:
    """Paper section 5.3: velocity ``(v_n, amplitude cos(pi t / period))`` north/east.

    Position in closed form: ``n = n0 + v_n t``,
    ``e = e0 + amplitude * period / pi * sin(pi t / period)``; heading is the
    velocity's bearing and the turn rate its exact derivative.
    """

    start_north_m: float = 200.0
    start_east_m: float = 200.0
    vel_north_m_s: float = 8.0
    east_amplitude_m_s: float = 4.0 * math.pi
    half_period_s: float = 250.0
    t0_s: float = 0.0
    name: str = "paper-5.3"

    def __post_init__(self) -> None:
        vals = (self.start_north_m, self.start_east_m, self.vel_north_m_s,
                self.east_amplitude_m_s, self.half_period_s, self.t0_s)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("WeavingTarget fields must be finite")
        if not self.half_period_s > 0.0:
            raise ValueError("half_period_s must be > 0")

    def state_at(self, t_s: float) -> TargetTruth:
        if t_s < self.t0_s:
            raise ValueError(f"t_s {t_s} before the script's start {self.t0_s}")
        tau = t_s - self.t0_s
        k = math.pi / self.half_period_s
        vn = self.vel_north_m_s
        ve = self.east_amplitude_m_s * math.cos(k * tau)
        ae = -self.east_amplitude_m_s * k * math.sin(k * tau)
        speed = math.hypot(vn, ve)
        turn = (vn * ae) / (speed * speed) if speed > 0.0 else 0.0
        return TargetTruth(t_s, self.start_north_m + vn * tau,
                           self.start_east_m + self.east_amplitude_m_s / k * math.sin(k * tau),
                           math.atan2(ve, vn), speed, turn)

    def initial(self) -> TargetTruth:
        return self.state_at(self.t0_s)

    def advance(self, truth: TargetTruth, dt_s: float) -> TargetTruth:
        _check_dt(dt_s)
        return self.state_at(truth.t_s + dt_s)


@dataclass(frozen=True, slots=True)
class StopAndGoTarget:
    """A vehicle that stops and starts: straight legs at ``cruise_m_s``, and at each stop
    ``(t_brake_s, hold_s, turn_rad)`` (from ``t0_s``) it brakes at ``accel_m_s2`` to a
    standstill, waits ``hold_s``, and leaves turned by ``turn_rad`` (as at a junction),
    accelerating back to cruise at ``accel_m_s2``.

    Position in closed form, leg by leg (constant acceleration). The heading turns
    while the vehicle stands, so the velocity stays continuous; the turn rate is
    reported 0 throughout. While it stands its heading is the one it stopped on.
    """

    start_north_m: float = 500.0
    start_east_m: float = 500.0
    heading_rad: float = math.pi / 4.0
    cruise_m_s: float = 8.0
    accel_m_s2: float = 1.0
    stops: tuple[tuple[float, float, float], ...] = ((60.0, 30.0, math.pi / 2.0),
                                                     (180.0, 15.0, 0.0),
                                                     (280.0, 45.0, -math.pi / 2.0))
    t0_s: float = 0.0
    name: str = "stop-and-go"

    def __post_init__(self) -> None:
        vals = (self.start_north_m, self.start_east_m, self.heading_rad, self.cruise_m_s,
                self.accel_m_s2, self.t0_s, *(v for stop in self.stops for v in stop))
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("StopAndGoTarget fields must be finite")
        if not (self.cruise_m_s > 0.0 and self.accel_m_s2 > 0.0):
            raise ValueError("cruise_m_s and accel_m_s2 must be > 0")
        ramp = self.cruise_m_s / self.accel_m_s2
        free_from = 0.0
        for t_brake, hold, _turn in self.stops:
            if t_brake < free_from or hold < 0.0:
                raise ValueError("stops must be in time order, each after the last one's "
                                 "restart, with hold_s >= 0")
            free_from = t_brake + 2.0 * ramp + hold

    def state_at(self, t_s: float) -> TargetTruth:
        if t_s < self.t0_s:
            raise ValueError(f"t_s {t_s} before the script's start {self.t0_s}")
        tau = t_s - self.t0_s
        v, a = self.cruise_m_s, self.accel_m_s2
        ramp = v / a
        n, e, psi, clock = self.start_north_m, self.start_east_m, self.heading_rad, 0.0

        def moved(d: float) -> tuple[float, float]:
            return n + d * math.cos(psi), e + d * math.sin(psi)

        for t_brake, hold, turn in self.stops:
            if tau <= t_brake:
                break
            n, e = moved(v * (t_brake - clock))
            dt = tau - t_brake
            if dt < ramp:  # braking
                n, e = moved(v * dt - 0.5 * a * dt * dt)
                return TargetTruth(t_s, n, e, psi, v - a * dt, 0.0)
            n, e = moved(0.5 * v * ramp)
            if dt < ramp + hold:  # standing
                return TargetTruth(t_s, n, e, psi, 0.0, 0.0)
            psi = math.atan2(math.sin(psi + turn), math.cos(psi + turn))
            dt -= ramp + hold
            if dt < ramp:  # accelerating
                n, e = moved(0.5 * a * dt * dt)
                return TargetTruth(t_s, n, e, psi, a * dt, 0.0)
            n, e = moved(0.5 * v * ramp)
            clock = t_brake + 2.0 * ramp + hold
        n, e = moved(v * (tau - clock))
        return TargetTruth(t_s, n, e, psi, v, 0.0)

    def initial(self) -> TargetTruth:
        return self.state_at(self.t0_s)

    def advance(self, truth: TargetTruth, dt_s: float) -> TargetTruth:
        _check_dt(dt_s)
        return self.state_at(truth.t_s + dt_s)


# --- presets ----------------------------------------------------------------------------------


def static_target(north_m: float = 600.0, east_m: float = 600.0) -> ManoeuvringTarget:
    return ManoeuvringTarget(north_m, east_m, 0.0, 0.0, name="static")


def straight_target(north_m: float = 0.0, east_m: float = 0.0, heading_rad: float = 0.0,
                    speed_m_s: float = 8.0) -> ManoeuvringTarget:
    return ManoeuvringTarget(north_m, east_m, heading_rad, speed_m_s, name="straight")


def paper_5_1_target(speed_m_s: float = 8.0) -> ManoeuvringTarget:
    """Paper section 5.1: start (500 m, 500 m), heading 45 deg; Table 1 / eq. 38 turn rates.

    F1 = -0.0349 rad/s on [100, 150) s, F2 = 0.005 (t - 180) on [180, 250) s,
    F3 = 0.08 sin(0.04 pi (t - 300)) on [300, 380) s, zero elsewhere. The paper
    does not state the speed; the project uses 8 m/s.
    """
    return ManoeuvringTarget(
        500.0, 500.0, math.radians(45.0), speed_m_s,
        (TurnSegment(100.0, 150.0, rate_rad_s=-0.0349),
         TurnSegment(180.0, 250.0, slope_rad_s2=0.005),
         TurnSegment(300.0, 380.0, sine_amplitude_rad_s=0.08,
                     sine_frequency_rad_s=0.04 * math.pi)),
        name="paper-5.1")


def random_manoeuvre_target(seed: int, duration_s: float = 400.0, speed_m_s: float = 8.0,
                            max_turn_rate_rad_s: float = 0.05,
                            mean_leg_s: float = 40.0,
                            start: Sequence[float] = (0.0, 0.0)) -> ManoeuvringTarget:
    """Seeded random legs: straight and constant-turn legs alternate, lengths exponential."""
    rng = np.random.default_rng(seed)
    segs: list[TurnSegment] = []
    t = 0.0
    turning = False
    while t < duration_s:
        leg = float(max(5.0, rng.exponential(mean_leg_s)))
        if turning:
            rate = float(rng.uniform(-max_turn_rate_rad_s, max_turn_rate_rad_s))
            segs.append(TurnSegment(t, t + leg, rate_rad_s=rate))
        turning = not turning
        t += leg
    heading = float(rng.uniform(-math.pi, math.pi))
    return ManoeuvringTarget(float(start[0]), float(start[1]), heading, speed_m_s, tuple(segs),
                             name="random")


# Battery S-turns: the period of the sine turn rate is drawn from this range, s.
BATTERY_S_TURN_PERIOD_S = (20.0, 60.0)
BATTERY_MIN_LEG_S = 5.0


def battery_target(seed: int, duration_s: float = 300.0, speed_m_s: float = 8.0,
                   max_turn_rate_rad_s: float = 0.1, mean_leg_s: float = 30.0,
                   start: Sequence[float] = (0.0, 0.0)) -> ManoeuvringTarget:
    """Seeded manoeuvres for the guidance battery (turn rate positive clockwise).

    From ``np.random.default_rng(seed)``, in this order: the initial heading,
    uniform in [-pi, pi) rad; whether the first leg is straight (probability
    1/2); then legs until ``duration_s`` is covered, each of length
    ``max(5 s, Exponential(mean_leg_s))``. Straight legs alternate with
    manoeuvre legs; a manoeuvre leg is, with probability 1/2 each,

    - a constant turn, rate uniform in [-max, max] rad/s, or
    - an S-turn, turn rate ``A sin(2 pi (t - t0) / T)`` with ``A`` uniform in
      [-max, max] rad/s and the period ``T`` uniform in [20, 60] s,

    so ``|turn rate| <= max_turn_rate_rad_s`` everywhere. The heading is drawn
    before the legs, so a shorter ``duration_s`` gives a prefix of the same
    script. Speed constant (m/s), start ``(north_m, east_m)``.
    """
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration_s {duration_s} must be finite and > 0")
    if not (math.isfinite(max_turn_rate_rad_s) and max_turn_rate_rad_s >= 0.0):
        raise ValueError(f"max_turn_rate_rad_s {max_turn_rate_rad_s} must be finite and >= 0")
    if not (math.isfinite(mean_leg_s) and mean_leg_s > 0.0):
        raise ValueError(f"mean_leg_s {mean_leg_s} must be finite and > 0")
    rng = np.random.default_rng(seed)
    heading = float(rng.uniform(-math.pi, math.pi))
    manoeuvre = bool(rng.random() < 0.5)
    segs: list[TurnSegment] = []
    t = 0.0
    lo_s, hi_s = BATTERY_S_TURN_PERIOD_S
    while t < duration_s:
        leg = float(max(BATTERY_MIN_LEG_S, rng.exponential(mean_leg_s)))
        if manoeuvre:
            s_turn = bool(rng.random() < 0.5)
            amp = float(rng.uniform(-max_turn_rate_rad_s, max_turn_rate_rad_s))
            if s_turn:
                period = float(rng.uniform(lo_s, hi_s))
                segs.append(TurnSegment(t, t + leg, sine_amplitude_rad_s=amp,
                                        sine_frequency_rad_s=2.0 * math.pi / period))
            else:
                segs.append(TurnSegment(t, t + leg, rate_rad_s=amp))
        manoeuvre = not manoeuvre
        t += leg
    return ManoeuvringTarget(float(start[0]), float(start[1]), heading, speed_m_s, tuple(segs),
                             name="battery")


PRESETS = ("static", "straight", "paper-5.1", "paper-5.3", "random", "battery", "stop-and-go")


def make_target(name: str, **kw: Any) -> TargetScript:
    """Target script by preset name; keyword arguments go to the preset's builder."""
    if name == "static":
        return static_target(**kw)
    if name == "straight":
        return straight_target(**kw)
    if name == "paper-5.1":
        return paper_5_1_target(**kw)
    if name == "paper-5.3":
        return WeavingTarget(**kw)
    if name == "stop-and-go":
        return StopAndGoTarget(**kw)
    if name == "random":
        if "seed" not in kw:
            raise ValueError("the 'random' target needs seed=")
        return random_manoeuvre_target(**kw)
    if name == "battery":
        if "seed" not in kw:
            raise ValueError("the 'battery' target needs seed=")
        return battery_target(**kw)
    raise ValueError(f"unknown target preset {name!r}; choose one of {', '.join(PRESETS)}")


def sample(script: TargetScript, dt_s: float, duration_s: float) -> list[TargetTruth]:
    """Truth at ``t0, t0 + dt, ...`` up to ``t0 + duration_s`` (inclusive, fixed step)."""
    _check_dt(dt_s)
    if dt_s == 0.0:
        raise ValueError("dt_s must be > 0")
    n = round(duration_s / dt_s)
    t0 = script.initial().t_s
    out = [script.initial()]
    for i in range(1, n + 1):
        # Advance from the previous truth by the exact step to the grid point, so no
        # rounding drift accumulates in t_s.
        prev = out[-1]
        out.append(script.advance(prev, (t0 + i * dt_s) - prev.t_s))
    return out
