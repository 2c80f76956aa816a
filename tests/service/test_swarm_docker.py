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
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import aiomqtt
import pytest
import yaml

from companion.adapters.mqtt.broker import ACL, free_tcp_port
from companion.cli import build_parser as companion_parser
from companion.service.settings import load_settings
from sim_bridge.cli import build_parser as emulator_parser

DOCKER = Path(__file__).resolve().parents[2] / "docker"
BIN = Path(sys.executable).parent


def _commands(text: str) -> list[list[str]]:
    """Every ``command:`` / ``CMD`` / ``ENTRYPOINT`` JSON list in a file (not a healthcheck's)."""
    return [json.loads(m) for m in re.findall(
        r'^(?:\s*command:|CMD|ENTRYPOINT)\s*(\[[^\]]*\])', text, re.M)]


def _compose() -> dict[str, Any]:
    doc = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    assert isinstance(doc, dict)
    return doc


@pytest.mark.parametrize("sysid", [1, 2, 3])
def test_each_companion_config_loads_and_points_at_its_vehicle(sysid: int) -> None:
    s = load_settings(DOCKER / "companion" / f"uav{sysid}.toml")
    assert s.vehicle.connection == f"udpout://emulator:{14550 + sysid - 1}"
    assert s.vehicle.sysid == sysid
    sw = s.swarm
    assert sw.enabled and sw.uav_id == f"uav{sysid}" and sw.host == "mosquitto"
    assert sw.password_file == f"/credentials/uav{sysid}/password" and not sw.password
    assert s.status.alive_file == "/tmp/companion.alive"
    # MAVLink 2 signing on, with the generated passphrase the emulator reads too.
    assert s.vehicle.signing_passphrase_file == "/credentials/signing/password"
    assert s.vehicle.signing_timestamp_file and not s.vehicle.signing_passphrase
    svc = _compose()["services"][f"uav{sysid}"]
    # Its config, its own credentials only (read-only; not another UAV's), the signing key.
    assert svc["volumes"] == [f"./companion/uav{sysid}.toml:/etc/companion/companion.toml:ro",
                              f"uav{sysid}-credentials:/credentials/uav{sysid}:ro",
                              "signing-key:/credentials/signing:ro"]


def test_no_password_is_committed_and_each_is_generated_once(tmp_path: Path) -> None:
    assert not (DOCKER / "secrets").exists()
    script = DOCKER / "credentials.sh"
    first = subprocess.run(["sh", str(script), str(tmp_path), "uav1", "uav2", "uav3"],
                           capture_output=True, text=True, check=True)
    assert first.stdout.count("generated") == 3
    pws = {u: (tmp_path / u / "password").read_text().strip() for u in ("uav1", "uav2", "uav3")}
    assert len(set(pws.values())) == 3 and all(len(p) >= 32 for p in pws.values())
    again = subprocess.run(["sh", str(script), str(tmp_path), "uav1", "uav2", "uav3"],
                           capture_output=True, text=True, check=True)
    assert again.stdout.count("kept") == 3
    assert pws == {u: (tmp_path / u / "password").read_text().strip() for u in pws}
    bad = subprocess.run(["sh", str(script), str(tmp_path), "../etc"], capture_output=True,
                         text=True, check=False)
    assert bad.returncode == 2 and "bad user name" in bad.stderr
    # The compose file runs it once, into one named volume per UAV, before the broker.
    c = _compose()
    cred = c["services"]["credentials"]
    assert cred["entrypoint"] == ["/bin/sh", "/opt/companion/docker/credentials.sh"]
    assert cred["command"] == ["/credentials", "uav1", "uav2", "uav3", "signing"]
    assert c["services"]["mosquitto"]["depends_on"]["credentials"]["condition"] == \
        "service_completed_successfully"
    assert set(c["volumes"]) == {"uav1-credentials", "uav2-credentials", "uav3-credentials",
                                 "signing-key"}


