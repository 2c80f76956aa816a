"""The target track: detections in, the posterior estimate out (sans-io).

A track starts by collecting ``init_window_s`` of detections for a velocity
prior (:mod:`companion.core.estimation.track_init`), starts the filter from
the first of them and replays the rest; after that each detection is
predicted-to and updated at its own time. One that arrives after newer ones
(a router or a busy detector reorders them) is slotted in at its own time: the
filter goes back to its state before the first newer update it kept (the
estimator returns new states, so the last ``REPLAY_MAX`` are at hand), takes
the late one and replays the newer ones over it. A detection older than all
of those is refused (``older_than_estimate``). A detection after
``lost_time_s`` without one starts a new track (docs/estimation.md, "Detections
out of sequence"). A detection that would have the target move faster than
``max_target_speed_m_s`` from the last one the filter took (while a track
starts: the newest of its window) is refused before the filter sees it
(``target_speed``, :mod:`companion.service.plausibility`). Every outcome
(accepted, rejected and why, initiating) is counted and handed to
``on_outcome`` for the flight record; time is always an argument. A track
whose every detection is gated for 3 s (10 or more of them, none taken) has
diverged from the target: it restarts at once from those detections
(:mod:`companion.core.estimation.divergence`, ``restarted``), rather than
coasting blind until ``lost_time_s``.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.core import guidance as gd
from companion.core.estimation import make_estimator
from companion.core.estimation.base import Estimator, FilterState
from companion.core.estimation.divergence import DivergenceMonitor, restart
from companion.core.estimation.track_init import prior_kwargs, velocity_prior
from companion.core.types import Detection, Measurement, TargetEstimate
from companion.service.logs import log_event
from companion.service.plausibility import implied_speed_m_s
from companion.service.settings import TrackingSettings

LOG = logging.getLogger("companion.service")

REPLAY_MAX = 64  # updates kept for a late detection to be slotted in (6 s at 10 Hz)

Outcome = Callable[[float, Measurement | None, str, float], None]
"""(t_s, detection or None, outcome, NIS) for the flight record."""


@dataclass(slots=True)
class TrackStats:
    used: int = 0  # detections that updated (or started) the estimate
    started: int = 0  # tracks started
    rejected: dict[str, int] = field(default_factory=dict)  # by reason
    slotted_in: int = 0  # used at their own time after newer ones (out of sequence)
    replayed: int = 0  # updates redone over one slotted in
    restarts: int = 0  # tracks restarted after a divergence (a run of gated detections)


class Track:
    """One target track on one estimator (see the module docstring)."""

    def __init__(self, settings: TrackingSettings,
                 estimator: Estimator[Any] | None = None,
                 on_outcome: Outcome | None = None) -> None:
        self.settings = settings
        self.estimator: Estimator[Any] = (estimator if estimator is not None
                                          else make_estimator(settings.estimator))
        self.filter_state: FilterState | None = None
        self.posterior: TargetEstimate | None = None  # estimate at the last update
        self.last_detection_t_s = -math.inf
        self.stats = TrackStats()
        self.refused: Counter[str] = Counter()  # implausible detections, by reason
        self.reference: Measurement | None = None  # the newest detection the filter took
        self._init_buffer: list[Measurement] = []
        self._on_outcome = on_outcome
        # (detection, filter state before it) of the updates kept, oldest first
        self._history: deque[tuple[Measurement, FilterState]] = deque(maxlen=REPLAY_MAX)
        self._divergence = DivergenceMonitor()
        self._last_refusal = ""

    def estimate_at(self, t_s: float) -> TargetEstimate | None:
        """The last posterior moved to ``t_s`` along the filter's own constant-turn model.

        That is the filter's predicted mean without the cost of predicting its
        covariance every tick (the covariance reported is the posterior's); the
        offline evaluation feeds guidance the same way.
        """
        post = self.posterior
        return None if post is None else gd.extrapolate_estimate(post, t_s)

    def use(self, det: Measurement) -> bool:
        """Feed one detection; True when it changed the estimate."""
        fs = self.filter_state
        if fs is None or det.t_s - self.last_detection_t_s > self.settings.lost_time_s:
            buf = self._init_buffer
            # While a track starts, against the newest of its window (a gap restarts it).
            ref = (buf[-1] if buf and det.t_s - buf[-1].t_s <= self.settings.coast_time_s
                   else None)
            return self._plausible(det, ref) and self._initiate(det)
        return self._plausible(det, self.reference) and self._update(fs, det)

    def _plausible(self, det: Measurement, ref: Measurement | None) -> bool:
        """False (counted, recorded) when the detection implies too fast a target."""
        limit_m_s = self.settings.max_target_speed_m_s
        if limit_m_s <= 0.0 or ref is None:
            return True
        speed_m_s = implied_speed_m_s(det, ref)
        if speed_m_s <= limit_m_s:
            return True
        self.refused["target_speed"] += 1
        self._count("target_speed")
        self._outcome(det.t_s, det, "target_speed")
        if self.refused["target_speed"] <= 3:  # the health window warns about the rest
            log_event(LOG, "detection_refused", logging.WARNING, reason="target_speed",
                      t_s=round(det.t_s, 3), implied_speed_m_s=round(speed_m_s, 1),
                      max_target_speed_m_s=limit_m_s)
        return False

    def reject(self, reason: str, t_s: float) -> None:
        """A detection refused before it reached the track (decoding, age, order)."""
        self._count(reason)
        self._outcome(t_s, None, reason)

    def drop(self) -> None:
        """The track is lost: the next detection starts a new one."""
        self._set_filter_state(None)
        self._init_buffer = []
        self._history.clear()
        self._divergence.accepted()
        self.reference = None

    # -- inside ----------------------------------------------------------------------
    def _initiate(self, det: Measurement) -> bool:
        """Collect ``init_window_s`` of detections, then start the filter (track_init)."""
        t = self.settings
        buf = self._init_buffer
        if buf and det.t_s - buf[-1].t_s > t.coast_time_s:
            buf.clear()  # a gap: the window must be one continuous look
        bisect.insort(buf, det, key=lambda d: d.t_s)
        self._outcome(det.t_s, det, "initiating")
        if det.t_s - buf[0].t_s < t.init_window_s or len(buf) < 3:
            return False
        kwargs = prior_kwargs(velocity_prior(buf))
        window, self._init_buffer = list(buf), []
        try:
            self._set_filter_state(self.estimator.initialise(window[0], **kwargs))
            self.reference = window[0]
        except ValueError as exc:
            self._count("initialise")
            log_event(LOG, "track_init_failed", logging.WARNING, reason=str(exc))
            return False
        self.last_detection_t_s = window[0].t_s
        self.stats.started += 1
        self.stats.used += 1
        for d in window[1:]:
            assert self.filter_state is not None
            self._update(self.filter_state, d)
        where: dict[str, Any] = {"measurement": type(det).__name__}
        if isinstance(det, Detection):
            where["range_m"] = round(det.range_m, 1)
        log_event(LOG, "track_started", t_s=round(det.t_s, 3), window=len(window),
                  speed_prior_m_s=round(kwargs.get("speed_m_s", 0.0), 2),
                  heading_prior_rad=round(kwargs.get("heading_rad", 0.0), 3), **where)
        return True

    def _update(self, fs: FilterState, det: Measurement) -> bool:
        if det.t_s < fs.t_s:
            return self._slot_in(det)
        state, nis = self._apply(fs, det)
        if state is None:
            if self._last_refusal == "gated" and self._divergence.gated(det):
                return self._restart()
            return False
        self._divergence.accepted()
        self._history.append((det, fs))
        self._took(det)
        self._set_filter_state(state)
        self.last_detection_t_s = max(self.last_detection_t_s, det.t_s)
        self.stats.used += 1
        self._outcome(det.t_s, det, "accepted", nis)
        return True

    def _slot_in(self, det: Measurement) -> bool:
        """A detection older than the estimate: back to before the newer ones, then forward."""
        kept = list(self._history)
        i = next((k for k, (d, _) in enumerate(kept) if d.t_s > det.t_s), None)
        if i is None or det.t_s < kept[i][1].t_s:
            self._count("older_than_estimate")
            return False
        base = kept[i][1]
        state, nis = self._apply(base, det)
        if state is None:
            return False
        history = [*kept[:i], (det, base)]
        for d, _ in kept[i:]:
            after, _ = self._apply(state, d, quiet=True)
            if after is not None:  # one the new state now gates out is dropped
                history.append((d, state))
                state = after
                self.stats.replayed += 1
        self._history = deque(history, maxlen=REPLAY_MAX)
        self._took(det)
        self._set_filter_state(state)
        self.stats.used += 1
        self.stats.slotted_in += 1
        self._outcome(det.t_s, det, "slotted_in", nis)
        return True

    def _apply(self, fs: FilterState, det: Measurement, quiet: bool = False
               ) -> tuple[FilterState | None, float]:
        """Predict ``fs`` to the detection and update: (new state, NIS); the state is
        None (counted, unless ``quiet``) when refused."""
        try:
            result = self.estimator.update(self.estimator.predict(fs, det.t_s), det)
        except (ValueError, np.linalg.LinAlgError) as exc:
            if not quiet:
                self._count("estimator_error")
                log_event(LOG, "estimator_error", logging.WARNING, reason=str(exc))
            return None, math.nan
        if not result.accepted:
            if not quiet:
                reason = result.rejection.reason.value if result.rejection else "rejected"
                self._last_refusal = reason
                self._count(reason)
                self._outcome(det.t_s, det, reason, result.nis)
            return None, result.nis
        state: FilterState = result.state
        return state, result.nis

    def _restart(self) -> bool:
        """The track diverged (every detection gated for ``DivergenceLimits``): a new
        filter on the newest of them with their velocity, counted and logged."""
        run = sorted(self._divergence.run, key=lambda m: m.t_s)
        self._divergence.accepted()
        try:
            state = restart(self.estimator, run, self.filter_state)
        except ValueError as exc:
            self._count("initialise")
            log_event(LOG, "track_init_failed", logging.WARNING, reason=str(exc))
            return False
        self._history.clear()
        self._set_filter_state(state)
        self.reference = run[-1]
        self.last_detection_t_s = max(self.last_detection_t_s, run[-1].t_s)
        self.stats.restarts += 1
        self.stats.used += 1
        self._outcome(run[-1].t_s, run[-1], "restarted")
        log_event(LOG, "track_restarted", logging.WARNING, t_s=round(run[-1].t_s, 3),
                  gated=len(run), span_s=round(run[-1].t_s - run[0].t_s, 2))
        return True

    def _took(self, det: Measurement) -> None:
        if self.reference is None or det.t_s >= self.reference.t_s:
            self.reference = det

    def _set_filter_state(self, state: FilterState | None) -> None:
        self.filter_state = state
        self.posterior = None
        if state is not None:
            try:
                self.posterior = self.estimator.estimate(state)
            except (ValueError, np.linalg.LinAlgError):
                self.posterior = None

    def _count(self, reason: str) -> None:
        r = self.stats.rejected
        r[reason] = r.get(reason, 0) + 1

    def _outcome(self, t_s: float, det: Measurement | None, outcome: str,
                 nis: float = math.nan) -> None:
        if self._on_outcome is not None:
            self._on_outcome(t_s, det, outcome, nis)
