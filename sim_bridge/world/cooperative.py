"""A cooperative target: the ground vehicle is a MAVLink system of its own, with GNSS and a radio.

Frame: local NED about the scenario origin; the target drives on the ground
plane (altitude 0 above the origin). SI inside; degE7, mm, cm/s and
centidegrees only in the messages.

GNSS error model (:class:`GnssErrors`, one seeded ``numpy.random.Generator``
per target): on each horizontal axis the position error is a first-order
Gauss-Markov process (time constant ``time_constant_s``, stationary sigma
``sqrt(sigma_m^2 - white_sigma_m^2)``, started from its stationary law and
propagated exactly, ``e' = a e + sqrt(1 - a^2) sigma w`` with ``a = exp(-dt/tau)``)
plus white noise ``white_sigma_m``, so ``sigma_m`` (3 m by default) is the
total 1-sigma PER AXIS (north and east each; the horizontal RMS radius is
``sqrt(2) sigma_m``). The vertical error has the same structure scaled to
``sigma_vertical_m`` (4.5 m). Velocity noise is white, ``sigma_velocity_m_s``
(0.3 m/s) per NED axis. Every fix draws 9 normals, in a fixed order.

On MAVLink (:class:`CooperativeTarget`): system ``sysid`` (200 by default; not
a vehicle's), component 1, its own encoder and sequence numbers (the frames are
packed once and relayed unchanged on every vehicle link, as the vehicles'
telemetry radios would relay them; signed with the run's key when signing is
on):

- HEARTBEAT at 1 Hz: MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_GENERIC, base mode 0,
  MAV_STATE_ACTIVE;
- at ``rate_hz`` (5 Hz) either GLOBAL_POSITION_INT (33; ``time_boot_ms`` of the
  target's boot clock, simulated ms since start; lat/lon degE7, alt AMSL mm,
  relative_alt above the origin mm, vx/vy/vz cm/s, hdg the true heading cdeg),
  which ArduPilot's follow mode reads through FOLL_SYSID, or, with
  ``message = "follow_target"``, FOLLOW_TARGET (144; timestamp ms since boot,
  est_capabilities POS | VEL = 3, lat/lon/alt (AMSL m), vel NED m/s, acc 0,
  attitude_q (1, 0, 0, 0) unknown, rates 0, ``position_cov`` = (eph, epv, 0):
  ``sigma_m`` and ``sigma_vertical_m``, as the field's description reads).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from sim_bridge.autopilot.geo import GeoOrigin
from sim_bridge.autopilot.telemetry import TelemetryBuilder
from sim_bridge.transport import Signing
from sim_bridge.world.camera import Schedule
from sim_bridge.world.target import TargetTruth
from tracking_dialect import mavlink

CoopMessage = Literal["global_position_int", "follow_target"]
COOP_MESSAGES: tuple[str, ...] = ("global_position_int", "follow_target")
TARGET_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
HEARTBEAT_PERIOD_S = 1.0
FOLLOW_POS_VEL = 0b11  # FOLLOW_TARGET est_capabilities: POS (bit 0) | VEL (bit 1)


@dataclass(frozen=True, slots=True)
class GnssErrors:
    """GNSS error model (see the module docstring): ``sigma_m`` > 0 total per horizontal
    axis, ``white_sigma_m`` in [0, sigma_m], ``time_constant_s`` > 0,
    ``sigma_vertical_m`` >= 0, ``sigma_velocity_m_s`` >= 0."""

    sigma_m: float = 3.0
    white_sigma_m: float = 1.0
    time_constant_s: float = 30.0
    sigma_vertical_m: float = 4.5
    sigma_velocity_m_s: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma_m) and self.sigma_m > 0.0):
            raise ValueError("GNSS sigma_m must be > 0")
        if not 0.0 <= self.white_sigma_m <= self.sigma_m:
            raise ValueError("GNSS white_sigma_m must be in [0, sigma_m]")
        if not (math.isfinite(self.time_constant_s) and self.time_constant_s > 0.0):
            raise ValueError("GNSS time_constant_s must be > 0")
        if not (math.isfinite(self.sigma_vertical_m) and self.sigma_vertical_m >= 0.0):
            raise ValueError("GNSS sigma_vertical_m must be >= 0")
        if not (math.isfinite(self.sigma_velocity_m_s) and self.sigma_velocity_m_s >= 0.0):
            raise ValueError("GNSS sigma_velocity_m_s must be >= 0")

    @property
    def markov_sigma_m(self) -> float:
        """Stationary sigma of the Gauss-Markov part (per horizontal axis)."""
        return math.sqrt(self.sigma_m**2 - self.white_sigma_m**2)

    @property
    def vertical_scale(self) -> float:
        return self.sigma_vertical_m / self.sigma_m


@dataclass(frozen=True, slots=True)
class GnssFix:
    """One fix: what the receiver reports and the truth it was made from (alt above origin)."""

    t_s: float
    true_north_m: float
    true_east_m: float
    true_alt_m: float
    true_vel_north_m_s: float
    true_vel_east_m_s: float
    north_m: float
    east_m: float
    alt_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    vel_down_m_s: float
    heading_rad: float


@dataclass(slots=True)
class GnssReceiver:
    """The target's seeded GNSS: fixes due on the grid ``t0 + k / rate_hz``."""

    errors: GnssErrors = field(default_factory=GnssErrors)
    rate_hz: float = 5.0
    seed: int = 0
    t0_s: float = 0.0
    rng: np.random.Generator = field(init=False, repr=False)
    markov_m: tuple[float, float, float] = field(init=False)  # north, east, down parts
    _schedule: Schedule = field(init=False, repr=False)
    _last_fix_s: float | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0.0 < self.rate_hz <= 100.0):
            raise ValueError("GNSS rate_hz must be in (0, 100]")
        self.rng = np.random.default_rng(self.seed)
        self._schedule = Schedule(self.rate_hz, self.t0_s)
        e = self.errors
        n = self.rng.standard_normal(3) * e.markov_sigma_m
        self.markov_m = (float(n[0]), float(n[1]), float(n[2]) * e.vertical_scale)

    def fix(self, t_s: float, truth: TargetTruth) -> GnssFix | None:
        """The fix due at ``t_s`` (None when none is); ``truth`` is the target at ``t_s``."""
        if not self._schedule.take(t_s):
            return None
        e = self.errors
        w = self.rng.standard_normal(9)
        dt = 0.0 if self._last_fix_s is None else t_s - self._last_fix_s
        self._last_fix_s = t_s
        a = math.exp(-dt / e.time_constant_s)
        b = math.sqrt(max(1.0 - a * a, 0.0)) * e.markov_sigma_m
        k = e.vertical_scale
        mn, me, md = self.markov_m
        self.markov_m = (a * mn + b * float(w[0]), a * me + b * float(w[1]),
                         a * md + k * b * float(w[2]))
        mn, me, md = self.markov_m
        sv = e.sigma_velocity_m_s
        true_alt = 0.0
        return GnssFix(
            t_s, truth.north_m, truth.east_m, true_alt, truth.vel_north_m_s, truth.vel_east_m_s,
            truth.north_m + mn + e.white_sigma_m * float(w[3]),
            truth.east_m + me + e.white_sigma_m * float(w[4]),
            true_alt - md - k * e.white_sigma_m * float(w[5]),
            truth.vel_north_m_s + sv * float(w[6]), truth.vel_east_m_s + sv * float(w[7]),
            sv * float(w[8]), truth.heading_rad)


