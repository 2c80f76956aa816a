"""Simulated time for the emulator: real time, accelerated, or lockstep.

One :class:`SimClock` per emulator. Simulated time ``now_s()`` starts at 0 and
only moves when the emulator's simulation task advances it; everything in the
emulator (physics, telemetry stamps, ``time_boot_ms``, detection timestamps)
reads this one clock, and a companion service running in the same process may
share it (``await clock.sleep(dt_s)`` sleeps ``dt_s`` of *simulated* time).

Modes (:class:`ClockMode`):

- ``real``: simulated time follows the event loop's monotonic clock
  (speedup 1).
- ``accelerated``: simulated time runs ``speedup`` times faster than wall time,
  so ``sleep(dt_s)`` takes ``dt_s / speedup`` wall seconds. When the process
  cannot keep up, simulated time slows down rather than skipping steps (the
  simulation stays deterministic for a given input sequence).
- ``lockstep``: simulated time moves only when a test calls
  ``await emulator.advance(dt_s)``; no wall-clock waits at all.

The clock is an event scheduler: time advances to the earliest of the next
physics tick and the next sleeper's deadline, so a sleeper wakes exactly at its
deadline (not at the next physics tick).
"""

from __future__ import annotations

import asyncio
import enum
import heapq
import itertools
import math
from dataclasses import dataclass


class ClockMode(enum.Enum):
    REAL = "real"
    ACCELERATED = "accelerated"
    LOCKSTEP = "lockstep"


WARN_PERIOD_WALL_S = 10.0  # at most one "falling behind" warning per this many wall seconds


@dataclass
class Pace:
    """How an accelerated clock kept up: wall time given up, and the speed-up achieved."""

    requested_speedup: float
    slowed_wall_s: float = 0.0  # wall seconds by which simulated time was held back
    slowdowns: int = 0  # times it fell more than the allowed lag behind
    wall0_s: float = math.nan
    sim0_s: float = 0.0
    _warned_at_s: float = -math.inf

    def start(self, wall_s: float, sim_s: float) -> None:
        self.wall0_s, self.sim0_s = wall_s, sim_s

    def fell_behind(self, lag_wall_s: float, wall_s: float) -> bool:
        """Count a slowdown; True when it is time to tell the operator."""
        self.slowed_wall_s += lag_wall_s
        self.slowdowns += 1
        if wall_s - self._warned_at_s >= WARN_PERIOD_WALL_S:
            self._warned_at_s = wall_s
            return True
        return False

    def achieved_speedup(self, wall_s: float, sim_s: float) -> float:
        """Simulated seconds per wall second since the start (nan before it)."""
        elapsed = wall_s - self.wall0_s
        return (sim_s - self.sim0_s) / elapsed if elapsed > 0.0 else math.nan


class SimClock:
    """Simulated seconds since emulator start, with simulated-time sleeps."""

    def __init__(self, mode: ClockMode = ClockMode.ACCELERATED, speedup: float = 1.0) -> None:
        if not (math.isfinite(speedup) and speedup > 0.0):
            raise ValueError(f"speedup must be finite and > 0, got {speedup}")
        if mode is ClockMode.REAL:
            speedup = 1.0
        self.mode = mode
        self.speedup = speedup
        self._t_s = 0.0
        self._sleepers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._seq = itertools.count()
        self._failure: BaseException | None = None
        self.pace = Pace(speedup)

    def now_s(self) -> float:
        """Current simulated time (s since the emulator started)."""
        return self._t_s

    def time_boot_ms(self) -> int:
        """Simulated milliseconds since start, as MAVLink's ``time_boot_ms``."""
        return int(self._t_s * 1000.0) & 0xFFFFFFFF

    async def sleep(self, dt_s: float) -> None:
        """Sleep ``dt_s`` seconds of simulated time (``dt_s / speedup`` wall seconds)."""
        if not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be finite, got {dt_s}")
        await self.sleep_until(self._t_s + max(dt_s, 0.0))

    async def sleep_until(self, t_s: float) -> None:
        """Sleep until simulated time reaches ``t_s``."""
        if self._failure is not None:
            raise RuntimeError("the simulation stopped") from self._failure
        if t_s <= self._t_s:
            # Still yield, so a loop of zero sleeps cannot starve the simulation.
            await asyncio.sleep(0)
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        heapq.heappush(self._sleepers, (t_s, next(self._seq), fut))
        await fut

    def next_deadline_s(self) -> float:
        """Earliest pending sleeper deadline (inf when none)."""
        while self._sleepers and self._sleepers[0][2].done():
            heapq.heappop(self._sleepers)  # cancelled sleepers
        return self._sleepers[0][0] if self._sleepers else math.inf

    def advance_to(self, t_s: float) -> None:
        """Move simulated time forward to ``t_s`` and wake every sleeper due by then.

        Only the emulator's simulation task calls this.
        """
        if t_s < self._t_s:
            raise ValueError(f"time cannot go backwards ({t_s} < {self._t_s})")
        self._t_s = t_s
        while self._sleepers and self._sleepers[0][0] <= t_s:
            _, _, fut = heapq.heappop(self._sleepers)
            if not fut.done():
                fut.set_result(None)

    def fail(self, exc: BaseException) -> None:
        """The simulation died: every sleeper, now and later, raises instead of hanging."""
        self._failure = exc
        for _, _, fut in self._sleepers:
            if not fut.done():
                fut.set_exception(RuntimeError(f"the simulation stopped: {exc!r}"))
        self._sleepers.clear()

    def cancel_all(self) -> None:
        """Cancel every pending sleeper (emulator shutdown)."""
        for _, _, fut in self._sleepers:
            if not fut.done():
                fut.cancel()
        self._sleepers.clear()
