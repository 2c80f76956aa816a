"""The service's side of the swarm bus: peers in, own state out (paper section 4.4).

A :class:`SwarmLink` joins one tracking service to the swarm's MQTT broker
(:class:`~companion.adapters.mqtt.bus.MqttBus`) and keeps a
:class:`~companion.adapters.mqtt.peers.PeerTable`. It converts between the wire
and the service's frame and clock:

- peers' states become coordination :class:`PeerReport` values: id = the peer's
  MAVLink sysid (the laws order by it), time = the peer's stamp mapped onto our
  clock by the table's per-peer offset estimate (aircraft clocks need not share
  an epoch), position = the peer's latitude/longitude in our local NED frame
  (the service's :class:`GeodeticOrigin`);
- peers' target estimates become :class:`TargetEstimate` values on our clock
  and frame (the covariance is kept in the peer's tangent plane: over the few
  kilometres of a swarm the axes differ by well under a milliradian), carried to
  now along their own turn (:func:`predict_estimate`) and fused with ours by
  covariance intersection (:func:`fuse_all`: consistent for the unknown
  correlation between estimates that share a target's process noise);
- detections that a perception pipeline on *this* companion publishes on our
  ``detections`` topic (TARGET_RELATIVE's fields) become core
  :class:`Detection` values for the estimator, as on the MAVLink path;
- the own state (phase, range, position, own-only estimate) is published at
  ``swarm.publish_rate_hz``.
- what is refused on the way in (a flood beyond ``swarm.topic_max_rate_hz`` or
  ``swarm.inbound_queue_max``, oversized or malformed payloads, a peer claiming
  our ``uav_id`` or sysid, more peers than ``swarm.max_peers``) is counted by
  reason in :attr:`SwarmLink.refused` and logged at most once per 10 s per
  reason (``docs/swarm.md``, "Flood and identity defences").

The coordination law (``swarm.law``): ``improved`` = ring consensus through
airspeed (:func:`improved_airspeed`, flown with DO_CHANGE_SPEED, plus the
outward separation turn), ``paper`` = eqs. 35/37's extra lateral acceleration
added to ICLGL, ``none``. With no fresh peer (broker down, everyone silent
past ``peer_timeout_s``) the laws return the lone-UAV command: nominal
airspeed, no extra acceleration, so the companion keeps its own ICLGL orbit.

Everything but :meth:`SwarmLink.run` is sans-io and takes time as an argument.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.adapters.mavlink.detections import ObserverAt, OffsetDetections, Rejected
from companion.adapters.mqtt.bus import MqttBus, MqttSettings
from companion.adapters.mqtt.payloads import DetectionPayload, PeerState, TargetEstimatePayload
from companion.adapters.mqtt.peers import PeerTable
from companion.core import guidance as gd
from companion.core.coordination import (
    CoordinationGains,
    PeerReport,
    phase_rad,
    phase_rate_rad_s,
)
from companion.core.fusion import fuse_all, predict_estimate
from companion.core.geometry import GeodeticOrigin, wrap_angle
from companion.core.step import CoordinationOutput
from companion.core.types import Detection, TargetEstimate, VehicleState
from companion.service.logs import log_event
from companion.service.settings import Settings, SettingsError

LOG = logging.getLogger("companion.swarm")

OriginFn = Callable[[], "GeodeticOrigin | None"]
DetectionSink = Callable[[Detection, float], None]

FUSE_PERIOD_S = 0.2  # covariance intersection at 5 Hz; the mean is carried along in between
DETECTION_MAX_AGE_S = 1.0
AIRSPEED_RESEND_S = 2.0  # repeat an unchanged airspeed this often (a lost COMMAND_LONG)
AIRSPEED_STEP_M_S = 0.2  # smaller changes than this wait for the resend
MAX_AIRSPEED_RATE_M_S2 = 3.0  # bound of the modelled airspeed rate handed to ICLGL


class OffsetClock:
    """Another aircraft's clock: a base clock plus a constant offset (tests and demo).

    Each companion of the multi-UAV demo runs on the emulator's simulated clock
    shifted by its own offset, so the swarm's clock-offset handling is exercised
    (every stamp on the wire is on the sender's clock).
    """

    def __init__(self, base: object, offset_s: float) -> None:
        self._base = base
        self.offset_s = offset_s

    def now_s(self) -> float:
        return float(self._base.now_s()) + self.offset_s  # type: ignore[attr-defined]

    async def sleep(self, dt_s: float) -> None:
        await self._base.sleep(dt_s)  # type: ignore[attr-defined]


@dataclass(slots=True)
class SwarmStats:
    states_published: int = 0
    detections_in: int = 0
    detections_rejected: dict[str, int] = field(default_factory=dict)
    fusions: int = 0
    fusion_failures: int = 0
    peer_estimates_used: int = 0
    airspeed_commands: int = 0


def read_password(settings: Settings) -> str | None:
    """The broker password from ``swarm.password`` or the first line of ``password_file``."""
    sw = settings.swarm
    if sw.password_file:
        try:
            text = Path(sw.password_file).read_text()
        except OSError as exc:
            raise SettingsError(f"swarm.password_file = {sw.password_file!r}: cannot read "
                                f"({exc.strerror})") from exc
        lines = text.splitlines()
        return lines[0].strip() if lines else ""
    return sw.password or None


def uav_id_of(settings: Settings) -> str:
    return settings.swarm.uav_id or f"uav{settings.vehicle.sysid}"


def mqtt_settings(settings: Settings) -> MqttSettings:
    """The bus's connection settings from the service's ``[swarm]`` section."""
    sw = settings.swarm
    uav_id = uav_id_of(settings)
    return MqttSettings(
        uav_id=uav_id, swarm_id=sw.swarm_id, host=sw.host, port=sw.port,
        username=sw.username or uav_id, password=read_password(settings),
        tls_ca_file=sw.tls_ca_file or None, tls_cert_file=sw.tls_cert_file or None,
        tls_key_file=sw.tls_key_file or None, keepalive_s=sw.keepalive_s,
        reconnect_min_s=min(0.2, sw.reconnect_max_s), reconnect_max_s=sw.reconnect_max_s,
        inbound_queue_max=sw.inbound_queue_max, topic_max_rate_hz=sw.topic_max_rate_hz)


def coordination_gains(settings: Settings) -> CoordinationGains:
    sw, t = settings.swarm, settings.tracking
    return CoordinationGains(
        radius_m=t.standoff_radius_m, nominal_airspeed_m_s=sw.nominal_airspeed_m_s,
        airspeed_min_m_s=sw.airspeed_min_m_s, airspeed_max_m_s=sw.airspeed_max_m_s,
        k_speed_1_s=sw.k_speed_1_s, k_phase_1_s=sw.k_phase_1_s,
        peer_timeout_s=sw.peer_timeout_s, min_separation_m=sw.min_separation_m,
        airspeed_lead_s=sw.airspeed_lead_s,
        direction_sign=-1.0 if t.direction == "ccw" else 1.0)


def own_phase_rate_rad_s(vs: VehicleState, est: TargetEstimate) -> float:
    """Rate of the bearing from the target to the UAV (relative motion, paper eq. 17)."""
    vn, ve = vs.ground_velocity_ne_m_s
    return phase_rate_rad_s(vs.north_m - est.north_m, vs.east_m - est.east_m,
                            vn - est.vel_north_m_s, ve - est.vel_east_m_s)


def estimate_from_payload(p: TargetEstimatePayload, origin: GeodeticOrigin, offset_s: float,
                          now_s: float) -> TargetEstimate:
    """A peer's estimate on our clock (``offset_s`` = ours - theirs) and in our NED frame."""
    n, e, _ = origin.to_ned(math.radians(p.lat_deg), math.radians(p.lon_deg), origin.alt_m)
    t_s = min(p.t_s + offset_s, now_s)  # never later than now (offset estimate error)
    cov = np.array(p.covariance, dtype=np.float64).reshape(4, 4)
    return TargetEstimate(t_s, np.array([n, e, wrap_angle(p.heading_rad), p.speed_m_s]), cov,
                          p.turn_rate_rad_s, p.turn_rate_var)


def payload_from_estimate(est: TargetEstimate, origin: GeodeticOrigin) -> TargetEstimatePayload:
    lat, lon, _ = origin.to_geodetic(est.north_m, est.east_m, 0.0)
    cov = np.asarray(est.covariance, dtype=np.float64)
    cov = 0.5 * (cov + cov.T)
    return TargetEstimatePayload(
        t_s=est.t_s, lat_deg=math.degrees(lat), lon_deg=math.degrees(lon),
        heading_rad=wrap_angle(est.heading_rad), speed_m_s=min(max(est.speed_m_s, 0.0), 100.0),
        covariance=tuple(float(v) for v in cov.ravel()),
        turn_rate_rad_s=min(max(est.turn_rate_rad_s, -2.0), 2.0),
        turn_rate_var=max(est.turn_rate_var, 0.0))


class SwarmLink:
    """One companion's membership of the swarm (see the module docstring)."""

    def __init__(self, settings: Settings, now_s: Callable[[], float], origin: OriginFn,
                 observer_at: ObserverAt | None = None,
                 on_detection: DetectionSink | None = None) -> None:
        sw = settings.swarm
        self.settings = settings
        self.uav_id = uav_id_of(settings)
        self.sysid = settings.vehicle.sysid
        self.law = sw.law
        self.gains = coordination_gains(settings)
        self._now = now_s
        self._origin = origin
        self._on_detection = on_detection
        self.peers = PeerTable(self.uav_id, sw.peer_timeout_s, max_peers=sw.max_peers,
                               own_sysid=self.sysid)
        self.bus = MqttBus(mqtt_settings(settings), clock=now_s, on_state=self._state,
                           on_status=self.peers.on_status,
                           on_detection=self._detection if sw.mqtt_detections else None)
        # Every message refused on the way in, by reason: the bus's counter itself.
        self.refused: Counter[str] = self.bus.refused
        self.stats = SwarmStats()
        self.publish_period_s = 1.0 / sw.publish_rate_hz
        self.airspeed_period_s = 1.0 / sw.airspeed_command_rate_hz
        self._next_publish_t_s = -math.inf
        self._seq = 0
        self._offsets = OffsetDetections(observer_at, DETECTION_MAX_AGE_S)
        self._fused: TargetEstimate | None = None
        self._fused_at_t_s = -math.inf
        self.last_fused: TargetEstimate | None = None
        self.last_output: CoordinationOutput | None = None
        self._airspeed_sent: tuple[float, float] | None = None  # (t_s, m/s)
        self._members: tuple[int, ...] | None = None

    # -- the network task ----------------------------------------------------------
    async def run(self) -> None:
        """The bus's connect / serve / reconnect loop (cancel to stop)."""
        await self.bus.run()

    @property
    def connected(self) -> bool:
        return self.bus.connected

    # -- peers in ------------------------------------------------------------------
    def _state(self, state: PeerState, now_s: float) -> str | None:
        return self.peers.on_state(state, now_s)  # a refusal is counted by the bus

    def reports(self, t_s: float) -> list[PeerReport]:
        """Fresh peers as coordination inputs (ids = sysids, our clock, our NED frame)."""
        origin = self._origin()
        out: list[PeerReport] = []
        for view in self.peers.active(t_s):
            s = view.state
            if not s.tracking:
                continue  # not orbiting the target: not part of the ring
            n = e = math.nan
            if origin is not None:
                n, e, _ = origin.to_ned(math.radians(s.lat_deg), math.radians(s.lon_deg),
                                        s.alt_m)
            out.append(PeerReport(s.sysid, view.state_t_s, s.phase_rad, s.phase_rate_rad_s,
                                  n, e, s.vel_north_m_s, s.vel_east_m_s))
        return out

    def peer_estimates(self, t_s: float) -> list[TargetEstimate]:
        """Peers' target estimates, fresh ones only, on our clock and frame (not predicted)."""
        origin = self._origin()
        if origin is None:
            return []
        out: list[TargetEstimate] = []
        for view in self.peers.active(t_s):
            p = view.state.estimate
            off = self.peers.offset_s(view.state.uav_id)
            if p is None or off is None or not math.isfinite(off):
                continue
            est = estimate_from_payload(p, origin, off, t_s)
            if t_s - est.t_s <= self.gains.peer_timeout_s:
                out.append(est)
        return out

    # -- fusion --------------------------------------------------------------------
    def guidance_estimate(self, t_s: float, own: TargetEstimate) -> TargetEstimate:
        """Own estimate fused with the peers' (covariance intersection), or own alone.

        Fused every ``FUSE_PERIOD_S``, or at once when there is no fused estimate to
        carry; in between the last fused estimate is carried to ``t_s`` along its own
        turn, so our own newer detections (10 Hz) join the fused one at the next
        fusion, at most one period later.
        """
        if not self.settings.swarm.fuse_estimates or not own.is_finite():
            return own
        # The tolerance: ticks a period apart on a float clock must count as due.
        due = t_s - self._fused_at_t_s >= FUSE_PERIOD_S - 1e-6
        if not due and self._fused is not None:
            fused = (gd.extrapolate_estimate(self._fused, t_s) if t_s > self._fused.t_s
                     else self._fused)
            self.last_fused = fused
            return fused
        peers = self.peer_estimates(t_s)
        if not peers:
            self._fused = None
            self.last_fused = None
            self._fused_at_t_s = t_s
            return own
        parts = [(np.asarray(own.mean, dtype=np.float64),
                  np.asarray(own.covariance, dtype=np.float64))]
        for est in peers:
            try:
                p = predict_estimate(est, t_s)
            except ValueError:
                continue
            if p.is_finite():
                parts.append((np.asarray(p.mean), np.asarray(p.covariance)))
        try:
            x, cov = fuse_all(parts)
        except (ValueError, np.linalg.LinAlgError):
            self.stats.fusion_failures += 1
            return own
        fused = TargetEstimate(t_s, x, cov, own.turn_rate_rad_s, own.turn_rate_var)
        if not fused.is_finite():
            self.stats.fusion_failures += 1
            return own
        self.stats.fusions += 1
        self.stats.peer_estimates_used += len(parts) - 1
        self._fused, self._fused_at_t_s = fused, t_s
        self.last_fused = fused
        return fused

    # -- coordination --------------------------------------------------------------
    def coordinated(self, t_s: float, out: CoordinationOutput) -> None:
        """The step's coordination output this tick (``core.step``): kept, and the ring's
        membership logged when it changes (what an operator needs when it re-spaces)."""
        if out.peers != self._members:
            log_event(LOG, "swarm_members", t_s=round(t_s, 3), uav=self.uav_id, law=self.law,
                      peers=",".join(str(i) for i in out.peers) or "none",
                      connected=self.bus.connected)
            self._members = out.peers
        self.last_output = out

    def airspeed_due(self, t_s: float, airspeed_m_s: float | None) -> bool:
        """Whether to send DO_CHANGE_SPEED now (rate-limited; changes or a periodic resend)."""
        if airspeed_m_s is None or not math.isfinite(airspeed_m_s):
            return False
        last = self._airspeed_sent
        if last is not None:
            age = t_s - last[0]
            if age < self.airspeed_period_s:
                return False
            if abs(airspeed_m_s - last[1]) < AIRSPEED_STEP_M_S and age < AIRSPEED_RESEND_S:
                return False
        self._airspeed_sent = (t_s, airspeed_m_s)
        self.stats.airspeed_commands += 1
        return True

    def airspeed_rate_m_s2(self, vs: VehicleState) -> float:
        """The own airspeed's rate of change that ICLGL takes out (paper eq. 21 assumes none).

        Modelled, not differentiated (VFR_HUD comes at a few Hz): the autopilot's
        airspeed loop as a first-order lag of ``airspeed_lead_s`` towards the last
        airspeed sent, the same lag the improved law leads.
        """
        last = self._airspeed_sent
        if last is None or not math.isfinite(vs.airspeed_m_s):
            return 0.0
        tau = max(self.gains.airspeed_lead_s, 0.5)
        rate = (last[1] - vs.airspeed_m_s) / tau
        return min(max(rate, -MAX_AIRSPEED_RATE_M_S2), MAX_AIRSPEED_RATE_M_S2)

    def forget_airspeed(self) -> None:
        """Commands stopped: the next airspeed is sent at once when they resume."""
        self._airspeed_sent = None

    # -- own state out ---------------------------------------------------------------
    def own_state(self, t_s: float, vs: VehicleState, est: TargetEstimate | None,
                  posterior: TargetEstimate | None, tracking: bool) -> PeerState | None:
        """The PeerState we publish (None without an origin or a finite own state)."""
        origin = self._origin()
        if origin is None or not vs.is_finite():
            return None
        lat, lon, alt = origin.to_geodetic(vs.north_m, vs.east_m, -vs.alt_m)
        ph, rate, radius = 0.0, 0.0, self.gains.radius_m
        if est is not None and est.is_finite():
            ph = phase_rad(vs.north_m, vs.east_m, est.north_m, est.east_m)
            rate = min(max(own_phase_rate_rad_s(vs, est), -10.0), 10.0)
            radius = min(max(math.hypot(vs.north_m - est.north_m, vs.east_m - est.east_m),
                             1.0), 100_000.0)
        else:
            tracking = False
        vn, ve = vs.ground_velocity_ne_m_s
        vn, ve = min(max(vn, -200.0), 200.0), min(max(ve, -200.0), 200.0)
        shared = None
        if posterior is not None and posterior.is_finite():
            shared = payload_from_estimate(posterior, origin)
        self._seq += 1
        return PeerState(
            uav_id=self.uav_id, sysid=self.sysid, seq=self._seq, stamp_s=t_s, phase_rad=ph,
            phase_rate_rad_s=rate, radius_m=radius, lat_deg=math.degrees(lat),
            lon_deg=math.degrees(lon), alt_m=alt,
            groundspeed_m_s=min(max(vs.groundspeed_m_s, 0.0), 200.0),
            airspeed_m_s=min(max(vs.airspeed_m_s, 0.0), 200.0),
            orbit_ccw=self.gains.direction_sign < 0.0, tracking=tracking, estimate=shared,
            vel_north_m_s=vn, vel_east_m_s=ve)

    def after_tick(self, t_s: float, vs: VehicleState | None, est: TargetEstimate | None,
                   posterior: TargetEstimate | None, tracking: bool) -> bool:
        """Publish the own state if it is due; True if one was handed to the bus."""
        if vs is None or t_s < self._next_publish_t_s:
            return False
        state = self.own_state(t_s, vs, est, posterior, tracking)
        if state is None:
            return False
        nxt = self._next_publish_t_s + self.publish_period_s
        self._next_publish_t_s = nxt if t_s < nxt else t_s + self.publish_period_s
        self.bus.publish_state(state)
        self.stats.states_published += 1
        return True

    # -- detections from the perception pipeline --------------------------------------
    def detection_from_payload(self, det: DetectionPayload, arrival_s: float
                               ) -> Detection | str:
        """TARGET_RELATIVE's decoding (``OffsetDetections``); a reason if refused."""
        if det.uav_id != self.uav_id:
            return "not_own"  # relative to another aircraft, whose position we do not fly
        result = self._offsets.detection(det.x_m, det.y_m, det.pos_std_m[0], det.pos_std_m[1],
                                         det.stamp_s, arrival_s, det.target_id)
        return result.reason if isinstance(result, Rejected) else result

    def _detection(self, det: DetectionPayload, arrival_s: float) -> None:
        result = self.detection_from_payload(det, arrival_s)
        if isinstance(result, str):
            if result != "not_own":
                r = self.stats.detections_rejected
                r[result] = r.get(result, 0) + 1
            return
        self.stats.detections_in += 1
        if self._on_detection is not None:
            self._on_detection(result, arrival_s)


__all__ = ["CoordinationOutput", "OffsetClock", "SwarmLink", "SwarmStats",
           "coordination_gains", "estimate_from_payload", "mqtt_settings",
           "payload_from_estimate", "phase_rate_rad_s", "read_password", "uav_id_of"]
