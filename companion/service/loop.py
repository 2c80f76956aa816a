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
(predicted to their own time first), unless they imply an impossible target
speed. Mode changes beyond the flapping bound are refused as pilot intent and
not logged one by one; the pilot's override is kept in ``override_store`` so
it survives a restart. Every refusal, the service's and the MAVLink adapter's
(their ``refused`` counters), is counted by reason into the health windows,
the flight record and the ``service_stop`` line (docs/mavlink.md, "The safety
supervisor").

``TrackingService`` is sans-io at its core: ``handle_message(msg, t_s)`` and
``tick(t_s)`` take time as an argument and hand messages to ``send``; ``run()``
is the asyncio shell that owns the link, the clock and the periodic work.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from companion.adapters.aio import stop_tasks
from companion.adapters.mavlink.commands import CommandSender
from companion.adapters.mavlink.connection import (
    LinkStats,
    MavlinkLink,
    signing_key_from_passphrase,
)
from companion.adapters.mavlink.detections import DetectionDecoder, Rejected
from companion.adapters.mavlink.modes import Personality, external_control_mode_name
from companion.adapters.mavlink.sensors import CameraDecoder, CooperativeDecoder, GeoDecoder
from companion.adapters.mavlink.tracker import Plausibility, VehicleTracker
from companion.core.estimation import EstimatorConfig, make_estimator
from companion.core.estimation.config import sensor_error_config
from companion.core.geometry import GeodeticOrigin
from companion.core.step import GuidanceLaw
from companion.core.types import (
    Detection,
    GuidanceCommand,
    Measurement,
    TargetEstimate,
    VehicleState,
)
from companion.service.clock import Clock
from companion.service.engage_state import OverrideStore
from companion.service.health import HealthCounters, HealthLimits, HealthWarning, InputHealth
from companion.service.logs import log_event
from companion.service.operator import REPEAT_S, OperatorFeedback
from companion.service.plausibility import ModeWatch
from companion.service.recorder import FlightRecorder
from companion.service.settings import Settings, signing_passphrase
from companion.service.shaper import CommandShaper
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
from companion.service.ticks import detection_record, tick_record
from companion.service.track import Track, TrackStats
from tracking_dialect import mavlink

LOG = logging.getLogger("companion.service")
# A bank-limited orbit is told to the pilot once it has lasted this long, s.
BANK_LIMITED_WARN_S = 2.0

OWN_FIX_TIMEOUT_S = 1.0  # an own position older than this is not flown on
HOUSEKEEPING_PERIOD_S = 2.0  # re-ask for what has not arrived (home, params, rates)

@dataclass(slots=True)
class ServiceStats:
    ticks: int = 0
    commands_sent: int = 0
    track: TrackStats = field(default_factory=TrackStats)
    non_finite: int = 0
    mode_requests: int = 0
    repositions: int = 0
    roi_commands: int = 0  # DO_SET_ROI_LOCATION sent (the camera pointed at the estimate)
    bank_limited_ticks: int = 0  # commands whose circle needed more than the bank allows
    last_command_t_s: float = -math.inf
    health: HealthCounters = field(default_factory=HealthCounters)

    @property
    def detections_used(self) -> int:
        return self.track.used

    @property
    def detections_rejected(self) -> dict[str, int]:
        return self.track.rejected


class TrackingService:
    """One vehicle's onboard tracking service (see the module docstring)."""

    def __init__(self, settings: Settings, clock: Clock,
                 recorder: FlightRecorder | None = None,
                 send: Callable[[Any], bool] | None = None,
                 guidance_law: GuidanceLaw | None = None,
                 estimator: Any | None = None,
                 override_store: OverrideStore | None = None) -> None:
        self.settings = settings
        self.clock = clock
        self.recorder = recorder
        self._send_fn = send
        v, t = settings.vehicle, settings.tracking
        self.personality: Personality = v.personality
        origin = None
        if settings.origin.source == "fixed":
            origin = GeodeticOrigin(math.radians(settings.origin.lat_deg),
                                    math.radians(settings.origin.lon_deg), settings.origin.alt_m)
        self.tracker = VehicleTracker(v.sysid, self.personality, origin, v.heartbeat_timeout_s,
                                      wind_time_constant_s=t.wind_time_constant_s,
                                      plausibility=Plausibility(
                                          max_ground_speed_m_s=v.max_ground_speed_m_s))
        self.decoder = DetectionDecoder(v.sysid, self.tracker.position_at, v.sensor_compid,
                                        t.detection_max_age_s)
        self.sender = CommandSender(self.personality, v.sysid, 1, settings.command.mode)
        self.sensor_decoder = sensor_decoder(settings, self.tracker)
        e = settings.engage
        self.override_store = override_store or OverrideStore(None)
        restored = self.override_store.load()
        self.supervisor = SafetySupervisor(SupervisorConfig(
            personality=self.personality, auto_engage=e.auto_engage,
            reposition_on_entry=e.reposition_on_entry,
            set_airspeed=settings.command.airspeed_m_s > 0.0, coast_time_s=t.coast_time_s,
            lost_time_s=t.lost_time_s, prestream_s=e.prestream_s, retry_s=e.retry_s,
            max_attempts=e.max_attempts, handback_s=e.handback_s),
            pilot_left=restored.override)
        self._override_kept = restored.override
        self._roi_next_t_s = -math.inf
        self._roi_set = False
        if restored.override:
            log_event(LOG, "override_restored", logging.WARNING,
                      path=str(self.override_store.path), mode=restored.mode,
                      problem=restored.problem or "none")
        self.modes = ModeWatch(e.mode_flap_max, e.mode_flap_window_s)
        self._flapping_logged_t_s = -math.inf
        self._closed_links_refused: Counter[str] = Counter()
        self.track = Track(t, estimator if estimator is not None
                           else make_estimator(t.estimator, estimator_config(settings)),
                           self._record_detection)
        self.t_start_s = clock.now_s()
        st = settings.status
        self.health = InputHealth(HealthLimits(st.late_detection_s, st.tick_late_s,
                                               st.warn_fraction, st.warn_window_s),
                                  self.t_start_s)
        self.stats = ServiceStats(track=self.track.stats, health=self.health.counters)
        # The last few warnings, with their service time, for the live view.
        self.recent_warnings: deque[tuple[float, HealthWarning]] = deque(maxlen=8)
        self.period_s = 1.0 / t.rate_hz
        self.next_tick_t_s = self.t_start_s
        self.last_decision: Decision | None = None
        self.last_estimate: TargetEstimate | None = None
        self.link: MavlinkLink | None = None
        self.link_stats: LinkStats | None = None
        self._non_finite_logged = 0
        self.on_tick: Callable[[float, dict[str, Any]], None] | None = None
        self.on_alive: Callable[[float], None] | None = None  # each turn of the loop
        self._in_batch = False
        self._pending_event = False
        # The swarm (settings [swarm]): peers' phases into the coordination law,
        # peers' estimates fused for guidance, own state out, MQTT detections in.
        self.swarm: SwarmLink | None = None
        if settings.swarm.enabled:
            self.swarm = SwarmLink(settings, clock.now_s, lambda: self.tracker.origin,
                                   self.tracker.position_at, self.use_detection)
        self.operator = OperatorFeedback(self.personality, t.standoff_radius_m, self.send)
        self._bank_limited_since_s = math.nan  # when the present bank-limited stretch began
        self._bank_limited_told_s = -math.inf
        self.shaper = CommandShaper(settings, self.tracker, self.period_s, self.sender.thrust,
                                    self.swarm, guidance_law)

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
            # TARGET_RELATIVE while another sensor kind is configured: counted, not used
            # (a sensor set up wrong shows in the health warnings instead of vanishing).
            self._take(self.decoder.decode(msg, t_s) if self.settings.sensor.kind
                       == "range_bearing" else Rejected("other_sensor_kind"), t_s)
            return
        if self.sensor_decoder is not None and self._sensor_message(msg, t_s):
            return
        before = len(self.tracker.fixes)
        was_fix_t = self.tracker.fixes[-1].t_s if before else None
        mode_changed = self.tracker.handle(msg, t_s)
        if mode_changed:
            self._mode_changed(t_s)
            if not self.tracker.in_external_control:
                # Stop at once, not at the next tick: the supervisor sees the mode now.
                self._event(t_s)
                return
        new_fix = bool(self.tracker.fixes) and self.tracker.fixes[-1].t_s != was_fix_t
        if new_fix and self.settings.tracking.tick_on_events:
            self._event(t_s)

    def _sensor_message(self, msg: Any, t_s: float) -> bool:
        """A camera's, a geolocating camera's or a cooperative target's message: True if
        it was one (taken, or refused with its reason)."""
        dec = self.sensor_decoder
        if isinstance(dec, CameraDecoder):
            if dec.observe(msg, t_s):
                return True
            if not dec.is_image_point(msg):
                return False
        elif dec is None or not dec.is_fix(msg):
            return False
        self._take(dec.decode(msg, t_s), t_s)
        return True

    def _take(self, result: Measurement | Rejected, t_s: float) -> None:
        """A decoded measurement into the track, or its refusal counted."""
        if isinstance(result, Rejected):
            if result.reason != "no_own_position" or self.tracker.fixes:
                self.health.refused(result.reason)  # not before the first own fix
            self.track.reject(result.reason, t_s)
            return
        self.health.arrived(t_s - result.t_s)
        if self.track.use(result) and self.settings.tracking.tick_on_events:
            self._event(t_s)

    def _mode_changed(self, t_s: float) -> None:
        """Log a mode change, or, when flapping, one warning per flapping window."""
        if self.modes.changed(t_s):
            log_event(LOG, "mode", t_s=round(t_s, 3), mode=self.tracker.mode,
                      external_control=self.tracker.in_external_control)
        elif t_s - self._flapping_logged_t_s >= self.modes.window_s:
            self._flapping_logged_t_s = t_s
            log_event(LOG, "mode_flapping", logging.WARNING, t_s=round(t_s, 3),
                      mode=self.tracker.mode, refused=self.modes.refused["mode_flapping"],
                      max_changes=self.modes.max_changes, window_s=self.modes.window_s)

    def refusals(self) -> Counter[str]:
        """Every refusal so far by reason: the service's, the MAVLink adapter's and the
        swarm bus's (its reasons prefixed ``mqtt_``)."""
        total: Counter[str] = Counter()
        total.update(self.track.refused)
        if self.swarm is not None:
            total.update({f"mqtt_{r}": n for r, n in self.swarm.refused.items()})
        total.update(self.modes.refused)
        total.update(self.supervisor.refused)
        total.update(self._closed_links_refused)
        for source in (self.tracker, self.link):
            counts = getattr(source, "refused", None)
            if counts:
                total.update(counts)
        return total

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
        self.health.arrived(t_s - det.t_s)
        if self.track.use(det) and self.settings.tracking.tick_on_events:
            self._event(t_s)

    def _record_detection(self, t_s: float, det: Measurement | None, outcome: str,
                          nis: float) -> None:
        if self.recorder is not None:
            self.recorder.record(detection_record(t_s, det, outcome, nis))

    # -- the tick --------------------------------------------------------
    def tick(self, t_s: float) -> Decision:
        """One pass of the loop at service time ``t_s``: estimate, step, supervisor, send."""
        self.stats.ticks += 1
        # Past the periodic tick's due time (an event's tick or the periodic one): the
        # schedule ran that late; an event's tick before it is not on the schedule.
        overdue_s = t_s - self.next_tick_t_s
        self.health.ticked(t_s, overdue_s if overdue_s >= 0.0 else None)
        vs = self.tracker.state(t_s)
        est = self.track.estimate_at(t_s)
        self.last_estimate = est
        own_fresh = vs is not None and self.tracker.fix_age_s(t_s) <= OWN_FIX_TIMEOUT_S
        own_finite = vs is None or vs.is_finite()
        est_finite = est is None or est.is_finite()
        cmd: GuidanceCommand | None = None
        accel = math.nan
        guide = est  # the swarm's fused estimate when enabled; ``est`` stays own-only
        if self.swarm is not None and est is not None and est_finite:
            guide = self.swarm.guidance_estimate(t_s, est)
        if vs is not None and own_finite and own_fresh and guide is not None and est_finite:
            cmd, accel = self.shaper.command(t_s, vs, guide)
        computable = vs is not None and own_fresh and est is not None
        finite = own_finite and est_finite and (cmd is not None or not computable)
        decision = self.supervisor.step(Inputs(
            t_s=t_s, link_alive=self.tracker.link_alive(t_s),
            in_control_mode=self.tracker.in_external_control,
            has_estimate=est is not None, estimate_age_s=t_s - self.track.last_detection_t_s,
            inputs_finite=finite, mode=self.tracker.mode, own_fresh=own_fresh,
            mode_steady_s=self.modes.steady_s(t_s), mode_flapping=self.modes.flapping(t_s)))
        if self.supervisor.pilot_left != self._override_kept:
            self._keep_override(t_s)
        if not finite:
            self._non_finite(t_s, own_finite, est_finite, accel)
        if self.last_decision is None or decision.state != self.last_decision.state:
            log_event(LOG, "supervisor", t_s=round(t_s, 3), state=decision.state.value,
                      reason=decision.reason, mode=self.tracker.mode)
            self.operator.transition(t_s, decision.state, self.tracker.mode)
        self._actions(t_s, decision, vs, est)
        self._point_camera(t_s, decision.send, guide)
        sent = decision.send and cmd is not None and vs is not None and self._send_command(
            t_s, vs, cmd)
        self.shaper.sent(t_s, cmd if sent else None)
        self._bank_limited(t_s, sent)
        if sent:
            self.stats.commands_sent += 1
            self.stats.last_command_t_s = t_s
        if self.swarm is not None:
            self._swarm_after_tick(t_s, vs, guide, cmd, sent)
        self.last_decision = decision
        self.next_tick_t_s = t_s + self.period_s
        self._record_tick(t_s, decision, vs, est, cmd, accel, sent)
        if self.health.window_due(t_s):
            self._health_window(t_s)
        return decision

    def _keep_override(self, t_s: float) -> None:
        """The pilot took over or handed back: into the override file at once."""
        taken = self.supervisor.pilot_left
        try:
            if taken:
                self.override_store.save(self.tracker.mode)
            else:
                self.override_store.clear()
        except OSError as exc:
            log_event(LOG, "override_not_kept", logging.ERROR,
                      path=str(self.override_store.path), reason=str(exc))
        self._override_kept = taken
        log_event(LOG, "override" if taken else "handback", t_s=round(t_s, 3),
                  mode=self.tracker.mode, kept_in=str(self.override_store.path))

    def _health_window(self, t_s: float) -> None:
        """A health window ended: warn the pilot of what breached, record the counters."""
        for w in self.health.close_window(t_s, self.refusals()):
            log_event(LOG, w.kind, logging.WARNING, t_s=round(t_s, 3), **w.fields)
            self.operator.text(mavlink.MAV_SEVERITY_WARNING, w.text)
            self.recent_warnings.append((t_s, w))
        self._record_health(t_s)

    def _record_health(self, t_s: float) -> None:
        self.health.note_refused(self.refusals())
        if self.recorder is not None:
            self.recorder.record({"kind": "health", "t_s": t_s,
                                  **asdict(self.health.counters)})

    def _bank_limited(self, t_s: float, sent: bool) -> None:
        """MCG says the circle needs more bank than the limit leaves it: counted, and the
        pilot told once it has lasted ``BANK_LIMITED_WARN_S`` (a fresh track's noisy
        speed does not), at most every REPEAT_S, in the log and by STATUSTEXT."""
        limited = sent and self.shaper.bank_limited
        if not limited:
            self._bank_limited_since_s = math.nan
            return
        self.stats.bank_limited_ticks += 1
        if not math.isfinite(self._bank_limited_since_s):
            self._bank_limited_since_s = t_s
        lasted = t_s - self._bank_limited_since_s >= BANK_LIMITED_WARN_S
        if lasted and t_s - self._bank_limited_told_s >= REPEAT_S and \
                self._bank_limited_told_s < self._bank_limited_since_s:
            self._bank_limited_told_s = t_s
            log_event(LOG, "orbit_bank_limited", logging.WARNING, t_s=round(t_s, 3),
                      radius_m=self.settings.tracking.standoff_radius_m)
            self.operator.text(mavlink.MAV_SEVERITY_WARNING,
                               "TRK: orbit needs more bank than the limit")

    def _send_command(self, t_s: float, vs: VehicleState, cmd: GuidanceCommand) -> bool:
        msg = self.sender.attitude_target(self.time_boot_ms(t_s), cmd.bank_rad,
                                          cmd.turn_rate_rad_s, vs.heading_rad, vs.roll_rad,
                                          self.shaper.thrust(t_s, vs, cmd))
        return self.send(msg)

    def _non_finite(self, t_s: float, own_finite: bool, est_finite: bool, accel: float) -> None:
        self.stats.non_finite += 1
        if self._non_finite_logged < 10:
            self._non_finite_logged += 1
            log_event(LOG, "non_finite", logging.WARNING, t_s=round(t_s, 3),
                      own_finite=own_finite, estimate_finite=est_finite, accel=accel)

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
        swarm.after_tick(t_s, vs, guide, self.track.posterior, tracking=sent)

    def _actions(self, t_s: float, decision: Decision, vs: VehicleState | None,
                 est: TargetEstimate | None) -> None:
        for action in decision.actions:
            if action is Action.REQUEST_MODE:
                self.stats.mode_requests += 1
                self.send(self.sender.set_external_control_mode())
                log_event(LOG, "request_mode", t_s=round(t_s, 3),
                          mode=external_control_mode_name(self.personality))
            elif action in (Action.REPOSITION_ENTRY, Action.REPOSITION_LOST):
                # Lost: the last estimate itself, not a prediction gone stale.
                where = self.track.posterior if action is Action.REPOSITION_LOST else est
                self._reposition(t_s, where, vs, action.value)
            elif action is Action.SET_AIRSPEED:
                self.send(self.sender.change_airspeed(self.settings.command.airspeed_m_s))
            elif action is Action.REINITIALISE:
                self.track.drop()
                log_event(LOG, "track_lost", logging.WARNING, t_s=round(t_s, 3),
                          age_s=round(t_s - self.track.last_detection_t_s, 2))

    def _point_camera(self, t_s: float, tracking: bool, est: TargetEstimate | None) -> None:
        """Keep a camera's region of interest on the estimate while tracking (at
        ``sensor.roi_rate_hz``); hand the mount back once, when tracking ends."""
        sensor = self.settings.sensor
        if not sensor.point_camera or sensor.kind not in ("camera", "geo"):
            return
        origin = self.tracker.origin
        if tracking and est is not None and est.is_finite() and origin is not None:
            if t_s < self._roi_next_t_s:
                return
            lat, lon, alt = origin.to_geodetic(est.north_m, est.east_m, -sensor.terrain_alt_m)
            if self.send(self.sender.roi_location(lat, lon, alt)):
                self.stats.roi_commands += 1
                self._roi_set = True
            self._roi_next_t_s = t_s + 1.0 / sensor.roi_rate_hz
        elif self._roi_set and not tracking:
            self.send(self.sender.roi_none())
            self._roi_set = False
            self._roi_next_t_s = -math.inf
            log_event(LOG, "roi_none", t_s=round(t_s, 3))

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
        rec = tick_record(
            t_s, decision, self.tracker.mode, t_s - self.track.last_detection_t_s, vs, est,
            self.swarm.last_fused if self.swarm is not None else None,
            self.tracker.wind(t_s) if self.settings.tracking.wind_estimate else None, accel, cmd,
            self.shaper.bank_limit_rad(), sent, self.settings.tracking.standoff_radius_m)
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
        cam = self.sensor_decoder
        if isinstance(cam, CameraDecoder) and not cam.has_fov:
            self.send(self.sender.request_message(mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION,
                                                  cam.camera_compid))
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
        passphrase = signing_passphrase(v)
        async with MavlinkLink(v.connection, v.sysid, v.compid, self.on_message,
                               self.on_raw if self.recorder is not None else None,
                               on_batch_start=self.on_batch_start,
                               on_batch_end=self.on_batch_end,
                               signing_key=signing_key_from_passphrase(passphrase)
                               if passphrase else None,
                               signing_link_id=v.signing_link_id,
                               autopilot_address=v.autopilot_address or None,
                               signing_timestamp_path=v.signing_timestamp_file or None) as link:
            self.link = link
            self.link_stats = link.stats
            self._send_fn = link.send
            swarm_task = asyncio.create_task(self.swarm.run()) if self.swarm else None
            try:
                await self.serve(duration_s, stop)
            finally:
                if swarm_task is not None:
                    await stop_tasks([swarm_task], what="swarm")
                self._closed_links_refused.update(getattr(link, "refused", None) or {})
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
                  guidance=self.settings.guidance)
        while not (stop is not None and stop.is_set()):
            now = clock.now_s()
            if self.on_alive is not None:
                self.on_alive(now)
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
        self._record_health(clock.now_s())
        if self.recorder is not None:
            self.recorder.flush()
        h = self.health.counters
        log_event(LOG, "service_stop", commands_sent=self.stats.commands_sent,
                  detections_used=self.stats.detections_used, ticks=self.stats.ticks,
                  detections_late=h.late, detections_stale=h.stale,
                  detections_dropped=h.dropped, ticks_late=h.ticks_late,
                  max_tick_late_s=round(h.max_tick_late_s, 3), health_warnings=h.warnings,
                  bank_limited_ticks=self.stats.bank_limited_ticks,
                  refused=",".join(f"{r}:{n}" for r, n in h.refused.items()) or "none")


