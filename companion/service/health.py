"""Input and timing health: how late detections arrive, what is dropped, how late ticks run.

A loop that falls behind flies on old information without knowing it: on a busy
companion computer detections arrive hundreds of milliseconds after they were
taken and a tick can start a second late, while the orbit quietly widens. Every
detection's age on arrival, every refusal and every periodic tick's lateness is
counted here, and at the end of each ``window_s`` the window's figures are held
against the ``[status]`` thresholds; each breach becomes a :class:`HealthWarning`
(a log line and a STATUSTEXT for the pilot; the same kind at most once every
``REPEAT_WINDOWS`` windows). Refusals of what would steer the aircraft (an
implausible detection, mode flapping, a frame from a foreign address, a replay:
the ``refused`` counters of the service and the MAVLink adapter) are handed to
:meth:`InputHealth.close_window` as cumulative counts by reason; any new one
in a window warns, each reason at most once every ``REPEAT_WINDOWS`` windows,
all in one text. They are reported, never acted on here. The cumulative
:class:`HealthCounters` go into the flight record and the JSON summaries.
Sans-io: every method takes the time.
The operator's view of it: docs/mavlink.md ("Operator messages: `STATUSTEXT`").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

REPEAT_WINDOWS = 3  # the same warning again only after this many windows
STALL_S = 0.5  # a tick this late is ten commands missed at 20 Hz: warn on one
STALE_REASONS = frozenset({"stale"})  # refusals that are lateness, not loss


@dataclass(frozen=True, slots=True)
class HealthLimits:
    late_detection_s: float = 0.3  # a detection older than this on arrival is late
    tick_late_s: float = 0.1  # a periodic tick starting later than this after due is late
    warn_fraction: float = 0.2  # of the window's detections (or ticks) before a warning
    window_s: float = 10.0


@dataclass(slots=True)
class HealthCounters:
    """Cumulative since the service started."""

    detections: int = 0  # arrived and decoded (whatever the filter then made of them)
    late: int = 0  # of those, older than late_detection_s on arrival
    stale: int = 0  # refused on arrival: older than tracking.detection_max_age_s
    dropped: int = 0  # refused for any other reason before the filter saw them
    ticks: int = 0  # periodic ticks (event ticks are not scheduled, so never late)
    ticks_late: int = 0  # periodic ticks that started more than tick_late_s after due
    max_detection_age_s: float = 0.0
    max_tick_late_s: float = 0.0
    max_tick_gap_s: float = 0.0  # longest time between two ticks of any kind
    warnings: int = 0
    refused: dict[str, int] = field(default_factory=dict)  # by reason, every source


@dataclass(frozen=True, slots=True)
class HealthWarning:
    kind: str  # "detections_late" | "detections_dropped" | "ticks_late" | "inputs_refused"
    text: str  # at most 50 characters: the STATUSTEXT
    fields: dict[str, float | int] = field(default_factory=dict)  # for the log line


@dataclass(slots=True)
class _Window:
    """One window's share of the counters (the same names)."""

    detections: int = 0
    late: int = 0
    stale: int = 0
    dropped: int = 0
    ticks: int = 0
    ticks_late: int = 0
    max_detection_age_s: float = 0.0
    max_tick_late_s: float = 0.0


