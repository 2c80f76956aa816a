"""Monte Carlo runs in run order: in this process, on a process pool, or on a Dask cluster.

Every evaluation hands :func:`iter_runs` / :func:`map_runs` a module-level
function and one task per run. Each task carries its own seed, derived from the
campaign's seed and the run's index only (``numpy.random.SeedSequence``), and
the function is pure in its task, so a run's figures do not depend on which
process runs it, or when; results come back in run order and the evaluation
reduces them in that order. Hence the figures are the same, bit for bit, for
any ``--jobs`` and with ``--scheduler``.

Why a Dask cluster (``distributed``) and not Ray for campaigns larger than one
machine: it is pure Python and pip-installable here (the ``cluster`` extra),
its ``LocalCluster`` gives the tests a real scheduler and worker processes on
loopback, and its futures are the process pool's model (submit a function of
one task, gather the result), so the two paths stay one small module. Ray would
bring its own runtime and object store for what is a map over independent runs.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import closing
from types import TracebackType
from typing import Any, TextIO, TypeVar

T = TypeVar("T")
R = TypeVar("R")

LOG_PERIOD_S = 10.0  # without a terminal: a progress line at least this often ...
LOG_FRACTION = 0.1  # ... and at every tenth of the runs
CONNECT_TIMEOUT_S = 30.0  # reaching the Dask scheduler


class ParallelError(RuntimeError):
    """The runs cannot be distributed as asked (no ``distributed``, no scheduler)."""


def jobs_arg(text: str) -> int:
    """``--jobs``: a number of worker processes; ``0`` or ``auto``: one per CPU."""
    if text.strip().lower() == "auto":
        return 0
    try:
        jobs = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--jobs wants a count or 'auto', got {text!r}") \
            from exc
    if jobs < 0:
        raise argparse.ArgumentTypeError(f"--jobs must be >= 0, got {jobs}")
    return jobs


def resolve_jobs(jobs: int) -> int:
    """The worker count ``jobs`` asks for: itself, or ``os.cpu_count()`` for 0."""
    return jobs if jobs >= 1 else (os.cpu_count() or 1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--jobs``, ``--scheduler`` and ``--no-progress``, the same on every evaluation."""
    parser.add_argument("--jobs", type=jobs_arg, default=1, metavar="N",
                        help="worker processes for the Monte Carlo runs; 0 or 'auto': one per "
                             "CPU (default 1: in this process). The figures are the same for "
                             "any N")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the Dask cluster whose scheduler is at ADDRESS, e.g. "
                             "tcp://127.0.0.1:8786 (needs pip install companion[cluster], and "
                             "companion on every worker); --jobs is then ignored. The figures "
                             "are the same as on one core")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (terminal) or progress lines (elsewhere) on "
                             "stderr")


class Progress:
    """Runs done, on stderr: a bar on a terminal, else a line every tenth or every 10 s.

    The lines (``estimation: 40/100 runs, 12.3 s elapsed, ~18 s left``) are what
    CI and log files keep of a long campaign; a bar's redraws would be noise there.
    """

    def __init__(self, label: str, total: int, enabled: bool = True,
                 stream: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label = label
        self.total = total
        self.enabled = enabled and total > 0
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock
        self.done = 0
        self.start_s = clock()
        self.logged_s = self.start_s
        self.bar: Any = None
        if self.enabled and _is_tty(self.stream):
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=label, unit="run", file=self.stream)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.bar is not None:
            self.bar.close()

    def advance(self) -> None:
        """One more run done."""
        before, self.done = self.done, self.done + 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
            return
        now = self.clock()
        step = max(1, math.ceil(LOG_FRACTION * self.total))
        if (self.done == self.total or self.done // step > before // step
                or now - self.logged_s >= LOG_PERIOD_S):
            self.logged_s = now
            print(self.line(now), file=self.stream, flush=True)

    def line(self, now_s: float) -> str:
        elapsed = now_s - self.start_s
        text = f"{self.label}: {self.done}/{self.total} runs, {elapsed:.1f} s elapsed"
        if self.done < self.total:
            left = elapsed / self.done * (self.total - self.done)
            text += f", ~{left:.0f} s left"
        return text