class CooperativeTarget:
    """The target as a MAVLink system: heartbeat and position frames, packed once."""

    def __init__(self, sysid: int, receiver: GnssReceiver, origin: GeoOrigin,
                 message: CoopMessage = "global_position_int",
                 signing: Signing | None = None) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"target sysid {sysid} outside 1..255")
        if message not in COOP_MESSAGES:
            raise ValueError(f"target message must be one of {COOP_MESSAGES}, got {message!r}")
        self.sysid = sysid
        self.receiver = receiver
        self.origin = origin
        self.message = message
        self._signing = signing
        self.enc = mavlink.MAVLink(None, sysid, TARGET_COMPID)
        if signing is not None:
            self.enc.signing.secret_key = signing.secret_key
            self.enc.signing.link_id = signing.link_id
            self.enc.signing.sign_outgoing = True
            self.enc.signing.timestamp = signing.timestamp(0.0)
        self._next_hb_s = 0.0

    def _pack(self, msg: Any, t_s: float) -> bytes:
        if self._signing is not None:
            # Keep the signing clock on simulated time (pymavlink only counts it up by one).
            self.enc.signing.timestamp = max(self.enc.signing.timestamp,
                                             self._signing.timestamp(t_s))
        return bytes(msg.pack(self.enc))

    def tick(self, t_s: float, truth: TargetTruth) -> tuple[list[bytes], list[GnssFix]]:
        """The frames due at ``t_s`` and the fixes in them; ``truth`` is the target now."""
        frames: list[bytes] = []
        if t_s + 1e-9 >= self._next_hb_s:
            self._next_hb_s += HEARTBEAT_PERIOD_S
            if self._next_hb_s <= t_s:
                self._next_hb_s = t_s + HEARTBEAT_PERIOD_S
            frames.append(self._pack(self.enc.heartbeat_encode(
                mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0,
                mavlink.MAV_STATE_ACTIVE), t_s))
        fix = self.receiver.fix(t_s, truth)
        if fix is None:
            return frames, []
        frames.append(self._pack(self.position_message(fix), t_s))
        return frames, [fix]

    def position_message(self, fix: GnssFix) -> Any:
        lat, lon, alt = self.origin.to_geodetic(fix.north_m, fix.east_m, fix.alt_m)
        boot_ms = TelemetryBuilder.boot_ms(fix.t_s)
        if self.message == "follow_target":
            e = self.receiver.errors
            return self.enc.follow_target_encode(
                boot_ms, FOLLOW_POS_VEL, round(lat * 1e7), round(lon * 1e7), alt,
                [fix.vel_north_m_s, fix.vel_east_m_s, fix.vel_down_m_s], [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [e.sigma_m, e.sigma_vertical_m, 0.0], 0)
        hdg = round(math.degrees(fix.heading_rad) % 360.0 * 100.0) % 36000
        return self.enc.global_position_int_encode(
            boot_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0),
            round(fix.alt_m * 1000.0), round(fix.vel_north_m_s * 100.0),
            round(fix.vel_east_m_s * 100.0), round(fix.vel_down_m_s * 100.0), hdg)