class InputHealth:
    """The counters and the windowed warnings (see the module docstring)."""

    def __init__(self, limits: HealthLimits, t0_s: float) -> None:
        self.limits = limits
        self.counters = HealthCounters()
        self._window = _Window()
        self._window_end_s = t0_s + limits.window_s
        self._last_tick_s = math.nan
        self._last_warned: dict[str, int] = {}
        self._windows = 0
        self._refused_before: dict[str, int] = {}  # the totals at the last window's end

    def arrived(self, age_s: float) -> None:
        """A detection decoded ``age_s`` after it was taken (service clock)."""
        age_s = max(age_s, 0.0)  # an offset estimate can put a fresh one a hair ahead
        late = age_s > self.limits.late_detection_s
        for c in (self.counters, self._window):
            c.detections += 1
            c.late += late
            c.max_detection_age_s = max(c.max_detection_age_s, age_s)

    def refused(self, reason: str) -> None:
        """A detection refused before the filter (decoding, age, order, own position)."""
        for c in (self.counters, self._window):
            if reason in STALE_REASONS:
                c.stale += 1
            else:
                c.dropped += 1

    def ticked(self, t_s: float, late_s: float | None) -> None:
        """A tick ran at ``t_s``; ``late_s`` after it was due when periodic, else None."""
        if math.isfinite(self._last_tick_s):
            gap_s = t_s - self._last_tick_s
            self.counters.max_tick_gap_s = max(self.counters.max_tick_gap_s, gap_s)
        self._last_tick_s = t_s
        if late_s is None:
            return
        late_s = max(late_s, 0.0)
        for c in (self.counters, self._window):
            c.ticks += 1
            c.ticks_late += late_s > self.limits.tick_late_s
            c.max_tick_late_s = max(c.max_tick_late_s, late_s)

    def window_due(self, t_s: float) -> bool:
        return t_s >= self._window_end_s

    def close_window(self, t_s: float,
                     refused: Mapping[str, int] | None = None) -> list[HealthWarning]:
        """End the window: the warnings its figures call for (each kind rate-limited).

        ``refused``: the cumulative refusals by reason of every source so far.
        """
        w, lim = self._window, self.limits
        self._window = _Window()
        self._window_end_s = max(self._window_end_s + lim.window_s, t_s)
        self._windows += 1
        found: list[HealthWarning] = []
        total = w.detections + w.stale + w.dropped
        if total and (w.late + w.stale) > lim.warn_fraction * total:
            pct = round(100.0 * (w.late + w.stale) / total)
            found.append(HealthWarning(
                "detections_late",
                f"TRK: {pct}% of detections late, max {w.max_detection_age_s:.1f}s",
                {"late": w.late, "stale": w.stale, "of": total,
                 "max_age_s": round(w.max_detection_age_s, 3)}))
        if total and w.dropped > lim.warn_fraction * total:
            found.append(HealthWarning(
                "detections_dropped", f"TRK: {w.dropped} of {total} detections dropped",
                {"dropped": w.dropped, "of": total}))
        if w.ticks and (w.ticks_late > lim.warn_fraction * w.ticks
                        or w.max_tick_late_s > STALL_S):
            found.append(HealthWarning(
                "ticks_late", f"TRK: loop late, {w.ticks_late} ticks, max {w.max_tick_late_s:.2f}s",
                {"late": w.ticks_late, "of": w.ticks,
                 "max_late_s": round(w.max_tick_late_s, 3)}))
        kept = [h for h in found if self._due(h.kind)]
        for h in kept:
            self._last_warned[h.kind] = self._windows
        refusal = self._refusals(refused or {})
        if refusal is not None:
            kept.append(refusal)
        self.counters.warnings += len(kept)
        return kept

    def note_refused(self, totals: Mapping[str, int]) -> None:
        """The cumulative refusals by reason into the counters (for the record), no warning."""
        self.counters.refused = {r: n for r, n in sorted(totals.items()) if n}

    def _due(self, kind: str) -> bool:
        return self._windows - self._last_warned.get(kind, -REPEAT_WINDOWS) >= REPEAT_WINDOWS

    def _refusals(self, totals: Mapping[str, int]) -> HealthWarning | None:
        """The window's new refusals; one warning for the reasons due to be warned of."""
        before = self._refused_before
        new = {r: n - before.get(r, 0) for r, n in sorted(totals.items())
               if n > before.get(r, 0)}
        self._refused_before = dict(totals)
        self.note_refused(totals)
        due = sorted((r for r in new if self._due(f"refused:{r}")), key=lambda r: -new[r])
        if not due:
            return None
        for r in due:
            self._last_warned[f"refused:{r}"] = self._windows
        text = "TRK: refused " + ", ".join(f"{new[r]} {r}" for r in due)
        return HealthWarning("inputs_refused", text[:50], dict(new))


__all__ = ["HealthCounters", "HealthLimits", "HealthWarning", "InputHealth"]