def estimator_config(settings: Settings) -> EstimatorConfig:
    """The estimator's settings: its defaults, with a camera's line-of-sight bias states
    (prior ``sensor.gimbal_bias_sigma_deg``) when the sensor gives sights (a camera, or a
    geolocating one with ``sensor.geo_as_sight``), with the GNSS error states for a
    cooperative target (``sensor.gnss_error_tau_s`` above 0)."""
    s = settings.sensor
    cfg = sensor_error_config(EstimatorConfig(), s.kind,
                              sights_bias_sigma_rad=math.radians(s.gimbal_bias_sigma_deg),
                              geo_as_sight=s.geo_as_sight, gnss_sigma_m=s.gnss_sigma_m,
                              gnss_white_sigma_m=s.gnss_white_sigma_m,
                              gnss_error_tau_s=s.gnss_error_tau_s)
    assert cfg is not None
    return cfg


def sensor_decoder(settings: Settings, tracker: VehicleTracker
                   ) -> CameraDecoder | GeoDecoder | CooperativeDecoder | None:
    """The decoder of ``sensor.kind`` (None: range-bearing, TARGET_RELATIVE's own decoder)."""
    s, v = settings.sensor, settings.vehicle
    if s.kind == "camera":
        return CameraDecoder(
            v.sysid, v.sensor_compid, s.gimbal_compid, tracker.ned_at, tracker.yaw_at,
            hfov_rad=math.radians(s.hfov_deg), vfov_rad=math.radians(s.vfov_deg),
            latency_s=s.image_latency_s, sigma_pixel=s.sigma_pixel,
            image_width_px=s.image_width_px, sigma_gimbal_rad=math.radians(s.sigma_gimbal_deg),
            gimbal_max_age_s=s.gimbal_max_age_s, terrain_down_m=-s.terrain_alt_m)
    if s.kind == "geo":
        return GeoDecoder(v.sysid, v.sensor_compid, lambda: tracker.origin,
                          latency_s=s.image_latency_s, accuracy_scale=s.geo_accuracy_scale,
                          default_sigma_m=s.geo_sigma_m,
                          own_at=tracker.ned_at if s.geo_as_sight else None,
                          terrain_down_m=-s.terrain_alt_m)
    if s.kind == "cooperative":
        return CooperativeDecoder(s.target_sysid, lambda: tracker.origin,
                                  sigma_m=(min(s.gnss_white_sigma_m, s.gnss_sigma_m)
                                           if s.gnss_error_tau_s > 0.0 else s.gnss_sigma_m),
                                  sigma_velocity_m_s=s.gnss_sigma_velocity_m_s,
                                  max_age_s=settings.tracking.detection_max_age_s)
    return None



__all__ = ["ServiceStats", "State", "TrackingService", "sensor_decoder"]
