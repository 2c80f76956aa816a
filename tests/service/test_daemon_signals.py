"""SIGTERM ends the real ``companion run`` within its bound in every state, record intact.

The daemon runs as its own process (the installed ``companion`` entry point), and
so do the emulator (``sim-bridge``) and Mosquitto; the test waits for the state's
log line, sends SIGTERM and times the exit. The states: waiting for the link,
tracking, link lost (the emulator killed), broker down, broker restarting. Each
state is tried ``SIGTERM_TRIES`` times (default 2; the figures in the README are
from ``SIGTERM_TRIES=20``). After each exit the flight record must read to its
end: every ``ticks.jsonl`` line is whole JSON, the last one the health record the
loop writes as it stops, and ``flight.tlog`` parses to its last frame.
"""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil

from companion.adapters.mqtt.broker import BrokerUnavailableError, MosquittoBroker, free_tcp_port
from companion.service.daemon import SHUTDOWN_BOUND_S

BIN = Path(sys.executable).parent
TRIES = int(os.environ.get("SIGTERM_TRIES", "2"))
REACH_S = 60.0  # to reach a state (generous: the machine may be loaded)


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Daemon:
    """``companion run`` in its own process; its log lines read on a thread."""

    def __init__(self, config: Path) -> None:
        self.proc = subprocess.Popen([str(BIN / "companion"), "run", "--config", str(config)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.log: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._reader.join(timeout=5.0)
        assert self.proc.stderr is not None
        self.proc.stderr.close()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.put(line)

    def wait_for(self, pattern: str, timeout_s: float = REACH_S) -> str:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                assert self.proc.poll() is None, "daemon exited:\n" + "".join(self.log)
                continue
            self.log.append(line)
            if rx.search(line):
                return line
        raise AssertionError(f"no {pattern!r} within {timeout_s} s:\n" + "".join(self.log))

    def terminate_timed(self) -> tuple[float, int]:
        t0 = time.monotonic()
        self.proc.send_signal(signal.SIGTERM)
        try:
            rc = self.proc.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError("SIGTERM did not end the daemon in 15 s:\n"
                                 + "".join(self.log)) from None
        return time.monotonic() - t0, rc


def _config(tmp: Path, connection: str, swarm: dict[str, object] | None = None) -> Path:
    lines = ["[vehicle]", f'connection = "{connection}"', "heartbeat_timeout_s = 1.0",
             "[engage]", "auto_engage = true", "[tracking]", "init_window_s = 1.0",
             "[record]", f'directory = "{tmp / "records"}"']
    if swarm:
        lines.append("[swarm]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in swarm.items()]
    path = tmp / "companion.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _check_record(tmp: Path) -> None:
    (folder,) = (tmp / "records").iterdir()
    text = (folder / "ticks.jsonl").read_text()
    assert text.endswith("\n")
    records = [json.loads(line) for line in text.splitlines()]
    assert records and records[-1]["kind"] == "health", records[-1:]
    tlog = mavutil.mavlink_connection(str(folder / "flight.tlog"))
    types: list[str] = []
    while (msg := tlog.recv_msg()) is not None:
        types.append(msg.get_type())
    tlog.close()
    assert "BAD_DATA" not in types


class Emulator:
    def __init__(self, port: int) -> None:
        self.proc = subprocess.Popen(
            [str(BIN / "sim-bridge"), "--scenario", "paper-5.3", "--seed", "3",
             "--listen", f"udpin://127.0.0.1:{port}", "--log-level", "WARNING"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait()


@pytest.fixture
def broker() -> Iterator[MosquittoBroker]:
    try:
        b = MosquittoBroker({"uav1": "pw-1"})
    except BrokerUnavailableError as exc:  # pragma: no cover - make test installs it
        pytest.skip(str(exc))
    with b:
        yield b


def _swarm(port: int) -> dict[str, object]:
    return {"enabled": True, "uav_id": "uav1", "port": port, "password": "pw-1",
            "reconnect_max_s": 1.0}


def _try(tmp: Path, connection: str, reach: list[str], swarm: dict[str, object] | None = None,
         between: object = None) -> float:
    tmp.mkdir()
    d = Daemon(_config(tmp, connection, swarm))
    try:
        for i, pattern in enumerate(reach):
            d.wait_for(pattern)
            if i == 0 and callable(between):
                between()
        time.sleep(0.3)  # a few ticks in the state
        elapsed_s, rc = d.terminate_timed()
    finally:
        d.close()
    assert rc == 0, "".join(d.log)
    _check_record(tmp)
    return elapsed_s


def _report(state: str, times: list[float]) -> None:
    print(f"\nSIGTERM to exit, {state}: {len(times)} tries, max {max(times):.2f} s, "
          f"mean {sum(times) / len(times):.2f} s")
    assert max(times) <= SHUTDOWN_BOUND_S, times


def test_sigterm_while_waiting_for_the_link(tmp_path: Path) -> None:
    port = _free_udp_port()
    times = [_try(tmp_path / str(k), f"udpin://127.0.0.1:{port}", ["state=wait_link"])
             for k in range(TRIES)]
    _report("waiting for the link", times)


def test_sigterm_while_tracking(tmp_path: Path) -> None:
    port = _free_udp_port()
    emu = Emulator(port)
    try:
        times = [_try(tmp_path / str(k), f"udpout://127.0.0.1:{port}", ["state=tracking"])
                 for k in range(TRIES)]
    finally:
        emu.kill()
    _report("tracking", times)


def test_sigterm_after_the_link_is_lost(tmp_path: Path) -> None:
    times = []
    for k in range(TRIES):
        port = _free_udp_port()
        emu = Emulator(port)
        try:
            times.append(_try(tmp_path / str(k), f"udpout://127.0.0.1:{port}",
                              ["state=tracking", "state=wait_link"], between=emu.kill))
        finally:
            emu.kill()
    _report("link lost", times)


def test_sigterm_while_the_broker_is_down(tmp_path: Path) -> None:
    link, mqtt = _free_udp_port(), free_tcp_port()
    times = [_try(tmp_path / str(k), f"udpin://127.0.0.1:{link}",
                  ["mqtt event=disconnected", "mqtt event=disconnected"], _swarm(mqtt))
             for k in range(TRIES)]
    _report("broker down", times)


def test_sigterm_while_the_broker_restarts(tmp_path: Path, broker: MosquittoBroker) -> None:
    link = _free_udp_port()

    def restart() -> None:
        broker.kill()
        broker.start()

    times = [_try(tmp_path / str(k), f"udpin://127.0.0.1:{link}",
                  ["mqtt event=connected", "mqtt event=disconnected"], _swarm(broker.port),
                  between=restart)
             for k in range(TRIES)]
    _report("broker restarting", times)
