"""Monte Carlo campaigns on a process pool and a Dask cluster: the figures of one core.

Each evaluation runs one small campaign serially, with ``--jobs 2`` and with
``--scheduler`` on a real ``distributed.LocalCluster`` (two worker processes on
loopback, started once for the module); the printed table and the JSON must
be equal, character for character. One test does it all, so that under
``pytest -n`` the serial figures and the cluster are never computed twice, on
two of pytest's worker processes.
"""

from __future__ import annotations

import argparse
import io
import sys
from collections.abc import Iterator
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import replace
from pathlib import Path

import pytest

from companion.cli import main
from companion.eval import estimation
from companion.eval.closed_loop import LAWS
from companion.eval.parallel import LOG_PERIOD_S, Progress, jobs_arg, map_runs, resolve_jobs

# Small campaigns: a few runs, a few simulated seconds, an estimator in the loop
# (so every run draws from its own seed).
CAMPAIGNS: dict[str, list[str]] = {
    "estimation": ["eval", "estimation", "--runs", "3", "--seed", "5"],
    "guidance": ["eval", "guidance", "--scenario", "paper-5.2", "--runs", "2",
                 "--estimator", "otsckf", "--duration", "20", "--seed", "5"],
    "coordination": ["eval", "coordination", "--runs", "2", "--duration", "10",
                     "--loss", "0.2", "--delay-s", "0.2", "--estimator", "otsckf",
                     "--seed", "5"],
}


@pytest.fixture(scope="module", autouse=True)
def _short_estimation_scenario() -> Iterator[None]:
    # The scenario travels inside each run's task, so the workers fly this one too.
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(estimation.SCENARIOS, "paper-5.1",
                   replace(estimation.SCENARIOS["paper-5.1"], duration_s=15.0))
        yield


def _campaign(argv: list[str], tmp: Path) -> tuple[str, str, str]:
    """(stdout, JSON, stderr) of one ``companion`` command line."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        assert main([*argv, "--json", str(tmp)]) == 0
    return out.getvalue(), tmp.read_text(), err.getvalue()


@pytest.fixture(scope="module")
def scheduler_address() -> Iterator[str]:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        yield str(cluster.scheduler_address)


def test_a_process_pool_and_a_dask_cluster_give_the_serial_figures(
        scheduler_address: str, tmp_path: Path) -> None:
    for name, argv in CAMPAIGNS.items():
        serial = _campaign([*argv, "--jobs", "1"], tmp_path / f"{name}-1.json")
        for how in (["--jobs", "2"], ["--scheduler", scheduler_address]):
            stdout, json_text, _ = _campaign([*argv, *how], tmp_path / f"{name}-{how[0]}.json")
            assert stdout == serial[0], (name, how)
            assert json_text == serial[1], (name, how)


def test_progress_lines_on_stderr_when_it_is_not_a_terminal(tmp_path: Path) -> None:
    _, _, err = _campaign(["eval", "guidance", "--runs", "2", "--duration", "5"],
                          tmp_path / "g.json")
    lines = err.splitlines()
    n = 2 * len(LAWS)
    assert lines[-1].startswith(f"guidance: {n}/{n} runs, ") and lines[-1].endswith(" s elapsed")
    assert all(line.startswith("guidance: ") and f"/{n} runs, " in line for line in lines)
    assert any(line.endswith(" s left") for line in lines)
    _, _, quiet = _campaign(["eval", "guidance", "--duration", "5", "--no-progress"],
                            tmp_path / "q.json")
    assert quiet == ""


def test_progress_logs_every_tenth_and_every_ten_seconds() -> None:
    now = [0.0]
    stream = io.StringIO()
    progress = Progress("estimation", 100, stream=stream, clock=lambda: now[0])
    for i in range(40):
        now[0] = 0.3 * (i + 1)
        progress.advance()
    assert stream.getvalue().splitlines() == [
        f"estimation: {n}/100 runs, {0.3 * n:.1f} s elapsed, ~{0.3 * (100 - n):.0f} s left"
        for n in (10, 20, 30, 40)]
    assert stream.getvalue().splitlines()[-1] == \
        "estimation: 40/100 runs, 12.0 s elapsed, ~18 s left"
    now[0] += LOG_PERIOD_S  # one slow run: a line although no tenth was crossed
    progress.advance()
    assert stream.getvalue().splitlines()[-1].startswith("estimation: 41/100 runs, 22.0 s")
    quiet = io.StringIO()
    off = Progress("estimation", 3, enabled=False, stream=quiet)
    for _ in range(3):
        off.advance()
    assert quiet.getvalue() == ""


def test_jobs_takes_a_count_zero_or_auto() -> None:
    assert jobs_arg("3") == 3
    assert jobs_arg("0") == jobs_arg("auto") == 0
    assert resolve_jobs(0) == resolve_jobs(jobs_arg("AUTO")) >= 1
    assert resolve_jobs(2) == 2
    for bad in ("-1", "two"):
        with pytest.raises(argparse.ArgumentTypeError):
            jobs_arg(bad)


def test_map_runs_keeps_the_run_order_on_a_pool() -> None:
    # The long sums first: the later, shorter ones finish before them.
    tasks = [range(k * 300_000) for k in range(8, 0, -1)]
    assert map_runs(sum, tasks, jobs=2, progress=False) == [sum(t) for t in tasks]


def test_scheduler_without_distributed_says_what_to_install(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    rc = main([*CAMPAIGNS["guidance"], "--scheduler", "tcp://127.0.0.1:1", "--no-progress",
               "--json", str(tmp_path / "g.json")])
    assert rc == 2
    assert "pip install companion[cluster]" in capsys.readouterr().err
