"""The onboard service: event-to-command latency and CPU per flight second at 20 Hz.

A pymavlink peer in its own process (so it shares no interpreter lock with the
service) plays the autopilot and its camera over real UDP loopback (blocking
sockets): it flies a 200 m circle at 25 m/s around a
static target, sends HEARTBEAT (GUIDED) at 1 Hz and, alternately every 50 ms,
either a GLOBAL_POSITION_INT (telemetry) or a TARGET_RELATIVE (detection),
then times how long the first SET_ATTITUDE_TARGET takes to come back. The
service runs as in flight: wall monotonic clock, 20 Hz loop, ``tick_on_events``
(the default: a fix or a detection is acted on at once). Figures:

- telemetry-to-command and detection-to-command latency, p50 / p99 / max, as
  the peer sees them (send -> receive, so the two loopback hops are included);
- the same two latencies inside the service (datagram read to the send call
  of the command: the part the service's own code decides);
- the service's CPU seconds per flight second (``process_time`` of the service's
  process over the measured wall time: the peer runs in another process);
- the baseline, run side by side: one pymavlink pack + parse of a
  SET_ATTITUDE_TARGET, the codec work any MAVLink companion does per command;
  latencies are also given as a ratio to it.

Each figure is taken in four phases, one after the other in this process
(``PHASES``): the service with default settings, then with ``[realtime]`` host
aids (a PM QoS CPU-latency request; the service and the peer on one CPU; both).
The aids touch nothing in the service's code path; they change how fast the
host hands it the datagram and lets it run. Before each phase, under the same
aids, the host's own jitter is taken as the baseline no service can beat: how
often, and how long, a loop that only reads the clock loses its vCPU.

Target: p99 <= 2 ms on the development machine (2 vCPUs). Writes
``out/bench/service.json``.
"""

from __future__ import annotations

import asyncio
import json
import math
import multiprocessing
import os
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np

from companion.service.clock import MonotonicClock
from companion.service.daemon import realtime_request
from companion.service.loop import TrackingService
from companion.service.realtime import RealtimeHold, RealtimeRequest
from companion.service.settings import Settings, settings_from_dict
from tracking_dialect import mavlink

WARMUP_S = 5.0  # the track starts after its 3 s initiation window
MEASURE_S = 30.0
EVENT_PERIOD_S = 0.05
RADIUS_M = 200.0
SPEED_M_S = 25.0
LAT0, LON0, ALT0 = -35.363261, 149.165230, 584.0
TARGET_P99_MS = 2.0
# How long the peer waits for the event's command: past the 20 Hz loop's own tick
# (50 ms), so a late command is timed, not lost; none by then counts as infinitely late.
COMMAND_WAIT_S = 0.1


