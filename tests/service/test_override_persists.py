"""The pilot's override survives a restart: lockstep, and a real ``kill -9`` of ``companion run``.

The lockstep test restarts the service object on the same override file; the
process test kills the installed daemon with SIGKILL (no handler, no flush)
after the pilot's LOITER and starts it again against the same emulator, which
runs in its own process (``emulator_process``) and reports every DO_SET_MODE
or SET_MODE that reaches its autopilot. Before the override was kept, the
restarted daemon asked for GUIDED again 8.9 s after the pilot had chosen LOITER.
"""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from sim_vehicle import PLANE_GUIDED, PLANE_LOITER, SimVehicle, SimWorld
from test_daemon_signals import Daemon, _free_udp_port

from companion.service.engage_state import STATE_NAME, OverrideStore
from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict

HERE = Path(__file__).parent
REACH_S = 60.0


def _mode_requests(vehicle: SimVehicle) -> int:
    return sum(1 for r in vehicle.received if r.msg.get_type() == "COMMAND_LONG"
               and r.msg.command == 176)


async def _fly(vehicle: SimVehicle, store: OverrideStore, duration_s: float,
               events: list[tuple[float, Any]] = ()) -> TrackingService:
    world = SimWorld(vehicle)
    settings = settings_from_dict({"engage": {"auto_engage": True},
                                   "tracking": {"init_window_s": 1.0}})
    service = TrackingService(settings, world, override_store=store)
    world.attach(service)
    for t, action in events:
        world.at(t, action)
    await service.serve(duration_s)
    return service


async def test_restarted_service_keeps_the_override_until_the_pilot_hands_back(
        tmp_path: Path) -> None:
    store = OverrideStore(tmp_path / STATE_NAME)
    v = SimVehicle("ardupilot", seed=5, start_guided=False)
    first = await _fly(v, store, 40.0, [(20.0, lambda: v.set_mode(PLANE_LOITER))])
    assert first.stats.mode_requests == 1 and first.supervisor.state.value == "override"
    assert json.loads(store.path.read_text()) == {"override": True, "mode": "LOITER"}
    # The restart: a new service on the same file, the vehicle still in the pilot's LOITER.
    v2 = SimVehicle("ardupilot", seed=6, start_guided=False)
    second = await _fly(v2, store, 30.0, [(25.0, lambda: v2.set_mode(PLANE_GUIDED))])
    assert second.stats.mode_requests == 0 and _mode_requests(v2) == 0
    before = [r for r in v2.attitude_targets() if r.t_s < 25.0]
    assert before == []
    # The pilot selected GUIDED at 25 s: after handback_s of it, tracking, file gone.
    assert second.supervisor.state.value in ("tracking", "coasting")
    assert not store.path.exists()
    assert min(r.t_s for r in v2.attitude_targets()) >= 25.0 + 2.0


def test_a_torn_or_unreadable_override_file_counts_as_an_override(tmp_path: Path) -> None:
    p = tmp_path / STATE_NAME
    p.write_text('{"overr')
    r = OverrideStore(p).load()
    assert r.override and r.problem == "not JSON"
    assert not OverrideStore(tmp_path / "absent").load().override
    assert not OverrideStore(None).load().override
    OverrideStore(p).save("FBWA")
    assert OverrideStore(p).load().mode == "FBWA"
    assert [q.name for q in tmp_path.iterdir()] == [STATE_NAME]  # no temporary left
    OverrideStore(p).clear()
    assert not p.exists()


class EmulatorProcess:
    """``emulator_process`` in its own process; its event lines read on a thread."""

    def __init__(self, port: int) -> None:
        self.proc = subprocess.Popen([sys.executable, str(HERE / "emulator_process.py"),
                                      str(port)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.strip())

    def wait_for(self, line: str, timeout_s: float = REACH_S) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                got = self.lines.get(timeout=0.1)
            except queue.Empty:
                assert self.proc.poll() is None, f"emulator exited: {self.seen}"
                continue
            self.seen.append(got)
            if got == line:
                return
        raise AssertionError(f"no {line!r} within {timeout_s} s: {self.seen}")

    def drain(self) -> list[str]:
        while True:
            try:
                self.seen.append(self.lines.get_nowait())
            except queue.Empty:
                return self.seen

    def pilot(self, mode: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"pilot {mode}\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def test_kill_9_after_the_pilot_chose_loiter_then_restart_asks_for_no_mode(
        tmp_path: Path) -> None:
    port = _free_udp_port()
    config = tmp_path / "companion.toml"
    config.write_text("\n".join([
        "[vehicle]", f'connection = "udpout://127.0.0.1:{port}"',
        "[engage]", "auto_engage = true", "[tracking]", "init_window_s = 1.0",
        "[record]", f'directory = "{tmp_path / "records"}"']) + "\n")
    emu = EmulatorProcess(port)
    daemons: list[Daemon] = []
    try:
        emu.wait_for("ready")
        first = Daemon(config)
        daemons.append(first)
        first.wait_for("state=tracking")
        emu.wait_for("mode GUIDED")
        asked_first = sum(1 for line in emu.drain() if line.startswith("mode_request"))
        emu.pilot("LOITER")
        emu.wait_for("mode LOITER")
        first.wait_for("event=override ")  # logged once the file is written
        first.proc.send_signal(signal.SIGKILL)
        first.proc.wait(timeout=5.0)
        assert (tmp_path / "records" / STATE_NAME).exists()
        emu.drain()
        before = len(emu.seen)
        second = Daemon(config)
        daemons.append(second)
        second.wait_for("event=override_restored")
        second.wait_for("state=override")
        # The old daemon asked 8.9 s after the restart, once its new track was fresh:
        # wait until the new daemon has a track, and as long again as it took to ask.
        second.wait_for("event=track_started")
        time.sleep(3.0 + 1.0)  # retry_s and a margin: any request would be out by now
        after = [line for line in emu.drain()[before:] if line.startswith("mode_request")]
        print(f"\nkill -9 after the pilot's LOITER: mode requests before {asked_first}, "
              f"after the restart {len(after)}")
        assert asked_first == 1
        assert after == []
        assert emu.seen[-1] == "mode LOITER" or "mode GUIDED" not in emu.seen[before:]
        assert second.proc.poll() is None
    finally:
        for d in daemons:
            d.close()
        emu.close()
