"""The live view: the page, in headless Chromium, draws what the service knows.

The flight is the emulator in lockstep (simulated time moves only when the test
advances it) with the service over UDP loopback, so once the service is
tracking the world stands still while Chromium loads the page: what the page
says it drew (``<pre id="drawn">``, see companion.adapters.live.page) can be
held against the service's own state exactly. Chromium is the Debian package
``chromium``; without it these tests skip, except under CI (``CI`` set), where
they fail.
"""

from __future__ import annotations

import argparse
import asyncio
import html
import json
import logging
import math
import os
import re
import shutil
from pathlib import Path
from typing import Any

import aiohttp
import numpy as np
import pytest

from companion.adapters.live import server as live_server
from companion.adapters.live.address import AddressError, parse_address
from companion.adapters.live.page import PAGE_HTML
from companion.adapters.live.server import LiveServer, encode_snapshot
from companion.service import daemon
from companion.service.live import LiveView
from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict
from companion.service.supervisor import State
from sim_bridge.endpoint import Emulator, EmulatorConfig

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                  "--disable-extensions", "--disable-dev-shm-usage",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--window-size=1000,700")
PAGE_BUDGET_MS = 1500  # virtual page time: about seven polls at 5 Hz


def _chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs the Debian package)")
        pytest.skip("chromium is not installed (Debian package chromium)")
    return path


async def _drawn(chromium: str, url: str, profile: Path) -> dict[str, Any]:
    """Load ``url`` for PAGE_BUDGET_MS of page time; what the page says it drew last."""
    proc = await asyncio.create_subprocess_exec(
        chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
        f"--virtual-time-budget={PAGE_BUDGET_MS}", "--dump-dom", url,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.DEVNULL)
    try:
        out, _ = await asyncio.wait_for(proc.communicate(), 60.0)
    except TimeoutError:
        proc.kill()
        await proc.wait()
        raise
    dom = out.decode()
    m = re.search(r'<pre id="drawn"[^>]*>(.*?)</pre>', dom, re.S)
    assert m is not None and m.group(1), f"the page drew nothing: {dom[:500]}"
    drawn: dict[str, Any] = json.loads(html.unescape(m.group(1)))
    return drawn


def _axes(cov: np.ndarray) -> tuple[float, float, float]:
    """2-sigma semi-axes and the major axis' angle from north toward east."""
    w, v = np.linalg.eigh(cov[:2, :2])
    return 2.0 * math.sqrt(w[1]), 2.0 * math.sqrt(max(w[0], 0.0)), math.atan2(v[1, 1], v[0, 1])


