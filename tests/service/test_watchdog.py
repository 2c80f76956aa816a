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

from companion.service.watchdog import SystemdNotifier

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


def test_the_daemon_says_ready_then_pings_from_its_loop(tmp_path: Path) -> None:
    sock = _notify_socket(tmp_path)
    env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": "1000000"}
    proc = subprocess.Popen([str(BIN / "companion"), "run", "--connection",
                             "udpin://127.0.0.1:0"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        got = _received(sock, 30.0, pings=10)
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
