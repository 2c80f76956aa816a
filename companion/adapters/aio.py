"""Stopping asyncio tasks within a bound, whatever a dependency does with cancellation.

A task is asked to stop with ``Task.cancel()``; it stops when the
``CancelledError`` reaches its top. A library that waits through
``asyncio.wait_for`` can lose that error on Python 3.11 (a cancellation that
arrives as the inner wait completes is dropped and the result returned), and
the task then goes on as if nothing had been asked. Two lines of defence:

- :func:`raise_if_cancelling` after such an await: the task's pending
  cancellation count (``Task.cancelling()``) survives the lost error, so the
  stop is honoured at the next statement.
- :func:`stop_tasks` asks again every ``RECANCEL_PERIOD_S`` and gives up after
  a bound, returning the tasks that would not stop instead of waiting forever;
  :func:`run_bounded` is ``asyncio.run`` whose final clean-up has that bound too.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Coroutine, Iterable
from typing import Any, TypeVar

T = TypeVar("T")

log = logging.getLogger("companion.tasks")

STOP_TIMEOUT_S = 1.0  # how long one owner waits for its tasks to stop (wall seconds)
RECANCEL_PERIOD_S = 0.05  # a task that swallowed its cancellation is asked again this often


def raise_if_cancelling() -> None:
    """Raise ``CancelledError`` if the current task was asked to stop and carried on."""
    task = asyncio.current_task()
    if task is not None and task.cancelling():
        raise asyncio.CancelledError


async def stop_tasks(tasks: Iterable[asyncio.Task[Any]], timeout_s: float = STOP_TIMEOUT_S,
                     what: str = "task") -> set[asyncio.Task[Any]]:
    """Cancel ``tasks`` and wait at most ``timeout_s`` (wall) for them to end.

    Returns the tasks still running after the bound (logged as an error; they
    are left behind rather than waited for). Exceptions of the tasks that ended
    are retrieved and logged, not raised: the caller is stopping.
    """
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    pending = {t for t in tasks if not t.done()}
    ended = {t for t in tasks if t.done()}
    while pending:
        for task in pending:
            task.cancel()
        remaining = deadline - loop.time()
        if remaining <= 0.0:
            break
        done, pending = await asyncio.wait(pending, timeout=min(RECANCEL_PERIOD_S, remaining))
        ended |= done
    for task in ended:
        if not task.cancelled() and task.exception() is not None:
            log.debug("%s %s ended with %r while stopping", what, task.get_name(),
                      task.exception())
    for task in pending:
        log.error("event=stop_timeout %s=%s bound_s=%.1f (left running)", what, task.get_name(),
                  timeout_s)
    return pending


class StuckTasksError(RuntimeError):
    """Tasks still running after their bounded stop (``run_bounded(strict=True)``)."""


def run_bounded(main: Coroutine[Any, Any, T], stop_timeout_s: float = STOP_TIMEOUT_S,
                strict: bool = False) -> T:
    """``asyncio.run(main)``, except that the tasks left at the end get a bounded stop.

    ``asyncio.run`` cancels the tasks still running when ``main`` returns and
    waits for all of them without a bound; one that swallows its cancellation
    would keep the process alive until it is killed. Here such a task is
    logged and left behind; with ``strict`` (tests) it raises
    :class:`StuckTasksError` instead.
    """
    loop = asyncio.new_event_loop()
    stuck: set[asyncio.Task[Any]] = set()
    try:
        asyncio.set_event_loop(loop)
        return loop.run_until_complete(main)
    finally:
        try:
            left = asyncio.all_tasks(loop)
            if left:
                stuck = loop.run_until_complete(
                    stop_tasks(left, stop_timeout_s, "leftover task"))
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.run_until_complete(loop.shutdown_default_executor())
        finally:
            asyncio.set_event_loop(None)
            loop.close()
        if stuck and strict:
            names = ", ".join(sorted(t.get_name() for t in stuck))
            raise StuckTasksError(f"{len(stuck)} task(s) would not stop: {names}")


__all__ = ["RECANCEL_PERIOD_S", "STOP_TIMEOUT_S", "StuckTasksError", "raise_if_cancelling",
           "run_bounded", "stop_tasks"]