def test_services_run_unprivileged_with_pinned_images_and_healthchecks() -> None:
    services = _compose()["services"]
    for name, svc in services.items():
        image = svc["image"]
        assert ":" in image and not image.endswith(":latest"), (name, image)
        if name != "credentials":  # a one-shot that exits
            df = svc.get("build", {}).get("dockerfile")
            text = (DOCKER.parent / df).read_text() if df else ""
            assert "healthcheck" in svc or "HEALTHCHECK" in text, name
            assert svc.get("user") or re.search(r"^USER (?!root)", text, re.M), name
    for df in ("companion.Dockerfile", "emulator.Dockerfile"):
        text = (DOCKER / df).read_text()
        base = re.search(r"^FROM (\S+)", text, re.M)
        assert base and re.fullmatch(r"python:\d+\.\d+\.\d+-slim-\w+", base.group(1)), df
        assert "pip install --require-hashes --no-deps -r requirements.lock" in text
        assert "pip install --no-deps ." in text


def test_ports_are_published_on_the_host_loopback_only() -> None:
    services = _compose()["services"]
    published = {name: svc.get("ports", []) for name, svc in services.items()}
    assert published["emulator"] == ["127.0.0.1:5760-5762:5760-5762"]  # a host GCS
    assert published["mosquitto"] == ["127.0.0.1:1883:1883"]
    for i in (1, 2, 3):
        assert published[f"uav{i}"] == [f"127.0.0.1:{8320 + i}:8321"]  # live views
        live = load_settings(DOCKER / "companion" / f"uav{i}.toml").live
        assert live.enabled and live.port == 8321


def _healthcheck(name: str) -> list[str]:
    test = _compose()["services"][name]["healthcheck"]["test"]
    assert isinstance(test, list) and test[0] in ("CMD", "CMD-SHELL")
    return [str(x) for x in test]


