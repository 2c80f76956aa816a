"""The systemd protocol: READY once the loop runs, WATCHDOG pings paced on the loop's clock."""

from __future__ import annotations

import itertools
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.service.watchdog import AliveFile, SystemdNotifier

BIN = Path(sys.executable).parent


def _notify_socket(tmp: Path) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(str(tmp / "notify"))
    s.settimeout(0.2)
    return s


def _received(s: socket.socket, for_s: float, pings: int = 0) -> list[tuple[float, str]]:
    """What arrives within ``for_s`` (or until ``pings`` WATCHDOG=1 have)."""
    out: list[tuple[float, str]] = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < for_s and not (
            pings and sum(m == "WATCHDOG=1" for _, m in out) >= pings):
        try:
            data = s.recv(4096)
        except TimeoutError:
            continue
        out += [(time.monotonic() - t0, line) for line in data.decode().splitlines()]
    return out


def test_pings_every_half_period_on_the_given_clock_and_survive_a_vanished_socket(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sock = _notify_socket(tmp_path)
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify"))
    monkeypatch.setenv("WATCHDOG_USEC", "4000000")
    n = SystemdNotifier()
    assert n.enabled and n.watchdog_s == 4.0
    for t_s in (0.0, 0.5, 1.9, 2.0, 2.1, 3.9, 4.0):  # pings at 0, 2 and 4 s
        n.alive(t_s)
    assert n.pings == 3
    assert [m for _, m in _received(sock, 0.3)] == ["WATCHDOG=1"] * 3
    sock.close()
    os.unlink(tmp_path / "notify")  # systemd gone: logged once, the loop flies on
    n.alive(10.0)
    assert n.pings == 3
    n.close()


def test_outside_systemd_nothing_is_sent(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    with SystemdNotifier() as n:
        n.ready("x")
        n.alive(0.0)
        assert not n.enabled and n.pings == 0


def test_the_alive_file_is_renewed_on_the_loop_clock_and_a_failure_logged_once(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "alive"
    f = AliveFile(str(path), period_s=1.0)
    for t_s in (0.0, 0.4, 0.99, 1.0, 1.5, 2.2):
        f.alive(t_s)
    assert path.exists() and f.touches == 3  # at 0, 1.0 and 2.2
    os.utime(path, (0.0, 0.0))
    f.alive(3.3)
    assert path.stat().st_mtime > 1e9  # renewed to now, not left at the epoch
    AliveFile("").alive(0.0)  # disabled: nothing to do
    blocked = AliveFile(str(tmp_path / "no-such-dir" / "alive"), period_s=1.0)
    for t_s in range(5):
        blocked.alive(float(t_s))
    assert blocked.touches == 0
    assert sum("alive_file_failed" in r.getMessage() for r in caplog.records) == 1


def test_the_daemon_says_ready_then_pings_from_its_loop(tmp_path: Path) -> None:
    sock = _notify_socket(tmp_path)
    env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": "1000000"}
    alive = tmp_path / "alive"
    config = tmp_path / "companion.toml"
    config.write_text(f'[status]\nalive_file = "{alive}"\n')
    proc = subprocess.Popen([str(BIN / "companion"), "run", "--config", str(config),
                             "--connection", "udpin://127.0.0.1:0"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        got = _received(sock, 30.0, pings=10)
        # The container healthcheck's view: renewed within the last 2 s of wall time.
        assert time.time() - alive.stat().st_mtime < 2.0
    finally:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=15.0)
        sock.close()
    lines = [m for _, m in got]
    assert rc == 0
    assert lines[0] == "READY=1", lines[:3]
    pings = [t for t, m in got if m == "WATCHDOG=1"]
    assert len(pings) >= 10, lines  # every 0.5 s once the loop runs
    gaps = [b - a for a, b in itertools.pairwise(pings)]
    assert max(gaps) < 1.0, gaps  # never a watchdog period without one
