"""The service under a flood of hostile MAVLink: memory and the command rate hold.

A pymavlink peer in its own process plays the autopilot and its camera over
real UDP loopback (``bench_service.Peer``: a 200 m circle, HEARTBEAT in GUIDED,
telemetry and detections every 50 ms); the service listens (``udpin``, as
behind a router) on the wall clock at 20 Hz. A second process, the attacker,
sends ``FLOOD_FRAMES`` hostile frames to the same port, each claiming system 1
(heartbeats in FBWA and GUIDED, positions 10 km away, phantom detections from
the sensor's component, a PARAM_VALUE lowering the roll limit, garbage), from
a new source port every ``FRAMES_PER_PORT`` frames (tens of thousands of
senders), at up to ``FLOOD_RATE_HZ`` frames a second.

Figures, each beside its baseline run side by side in this process:

- the service's resident memory growth over the flood, against the same span
  of time without it (target: < 5 MB more);
- the command rate in every 1 s window of the flood, against the clean run's
  (target: >= 19 Hz throughout);
- what was refused, by reason, against what was sent.

Writes ``out/bench/attacks.json``. ``BENCH_FLOOD_FRAMES`` overrides the count.
"""

from __future__ import annotations

import asyncio
import json
import math
import multiprocessing
import os
import socket
import time
from collections import Counter
from pathlib import Path
from typing import Any

from bench.bench_service import Peer
from companion.service.clock import MonotonicClock
from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict
from tracking_dialect import mavlink

FLOOD_FRAMES = int(os.environ.get("BENCH_FLOOD_FRAMES", "1000000"))
FLOOD_RATE_HZ = 25_000.0
FRAMES_PER_PORT = 50
WARMUP_S = 6.0
CLEAN_S = 20.0


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _peer_main(port: int, stop: Any, window: Any) -> None:
    peer = Peer(stop, window)
    peer.service_addr = ("127.0.0.1", port)
    # A heartbeat first: on udpin the service learns its autopilot from it, and refuses
    # what claims the vehicle before (the peer's one HOME_POSITION included).
    peer._send(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 15,
        mavlink.MAV_STATE_ACTIVE, 3).pack(peer.ap))
    time.sleep(0.5)
    peer.run()
    peer.sock.close()


def _hostile_frames() -> list[bytes]:
    ap, cam = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 1, 100)
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    frames = [
        ap.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                            flags, 5, mavlink.MAV_STATE_ACTIVE).pack(ap),
        ap.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                            flags, 15, mavlink.MAV_STATE_ACTIVE).pack(ap),
        ap.global_position_int_encode(1000, int(-35.27 * 1e7), int(149.165 * 1e7), 684_000,
                                      100_000, 0, 0, 0, 0).pack(ap),
        cam.target_relative_encode(int(time.time() * 1e6), 1,
                                   mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED, 300.0, 0.0, 100.0,
                                   [5.0, 5.0, 5.0], math.nan, [1, 0, 0, 0], [1, 0, 0, 0],
                                   mavlink.LANDING_TARGET_TYPE_VISION_OTHER).pack(cam),
        ap.param_value_encode(b"ROLL_LIMIT_DEG", 5.0, mavlink.MAV_PARAM_TYPE_REAL32, 60,
                              0).pack(ap),
        bytes(range(256))[:40],  # garbage
    ]
    return frames


def _flood_main(port: int, count: int, started: Any, done: Any) -> None:
    frames = _hostile_frames()
    started.set()
    t0 = time.perf_counter()
    sock: socket.socket | None = None
    for i in range(count):
        if i % FRAMES_PER_PORT == 0:
            if sock is not None:
                sock.close()
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", 0))
        assert sock is not None
        sock.sendto(frames[i % len(frames)], ("127.0.0.1", port))
        if i % 500 == 0:
            ahead = t0 + i / FLOOD_RATE_HZ - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
    if sock is not None:
        sock.close()
    done.set()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _windows(svc: TrackingService, until: Any, max_s: float) -> tuple[list[float], int]:
    """Commands per 1 s window until ``until()`` or ``max_s``; the RSS growth."""
    rates = []
    rss0 = _rss_bytes()
    t_end = time.perf_counter() + max_s
    while not until() and time.perf_counter() < t_end:
        c0, t0 = svc.stats.commands_sent, time.perf_counter()
        await asyncio.sleep(1.0)
        rates.append((svc.stats.commands_sent - c0) / (time.perf_counter() - t0))
    return rates, _rss_bytes() - rss0


