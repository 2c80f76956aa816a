"""The service's one clock: ``now_s()`` and ``async sleep(dt_s)``.

In flight it is the monotonic wall clock; in the demo and end-to-end tests the
emulator's simulated clock is injected instead (accelerated time), so one run
never mixes wall and simulated seconds.
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    def now_s(self) -> float:
        """Monotonic seconds."""
        ...

    async def sleep(self, dt_s: float) -> None:
        """Wait ``dt_s`` seconds of this clock."""
        ...


class MonotonicClock:
    """Wall-clock monotonic time (``time.monotonic``)."""

    def now_s(self) -> float:
        return time.monotonic()

    async def sleep(self, dt_s: float) -> None:
        await asyncio.sleep(max(dt_s, 0.0))
