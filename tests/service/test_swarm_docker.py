"""docker/: the files agree with the real CLIs, the settings schema and the broker's setup.

Docker cannot run on the development machines, so the images are not built
here; what can be checked without it is: every companion config loads with the
service's own settings loader and points at its vehicle, every command line in
the compose file and the Dockerfiles parses with the real argument parsers, the
broker's ACL is the one the tests exercise, and the real mosquitto accepts the
broker configuration (paths moved to a temporary folder).
"""

from __future__ import annotations

import asyncio
import getpass
import json
import re
import shutil
import socket
import subprocess
import time
from pathlib import Path

import aiomqtt
import pytest

from companion.adapters.mqtt.broker import ACL, free_tcp_port
from companion.cli import build_parser as companion_parser
from companion.service.settings import load_settings
from sim_bridge.cli import build_parser as emulator_parser

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def _commands(text: str) -> list[list[str]]:
    """Every ``command:`` / ``CMD`` / ``ENTRYPOINT`` JSON list in a file."""
    return [json.loads(m) for m in re.findall(r'(?:command:|CMD|ENTRYPOINT)\s*(\[[^\]]*\])',
                                              text)]


@pytest.mark.parametrize("sysid", [1, 2, 3])
def test_each_companion_config_loads_and_points_at_its_vehicle(sysid: int) -> None:
    s = load_settings(DOCKER / "companion" / f"uav{sysid}.toml")
    assert s.vehicle.sysid == sysid
    assert s.vehicle.connection == f"udpout://emulator:{14550 + sysid - 1}"
    sw = s.swarm
    assert sw.enabled and sw.uav_id == f"uav{sysid}" and sw.host == "mosquitto"
    assert sw.password_file == f"/run/secrets/uav{sysid}_password" and not sw.password
    compose = (DOCKER / "compose.yaml").read_text()
    assert f"./companion/uav{sysid}.toml:/etc/companion/companion.toml:ro" in compose
    assert f"uav{sysid}_password:\n    file: ./secrets/uav{sysid}.password" in compose
    assert (DOCKER / "secrets" / f"uav{sysid}.password").read_text().strip()


def test_command_lines_parse_with_the_real_clis() -> None:
    compose = (DOCKER / "compose.yaml").read_text()
    cmds = _commands(compose)
    emulator = [c for c in cmds if "--scenario" in c]
    companions = [c for c in cmds if "--config" in c]
    assert len(emulator) == 1 and len(companions) == 3
    a = emulator_parser().parse_args(emulator[0])
    assert (a.scenario, a.vehicles, a.listen) == ("paper-5.4", 3, "udpin://0.0.0.0:14550")
    for c in companions:
        ns = companion_parser(["run", *c]).parse_args(["run", *c])
        assert ns.command == "run" and ns.wait_for_link
    comp_df = _commands((DOCKER / "companion.Dockerfile").read_text())
    assert comp_df[0] == ["companion", "run"]
    companion_parser(["run", *comp_df[1]]).parse_args(["run", *comp_df[1]])
    emu_df = _commands((DOCKER / "emulator.Dockerfile").read_text())
    assert emu_df[0] == ["sim-bridge"]
    emulator_parser().parse_args(emu_df[1])


def test_the_acl_is_the_one_the_tests_exercise() -> None:
    assert (DOCKER / "mosquitto" / "acl").read_text() == ACL
    start = (DOCKER / "mosquitto" / "start.sh").read_text()
    for sysid in (1, 2, 3):
        assert f"uav{sysid}" in start
    assert "/run/secrets/${user}_password" in start


@pytest.mark.skipif(shutil.which("mosquitto") is None and not Path("/usr/sbin/mosquitto").exists(),
                    reason="the Debian package mosquitto is not installed")
def test_mosquitto_accepts_the_broker_config_and_refuses_anonymous(tmp_path: Path) -> None:
    exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    passwd = shutil.which("mosquitto_passwd") or "/usr/bin/mosquitto_passwd"
    port = free_tcp_port()
    conf = (DOCKER / "mosquitto" / "mosquitto.conf").read_text()
    conf = conf.replace("/mosquitto/data", str(tmp_path)).replace(
        "listener 1883 0.0.0.0", f"listener {port} 127.0.0.1").replace(
        "log_dest stdout", f"log_dest file {tmp_path / 'log'}")
    (tmp_path / "mosquitto.conf").write_text(f"user {getpass.getuser()}\n{conf}")
    (tmp_path / "passwd").write_text("")
    subprocess.run([passwd, "-b", str(tmp_path / "passwd"), "uav1", "pw1"], check=True,
                   capture_output=True)
    shutil.copy(DOCKER / "mosquitto" / "acl", tmp_path / "acl")
    for f in ("passwd", "acl"):
        (tmp_path / f).chmod(0o600)
    proc = subprocess.Popen([exe, "-c", str(tmp_path / "mosquitto.conf")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 5.0
        while True:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                    break
            except OSError:
                assert time.monotonic() < deadline, "mosquitto did not listen"
                time.sleep(0.02)

        async def clients() -> None:
            async with aiomqtt.Client("127.0.0.1", port, username="uav1", password="pw1",
                                      timeout=3):
                pass
            with pytest.raises(aiomqtt.MqttError):
                async with aiomqtt.Client("127.0.0.1", port, timeout=3):
                    pass

        asyncio.run(clients())
    finally:
        proc.terminate()
        proc.wait(timeout=5)
        if proc.stderr:
            proc.stderr.close()