async def _run(count: int) -> dict[str, Any]:
    ctx = multiprocessing.get_context("forkserver")
    port = _free_port()
    stop, window = ctx.Event(), ctx.Event()
    svc = TrackingService(settings_from_dict({
        "vehicle": {"connection": f"udpin://127.0.0.1:{port}"},
        "tracking": {"rate_hz": 20.0}}), MonotonicClock())
    halt = asyncio.Event()
    task = asyncio.create_task(svc.run(stop=halt))
    peer = ctx.Process(target=_peer_main, args=(port, stop, window), daemon=True)
    peer.start()
    try:
        await asyncio.sleep(WARMUP_S)
        link = svc.link
        assert link is not None
        clean_rates, clean_rss = await _windows(svc, lambda: False, CLEAN_S)
        started, done = ctx.Event(), ctx.Event()
        flood = ctx.Process(target=_flood_main, args=(port, count, started, done), daemon=True)
        flood.start()
        while not started.is_set():
            await asyncio.sleep(0.05)
        t0 = time.perf_counter()
        rates, rss = await _windows(svc, done.is_set, 4.0 * count / FLOOD_RATE_HZ + 60.0)
        flood_s = time.perf_counter() - t0
        flood.join(timeout=10)
        await asyncio.sleep(1.0)  # what is still queued
        refused = Counter(getattr(link, "refused", Counter()))
        tracker_refused = Counter(getattr(svc.tracker, "refused", Counter()))
        out = {
            "flood_frames": count, "flood_s": flood_s,
            "clean": {"commands_per_s_min": min(clean_rates),
                      "commands_per_s_mean": sum(clean_rates) / len(clean_rates),
                      "rss_growth_mb": clean_rss / 1e6},
            "flood": {"commands_per_s_min": min(rates) if rates else 0.0,
                      "commands_per_s_mean": sum(rates) / len(rates) if rates else 0.0,
                      "windows": len(rates), "rss_growth_mb": rss / 1e6},
            "refused_by_link": dict(refused), "refused_by_tracker": dict(tracker_refused),
            "refused_total": sum(refused.values()) + sum(tracker_refused.values()),
            "rx_errors": link.stats.rx_errors, "senders_seen": link.stats.peers_seen,
            "senders_with_state": len(link.stats.peers),
            "supervisor_state": svc.supervisor.state.value,
            "detections_used": svc.stats.detections_used,
            "detections_rejected": dict(svc.stats.detections_rejected),
            "service_refused": dict(svc.refusals()),
            "mode": svc.tracker.mode,
        }
    finally:
        stop.set()
        halt.set()
        await task
        peer.join(timeout=10)
    return out


def main() -> int:
    out = asyncio.run(_run(FLOOD_FRAMES))
    c, f = out["clean"], out["flood"]
    print(f"flood: {out['flood_frames']} hostile frames in {out['flood_s']:.1f} s")
    print(f"  commands/s, min over 1 s windows: {f['commands_per_s_min']:.1f} under flood, "
          f"{c['commands_per_s_min']:.1f} clean (target >= 19)")
    print(f"  RSS growth: {f['rss_growth_mb']:.2f} MB under flood, {c['rss_growth_mb']:.2f} MB "
          f"clean over {CLEAN_S:.0f} s (target < 5 MB)")
    print(f"  refused: link {out['refused_by_link']}, tracker {out['refused_by_tracker']}; "
          f"{out['senders_seen']} senders seen, {out['senders_with_state']} with state at end")
    print(f"  state at end: {out['supervisor_state']}, mode {out['mode']}; detections used "
          f"{out['detections_used']}, rejected {out['detections_rejected']}")
    path = Path("out/bench/attacks.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    ok = f["commands_per_s_min"] >= 19.0 and f["rss_growth_mb"] < 5.0
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