async def test_the_page_draws_aircraft_estimate_circle_truth_and_status(tmp_path: Path) -> None:
    chromium = _chromium()
    async with Emulator(EmulatorConfig(scenario="paper-5.3", lockstep=True, seed=1)) as emu:
        host, port = emu.address(1)
        svc = TrackingService(settings_from_dict({
            "vehicle": {"connection": f"udpout://{host}:{port}"},
            "engage": {"auto_engage": True}}), emu.clock)
        view = LiveView([svc], lambda: (emu.target_truth.north_m, emu.target_truth.east_m),
                        source="test")
        stop = asyncio.Event()
        task = asyncio.create_task(svc.run(None, stop))
        async with LiveServer(view.snapshot, "127.0.0.1", 0) as server:
            assert await emu.wait_for(lambda: svc.stats.commands_sent >= 40, 60.0)
            for _ in range(6):  # as a page polling meanwhile would: the trail
                await emu.advance(1.0)
                view.snapshot()
            # From here the world stands still: the page draws what the service knows now.
            drawn = await _drawn(chromium, server.url + "?probe", tmp_path / "profile")
            async with aiohttp.ClientSession() as http, \
                    http.get(server.url + "state.json") as resp:
                state = await resp.json()
            t_s = emu.clock.now_s()
            vs, est, sent = svc.tracker.state(t_s), svc.last_estimate, svc.stats.commands_sent
            truth = emu.target_truth
        stop.set()
        await emu.advance(0.2)
        await task
    assert vs is not None and est is not None
    assert svc.supervisor.state is State.TRACKING
    # At least 2 Hz: a second frame within a second of page time, half a second apart.
    assert drawn["frames"] >= 2 and drawn["connected"] and drawn["failures"] == 0
    assert drawn["frame_ms"][1] - drawn["frame_ms"][0] <= 500.0
    assert drawn["t_s"] == pytest.approx(t_s) == state["t_s"]
    assert drawn["canvas_px"] == drawn["shown_px"]  # a metre is as many pixels either way
    (plane,) = drawn["aircraft"]
    assert plane["id"] == "uav1" and plane["trail_points"] >= 5
    assert (plane["north_m"], plane["east_m"]) == pytest.approx((vs.north_m, vs.east_m), abs=0.01)
    assert drawn["pixels"][plane["colour"]] > 40  # the aircraft's triangle is on the canvas
    (e,) = drawn["estimates"]
    assert (e["north_m"], e["east_m"]) == pytest.approx((est.north_m, est.east_m), abs=0.01)
    major, minor, angle = _axes(np.asarray(est.covariance))
    assert e["semi_major_m"] == pytest.approx(major, rel=1e-6)
    assert e["semi_minor_m"] == pytest.approx(minor, rel=1e-6)
    assert math.sin(e["angle_rad"] - angle) == pytest.approx(0.0, abs=1e-6)  # axis, mod pi
    assert 0.0 < minor <= major < 100.0
    assert e["circle_radius_m"] == 200.0
    assert e["circle_radius_px"] == pytest.approx(200.0 / drawn["m_per_px"])
    # North up, east right: pixel offsets follow the NED offsets, y flipped.
    dn, de = plane["north_m"] - e["north_m"], plane["east_m"] - e["east_m"]
    px = drawn["m_per_px"]
    assert plane["x_px"] - e["x_px"] == pytest.approx(de / px, abs=0.01)
    assert plane["y_px"] - e["y_px"] == pytest.approx(-dn / px, abs=0.01)
    assert (drawn["truth"]["north_m"], drawn["truth"]["east_m"]) == pytest.approx(
        (truth.north_m, truth.east_m), abs=0.01)
    (status,) = drawn["status"]
    assert "TRACKING" in status and "mode GUIDED" in status and "link ok" in status
    s = state["aircraft"][0]["status"]
    assert s["state"] == "tracking" and s["mode"] == "GUIDED" and s["link_alive"]
    assert s["commands_sent"] == sent
    assert 0.0 <= s["detection_age_s"] <= 2.0


async def test_one_page_draws_every_aircraft_and_skips_what_is_not_known(tmp_path: Path) -> None:
    chromium = _chromium()
    cov = [[400.0, 100.0], [100.0, 100.0]]
    snap = {"source": "swarm", "t_s": 12.5, "truth": None, "aircraft": [
        {"id": f"uav{i}", "north_m": 100.0 * i, "east_m": -50.0 * i, "course_rad": 0.3 * i,
         "trail_ne_m": [[100.0 * i - 30.0, -50.0 * i], [100.0 * i, -50.0 * i]],
         "standoff_radius_m": 200.0,
         "estimate": {"north_m": 300.0, "east_m": 200.0, "cov_ne_m2": cov},
         "status": {"state": "tracking", "mode": "GUIDED", "link_alive": True,
                    "warnings": [{"kind": "ticks_late", "text": "TRK: loop late", "age_s": 3}]}}
        for i in (1, 2)] + [
        {"id": "uav3", "north_m": math.nan, "east_m": math.nan, "trail_ne_m": [],
         "standoff_radius_m": 200.0,
         "estimate": {"north_m": 1.0, "east_m": 2.0, "cov_ne_m2": [[math.nan, 0], [0, 1]]},
         "status": {"state": "wait_link", "link_alive": False}}]}
    async with LiveServer(lambda: snap, "127.0.0.1", 0) as server:
        drawn = await _drawn(chromium, server.url + "?probe", tmp_path / "profile")
    assert [a["id"] for a in drawn["aircraft"]] == ["uav1", "uav2"]  # uav3 has no position
    assert len({a["colour"] for a in drawn["aircraft"]}) == 2
    assert all(drawn["pixels"][a["colour"]] > 40 for a in drawn["aircraft"])
    assert [e["id"] for e in drawn["estimates"]] == ["uav1", "uav2", "uav3"]
    assert drawn["estimates"][2]["semi_major_m"] is None  # a NaN covariance: no ellipse
    major, minor, _ = _axes(np.array(cov))
    assert drawn["estimates"][0]["semi_major_m"] == pytest.approx(major)
    assert drawn["estimates"][0]["semi_minor_m"] == pytest.approx(minor)
    assert drawn["truth"] is None
    assert "TRK: loop late" in drawn["status"][0] and "link LOST" in drawn["status"][2]


