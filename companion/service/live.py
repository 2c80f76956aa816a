"""The live view for ground tests: what the tracking loop knows, as a snapshot for a page.

``companion run --live HOST:PORT`` (or ``[live]`` in the settings) and
``companion demo --live`` serve it (docs/live.md). Frame: each service's local
NED (``north_m``, ``east_m``, metres; the demo's and the swarm's companions
share their emulator's origin), angles in radians; the page draws north up.

A snapshot is built only when a page asks for one (the server caches it for
0.1 s), from what the loop keeps anyway: the tracker's latest fix moved to now
(at most ``OWN_FIX_TIMEOUT_S`` on, as far as the loop flies on one),
``last_estimate`` and ``last_decision``, the supervisor's state, the recent
health warnings. The trail of each aircraft is taken from the tracker's recent
fixes at each snapshot, one point per ``TRAIL_SPACING_S`` of service time, at
most ``TRAIL_POINTS`` (it starts when the first page does; the tracker keeps
the last ~6 s of fixes, so polling slower than that at a high demo speed-up
leaves gaps). Nothing here is called by the loop.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections import deque
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.adapters.live.server import LiveServer
from companion.service.logs import log_event
from companion.service.loop import OWN_FIX_TIMEOUT_S

LOG = logging.getLogger("companion.live")

TRAIL_SPACING_S = 1.0  # service time between two trail points
TRAIL_POINTS = 600  # per aircraft (10 min at 1 s)
WARNING_SHOWN_S = 120.0  # a health warning stays on the page this long (service time)

Truth = Callable[[], tuple[float, float] | None]  # target (north_m, east_m), or None


@dataclass(slots=True)
class _Trail:
    points: deque[tuple[float, float]] = field(
        default_factory=lambda: deque(maxlen=TRAIL_POINTS))
    last_t_s: float = -math.inf


def _r(v: float, digits: int = 2) -> float:
    return round(v, digits) if math.isfinite(v) else math.nan


class LiveView:
    """Snapshots of one or more :class:`~companion.service.loop.TrackingService`.

    ``names`` label the aircraft (default ``uav<sysid>``); ``truth`` gives the
    target's true position where one is known (the demo's emulator); ``source``
    is shown on the page.
    """

    def __init__(self, services: Sequence[Any], truth: Truth | None = None,
                 names: Sequence[str] | None = None, source: str = "") -> None:
        self.services = list(services)
        self.names = list(names) if names is not None else [
            f"uav{svc.settings.vehicle.sysid}" for svc in self.services]
        self.truth = truth
        self.source = source
        self._trails = [_Trail() for _ in self.services]

    def snapshot(self) -> dict[str, Any]:
        """The page's JSON (non-finite values are the server's to turn into null)."""
        aircraft = [self._aircraft(svc, name, trail)
                    for svc, name, trail in zip(self.services, self.names, self._trails,
                                                strict=True)]
        truth = self.truth() if self.truth is not None else None
        return {
            "source": self.source,
            "t_s": aircraft[0]["t_s"] if aircraft else math.nan,
            "aircraft": aircraft,
            "truth": None if truth is None else {"north_m": _r(truth[0]),
                                                 "east_m": _r(truth[1])},
        }

    def _aircraft(self, svc: Any, name: str, trail: _Trail) -> dict[str, Any]:
        t_s = svc.clock.now_s()
        tracker = svc.tracker
        for fix in tracker.fixes:
            if fix.t_s >= trail.last_t_s + TRAIL_SPACING_S:
                trail.points.append((_r(fix.north_m, 1), _r(fix.east_m, 1)))
                trail.last_t_s = fix.t_s
        # A fix older than the loop flies on is shown where it was, not carried on
        # around a turn (a companion whose telemetry stopped would seem to fly on).
        fix_t_s = tracker.fixes[-1].t_s if tracker.fixes else t_s
        vs = tracker.state(min(t_s, fix_t_s + OWN_FIX_TIMEOUT_S))
        est = svc.last_estimate
        estimate = None
        if est is not None:
            cov = np.asarray(est.covariance, dtype=float)
            estimate = {"t_s": est.t_s, "north_m": _r(est.north_m), "east_m": _r(est.east_m),
                        "heading_rad": _r(est.heading_rad, 4), "speed_m_s": _r(est.speed_m_s),
                        "cov_ne_m2": [[float(cov[0, 0]), float(cov[0, 1])],
                                      [float(cov[1, 0]), float(cov[1, 1])]]}
        return {
            "id": name,
            "t_s": t_s,
            "north_m": _r(vs.north_m) if vs is not None else math.nan,
            "east_m": _r(vs.east_m) if vs is not None else math.nan,
            "alt_m": _r(vs.alt_m, 1) if vs is not None else math.nan,
            "course_rad": _r(vs.course_rad, 4) if vs is not None else math.nan,
            "groundspeed_m_s": _r(vs.groundspeed_m_s) if vs is not None else math.nan,
            "trail_ne_m": list(trail.points),
            "estimate": estimate,
            "standoff_radius_m": svc.settings.tracking.standoff_radius_m,
            "status": self._status(svc, t_s),
        }

    @staticmethod
    def _status(svc: Any, t_s: float) -> dict[str, Any]:
        tracker, dec, h = svc.tracker, svc.last_decision, svc.health.counters
        hb = tracker.last_heartbeat_t_s
        return {
            "state": svc.supervisor.state.value,
            "reason": dec.reason if dec is not None else "",
            "commanding": bool(dec.send) if dec is not None else False,
            "mode": tracker.mode,
            "link_alive": tracker.link_alive(t_s),
            "heartbeat_age_s": t_s - hb if hb is not None else math.nan,
            "own_fix_age_s": tracker.fix_age_s(t_s),
            "detection_age_s": t_s - svc.track.last_detection_t_s,
            "detections_used": svc.stats.detections_used,
            "commands_sent": svc.stats.commands_sent,
            "warnings": [{"kind": w.kind, "text": w.text, "age_s": t_s - at_s}
                         for at_s, w in svc.recent_warnings
                         if t_s - at_s <= WARNING_SHOWN_S],
            "health": {"late": h.late, "stale": h.stale, "dropped": h.dropped,
                       "ticks_late": h.ticks_late, "warnings": h.warnings},
        }


async def start_live(view: LiveView, host: str, port: int) -> LiveServer:
    """Serve ``view`` on ``host:port`` and log where (``event=live_view url=...``)."""
    server = LiveServer(view.snapshot, host, port)
    await server.start()
    log_event(LOG, "live_view", url=server.url, host=host, port=server.port)
    return server


@contextlib.asynccontextmanager
async def serving(view: LiveView, address: tuple[str, int] | None,
                  announce: Callable[[str], None] | None = None
                  ) -> AsyncIterator[LiveServer | None]:
    """Serve ``view`` on ``address`` for the block (nothing when None); ``announce(url)``."""
    if address is None:
        yield None
        return
    server = await start_live(view, *address)
    if announce is not None:
        announce(server.url)
    try:
        yield server
    finally:
        await server.close()


__all__ = ["TRAIL_POINTS", "TRAIL_SPACING_S", "LiveView", "serving", "start_live"]