class Peer:
    """The autopilot (compid 1) and its camera (compid 100), sysid 1."""

    def __init__(self, stop: Any, window: Any) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = int(self.sock.getsockname()[1])
        self.ap = mavlink.MAVLink(None, 1, 1)
        self.cam = mavlink.MAVLink(None, 1, 100)
        self.rx = mavlink.MAVLink(None, 1, 1)
        self.rx.robust_parsing = True
        self.service_addr: tuple[str, int] | None = None
        self.latency_s: dict[str, list[float]] = {"telemetry": [], "detection": []}
        self.timeouts: dict[str, list[float]] = {"telemetry": [], "detection": []}
        self.stop = stop
        self.window = window  # set by the service while it measures
        self.commands = 0

    def _send(self, frame: bytes) -> None:
        if self.service_addr is not None:
            self.sock.sendto(frame, self.service_addr)

    def _wait_command(self, deadline: float) -> float | None:
        """Receive until a SET_ATTITUDE_TARGET arrives; its arrival time, or None."""
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                return None
            t = time.perf_counter()
            self.service_addr = addr
            for m in self.rx.parse_buffer(data) or ():
                if m.get_type() == "SET_ATTITUDE_TARGET":
                    self.commands += 1
                    return t

    def run(self) -> None:
        # The service sends first (heartbeat, requests): learn its address.
        while self.service_addr is None and not self.stop.is_set():
            try:
                _, self.service_addr = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
        t0 = time.perf_counter()
        next_hb = t0
        k = 0
        self._send(mavlink.MAVLink_home_position_message(
            round(LAT0 * 1e7), round(LON0 * 1e7), round(ALT0 * 1000), 0, 0, 0, [1, 0, 0, 0],
            0, 0, 0).pack(self.ap))
        while not self.stop.is_set():
            now = time.perf_counter()
            t = now - t0
            if now >= next_hb:
                self._send(mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                    15, mavlink.MAV_STATE_ACTIVE, 3).pack(self.ap))
                next_hb += 1.0
            # Own position on the circle (clockwise), target static at the origin.
            theta = SPEED_M_S / RADIUS_M * t
            n, e = RADIUS_M * math.cos(theta), -RADIUS_M * math.sin(theta)
            vn, ve = -SPEED_M_S * math.sin(theta), -SPEED_M_S * math.cos(theta)
            kind = "telemetry" if k % 2 == 0 else "detection"
            if kind == "telemetry":
                lat = LAT0 + math.degrees(n / 6356752.0)
                lon = LON0 + math.degrees(e / (6378137.0 * math.cos(math.radians(LAT0))))
                frames = [
                    mavlink.MAVLink_attitude_message(
                        int(t * 1000), math.radians(17.7), 0.0, math.atan2(ve, vn), 0, 0,
                        0).pack(self.ap),
                    mavlink.MAVLink_global_position_int_message(
                        int(t * 1000), round(lat * 1e7), round(lon * 1e7),
                        round((ALT0 + 100) * 1000), 100000, round(vn * 100), round(ve * 100), 0,
                        0).pack(self.ap)]
            else:
                frames = [mavlink.MAVLink_target_relative_message(
                    round((time.time()) * 1e6), 1, mavlink.TARGET_OBS_FRAME_LOCAL_OFFSET_NED,
                    -n, -e, 100.0, [20.0, 2.0, 5.0], 0.0, [1, 0, 0, 0], [0, 0, 0, 0],
                    mavlink.LANDING_TARGET_TYPE_VISION_OTHER).pack(self.cam)]
            for f in frames[:-1]:
                self._send(f)
            sent = time.perf_counter()
            self._send(frames[-1])
            in_window = self.window.is_set()
            got = self._wait_command(sent + COMMAND_WAIT_S)
            if in_window and self.window.is_set():
                if got is None:
                    self.timeouts[kind].append(t)
                else:
                    self.latency_s[kind].append(got - sent)
            k += 1
            # Drain what else came back, until the next event is due.
            self._wait_until(t0 + (k * EVENT_PERIOD_S))

    def _wait_until(self, t_wall: float) -> None:
        while (left := t_wall - time.perf_counter()) > 0:
            self.sock.settimeout(left)
            try:
                data, _ = self.sock.recvfrom(4096)
            except TimeoutError:
                return
            for m in self.rx.parse_buffer(data) or ():
                if m.get_type() == "SET_ATTITUDE_TARGET":
                    self.commands += 1


def _peer_main(port_q: Any, result_q: Any, stop: Any, window: Any, cpu: int | None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    peer = Peer(stop, window)
    port_q.put(peer.port)
    peer.run()
    peer.sock.close()
    result_q.put({"latency_s": peer.latency_s, "timeouts": peer.timeouts,
                  "commands": peer.commands})


def codec_baseline_s() -> float:
    """Best-of-5 time of one pack + parse of a SET_ATTITUDE_TARGET (pymavlink)."""
    tx = mavlink.MAVLink(None, 1, 191)
    rx = mavlink.MAVLink(None, 1, 1)
    msg = mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 198, [1, 0, 0, 0], 0, 0, 0, 0)
    best = math.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(2000):
            rx.parse_buffer(msg.pack(tx))
        best = min(best, (time.perf_counter() - t) / 2000)
    return best


async def _serve(port: int, realtime: dict[str, Any], window: Any) -> dict[str, Any]:
    settings = settings_from_dict({
        "vehicle": {"connection": f"udpout://127.0.0.1:{port}"},
        "tracking": {"rate_hz": 20.0, "tick_on_events": True}, "realtime": realtime})
    with RealtimeHold(realtime_request(settings)) as hold:
        out = await _measure(settings, window)
    out["realtime_applied"] = hold.status.applied
    out["realtime_refused"] = hold.status.refused
    return out