def _is_tty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def iter_runs(fn: Callable[[T], R], tasks: Sequence[T], jobs: int = 1,
              scheduler: str | None = None, progress_label: str = "runs",
              progress: bool = True) -> Iterator[R]:
    """``fn(task)`` for every task, yielded in task order as soon as each is in.

    ``fn`` must be a module-level function (it is pickled by reference) and pure
    in its task. ``scheduler``: a Dask scheduler's address (``jobs`` is then the
    cluster's business); else ``jobs`` worker processes (0: one per CPU; 1: this
    process, no pool). Results that finish early wait in order, so a reduction
    over them sees run 0, 1, 2, ... whatever the executor.
    """
    with Progress(progress_label, len(tasks), progress) as bar, \
            closing(_executor(fn, tasks, jobs, scheduler)) as done:
        waiting: dict[int, R] = {}
        next_index = 0
        for index, result in done:
            bar.advance()
            waiting[index] = result
            while next_index in waiting:
                yield waiting.pop(next_index)
                next_index += 1


def map_runs(fn: Callable[[T], R], tasks: Sequence[T], jobs: int = 1,
             scheduler: str | None = None, progress_label: str = "runs",
             progress: bool = True) -> list[R]:
    """:func:`iter_runs` as a list, in task order."""
    return list(iter_runs(fn, tasks, jobs, scheduler, progress_label, progress))


def _executor(fn: Callable[[T], R], tasks: Sequence[T], jobs: int, scheduler: str | None
              ) -> Generator[tuple[int, R], None, None]:
    """(task index, result) pairs in the order the runs finish."""
    workers = min(resolve_jobs(jobs), len(tasks))
    if scheduler is not None:
        return _on_cluster(fn, tasks, scheduler)
    if workers > 1:
        return _on_pool(fn, tasks, workers)
    return ((i, fn(task)) for i, task in enumerate(tasks))


def _pool_context(fn: Callable[..., Any]) -> multiprocessing.context.BaseContext:
    """Workers from a fork server (preloaded with ``fn``'s module), or spawned.

    Not ``fork``: the parent may have threads running (tqdm's monitor, a Dask
    client's event loop, pytest-timeout's watchdog, BLAS/OpenMP pools), and a
    forked child inherits their locks without the threads that would release
    them; Python 3.12 warns about it and 3.14 makes ``forkserver`` the POSIX
    default. The fork server starts once, imports numpy, scipy and the evaluation
    once, and forks workers from that clean single-threaded state, so a worker
    costs milliseconds instead of a second of imports. ``spawn`` where there is
    no fork server (Windows).
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        # Taken into account only when the server first starts.
        ctx.set_forkserver_preload([fn.__module__])
        return ctx
    return multiprocessing.get_context("spawn")


def _on_pool(fn: Callable[[T], R], tasks: Sequence[T], workers: int
             ) -> Generator[tuple[int, R], None, None]:
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context(fn))
    try:
        futures: dict[Future[R], int] = {pool.submit(fn, task): i
                                         for i, task in enumerate(tasks)}
        for future in as_completed(futures):
            yield futures[future], future.result()
    except BaseException:
        # A failed run, Ctrl-C or an abandoned campaign: do not start the rest.
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _on_cluster(fn: Callable[[T], R], tasks: Sequence[T], address: str
                ) -> Generator[tuple[int, R], None, None]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise ParallelError("--scheduler needs the Dask 'distributed' package: "
                            "pip install companion[cluster]") from exc
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S,  # type: ignore[no-untyped-call]
                        set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ParallelError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
    with client:
        # pure=False: every run is its own task, never merged with an equal-looking one.
        # A run the cluster re-executes (a worker lost) gives the same figures: its
        # seed is in its task.
        futures = client.map(fn, tasks, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        completed = as_completed(futures, loop=client.loop)  # type: ignore[no-untyped-call]
        del futures  # as_completed lets go of each one it hands out: the cluster frees it
        for future in completed:
            yield index[future.key], future.result()
