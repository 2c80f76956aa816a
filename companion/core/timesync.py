"""Mapping a remote clock's stamps onto the local clock.

A sensor or a peer stamps its messages with its own clock, which the local
clock does not share (different epoch, offset, drift). Each arrival gives one
sample of ``arrival - stamp`` = offset + latency; latency is never negative, so
the minimum over a sliding window is the tightest bound on the offset and the
least disturbed by delayed messages. A sliding window follows slow drift.
"""

from __future__ import annotations

import math
from collections import deque


class StampMapper:
    """Map a remote clock's stamps (s) onto the local clock with a min-filtered offset."""

    def __init__(self, window: int = 64) -> None:
        if window < 1:
            raise ValueError("window must be >= 1")
        self._offsets: deque[float] = deque(maxlen=window)

    def map(self, stamp_s: float, arrival_s: float) -> float:
        """Add the sample of this arrival; return the stamp on the local clock."""
        self._offsets.append(arrival_s - stamp_s)
        mapped = stamp_s + min(self._offsets)
        # A stamp can never be later than its own arrival.
        return min(mapped, arrival_s)

    @property
    def offset_s(self) -> float:
        """Current offset estimate (local - remote), NaN before any sample."""
        return min(self._offsets) if self._offsets else math.nan

    def reset(self) -> None:
        self._offsets.clear()