async def _measure(settings: Settings, window: Any) -> dict[str, Any]:
    svc = TrackingService(settings, MonotonicClock())
    stop = asyncio.Event()
    task = asyncio.create_task(svc.run(stop=stop))
    await asyncio.sleep(0.5)
    # In-process: from the datagram read to the command's send, per triggering message.
    inproc: dict[str, list[float]] = {"telemetry": [], "detection": []}
    link = svc.link
    assert link is not None
    send = link.send
    last_type = [""]
    on_message = link.on_message

    def seen(msg: Any) -> None:
        last_type[0] = msg.get_type()
        on_message(msg)

    def timed_send(msg: Any) -> bool:
        # Up to the send call: the work the service's code does (the send syscall on a
        # loaded machine may deschedule the sender as it wakes the receiver).
        t_call = time.perf_counter()
        ok = send(msg)
        if msg.get_type() == "SET_ATTITUDE_TARGET" and measuring[0]:
            kind = {"GLOBAL_POSITION_INT": "telemetry", "TARGET_RELATIVE": "detection"}.get(
                last_type[0])
            if kind is not None:
                inproc[kind].append(t_call - link.last_rx_perf_s)
            last_type[0] = ""
        return ok

    measuring = [False]
    link.on_message = seen
    svc._send_fn = timed_send
    await asyncio.sleep(WARMUP_S - 0.5)
    measuring[0] = True
    window.set()
    cpu0, wall0, ticks0, sent0 = time.process_time(), time.perf_counter(), svc.stats.ticks, \
        svc.stats.commands_sent
    await asyncio.sleep(MEASURE_S)
    window.clear()
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    out = {"cpu_s_per_flight_s": cpu / wall, "ticks_per_s": (svc.stats.ticks - ticks0) / wall,
           "commands_per_s": (svc.stats.commands_sent - sent0) / wall,
           "detections_used": svc.stats.detections_used, "in_process_s": inproc,
           "detections_rejected": dict(svc.stats.detections_rejected),
           "supervisor_state": svc.supervisor.state.value}
    stop.set()
    await task
    return out


def estimator_step_cost_s(idle_s: float, n: int = 100) -> list[float]:
    """OTSCKF predict + update of one detection on a settled orbit track, each after
    ``idle_s`` of sleep (0: back to back).

    The detection path's dominant cost. In the service a detection arrives after
    ~50 ms asleep, when the small-matrix numpy calls run on cold caches (and, on a
    shared machine, after other processes ran): the idle figure is the one the
    latency sees, the back-to-back one the code's own cost.
    """
    from companion.core.estimation import make_estimator
    from companion.core.types import Detection

    est = make_estimator("otsckf")

    def det(t_s: float) -> Detection:
        a = SPEED_M_S / RADIUS_M * t_s
        on, oe = RADIUS_M * math.cos(a), RADIUS_M * math.sin(a)
        return Detection(t_s, math.hypot(on, oe), math.atan2(-oe, -on), 2.0, 0.01, on, oe)

    state = est.initialise(det(0.0), speed_m_s=1.0, heading_rad=0.0, speed_sigma_m_s=3.0,
                           heading_sigma_rad=1.0)
    for i in range(1, 100):
        state = est.update(est.predict(state, 0.1 * i), det(0.1 * i)).state
    out = []
    for k in range(n):
        if idle_s > 0.0:
            time.sleep(idle_s)
        t0 = time.perf_counter()
        est.update(est.predict(state, 10.0 + 0.1 * (k + 1)), det(10.0 + 0.1 * (k + 1)))
        out.append(time.perf_counter() - t0)
    return out


def _pct(xs: list[float]) -> dict[str, float]:
    a = np.sort(np.array(xs)) * 1e3
    # Nearest-rank percentiles: defined with infinite (timed-out) samples, never interpolated.
    return {"n": float(a.size), "p50_ms": float(a[math.ceil(0.50 * a.size) - 1]),
            "p99_ms": float(a[math.ceil(0.99 * a.size) - 1]), "max_ms": float(a[-1])}


# The service as shipped, then with [realtime] host aids (README "Latency"), one after
# the other in this process against a fresh peer each: the same code, the same machine,
# minutes apart. With cpu_affinity the peer is pinned to the service's CPU too: it
# stands for the link's interrupt steered to the daemon's core, so that the event
# wakes the service on its own CPU, not through an inter-processor interrupt.
_PIN = str(max(os.sched_getaffinity(0)))
PHASES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("default", {}),
    ("cpu_latency_us=0", {"cpu_latency_us": 0}),
    (f"cpu_affinity={_PIN}", {"cpu_affinity": _PIN}),
    (f"cpu_affinity={_PIN} + cpu_latency_us=0", {"cpu_affinity": _PIN, "cpu_latency_us": 0}),
)


def host_stalls(realtime: dict[str, Any], duration_s: float = 5.0) -> dict[str, float]:
    """The host's own jitter, the baseline no service code can beat: a loop that only
    reads the clock, under the same aids, for ``duration_s``. Every gap over 0.5 ms
    between two reads is time the vCPU was taken away (no syscall, no page touched)."""
    settings = settings_from_dict({"realtime": realtime})
    gaps: list[float] = []
    with RealtimeHold(realtime_request(settings)):
        t0 = last = time.perf_counter()
        while (t := time.perf_counter()) - t0 < duration_s:
            if t - last > 0.0005:
                gaps.append(t - last)
            last = t
    wall = time.perf_counter() - t0
    return {"gaps_per_s": len(gaps) / wall,
            "gaps_over_2ms_per_s": sum(1 for g in gaps if g > 0.002) / wall,
            "max_gap_ms": max(gaps, default=0.0) * 1e3,
            "lost_fraction": sum(gaps) / wall}


