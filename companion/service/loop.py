"""The tracking loop: telemetry and detections in, limited bank commands out.

Per tick (``tracking.rate_hz``, default 20 Hz, and, with ``tick_on_events``, at
once after each read that brought a new detection or position fix, so the
latency from information to command is the processing time only; everything
read in one go is handled before that tick, so a heartbeat showing another mode
stops it): move the last posterior to now along the filter's constant-turn
model (the filter state stays at its last update, so no prediction is ever
committed), run the guidance law (ICLGL by default, paper eq. 21 on the relative motion,
eqs. 17-18), limit the bank (min(own limit, the autopilot's roll limit) and a
rate limit), ask the safety supervisor, and send SET_ATTITUDE_TARGET in the
personality's dialect. Detections update the estimate when they arrive
(predicted to their own time first).

``TrackingService`` is sans-io at its core: ``handle_message(msg, t_s)`` and
``tick(t_s)`` take time as an argument and hand messages to ``send``; ``run()``
is the asyncio shell that owns the link, the clock and the periodic work.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from companion.adapters.aio import stop_tasks
from companion.adapters.mavlink.commands import CommandSender
from companion.adapters.mavlink.connection import (
    LinkStats,
    MavlinkLink,
    signing_key_from_passphrase,
)
from companion.adapters.mavlink.detections import DetectionDecoder, Rejected
from companion.adapters.mavlink.modes import Personality
from companion.adapters.mavlink.tracker import VehicleTracker
from companion.core import guidance as gd
from companion.core.estimation import make_estimator
from companion.core.geometry import GeodeticOrigin
from companion.core.types import Detection, GuidanceCommand, TargetEstimate, VehicleState
from companion.service.airspeed_hold import AirspeedHold, AirspeedHoldGains
from companion.service.clock import Clock
from companion.service.logs import log_event
from companion.service.recorder import FlightRecorder
from companion.service.settings import Settings
from companion.service.supervisor import (
    STATE_CODES,
    Action,
    Decision,
    Inputs,
    SafetySupervisor,
    State,
    SupervisorConfig,
)
from companion.service.swarm import SwarmLink
from companion.service.track_init import velocity_prior
from tracking_dialect import mavlink

LOG = logging.getLogger("companion.service")

OWN_FIX_TIMEOUT_S = 1.0  # an own position older than this is not flown on
HOUSEKEEPING_PERIOD_S = 2.0  # re-ask for what has not arrived (home, params, rates)

Wind = tuple[float, float]
GuidanceLaw = Callable[[gd.OwnKinematics, gd.TargetKinematics, Wind], float]
"""Own and target kinematics and the wind (north, east m/s) -> lateral acceleration
(m/s^2, + right)."""


def make_guidance_law(settings: Settings) -> GuidanceLaw:
    """The configured standoff law as a function of (own, target, wind)."""
    t = settings.tracking
    direction: gd.OrbitDirection = "ccw" if t.direction == "ccw" else "cw"
    if t.guidance == "iclgl":
        # Default "symmetric": the paper's inside branch pulls back with a time constant
        # of ~eps k R / V (80 s at R = 200 m, V = 25 m/s), so estimate noise that puts the
        # UAV inside is rectified into an inward bias (README, "The onboard service").
        inside: Literal["paper", "symmetric"] = ("paper" if t.iclgl_inside == "paper"
                                                 else "symmetric")
        ig = gd.IclglGains(radius_m=t.standoff_radius_m, eps=t.iclgl_eps, k=t.iclgl_k,
                           direction=direction, turn_feedforward=t.turn_feedforward,
                           inside=inside)
        return lambda own, tgt, wind: gd.iclgl(own, tgt, wind, ig).lateral_accel_m_s2
    if t.guidance == "lvfg":
        lg = gd.LvfgGains(radius_m=t.standoff_radius_m, direction=direction)
        return lambda own, tgt, wind: gd.lvfg(own, tgt, wind, lg).lateral_accel_m_s2
    l1g = gd.L1LoiterGains(radius_m=t.standoff_radius_m, direction=direction)
    last_nu = [0.0]

    def l1(own: gd.OwnKinematics, tgt: gd.TargetKinematics, wind: Wind) -> float:
        out = gd.l1_loiter(own, tgt, wind, l1g, last_nu[0])
        last_nu[0] = out.nu_rad
        return out.lateral_accel_m_s2

    return l1


@dataclass(slots=True)
class ServiceStats:
    ticks: int = 0
    commands_sent: int = 0
    detections_used: int = 0
    detections_rejected: dict[str, int] = field(default_factory=dict)
    tracks_started: int = 0
    non_finite: int = 0
    mode_requests: int = 0
    repositions: int = 0
    last_command_t_s: float = -math.inf


class TrackingService:
    """One vehicle's onboard tracking service (see the module docstring)."""

    def __init__(self, settings: Settings, clock: Clock,
                 recorder: FlightRecorder | None = None,
                 send: Callable[[Any], bool] | None = None,
                 guidance_law: GuidanceLaw | None = None,
                 estimator: Any | None = None) -> None:
        self.settings = settings
        self.clock = clock
        self.recorder = recorder
        self._send_fn = send
        v, t = settings.vehicle, settings.tracking
        self.personality: Personality = "px4" if v.personality == "px4" else "ardupilot"
        origin = None
        if settings.origin.source == "fixed":
            origin = GeodeticOrigin(math.radians(settings.origin.lat_deg),
                                    math.radians(settings.origin.lon_deg), settings.origin.alt_m)
        self.tracker = VehicleTracker(v.sysid, self.personality, origin, v.heartbeat_timeout_s,
                                      wind_time_constant_s=t.wind_time_constant_s)
        self.decoder = DetectionDecoder(v.sysid, self.tracker.position_at, v.sensor_compid,
                                        t.detection_max_age_s)
        self.sender = CommandSender(self.personality, v.sysid, 1,
                                    "body_rate" if settings.command.mode == "body_rate"
                                    else "attitude")
        e = settings.engage
        self.supervisor = SafetySupervisor(SupervisorConfig(
            personality=self.personality, auto_engage=e.auto_engage,
            reposition_on_entry=e.reposition_on_entry,
            set_airspeed=settings.command.airspeed_m_s > 0.0, coast_time_s=t.coast_time_s,
            lost_time_s=t.lost_time_s, prestream_s=e.prestream_s, retry_s=e.retry_s,
            max_attempts=e.max_attempts))
        self.estimator = estimator if estimator is not None else make_estimator(t.estimator)
        self.law = guidance_law if guidance_law is not None else make_guidance_law(settings)
        self.filter_state: Any | None = None
        # PX4 OFFBOARD takes thrust from the set-point and ignores DO_CHANGE_SPEED: an
        # airspeed to fly (swarm speed law, command.airspeed_m_s) is held through thrust
        # here. Trim from FW_THR_TRIM once read (thrust()).
        self.airspeed_hold: AirspeedHold | None = None
        self._hold_trim = math.nan
        self.posterior: TargetEstimate | None = None  # estimate at the last update
        self._limits_cache: gd.CommandLimits | None = None
        self._init_buffer: list[Detection] = []
        self.last_detection_t_s = -math.inf
        self.stats = ServiceStats()
        self.t_start_s = clock.now_s()
        self.period_s = 1.0 / t.rate_hz
        self.next_tick_t_s = self.t_start_s
        self.last_tick_t_s = -math.inf
        self.prev_bank_rad = math.nan  # last bank sent; NaN after a tick without a command
        self.last_decision: Decision | None = None
        self.last_estimate: TargetEstimate | None = None
        self.link: MavlinkLink | None = None
        self.link_stats: LinkStats | None = None
        self._non_finite_logged = 0
        self.on_tick: Callable[[float, dict[str, Any]], None] | None = None
        self._in_batch = False
        self._pending_event = False
        # The swarm (settings [swarm]): peers' phases into the coordination law,
        # peers' estimates fused for guidance, own state out, MQTT detections in.
        self.swarm: SwarmLink | None = None
        if settings.swarm.enabled:
            self.swarm = SwarmLink(settings, clock.now_s, lambda: self.tracker.origin,
                                   self.tracker.position_at, self.use_detection)

    # -- plumbing --------------------------------------------------------
    def time_boot_ms(self, t_s: float) -> int:
        return int(max(t_s - self.t_start_s, 0.0) * 1000.0)

    def send(self, msg: Any) -> bool:
        if self._send_fn is None:
            return False
        return self._send_fn(msg)

    def on_raw(self, frame: bytes) -> None:
        if self.recorder is not None:
            self.recorder.frame(frame, self.clock.now_s())

    def on_message(self, msg: Any) -> None:
        """Link callback: stamp on the service clock, then handle."""
        self.handle_message(msg, self.clock.now_s())

    # -- input -----------------------------------------------------------
    def handle_message(self, msg: Any, t_s: float) -> None:
        if self.decoder.is_detection(msg):
            result = self.decoder.decode(msg, t_s)
            if isinstance(result, Rejected):
                self._count_rejection(result.reason)
                self._record_detection(t_s, None, result.reason)
                return
            if self._use_detection(result) and self.settings.tracking.tick_on_events:
                self._event(t_s)
            return
        before = len(self.tracker.fixes)
        was_fix_t = self.tracker.fixes[-1].t_s if before else None
        mode_changed = self.tracker.handle(msg, t_s)
        if mode_changed:
            log_event(LOG, "mode", t_s=round(t_s, 3), mode=self.tracker.mode,
                      external_control=self.tracker.in_external_control)
            if not self.tracker.in_external_control:
                # Stop at once, not at the next tick: the supervisor sees the mode now.
                self._event(t_s)
                return
        new_fix = bool(self.tracker.fixes) and self.tracker.fixes[-1].t_s != was_fix_t
        if new_fix and self.settings.tracking.tick_on_events:
            self._event(t_s)

    def _event(self, t_s: float) -> None:
        """Something worth acting on at once: tick now, or after the batch being read.

        The link hands over everything it has read in one go (a batch) before the
        tick: a fix read just before a heartbeat showing LOITER must not produce a
        command the heartbeat would have stopped.
        """
        if self._in_batch:
            self._pending_event = True
        else:
            self.tick(t_s)

    def on_batch_start(self) -> None:
        self._in_batch = True

    def on_batch_end(self) -> None:
        self._in_batch = False
        if self._pending_event:
            self._pending_event = False
            self.tick(self.clock.now_s())

    def use_detection(self, det: Detection, t_s: float) -> None:
        """A detection from a second source (the swarm's perception topic), service clock."""
        if self._use_detection(det) and self.settings.tracking.tick_on_events:
            self._event(t_s)

    def _count_rejection(self, reason: str) -> None:
        r = self.stats.detections_rejected
        r[reason] = r.get(reason, 0) + 1

    def _use_detection(self, det: Detection) -> bool:
        t = self.settings.tracking
        fs = self.filter_state
        if fs is None or det.t_s - self.last_detection_t_s > t.lost_time_s:
            return self._initiate(det)
        return self._update(fs, det)

    def _initiate(self, det: Detection) -> bool:
        """Collect ``init_window_s`` of detections, then start the filter (track_init)."""
        t = self.settings.tracking
        buf = self._init_buffer
        if buf and det.t_s - buf[-1].t_s > t.coast_time_s:
            buf.clear()  # a gap: the window must be one continuous look
        buf.append(det)
        self._record_detection(det.t_s, det, "initiating")
        if det.t_s - buf[0].t_s < t.init_window_s or len(buf) < 3:
            return False
        prior = velocity_prior(buf)
        kwargs: dict[str, float] = {}
        if prior is not None:
            kwargs = {"speed_m_s": prior.speed_m_s, "heading_rad": prior.heading_rad,
                      "speed_sigma_m_s": prior.speed_sigma_m_s,
                      "heading_sigma_rad": prior.heading_sigma_rad}
        window, self._init_buffer = list(buf), []
        try:
            self._set_filter_state(self.estimator.initialise(window[0], **kwargs))
        except ValueError as exc:
            self._count_rejection("initialise")
            log_event(LOG, "track_init_failed", logging.WARNING, reason=str(exc))
            return False
        self.last_detection_t_s = window[0].t_s
        self.stats.tracks_started += 1
        self.stats.detections_used += 1
        for d in window[1:]:
            self._update(self.filter_state, d)
        log_event(LOG, "track_started", t_s=round(det.t_s, 3), range_m=round(det.range_m, 1),
                  window=len(window), speed_prior_m_s=round(kwargs.get("speed_m_s", 0.0), 2),
                  heading_prior_rad=round(kwargs.get("heading_rad", 0.0), 3))
        return True

    def _update(self, fs: Any, det: Detection) -> bool:
        if det.t_s < fs.t_s:
            self._count_rejection("older_than_estimate")
            return False
        try:
            result = self.estimator.update(self.estimator.predict(fs, det.t_s), det)
        except (ValueError, np.linalg.LinAlgError) as exc:
            self._count_rejection("estimator_error")
            log_event(LOG, "estimator_error", logging.WARNING, reason=str(exc))
            return False
        if not result.accepted:
            reason = result.rejection.reason.value if result.rejection else "rejected"
            self._count_rejection(reason)
            self._record_detection(det.t_s, det, reason, result.nis)
            return False
        self._set_filter_state(result.state)
        self.last_detection_t_s = det.t_s
        self.stats.detections_used += 1
        self._record_detection(det.t_s, det, "accepted", result.nis)
        return True

    def _record_detection(self, t_s: float, det: Detection | None, outcome: str,
                          nis: float = math.nan) -> None:
        if self.recorder is None:
            return
        rec: dict[str, Any] = {"kind": "detection", "t_s": t_s, "outcome": outcome, "nis": nis}
        if det is not None:
            rec.update(range_m=det.range_m, bearing_rad=det.bearing_rad,
                       observer_ne_m=[det.observer_north_m, det.observer_east_m])
        self.recorder.record(rec)

    # -- the tick --------------------------------------------------------
    def current_estimate(self, t_s: float) -> TargetEstimate | None:
        """The last posterior moved to ``t_s`` along the filter's own constant-turn model.

        That is the filter's predicted mean without the cost of predicting its
        covariance every tick (the covariance reported is the posterior's); the
        offline evaluation feeds guidance the same way.
        """
        post = self.posterior
        return None if post is None else gd.extrapolate_estimate(post, t_s)

    def _set_filter_state(self, state: Any | None) -> None:
        self.filter_state = state
        self.posterior = None
        if state is not None:
            try:
                self.posterior = self.estimator.estimate(state)
            except (ValueError, np.linalg.LinAlgError):
                self.posterior = None

    def thrust(self) -> float:
        """PX4 thrust: the configured one, else the autopilot's trim throttle (0.6 unread)."""
        if self.settings.command.thrust >= 0.0:
            return self.settings.command.thrust
        trim = self.tracker.params.get("FW_THR_TRIM")
        return trim if trim is not None and 0.0 <= trim <= 1.0 else self.sender.thrust

    def _thrust_now(self, t_s: float, vs: VehicleState, cmd: GuidanceCommand) -> float:
        """PX4 thrust: the airspeed hold's when there is an airspeed to fly and thrust is
        left to the companion (command.thrust = -1), else ``thrust()``."""
        trim = self.thrust()
        c = self.settings.command
        if (self.personality != "px4" or c.thrust >= 0.0 or cmd.airspeed_m_s is None
                or not math.isfinite(cmd.airspeed_m_s)):
            return trim
        if self.airspeed_hold is None or trim != self._hold_trim:
            lo, hi = c.thrust_min, c.thrust_max
            self.airspeed_hold = AirspeedHold(AirspeedHoldGains(
                trim_thrust=min(max(trim, lo), hi), kp_per_m_s=c.thrust_kp_per_m_s,
                ki_per_m=c.thrust_ki_per_m, thrust_min=lo, thrust_max=hi,
                rate_limit_1_s=c.thrust_rate_limit_1_s))
            self._hold_trim = trim
        return self.airspeed_hold.update(t_s, cmd.airspeed_m_s, vs.airspeed_m_s)

    def bank_limit_rad(self) -> float:
        own = math.radians(self.settings.limits.bank_limit_deg)
        autopilot = self.tracker.roll_limit_rad()
        return min(own, autopilot) if autopilot is not None else own

    def _limits(self) -> gd.CommandLimits:
        """Command limits, rebuilt only when the autopilot's roll limit changes."""
        bank = min(self.bank_limit_rad(), math.radians(80.0))
        if self._limits_cache is None or self._limits_cache.bank_limit_rad != bank:
            self._limits_cache = gd.CommandLimits(
                bank_limit_rad=bank,
                bank_rate_limit_rad_s=math.radians(self.settings.limits.bank_rate_limit_deg_s))
        return self._limits_cache

    def wind_ne_m_s(self, t_s: float) -> Wind:
        """The wind handed to the laws: the tracker's estimate, or calm when it is off.

        ICLGL uses it only without a heading (ATTITUDE yaw); LVFG and L1 fly the
        air-relative geometry on it.
        """
        if not self.settings.tracking.wind_estimate:
            return (0.0, 0.0)
        w = self.tracker.wind(t_s)
        return (w.north_m_s, w.east_m_s)

    def _command(self, t_s: float, vs: VehicleState, est: TargetEstimate
                 ) -> tuple[GuidanceCommand | None, float]:
        try:
            own = gd.own_from_vehicle_state(vs)
            if self.swarm is not None:  # a coordination law flies speed: ICLGL takes it out
                own = replace(own, airspeed_rate_m_s2=self.swarm.airspeed_rate_m_s2(vs))
            wind = self.wind_ne_m_s(t_s)
            accel = self.law(own, gd.target_from_estimate(est), wind)
        except (ValueError, ZeroDivisionError, OverflowError):
            return None, math.nan
        if not math.isfinite(accel):
            return None, accel
        limits = self._limits()
        prev = self.prev_bank_rad if math.isfinite(self.prev_bank_rad) else vs.roll_rad
        dt = t_s - self.last_tick_t_s if math.isfinite(self.last_tick_t_s) else self.period_s
        airspeed = self.settings.command.airspeed_m_s or None
        if self.swarm is not None:
            lim = limits.lateral_accel_limit_m_s2
            co = self.swarm.coordinate(t_s, vs, est, lim, accel, wind)
            accel = (1.0 - co.avoid_weight) * min(max(accel + co.extra_accel_m_s2, -lim), lim) \
                + co.avoid_accel_m_s2
            if co.airspeed_m_s is not None:
                airspeed = co.airspeed_m_s
        cmd = gd.make_command(t_s, accel, vs.airspeed_m_s, limits, prev, dt, airspeed)
        return (cmd if cmd.is_finite() else None), accel

    def tick(self, t_s: float) -> Decision:
        """One pass of the loop at service time ``t_s``."""
        self.stats.ticks += 1
        vs = self.tracker.state(t_s)
        est = self.current_estimate(t_s)
        self.last_estimate = est
        own_fresh = vs is not None and self.tracker.fix_age_s(t_s) <= OWN_FIX_TIMEOUT_S
        own_finite = vs is None or vs.is_finite()
        est_finite = est is None or est.is_finite()
        cmd: GuidanceCommand | None = None
        accel = math.nan
        guide = est  # the swarm's fused estimate when enabled; ``est`` stays own-only
        if self.swarm is not None and est is not None and est_finite:
            post_t = self.posterior.t_s if self.posterior is not None else math.nan
            guide = self.swarm.guidance_estimate(t_s, est, post_t)
        if vs is not None and own_finite and own_fresh and guide is not None and est_finite:
            cmd, accel = self._command(t_s, vs, guide)
        computable = vs is not None and own_fresh and est is not None
        finite = own_finite and est_finite and (cmd is not None or not computable)
        age = t_s - self.last_detection_t_s
        decision = self.supervisor.step(Inputs(
            t_s=t_s, link_alive=self.tracker.link_alive(t_s),
            in_control_mode=self.tracker.in_external_control,
            has_estimate=est is not None, estimate_age_s=age,
            inputs_finite=finite, mode=self.tracker.mode, own_fresh=own_fresh))
        if not finite:
            self.stats.non_finite += 1
            if self._non_finite_logged < 10:
                self._non_finite_logged += 1
                log_event(LOG, "non_finite", logging.WARNING, t_s=round(t_s, 3),
                          own_finite=own_finite, estimate_finite=est_finite, accel=accel)
        if self.last_decision is None or decision.state != self.last_decision.state:
            log_event(LOG, "supervisor", t_s=round(t_s, 3), state=decision.state.value,
                      reason=decision.reason, mode=self.tracker.mode)
        self._actions(t_s, decision, vs, est)
        sent = False
        if decision.send and cmd is not None and vs is not None:
            msg = self.sender.attitude_target(self.time_boot_ms(t_s), cmd.bank_rad,
                                              cmd.turn_rate_rad_s, vs.heading_rad, vs.roll_rad,
                                              self._thrust_now(t_s, vs, cmd))
            sent = self.send(msg)
        if not sent and self.airspeed_hold is not None:
            self.airspeed_hold.reset()
        if sent and cmd is not None:
            self.stats.commands_sent += 1
            self.stats.last_command_t_s = t_s
            self.prev_bank_rad = cmd.bank_rad
        else:
            self.prev_bank_rad = math.nan
        if self.swarm is not None:
            self._swarm_after_tick(t_s, vs, guide, cmd, sent)
        self.last_decision = decision
        self.last_tick_t_s = t_s
        self.next_tick_t_s = t_s + self.period_s
        self._record_tick(t_s, decision, vs, est, cmd, accel, sent)
        return decision

    def _swarm_after_tick(self, t_s: float, vs: VehicleState | None,
                          guide: TargetEstimate | None, cmd: GuidanceCommand | None,
                          sent: bool) -> None:
        swarm = self.swarm
        assert swarm is not None
        co = swarm.last_output
        if sent and cmd is not None and co is not None and co.airspeed_m_s is not None:
            # On PX4 the thrust loop flies it (airspeed_due still paces the model of
            # the airspeed's rate that ICLGL takes out).
            if swarm.airspeed_due(t_s, cmd.airspeed_m_s) and self.personality != "px4":
                self.send(self.sender.change_airspeed(co.airspeed_m_s))
        elif not sent:
            swarm.forget_airspeed()
        swarm.after_tick(t_s, vs, guide, self.posterior, tracking=sent)

    def _actions(self, t_s: float, decision: Decision, vs: VehicleState | None,
                 est: TargetEstimate | None) -> None:
        for action in decision.actions:
            if action is Action.REQUEST_MODE:
                self.stats.mode_requests += 1
                self.send(self.sender.set_external_control_mode())
                log_event(LOG, "request_mode", t_s=round(t_s, 3),
                          mode="GUIDED" if self.personality == "ardupilot" else "OFFBOARD")
            elif action in (Action.REPOSITION_ENTRY, Action.REPOSITION_LOST):
                # Lost: the last estimate itself, not a prediction gone stale.
                where = self.posterior if action is Action.REPOSITION_LOST else est
                self._reposition(t_s, where, vs, action.value)
            elif action is Action.SET_AIRSPEED:
                self.send(self.sender.change_airspeed(self.settings.command.airspeed_m_s))
            elif action is Action.REINITIALISE:
                self._set_filter_state(None)
                self._init_buffer = []
                log_event(LOG, "track_lost", logging.WARNING, t_s=round(t_s, 3),
                          age_s=round(t_s - self.last_detection_t_s, 2))

    def _reposition(self, t_s: float, where: TargetEstimate | None, vs: VehicleState | None,
                    why: str) -> None:
        origin = self.tracker.origin
        if where is None or origin is None or not where.is_finite():
            return
        alt_m = vs.alt_m if vs is not None and math.isfinite(vs.alt_m) else 100.0
        lat, lon, alt = origin.to_geodetic(where.north_m, where.east_m, -alt_m)
        radius = self.settings.engage.loiter_radius_m or self.settings.tracking.standoff_radius_m
        self.send(self.sender.reposition(lat, lon, alt, radius,
                                         clockwise=self.settings.tracking.direction == "cw"))
        self.stats.repositions += 1
        log_event(LOG, "reposition", t_s=round(t_s, 3), why=why,
                  north_m=round(where.north_m, 1), east_m=round(where.east_m, 1),
                  radius_m=radius)

    def _record_tick(self, t_s: float, decision: Decision, vs: VehicleState | None,
                     est: TargetEstimate | None, cmd: GuidanceCommand | None, accel: float,
                     sent: bool) -> None:
        if self.recorder is None and self.on_tick is None:
            return
        rec: dict[str, Any] = {"kind": "tick", "t_s": t_s, "state": decision.state.value,
                               "reason": decision.reason, "sent": sent,
                               "mode": self.tracker.mode,
                               "det_age_s": t_s - self.last_detection_t_s}
        if vs is not None:
            rec["own"] = {"north_m": vs.north_m, "east_m": vs.east_m, "alt_m": vs.alt_m,
                          "course_rad": vs.course_rad, "groundspeed_m_s": vs.groundspeed_m_s,
                          "roll_rad": vs.roll_rad}
        if est is not None:
            cov = np.asarray(est.covariance)
            rec["est"] = {"north_m": est.north_m, "east_m": est.east_m,
                          "heading_rad": est.heading_rad, "speed_m_s": est.speed_m_s,
                          "turn_rate_rad_s": est.turn_rate_rad_s,
                          "sigma_pos_m": math.sqrt(max(float(cov[0, 0] + cov[1, 1]), 0.0))}
            if vs is not None:
                r = math.hypot(vs.north_m - est.north_m, vs.east_m - est.east_m)
                rec["range_m"] = r
                rec["radial_error_m"] = r - self.settings.tracking.standoff_radius_m
        if self.swarm is not None and self.swarm.last_fused is not None:
            f = self.swarm.last_fused
            rec["fused_est"] = {"north_m": f.north_m, "east_m": f.east_m,
                                "heading_rad": f.heading_rad, "speed_m_s": f.speed_m_s}
        if self.settings.tracking.wind_estimate:
            w = self.tracker.wind(t_s)
            rec["wind"] = {"north_m_s": w.north_m_s, "east_m_s": w.east_m_s,
                           "source": w.source}
        rec["accel_m_s2"] = accel
        if cmd is not None:
            rec["bank_cmd_rad"] = cmd.bank_rad
            rec["turn_rate_cmd_rad_s"] = cmd.turn_rate_rad_s
        rec["bank_limit_rad"] = self.bank_limit_rad()
        if self.recorder is not None:
            self.recorder.now_s = t_s
            self.recorder.record(rec)
        if self.on_tick is not None:
            self.on_tick(t_s, rec)

    # -- periodic work ---------------------------------------------------
    def heartbeat(self) -> None:
        self.send(self.sender.heartbeat())

    def housekeeping(self, t_s: float) -> None:
        """Ask again for what has not arrived: message rates, home, the roll limit."""
        if not self.tracker.link_alive(t_s):
            return
        v = self.settings.vehicle
        if self.tracker.fix_age_s(t_s) > OWN_FIX_TIMEOUT_S or not math.isfinite(
                self.tracker.roll_rad):
            for msg_id, rate in ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                  v.telemetry_rate_hz),
                                 (mavlink.MAVLINK_MSG_ID_ATTITUDE, v.telemetry_rate_hz),
                                 (mavlink.MAVLINK_MSG_ID_VFR_HUD, 2.0)):
                self.send(self.sender.set_message_interval(msg_id, rate))
        if self.tracker.origin is None:
            self.send(self.sender.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION))
        if self.tracker.roll_limit_rad() is None:
            for m in self.sender.request_roll_limit():
                self.send(m)
        if (self.personality == "px4" and self.settings.command.thrust < 0.0
                and "FW_THR_TRIM" not in self.tracker.params):
            for m in self.sender.request_params(["FW_THR_TRIM"]):
                self.send(m)

    def status(self, t_s: float) -> None:
        """NAMED_VALUE_FLOAT for the ground station: radial error, estimate quality, state."""
        tb = self.time_boot_ms(t_s)
        est, vs = self.last_estimate, self.tracker.state(t_s)
        if est is not None and vs is not None:
            r = math.hypot(vs.north_m - est.north_m, vs.east_m - est.east_m)
            self.send(self.sender.named_value(
                tb, "radial_err", r - self.settings.tracking.standoff_radius_m))
            cov = np.asarray(est.covariance)
            self.send(self.sender.named_value(
                tb, "est_sigma", math.sqrt(max(float(cov[0, 0] + cov[1, 1]), 0.0))))
        state = self.supervisor.state
        self.send(self.sender.named_value(tb, "trk_state", float(STATE_CODES[state])))

    async def run(self, duration_s: float | None = None,
                  stop: asyncio.Event | None = None) -> ServiceStats:
        """Own the link and run until ``stop`` is set or ``duration_s`` has passed."""
        v = self.settings.vehicle
        async with MavlinkLink(v.connection, v.sysid, v.compid, self.on_message,
                               self.on_raw, on_batch_start=self.on_batch_start,
                               on_batch_end=self.on_batch_end,
                               signing_key=signing_key_from_passphrase(v.signing_passphrase)
                               if v.signing_passphrase else None,
                               signing_link_id=v.signing_link_id) as link:
            self.link = link
            self.link_stats = link.stats
            self._send_fn = link.send
            swarm_task = asyncio.create_task(self.swarm.run()) if self.swarm else None
            try:
                await self.serve(duration_s, stop)
            finally:
                if swarm_task is not None:
                    await stop_tasks([swarm_task], what="swarm")
        self.link = None
        return self.stats

    async def serve(self, duration_s: float | None = None,
                    stop: asyncio.Event | None = None) -> None:
        """The periodic loop on an already-open link (``send`` must be set)."""
        clock = self.clock
        t0 = clock.now_s()
        end = t0 + duration_s if duration_s is not None else math.inf
        hb_period = 1.0 / self.settings.vehicle.heartbeat_rate_hz
        status_rate = self.settings.status.rate_hz
        next_hb = next_house = next_status = t0
        self.next_tick_t_s = t0
        log_event(LOG, "service_start", personality=self.personality,
                  connection=self.settings.vehicle.connection, rate_hz=1.0 / self.period_s,
                  estimator=self.settings.tracking.estimator,
                  guidance=self.settings.tracking.guidance)
        while not (stop is not None and stop.is_set()):
            now = clock.now_s()
            if now >= end:
                break
            if self.link is not None and self.link.lost:
                log_event(LOG, "link_lost", logging.WARNING,
                          connection=self.settings.vehicle.connection)
                break
            if now >= next_hb:
                self.heartbeat()
                next_hb = max(next_hb + hb_period, now)
            if now >= next_house:
                self.housekeeping(now)
                next_house = now + HOUSEKEEPING_PERIOD_S
            if status_rate > 0.0 and now >= next_status:
                self.status(now)
                next_status = max(next_status + 1.0 / status_rate, now)
            if now >= self.next_tick_t_s and self.link is not None:
                # Read what has arrived before deciding (a heartbeat may stop us).
                self.link.poll()
            if now >= self.next_tick_t_s:
                self.tick(now)
            wake = min(self.next_tick_t_s, next_hb, next_house, end,
                       next_status if status_rate > 0.0 else math.inf)
            await clock.sleep(max(wake - clock.now_s(), 0.0))
        if self.recorder is not None:
            self.recorder.flush()
        log_event(LOG, "service_stop", commands_sent=self.stats.commands_sent,
                  detections_used=self.stats.detections_used, ticks=self.stats.ticks)


__all__ = ["GuidanceLaw", "ServiceStats", "State", "TrackingService", "Wind", "make_guidance_law"]