def test_the_emulator_healthcheck_passes_while_it_serves_and_fails_after(tmp_path: Path) -> None:
    port = free_tcp_port()
    cmd = _healthcheck("emulator")
    assert cmd[:3] == ["CMD", "python", "-c"]
    probe = [sys.executable, "-c", cmd[3].replace("5760", str(port))]
    emu = subprocess.Popen([str(BIN / "sim-bridge"), "--scenario", "paper-5.4", "--vehicles", "3",
                            "--listen", "udpin://127.0.0.1:0", "--gcs",
                            f"tcpin://127.0.0.1:{port}"], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    try:
        assert emu.stdout is not None
        for line in emu.stdout:  # one line per link once all are open
            if f"sysid 3 tcpin://127.0.0.1:{port + 2}" in line:
                break
        assert subprocess.run(probe, capture_output=True, timeout=10).returncode == 0
    finally:
        emu.terminate()
        emu.wait(timeout=10)
        if emu.stdout:
            emu.stdout.close()
    assert subprocess.run(probe, capture_output=True, timeout=10).returncode != 0


def test_the_companion_healthcheck_reads_the_alive_file_age(tmp_path: Path) -> None:
    text = (DOCKER / "companion.Dockerfile").read_text()
    m = re.search(r'HEALTHCHECK .*\n\s*CMD (\[.*\])', text)
    assert m, "no HEALTHCHECK in companion.Dockerfile"
    cmd = json.loads(m.group(1))
    alive = tmp_path / "alive"
    probe = [sys.executable, "-c", cmd[2].replace("/tmp/companion.alive", str(alive))]
    assert cmd[:2] == ["python", "-c"]
    assert subprocess.run(probe, capture_output=True).returncode != 0  # never written
    alive.touch()
    assert subprocess.run(probe, capture_output=True).returncode == 0
    old = time.time() - 30.0
    os.utime(alive, (old, old))
    assert subprocess.run(probe, capture_output=True).returncode == 1  # the loop stopped


def test_the_lock_pins_every_runtime_dependency_with_hashes() -> None:
    import tomllib

    from packaging.requirements import Requirement

    lock = (DOCKER / "requirements.lock").read_text()
    pinned = dict(re.findall(r"^([A-Za-z0-9_.-]+)==(\S+) \\$", lock, re.M))
    assert pinned and "/opt/" not in lock and "--index-url" not in lock
    norm = {k.lower().replace("_", "-"): v for k, v in pinned.items()}
    # Each pin carries its hashes (pip --require-hashes refuses a lock without them).
    for block in re.split(r"\n(?=[A-Za-z0-9_.-]+==)", lock.split("\n\n", 1)[1]):
        assert "--hash=sha256:" in block, block.splitlines()[0]
    deps = tomllib.loads((DOCKER.parent / "pyproject.toml").read_text())["project"]["dependencies"]
    for dep in deps:
        req = Requirement(dep)
        name = req.name.lower().replace("_", "-")
        assert name in norm, f"{name} missing from docker/requirements.lock (run make lock)"
        assert req.specifier.contains(norm[name]), (name, norm[name], str(req.specifier))


def test_command_lines_parse_with_the_real_clis() -> None:
    compose = (DOCKER / "compose.yaml").read_text()
    cmds = _commands(compose)
    emulator = [c for c in cmds if "--scenario" in c]
    companions = [c for c in cmds if "--config" in c]
    assert len(emulator) == 1 and len(companions) == 3
    a = emulator_parser().parse_args(emulator[0])
    assert (a.scenario, a.vehicles, a.listen) == ("paper-5.4", 3, "udpin://0.0.0.0:14550")
    assert a.gcs == "tcpin://0.0.0.0:5760"
    assert a.signing_passphrase_file == "/credentials/signing/password"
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
    assert "/credentials/${user}/password" in start


@pytest.mark.skipif(shutil.which("mosquitto") is None and not Path("/usr/sbin/mosquitto").exists(),
                    reason="the Debian package mosquitto is not installed")
def test_mosquitto_accepts_the_broker_config_and_refuses_anonymous(tmp_path: Path) -> None:
    """The broker's own start script, run as it is (paths moved): generated passwords work."""
    exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    port = free_tcp_port()
    creds, data, conf_dir = tmp_path / "credentials", tmp_path / "data", tmp_path / "config"
    data.mkdir()
    shutil.copytree(DOCKER / "mosquitto", conf_dir)
    subprocess.run(["sh", str(DOCKER / "credentials.sh"), str(creds), "uav1", "uav2", "uav3"],
                   check=True, capture_output=True)
    conf = (conf_dir / "mosquitto.conf").read_text()
    conf = conf.replace("/mosquitto/data", str(data)).replace(
        "listener 1883 0.0.0.0", f"listener {port} 127.0.0.1").replace(
        "log_dest stdout", f"log_dest file {tmp_path / 'log'}")
    (conf_dir / "mosquitto.conf").write_text(f"user {getpass.getuser()}\n{conf}")
    start = (conf_dir / "start.sh").read_text()
    start = start.replace("/mosquitto/data", str(data)).replace(
        "/mosquitto/config", str(conf_dir)).replace("/credentials/", f"{creds}/").replace(
        "exec mosquitto ", f"exec {exe} ")
    (conf_dir / "start.sh").write_text(start)
    pw1 = (creds / "uav1" / "password").read_text().strip()
    proc = subprocess.Popen(["sh", str(conf_dir / "start.sh")],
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
            async with aiomqtt.Client("127.0.0.1", port, username="uav1", password=pw1,
                                      timeout=3):
                pass
            with pytest.raises(aiomqtt.MqttError):
                async with aiomqtt.Client("127.0.0.1", port, username="uav1",
                                          password="not-it", timeout=3):
                    pass
            with pytest.raises(aiomqtt.MqttError):
                async with aiomqtt.Client("127.0.0.1", port, timeout=3):
                    pass

        asyncio.run(clients())
        # The compose healthcheck, as compose runs it ($$ is compose's escaped $).
        health = _healthcheck("mosquitto")[1].replace("$$", "$").replace(
            "-p 1883", f"-p {port}").replace("/credentials/", f"{creds}/")
        assert subprocess.run(["sh", "-c", health], capture_output=True,
                              timeout=10).returncode == 0
    finally:
        proc.terminate()
        proc.wait(timeout=5)
        if proc.stderr:
            proc.stderr.close()