def _phase(realtime: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    stalls = host_stalls(realtime)
    ctx = multiprocessing.get_context("spawn")
    port_q, result_q, stop, window = ctx.Queue(), ctx.Queue(), ctx.Event(), ctx.Event()
    pin = realtime.get("cpu_affinity")
    proc = ctx.Process(target=_peer_main, daemon=True, args=(
        port_q, result_q, stop, window, int(pin) if pin else None))
    proc.start()
    try:
        service = asyncio.run(_serve(port_q.get(timeout=30.0), realtime, window))
        stop.set()
        peer = result_q.get(timeout=30.0)
    finally:
        stop.set()
        proc.join(timeout=5.0)
    service["host_stalls"] = stalls
    return service, peer


def _report(label: str, service: dict[str, Any], peer: dict[str, Any],
            base: float) -> tuple[dict[str, Any], bool]:
    latency: dict[str, list[float]] = peer["latency_s"]
    result: dict[str, Any] = {"timeouts": peer["timeouts"]}
    print(f"-- {label}: applied {service['realtime_applied'] or 'nothing'}"
          + (f", refused {service['realtime_refused']}" if service["realtime_refused"] else ""))
    h = service["host_stalls"]
    print(f"host baseline (a loop reading the clock, 5 s): {h['gaps_per_s']:.1f} stalls/s over "
          f"0.5 ms, {h['gaps_over_2ms_per_s']:.1f}/s over 2 ms, longest {h['max_gap_ms']:.1f} ms, "
          f"{h['lost_fraction']:.2%} of the time lost")
    ok = True
    for kind, got in latency.items():
        # An event without a command within COMMAND_WAIT_S counts as infinitely late.
        xs = got + [math.inf] * len(peer["timeouts"][kind])
        if not xs:
            print(f"{kind}-to-command: no samples")
            ok = False
            continue
        p = _pct(xs)
        result[f"{kind}_to_command"] = p
        verdict = "meets" if p["p99_ms"] <= TARGET_P99_MS else "MISSES"
        ok &= p["p99_ms"] <= TARGET_P99_MS
        print(f"{kind}-to-command latency over UDP loopback: p50 {p['p50_ms']:.3f} ms, "
              f"p99 {p['p99_ms']:.3f} ms, max {p['max_ms']:.3f} ms (n = {int(p['n'])}, "
              f"{len(peer['timeouts'][kind])} without a command within "
              f"{COMMAND_WAIT_S * 1e3:.0f} ms; "
              f"p99 = {p['p99_ms'] / (base * 1e3):.1f}x the codec baseline) -> {verdict} "
              f"the {TARGET_P99_MS:g} ms p99 target")
    for kind, xs in service.pop("in_process_s").items():
        if xs:
            p = _pct(xs)
            result[f"{kind}_to_command_in_process"] = p
            print(f"{kind}-to-command in the service (datagram read -> send call): "
                  f"p50 {p['p50_ms']:.3f} ms, p99 {p['p99_ms']:.3f} ms, max {p['max_ms']:.3f} ms "
                  f"(n = {int(p['n'])})")
    print(f"CPU: {service['cpu_s_per_flight_s']:.4f} s per flight second "
          f"({service['ticks_per_s']:.1f} ticks/s, {service['commands_per_s']:.1f} commands/s, "
          f"state {service['supervisor_state']}); detections rejected: "
          f"{service['detections_rejected'] or 'none'}")
    result.update(service)
    return result, ok


def main() -> int:
    base = codec_baseline_s()
    print(f"baseline: pymavlink pack+parse of SET_ATTITUDE_TARGET {base * 1e6:.1f} us")
    result: dict[str, Any] = {"codec_pack_parse_baseline_ms": base * 1e3, "phases": {}}
    met: dict[str, bool] = {}
    for label, realtime in PHASES:
        service, peer = _phase(realtime)
        result["phases"][label], met[label] = _report(label, service, peer, base)
    for key, label, idle, request in (
            ("hot", "back to back", 0.0, RealtimeRequest()),
            ("idle_50ms", "after 50 ms idle", 0.05, RealtimeRequest()),
            ("idle_50ms_cpu_latency_0", "after 50 ms idle, cpu_latency_us=0", 0.05,
             RealtimeRequest(cpu_latency_us=0))):
        with RealtimeHold(request):
            p = _pct(estimator_step_cost_s(idle, n=200))
        result[f"estimator_predict_update_{key}"] = p
        print(f"OTSCKF predict + update of one detection, {label}: p50 {p['p50_ms']:.3f} ms, "
              f"p99 {p['p99_ms']:.3f} ms (n = {int(p['n'])})")
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "service.json").write_text(json.dumps(result, indent=2))
    for label, ok in met.items():
        print(f"bench_service: {label}: p99 target {'met' if ok else 'missed'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
