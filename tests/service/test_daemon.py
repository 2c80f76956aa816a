"""``companion run``: settings checked before anything opens, then the real daemon path."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from companion.cli import main
from companion.service import daemon
from companion.service.settings import settings_from_dict
from sim_bridge.endpoint import Emulator, EmulatorConfig

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "companion.toml"


def test_check_prints_the_settings(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--config", str(EXAMPLE), "--check"]) == 0
    out = capsys.readouterr().out
    assert "tracking.rate_hz = 20.0" in out and "vehicle.compid = 191" in out


def test_a_bad_setting_stops_the_daemon_with_its_name(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[vehicle]\npersonality = "ardupilot"\n[command]\nmode = "body_rate"\n')
    assert main(["run", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "command.mode = 'body_rate': refused" in err and "ignores" in err
    assert main(["run", "--connection", "udp://nowhere:1", "--check"]) == 2


async def test_daemon_flies_against_the_emulator_in_real_time(tmp_path: Path) -> None:
    # Real time (speedup 1): the daemon's own monotonic wall clock and the emulator agree.
    async with Emulator(EmulatorConfig(scenario="paper-5.3", speedup=1.0, seed=3)) as emu:
        host, port = emu.address(1)
        settings = settings_from_dict({
            "vehicle": {"connection": f"udpout://{host}:{port}"},
            "engage": {"auto_engage": True},
            "tracking": {"init_window_s": 1.0},
            "record": {"directory": str(tmp_path)}})
        rc = await daemon.run_service(settings, duration_s=4.0)
        assert rc == 0
        await emu.clock.sleep(0.1)  # let the emulator read the last datagrams in flight
        assert emu.vehicles[1].mode_name == "GUIDED"
        sent = emu.stats.set_attitude_target[1]
    assert sent > 20  # about 20 Hz once engaged (track after 1 s, GUIDED at the next heartbeat)
    (record,) = tmp_path.iterdir()
    ticks = [json.loads(line) for line in (record / "ticks.jsonl").read_text().splitlines()]
    assert sum(1 for t in ticks if t.get("sent")) == sent
    assert (record / "flight.tlog").stat().st_size > 1000


def test_run_service_reports_a_link_that_cannot_open() -> None:
    settings = settings_from_dict({"vehicle": {"connection": "udpin://192.0.2.1:14550"}})
    assert asyncio.run(daemon.run_service(settings, duration_s=0.1)) == 1


async def test_a_dropped_tcp_link_is_reopened(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(daemon, "RECONNECT_S", 0.2)
    connections: list[int] = []

    async def autopilot(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        from tracking_dialect import mavlink

        connections.append(1)
        writer.write(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 12, 4,
            3).pack(mavlink.MAVLink(None, 1, 1)))
        await writer.drain()
        await asyncio.sleep(0.3)
        writer.close()  # the autopilot restarts

    server = await asyncio.start_server(autopilot, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    settings = settings_from_dict({"vehicle": {"connection": f"tcpout://127.0.0.1:{port}"}})
    rc = await daemon.run_service(settings, duration_s=2.0)
    server.close()
    await server.wait_closed()
    assert rc == 0 and len(connections) >= 3


def test_check_reports_every_path_and_cpu_this_host_cannot_honour(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("\n".join([
        "[record]", 'directory = "/proc/nope"',
        "[realtime]", 'cpu_affinity = "0-999"',
        "[swarm]", "enabled = true", f'password_file = "{tmp_path / "absent"}"',
        "[status]", f'alive_file = "{tmp_path / "file" / "alive"}"']) + "\n")
    (tmp_path / "file").write_text("")  # a file where a folder should be
    for extra in (["--check"], ["--duration", "0.1"]):  # --check and the real start alike
        assert main(["run", "--config", str(cfg), *extra]) == 2
        err = capsys.readouterr().err.splitlines()
        assert "Traceback" not in "\n".join(err)
        assert [line.split(" = ")[0] for line in err] == [
            "companion run: record.directory", "companion run: status.alive_file",
            "companion run: swarm.password_file", "companion run: realtime.cpu_affinity"]
        assert "cannot create files there" in err[0] and "cannot read" in err[2]
        assert "are not available here" in err[3]
    assert not Path("/proc/nope").exists()


def test_check_creates_nothing_it_probes(tmp_path: Path) -> None:
    from companion.service.preflight import folder_problem, host_problems

    deep = tmp_path / "a" / "b" / "c"
    assert folder_problem(deep) is None and not (tmp_path / "a").exists()
    s = settings_from_dict({"record": {"directory": str(deep)},
                            "realtime": {"cpu_affinity": "0"}})
    assert host_problems(s, available_cpus=frozenset({0})) == []
    s = settings_from_dict({"engage": {"state_file": str(tmp_path)}})
    assert host_problems(s) == [f"engage.state_file = {str(tmp_path)!r}: {tmp_path} is a "
                                "folder, not the override file"]
    assert list(tmp_path.iterdir()) == []
