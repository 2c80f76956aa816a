"""``sim-bridge`` as a user runs it: a subprocess, a real UDP client, a truth log."""

from __future__ import annotations

import math
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sim_bridge.cli import build_parser, main
from sim_bridge.scenario import PRESETS, load_scenario, scenario_from_dict
from sim_bridge.truth import read_truth
from tracking_dialect import mavlink

OPTIONS = ["--scenario", "--personality", "--vehicles", "--listen", "--connect",
           "--connect-same-port", "--speedup", "--duration", "--truth", "--truth-rate", "--seed",
           "--param", "--physics-rate", "--log-level", "--legacy-params", "--epoch",
           "--signing-passphrase", "--dynamics", "--turn-ratio"]


def test_help_documents_every_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in OPTIONS:
        assert opt in out
    for action in build_parser()._actions:
        assert action.help, action.option_strings
    for preset in ("loiter", "paper-5.2", "paper-5.3", "paper-5.4"):
        assert preset in out


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--scenario", "no-such-preset", "--duration", "1"]) == 2
    assert main(["--personality", "px4", "--param", "GUIDED_TIMEOUT=2", "--duration", "1"]) == 2
    assert "GUIDED_TIMEOUT" in capsys.readouterr().err


def test_presets_and_toml_scenarios(tmp_path: Path) -> None:
    assert {"loiter", "paper-5.2", "paper-5.3", "paper-5.4"} <= set(PRESETS)
    assert len(PRESETS["paper-5.4"].vehicles) == 3
    f = tmp_path / "s.toml"
    f.write_text(
        'name = "two"\nduration_s = 60\n[target]\npreset = "straight"\n'
        '[target.params]\nnorth_m = 100.0\nspeed_m_s = 5.0\n[sensor]\nsigma_range_m = 5.0\n'
        '[wind]\nmean_east_m_s = 3.0\n'
        '[[vehicles]]\nalt_m = 150.0\nheading_deg = 90.0\n'
        '[[vehicles]]\nnorth_m = 300.0\nmode = "GUIDED"\n')
    sc = load_scenario(f)
    assert sc.name == "two" and len(sc.vehicles) == 2
    assert sc.vehicles[0].heading_rad == pytest.approx(math.pi / 2)
    assert sc.vehicles[1].mode == "GUIDED" and sc.sensor.sigma_range_m == 5.0
    assert sc.wind.mean_east_m_s == 3.0 and sc.target.params["speed_m_s"] == 5.0
    with pytest.raises(ValueError, match="unknown keys"):
        scenario_from_dict({"vehicles": [{"altitude": 100.0}]})
    assert len(sc.with_vehicle_count(5).vehicles) == 5


def _free_udp_ports(n: int) -> int:
    """A base port with n consecutive free UDP ports (best effort)."""
    for _ in range(50):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base + n > 65535:
            continue
        socks = []
        try:
            for k in range(n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free UDP ports")


def test_cli_serves_two_vehicles_on_consecutive_ports_and_logs_truth(tmp_path: Path) -> None:
    base = _free_udp_ports(2)
    truth = tmp_path / "truth.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge", "--scenario", "loiter", "--vehicles", "2",
         "--listen", f"udpin://127.0.0.1:{base}", "--speedup", "10", "--duration", "30",
         "--truth", str(truth)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline(), proc.stdout.readline()]
        ports = [int(re.search(r":(\d+)$", ln.strip()).group(1)) for ln in lines]  # type: ignore[union-attr]
        assert ports == [base, base + 1]
        mav = mavlink.MAVLink(None, 255, 190)
        mav.robust_parsing = True
        seen: dict[int, set[str]] = {1: set(), 2: set()}
        socks = []
        for port in ports:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.settimeout(0.05)
            s.sendto(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav), ("127.0.0.1", port))
            socks.append(s)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not all(
                {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= v for v in seen.values()):
            for s in socks:
                try:
                    data = s.recv(65536)
                except TimeoutError:
                    continue
                for m in mav.parse_buffer(data) or ():
                    if m.get_srcComponent() == 1:
                        seen[m.get_srcSystem()].add(m.get_type())
        for s in socks:
            s.close()
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= seen[1]
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= seen[2]
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert "stopped at t=30.0" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    records = read_truth(truth)
    assert records[0]["kind"] == "header" and records[0]["vehicles"] == 2
    states = [r for r in records if r["kind"] == "state"]
    assert len(states) == 301  # t = 0, 0.1, ..., 30 s at 10 Hz
    assert {v["sysid"] for v in states[-1]["vehicles"]} == {1, 2}
    assert all(v["mode"] == "LOITER" for v in states[-1]["vehicles"])
    assert sum(r["kind"] == "detection" for r in records) >= 2 * 290


def test_the_signing_passphrase_from_a_file(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    key = tmp_path / "key"
    key.write_text("\n")
    args = ["--listen", "udpin://127.0.0.1:0", "--duration", "0.2", "--speedup", "10"]
    assert main([*args, "--signing-passphrase-file", str(key)]) == 2
    assert "first line is empty" in capsys.readouterr().err
    assert main([*args, "--signing-passphrase-file", str(key),
                 "--signing-passphrase", "x"]) == 2
    key.write_text("correct horse battery staple\n")
    assert main([*args, "--signing-passphrase-file", str(key)]) == 0
    assert main([*args, "--signing-passphrase-file", str(tmp_path / "missing")]) == 2
