"""Bounded task stops, against tasks that swallow their cancellation."""

from __future__ import annotations

import asyncio
import contextlib
import time

import pytest

from companion.adapters.aio import StuckTasksError, raise_if_cancelling, run_bounded, stop_tasks


async def _swallow_once(event: asyncio.Event) -> None:
    """Loses the first cancellation (as a racing asyncio.wait_for can), then waits for work."""
    with contextlib.suppress(asyncio.CancelledError):
        await asyncio.sleep(10.0)
    await event.wait()


async def _swallow_always(release: list[bool]) -> None:
    while not release:
        try:
            await asyncio.sleep(10.0)
        except asyncio.CancelledError:
            continue


def test_a_task_that_swallowed_its_cancellation_is_asked_again_and_stops() -> None:
    async def main() -> float:
        task = asyncio.create_task(_swallow_once(asyncio.Event()))
        await asyncio.sleep(0)
        t0 = time.monotonic()
        left = await stop_tasks([task], timeout_s=2.0)
        assert not left and task.cancelled()
        return time.monotonic() - t0

    assert run_bounded(main()) < 1.0


def test_a_task_that_never_stops_is_left_behind_after_the_bound() -> None:
    async def main() -> None:
        release: list[bool] = []
        task = asyncio.create_task(_swallow_always(release), name="stubborn")
        await asyncio.sleep(0)
        t0 = time.monotonic()
        left = await stop_tasks([task], timeout_s=0.3)
        waited_s = time.monotonic() - t0
        assert left == {task}
        assert 0.3 <= waited_s < 1.5
        release.append(True)
        task.cancel()
        await asyncio.wait([task])

    run_bounded(main())


def test_raise_if_cancelling_honours_a_cancellation_that_was_lost() -> None:
    async def worker(steps: list[str]) -> None:
        try:
            await asyncio.sleep(10.0)
        except asyncio.CancelledError:
            steps.append("lost")
        raise_if_cancelling()
        steps.append("carried on")  # pragma: no cover - must not be reached

    async def main() -> list[str]:
        steps: list[str] = []
        task = asyncio.create_task(worker(steps))
        await asyncio.sleep(0)
        task.cancel()
        await asyncio.wait([task], timeout=1.0)
        assert task.cancelled()
        return steps

    assert run_bounded(main()) == ["lost"]


def test_raise_if_cancelling_is_silent_when_nothing_was_asked() -> None:
    async def main() -> None:
        raise_if_cancelling()

    run_bounded(main())


def test_run_bounded_ends_even_when_a_leftover_task_will_not_stop() -> None:
    kept: list[asyncio.Task[None]] = []

    async def main() -> int:
        kept.append(asyncio.create_task(_swallow_always([]), name="stubborn"))
        await asyncio.sleep(0)
        return 7

    t0 = time.monotonic()
    with pytest.raises(StuckTasksError, match="stubborn"):
        run_bounded(main(), stop_timeout_s=0.2, strict=True)
    assert time.monotonic() - t0 < 2.0
    t0 = time.monotonic()
    assert run_bounded(main(), stop_timeout_s=0.2) == 7  # not strict: logged, left behind
    assert time.monotonic() - t0 < 2.0
