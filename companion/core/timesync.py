"""Mapping a remote clock's stamps onto the local clock, robust to outliers.

A sensor or a peer stamps its messages with its own clock, which the local
clock does not share (different epoch, offset, drift). Each arrival gives one
sample of ``d = arrival - stamp`` = offset + latency; latency is never
negative, so the minimum over a sliding window is the tightest bound on the
offset and the least disturbed by delayed messages. A sliding window follows
slow drift.

A plain minimum is captured by one stamp from the future (a wrong or forged
stamp): its small ``d`` becomes the offset and every genuine stamp after it
maps too early, so looks old. So a sample is an *outlier* when

    d < median(window) - outlier_s,

i.e. its stamp maps more than ``outlier_s`` after the arrival of a typically
delayed sample; an outlier is refused and never enters the window, and the
offset is the minimum of the window's samples that pass the same test
(so one that came in while the window was nearly empty is dropped as soon
as the median has moved). One sample can lower the offset by at most
``outlier_s``, and moving the median takes half the window. A real step of
the remote clock (all later samples outliers, none admitted in between) is
followed once such samples have agreed within ``outlier_s`` for
``reanchor_s`` of arrival time: the window restarts from them.
"""

from __future__ import annotations

import math
import statistics
from collections import deque


class StampMapper:
    """Map a remote clock's stamps (s) onto the local clock (see the module docstring).

    ``window``: samples kept (>= 1); ``outlier_s`` (s, > 0, inf = never refuse):
    how far below the window's median a sample may be; ``reanchor_s`` (s, >= 0):
    how long consistent outliers must persist before they are taken as a real
    clock step; ``reanchor_count``: and how many of them at least.
    """

    def __init__(self, window: int = 64, outlier_s: float = 0.5, reanchor_s: float = 2.0,
                 reanchor_count: int = 5) -> None:
        if window < 1:
            raise ValueError("window must be >= 1")
        if not outlier_s > 0.0:
            raise ValueError("outlier_s must be > 0 s")
        if not (reanchor_s >= 0.0 and reanchor_count >= 1):
            raise ValueError("reanchor_s must be >= 0 s and reanchor_count >= 1")
        self.outlier_s = outlier_s
        self.reanchor_s = reanchor_s
        self.reanchor_count = reanchor_count
        self._offsets: deque[float] = deque(maxlen=window)
        # (arrival_s, d) of the outliers in a row since the last admitted sample
        self._pending: deque[tuple[float, float]] = deque(maxlen=max(window, reanchor_count))
        self.outliers = 0
        self.reanchors = 0

    def map_or_refuse(self, stamp_s: float, arrival_s: float) -> float | None:
        """The stamp on the local clock, or None if the sample is an outlier (refused)."""
        d = arrival_s - stamp_s
        if not math.isfinite(d):
            self.outliers += 1
            return None
        if self._offsets and d < self._median() - self.outlier_s:
            self.outliers += 1
            if self._reanchored(arrival_s, d):
                return min(stamp_s + self.offset_s, arrival_s)
            return None
        self._pending.clear()
        self._offsets.append(d)
        # A stamp can never be later than its own arrival.
        return min(stamp_s + self.offset_s, arrival_s)

    def map(self, stamp_s: float, arrival_s: float) -> float:
        """The stamp on the local clock; an outlier maps with the current offset (never
        after its arrival) and leaves the estimate alone."""
        mapped = self.map_or_refuse(stamp_s, arrival_s)
        if mapped is not None:
            return mapped
        offset = self.offset_s
        if not math.isfinite(stamp_s) or math.isnan(offset):
            return arrival_s
        return min(stamp_s + offset, arrival_s)

    def _median(self) -> float:
        return statistics.median(self._offsets)

    def _reanchored(self, arrival_s: float, d: float) -> bool:
        """Count one outlier in a run; True if the run has become a real clock step."""
        pending = self._pending
        pending.append((arrival_s, d))
        ds = [p[1] for p in pending]
        while ds and max(ds) - min(ds) > self.outlier_s:  # keep only those that agree
            pending.popleft()
            ds.pop(0)
        if (len(pending) >= self.reanchor_count
                and pending[-1][0] - pending[0][0] >= self.reanchor_s):
            self._offsets.clear()
            self._offsets.extend(ds)
            pending.clear()
            self.reanchors += 1
            return True
        return False

    @property
    def offset_s(self) -> float:
        """Current offset estimate (local - remote), NaN before any sample."""
        if not self._offsets:
            return math.nan
        floor = self._median() - self.outlier_s
        return min(d for d in self._offsets if d >= floor)

    def reset(self) -> None:
        self._offsets.clear()
        self._pending.clear()