async def test_state_json_is_finite_and_failures_stay_in_their_request(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(live_server, "MIN_REBUILD_S", 0.0)
    calls = {"n": 0}

    def snapshot() -> dict[str, Any]:
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("a bad snapshot")
        return {"nan": math.nan, "inf": [math.inf, -math.inf, 1.5], "np": np.float64("nan"),
                "arr": np.array([1.0, np.nan]), "n": np.int64(3), "ok": True}

    def no_constants(name: str) -> Any:
        raise AssertionError(f"{name} in the JSON")

    loop = asyncio.get_running_loop()
    async with LiveServer(snapshot, "127.0.0.1", 0) as server:
        url = server.url + "state.json"
        async with aiohttp.ClientSession() as http:
            async with http.get(url) as r:
                assert r.status == 200 and r.content_type == "application/json"
                body = json.loads(await r.text(), parse_constant=no_constants)
            assert body == {"nan": None, "inf": [None, None, 1.5], "np": None, "arr": [1.0, None],
                            "n": 3, "ok": True}
            async with http.get(url) as r:
                assert r.status == 500  # the snapshot raised: this request only
            # A client that goes away with its request half sent, and one mid-answer.
            for raw in (b"GET /state.json HTTP/1.1\r\nHost: x\r\n", b"GET / HTTP/1.1\r\n\r\n"):
                _reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
                writer.write(raw)
                await writer.drain()
                writer.close()
                await writer.wait_closed()
            async with http.get(url) as r:
                assert r.status == 200
            async with http.get(server.url) as r:
                page = await r.text()
                assert r.content_type == "text/html"
                assert "default-src 'none'" in r.headers["Content-Security-Policy"]
            # Closing with this session's keep-alive connection still open: within the bound.
            t0 = loop.time()
            await server.close()
            assert loop.time() - t0 < live_server.STOP_TIMEOUT_S + 0.1
    assert server.errors == 1 and server.requests == 2
    assert page == PAGE_HTML and "<canvas" in page
    # Offline: nothing is loaded from anywhere else.
    assert not re.search(r"https?://|<link|<script\s+src|<img|@import|url\(", page)


async def test_snapshots_are_built_at_most_every_min_rebuild_s(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(live_server, "MIN_REBUILD_S", 60.0)
    calls = {"n": 0}

    def snapshot() -> dict[str, Any]:
        calls["n"] += 1
        return {"n": calls["n"]}

    async with LiveServer(snapshot, "127.0.0.1", 0) as server, aiohttp.ClientSession() as http:
        for _ in range(5):
            async with http.get(server.url + "state.json") as r:
                assert (await r.json()) == {"n": 1}
    assert calls["n"] == 1 and server.snapshots == 1 and server.requests == 5


class _Clock:
    def __init__(self) -> None:
        self.t_s = 100.0

    def now_s(self) -> float:
        return self.t_s


def test_a_service_snapshot_before_any_telemetry_is_null_not_nan() -> None:
    clock = _Clock()
    services = [TrackingService(settings_from_dict({"vehicle": {"sysid": i}}), clock)
                for i in (1, 2)]
    # A health window that breached (one tick 1 s late): its warning is on the page.
    services[0].health.ticked(100.0, 1.0)
    clock.t_s = 111.0
    services[0]._health_window(clock.t_s)
    clock.t_s = 114.0
    body = json.loads(encode_snapshot(LiveView(services).snapshot()))
    assert [a["id"] for a in body["aircraft"]] == ["uav1", "uav2"] and body["truth"] is None
    a = body["aircraft"][0]
    assert a["north_m"] is None and a["estimate"] is None and a["trail_ne_m"] == []
    assert a["status"]["state"] == "wait_link" and a["status"]["detection_age_s"] is None
    (w,) = a["status"]["warnings"]
    assert w["kind"] == "ticks_late" and w["text"].startswith("TRK: loop late")
    assert w["age_s"] == pytest.approx(3.0) and a["status"]["health"]["warnings"] == 1


@pytest.mark.parametrize(("text", "expected"), [
    ("8321", ("127.0.0.1", 8321)), (":0", ("127.0.0.1", 0)), ("0.0.0.0:80", ("0.0.0.0", 80)),
    ("[::1]:9000", ("::1", 9000)), ("ground.local:8000", ("ground.local", 8000))])
def test_live_addresses(text: str, expected: tuple[str, int]) -> None:
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", ["", "x:y", "127.0.0.1:70000", "::1:9000", "host:"])
def test_bad_live_addresses(text: str) -> None:
    with pytest.raises(AddressError):
        parse_address(text)


def test_live_on_the_command_line_overrides_the_settings(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[live]\nenabled = false\nhost = "0.0.0.0"\nport = 9000\n')
    parser = argparse.ArgumentParser()
    daemon.add_arguments(parser)
    s = daemon.build_settings(parser.parse_args(["--config", str(cfg)]))
    assert (s.live.enabled, s.live.host, s.live.port) == (False, "0.0.0.0", 9000)
    s = daemon.build_settings(parser.parse_args(["--config", str(cfg), "--live", ":0"]))
    assert (s.live.enabled, s.live.host, s.live.port) == (True, "127.0.0.1", 0)
    with pytest.raises(SystemExit):
        parser.parse_args(["--live", "nowhere"])


class _Urls(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []
        self.seen = asyncio.Event()

    def emit(self, record: logging.LogRecord) -> None:
        url = getattr(record, "fields", {}).get("url")
        if record.getMessage() == "live_view" and url:
            self.urls.append(url)
            self.seen.set()


async def test_the_daemon_serves_its_live_view_and_closes_it() -> None:
    settings = settings_from_dict({"vehicle": {"connection": "udpin://127.0.0.1:0"},
                                   "live": {"enabled": True, "port": 0}})
    logger = logging.getLogger("companion.live")
    urls = _Urls()
    logger.addHandler(urls)
    level = logger.level
    logger.setLevel(logging.INFO)
    try:
        run = asyncio.create_task(daemon.run_service(settings, duration_s=0.5))
        await asyncio.wait_for(urls.seen.wait(), 5.0)
        (url,) = urls.urls
        assert url.startswith("http://127.0.0.1:")
        async with aiohttp.ClientSession() as http, http.get(url + "state.json") as r:
            body = await r.json()
        assert await run == 0
    finally:
        logger.removeHandler(urls)
        logger.setLevel(level)
    (plane,) = body["aircraft"]
    assert plane["status"]["state"] == "wait_link" and plane["north_m"] is None
    assert body["source"] == "companion run" and body["truth"] is None
    with pytest.raises(OSError):  # closed with the daemon
        await asyncio.open_connection("127.0.0.1", int(url.rsplit(":", 1)[1].strip("/")))
