"""Helpers for the tests that run real asyncio services (MQTT buses, swarm links)."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Callable, Coroutine
from typing import Any, Protocol


class Runnable(Protocol):
    def run(self) -> Coroutine[Any, Any, Any]: ...


async def until(cond: Callable[[], bool], timeout_s: float = 10.0) -> None:
    """Wait (wall clock, polling) until ``cond()`` holds; AssertionError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.02)


@contextlib.asynccontextmanager
async def running(*services: Runnable) -> AsyncIterator[None]:
    """Each service's ``run()`` as a task for the block, cancelled and awaited after it."""
    tasks = [asyncio.create_task(s.run()) for s in services]
    try:
        yield
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
