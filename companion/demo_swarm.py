"""``companion demo --uavs N``: N companions tracking one target together over MQTT.

The emulator (``sim_bridge``) flies ``paper-5.4`` (three UAVs at (0, 0),
(0, 100), (0, -100) m, the target on a straight line from (200, 200) m at 8 m/s
heading east; more UAVs at +-200, +-300 m ... east); one
:class:`~companion.service.loop.TrackingService` per vehicle talks MAVLink to
it over UDP loopback, and each joins the swarm through its own MQTT client on a
private Mosquitto (:class:`~companion.adapters.mqtt.broker.MosquittoBroker`:
password file and ACL, each UAV writes only under its own topic), all in one
process on the emulator's accelerated simulated clock. Each companion's clock
is that clock shifted by its own offset (:class:`OffsetClock`), so every stamp
on the wire is on its sender's clock and the receivers must map it.

Scripted faults (``--kill-broker T1:T2``, ``--drop-uav SYSID@T``) exercise what
real networks do. Metrics are taken on the emulator's truth, as ``companion
eval coordination`` defines them: ring phase error (gap between phase-adjacent
UAVs minus 2 pi / N_alive, true phases around the true target), settled from
when the largest stays within 10 deg (the second half of the run before any
fault when it never does), radial error RMS per UAV over the same window; the
fused estimate's and the own-only estimate's position RMSE (the fused one
guided, the own-only one is kept beside it on the same run).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.adapters.aio import run_bounded, stop_tasks
from companion.core.coordination import phase_rad
from companion.demo_swarm_metrics import RADIUS_M, SETTLE_BAND_DEG, metrics, ring_errors

if TYPE_CHECKING:
    from sim_bridge.config import EmulatorConfig

SAMPLE_PERIOD_S = 0.5
# Deliberately different clocks per aircraft (s): a shared epoch is not assumed.
CLOCK_OFFSETS_S = (0.0, 1_000.25, -37.5, 512.0, -2_048.75, 77.7, -9.9, 3_600.0)


@dataclass(frozen=True)
class SwarmRunConfig:
    """One multi-companion flight."""

    uavs: int = 3
    duration_s: float = 240.0
    seed: int = 1
    speedup: float = 10.0
    personality: str = "ardupilot"
    law: str = "improved"
    fuse_estimates: bool = True
    publish_rate_hz: float = 5.0
    peer_timeout_s: float = 3.0
    kill_broker: tuple[float, float] | None = None  # (kill at, restart at), simulated s
    drop_uav: tuple[int, float] | None = None  # (sysid, at), simulated s: its companion stops
    drop_crash: bool = False  # the dropped companion crashes (no goodbye: its last will)
    clock_offsets_s: tuple[float, ...] = CLOCK_OFFSETS_S
    dynamics: str = "kinematic"  # the emulator's aircraft: or "jsbsim" (6-DOF)
    # Heading rate the emulator's kinematic aircraft flies per g tan(bank)/V, [0.3, 1.5].
    turn_rate_ratio: float = 1.0
    # What detects the target on every UAV: the emulator's sensor and each service's
    # sensor.kind (docs/sensors.md); a camera starts pointed at the target.
    sensor: str = "range_bearing"

    def __post_init__(self) -> None:
        if not 2 <= self.uavs <= len(CLOCK_OFFSETS_S):
            raise ValueError(f"uavs must be in 2..{len(CLOCK_OFFSETS_S)}")
        if self.drop_uav is not None and not 1 <= self.drop_uav[0] <= self.uavs:
            raise ValueError(f"drop-uav sysid {self.drop_uav[0]} not in 1..{self.uavs}")
        if self.kill_broker is not None and not self.kill_broker[0] < self.kill_broker[1]:
            raise ValueError("kill-broker: need T1 < T2")
        from sim_bridge.dynamics.backend import check_dynamics_turn_rate_ratio

        check_dynamics_turn_rate_ratio(self.dynamics, self.turn_rate_ratio)  # type: ignore[arg-type]

    def emulator_config(self) -> EmulatorConfig:
        """The emulator's side of the flight: paper-5.4 with this many UAVs and aircraft."""
        from sim_bridge.config import EmulatorConfig

        return EmulatorConfig(scenario="paper-5.4",
                              personality=self.personality,  # type: ignore[arg-type]
                              vehicles=self.uavs, speedup=self.speedup, seed=self.seed,
                              dynamics=self.dynamics,  # type: ignore[arg-type]
                              turn_rate_ratio=self.turn_rate_ratio,
                              sensor_kind=self.sensor)


@dataclass
class SwarmRun:
    """What a flight returns: samples on the simulated clock and the services' counters."""

    config: SwarmRunConfig
    t_s: np.ndarray  # (k,)
    own_ne_m: np.ndarray  # (k, n, 2) truth
    target_ne_m: np.ndarray  # (k, 2) truth
    alive: np.ndarray  # (k, n) bool: companion running
    tracking: np.ndarray  # (k, n) bool: commands flowing (supervisor sends)
    own_est_ne_m: np.ndarray  # (k, n, 2) own-only estimate, NaN without one
    fused_est_ne_m: np.ndarray  # (k, n, 2) fused estimate, NaN when none
    airspeed_m_s: np.ndarray  # (k, n) truth
    connected: np.ndarray  # (k, n) bool: MQTT connected
    peers_seen: np.ndarray  # (k, n) peers in the coordination law
    services: list[Any]
    events: list[tuple[float, str]] = field(default_factory=list)
    wall_s: float = 0.0
    cpu_s: float = 0.0
    achieved_speedup: float = math.nan  # simulated s per wall s (below the requested: slowed)
    clock_slowed_wall_s: float = 0.0  # wall s by which the emulator held simulated time back


def _settings(cfg: SwarmRunConfig, sysid: int, host: str, port: int, broker: Any
              ) -> Any:
    from companion.service.settings import settings_from_dict

    uav = f"uav{sysid}"
    return settings_from_dict({
        "vehicle": {"connection": f"udpout://{host}:{port}", "sysid": sysid,
                    "personality": cfg.personality},
        "engage": {"auto_engage": True},
        "status": {"rate_hz": 0.0},
        "sensor": {"kind": cfg.sensor},
        "swarm": {"enabled": True, "uav_id": uav, "swarm_id": "demo", "host": broker.host,
                  "port": broker.port, "password": broker.users[uav], "law": cfg.law,
                  "fuse_estimates": cfg.fuse_estimates,
                  "publish_rate_hz": cfg.publish_rate_hz,
                  "peer_timeout_s": cfg.peer_timeout_s,
                  # Wall seconds: at xSPEEDUP they are SPEEDUP times longer in flight time.
                  "keepalive_s": 1, "reconnect_max_s": 0.5},
    })


def broker_users(uavs: int) -> dict[str, str]:
    return {f"uav{i}": f"demo-pw-{i}" for i in range(1, uavs + 1)}


@dataclass
class _Faults:
    """The scripted faults of one run (``--kill-broker``, ``--drop-uav``), applied per sample."""

    cfg: SwarmRunConfig
    broker: Any
    events: list[tuple[float, str]] = field(default_factory=list)
    broker_down: bool = False
    crashed: bool = False

    def apply(self, rel_s: float, tasks: list[asyncio.Task[Any]], services: list[Any]) -> None:
        cfg = self.cfg
        if cfg.kill_broker is not None:
            if not self.broker_down and cfg.kill_broker[0] <= rel_s < cfg.kill_broker[1]:
                self.broker.kill()
                self.broker_down = True
                self.events.append((rel_s, "broker killed"))
            elif self.broker_down and rel_s >= cfg.kill_broker[1]:
                self.broker.start()
                self.broker_down = False
                self.events.append((rel_s, "broker restarted"))
        if cfg.drop_uav is not None and rel_s >= cfg.drop_uav[1]:
            self._drop(rel_s, cfg.drop_uav[0], tasks[cfg.drop_uav[0] - 1],
                       services[cfg.drop_uav[0] - 1].swarm)

    def _drop(self, rel_s: float, sysid: int, task: asyncio.Task[Any], sw: Any) -> None:
        if self.cfg.drop_crash and sw is not None and not sw.bus.stopped:
            if not self.crashed:
                # Its MQTT connection dies first, without a goodbye; the rest of the
                # companion once the bus has noticed (next sample).
                sw.bus.abort()
                self.crashed = True
                self.events.append((rel_s, f"companion uav{sysid} crashed (last will)"))
        elif not task.done():
            task.cancel()
            if not self.cfg.drop_crash:
                self.events.append((rel_s, f"companion uav{sysid} stopped"))


_NAN2 = (math.nan, math.nan)


def _sample_uav(state: Any, svc: Any, up: bool) -> dict[str, Any]:
    """One UAV at one sample: truth, whether it commands, its estimates and its links."""
    dec, e, sw = svc.last_decision, svc.last_estimate, svc.swarm
    f = sw.last_fused if sw is not None else None
    co = sw.last_output if sw is not None else None
    return {"own": (state.north_m, state.east_m), "va": state.airspeed_m_s, "alive": up,
            "tracking": up and dec is not None and dec.send,
            "own_est": (e.north_m, e.east_m) if e is not None else _NAN2,
            "fused": (f.north_m, f.east_m) if f is not None else _NAN2,
            "conn": sw is not None and sw.connected,
            "peers": len(co.peers) if co is not None and up else 0}


async def fly_swarm(cfg: SwarmRunConfig, broker: Any,
                    live: tuple[str, int] | None = None) -> SwarmRun:
    """Fly the team against ``broker`` (a started MosquittoBroker with broker_users).

    ``live``: serve the live view of every companion on that (host, port) meanwhile.
    """
    from companion.demo import announce_live
    from companion.service.live import LiveView, serving
    from companion.service.loop import TrackingService
    from companion.service.swarm import OffsetClock
    from sim_bridge.autopilot.vehicle import RegionOfInterest
    from sim_bridge.endpoint import Emulator

    emu_cfg = cfg.emulator_config()
    rows: dict[str, list[Any]] = {k: [] for k in (
        "t", "own", "tgt", "alive", "tracking", "own_est", "fused", "va", "conn", "peers")}
    faults = _Faults(cfg, broker)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    async with Emulator(emu_cfg) as emu:
        if cfg.sensor in ("camera", "geo"):
            # The operator designates the target to every camera at the start (as the
            # single-UAV demo does); each service points its camera at its estimate then.
            truth = emu.target_truth
            for sysid in range(1, cfg.uavs + 1):
                emu.vehicles[sysid].sim.roi = RegionOfInterest(truth.north_m, truth.east_m, 0.0)
        services: list[TrackingService] = []
        tasks: list[asyncio.Task[Any]] = []
        for sysid in range(1, cfg.uavs + 1):
            host, port = emu.address(sysid)
            clock = OffsetClock(emu.clock, cfg.clock_offsets_s[sysid - 1])
            services.append(TrackingService(_settings(cfg, sysid, host, port, broker), clock))
            tasks.append(asyncio.create_task(services[-1].run(cfg.duration_s)))
        t0 = emu.clock.now_s()
        view = LiveView(services, lambda: (emu.target_truth.north_m, emu.target_truth.east_m),
                        source=f"companion demo --uavs {cfg.uavs}")
        async with serving(view, live, announce_live):
            while emu.clock.now_s() < t0 + cfg.duration_s and not all(t.done() for t in tasks):
                await emu.clock.sleep(SAMPLE_PERIOD_S)
                rel = emu.clock.now_s() - t0
                faults.apply(rel, tasks, services)
                tg = emu.target_truth
                rows["t"].append(rel)
                rows["tgt"].append((tg.north_m, tg.east_m))
                uavs = [_sample_uav(emu.vehicles[i + 1].state, svc, not tasks[i].done())
                        for i, svc in enumerate(services)]
                for key in ("own", "alive", "tracking", "own_est", "fused", "va", "conn",
                            "peers"):
                    rows[key].append([u[key] for u in uavs])
        await stop_tasks(tasks, what="companion")
        if faults.broker_down:
            broker.start()
        pace = emu.clock.pace
        achieved = pace.achieved_speedup(asyncio.get_running_loop().time(), emu.clock.now_s())
        events = faults.events
    return SwarmRun(cfg, np.array(rows["t"]), np.array(rows["own"]), np.array(rows["tgt"]),
                    np.array(rows["alive"], dtype=bool), np.array(rows["tracking"], dtype=bool),
                    np.array(rows["own_est"], dtype=float), np.array(rows["fused"], dtype=float),
                    np.array(rows["va"]), np.array(rows["conn"], dtype=bool),
                    np.array(rows["peers"]), services, events,
                    time.perf_counter() - wall0, time.process_time() - cpu0,
                    achieved, pace.slowed_wall_s)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.2f}"
    return str(v)


def phase_table(run: SwarmRun, m: dict[str, Any]) -> str:
    """Per-UAV final phase and gap, radial and estimate figures; then the team's."""
    k = len(run.t_s) - 1
    tn, te = run.target_ne_m[k]
    lines = [f"## companion demo --uavs {m['uavs']}: paper-5.4, law {m['law']}, seed "
             f"{m['seed']}, {m['duration_s']:g} s at x{m['speedup']:g}, MQTT (Mosquitto), "
             f"{m.get('sensor', 'range_bearing')} sensor", "",
             "| UAV | alive | phase at end (deg) | gap ahead (deg) | radial RMS (m) | "
             "own est RMSE (m) | fused est RMSE (m) | MQTT connects | rejected |",
             "|---|---|---|---|---|---|---|---|---|"]
    alive = [j for j in range(run.config.uavs) if run.alive[k, j]]
    ph = {j: math.degrees(phase_rad(run.own_ne_m[k, j, 0], run.own_ne_m[k, j, 1], tn, te))
          % 360.0 for j in alive}
    for j in range(run.config.uavs):
        gap = None
        if j in ph and len(ph) > 1:
            gap = min((p - ph[j]) % 360.0 for i, p in ph.items() if i != j)
        c = m["companions"][j]
        lines.append(
            f"| uav{j + 1} | {'yes' if j in ph else 'no'} | {_fmt(ph.get(j))} | {_fmt(gap)} | "
            f"{_fmt(m['radial_error_rms_m'][j])} | {_fmt(m['estimate_rmse_own_m'][j])} | "
            f"{_fmt(m['estimate_rmse_fused_m'][j])} | {c['mqtt_connects']} | "
            f"{sum(c['mqtt_rejected'].values())} |")
    lines += ["", "| team | value |", "|---|---|"]
    for label, key in (("settle time, ring error within 10 deg (s)", "settle_time_s"),
                       ("phase error RMS after settling (deg)", "phase_error_rms_deg"),
                       ("phase error max after settling (deg)", "phase_error_max_deg"),
                       ("recovery after the last fault (s)", "recover_time_s"),
                       ("min separation while tracking (m)", "min_separation_m"),
                       ("airspeed range flown (m/s)", "airspeed_min_m_s"),
                       ("wall / CPU seconds", "wall_s"),
                       ("simulated clock: speed-up achieved / requested", "achieved_speedup")):
        v = _fmt(m.get(key))
        if key == "airspeed_min_m_s":
            v += f" - {m['airspeed_max_m_s']:.1f}"
        elif key == "wall_s":
            v += f" / {m['cpu_s']:.1f}"
        elif key == "achieved_speedup":
            v += f" / {m['speedup']:g}"
            if m["clock_slowed_wall_s"] > 0.0:
                v += " (slowed: the process could not keep up)"
        lines.append(f"| {label} | {v} |")
    hs = [c["health"] for c in m["companions"]]
    lines.append("| detections late / stale / dropped, per UAV | "
                 + ", ".join(f"{h['late']}/{h['stale']}/{h['dropped']}" for h in hs) + " |")
    lines.append("| ticks late, per UAV (longest gap, s) | " + ", ".join(
        f"{h['ticks_late']} ({h['max_tick_gap_s']:.2f})" for h in hs) + " |")
    for t, what in run.events:
        lines.append(f"| event at {t:.1f} s | {what} |")
    out = m.get("broker_outage")
    if out is not None:
        lines.append("| broker down: radial RMS per UAV (m) | "
                     + ", ".join(_fmt(v) for v in out["radial_error_rms_m"]) + " |")
        lines.append("| broker down: fraction of ticks commanding | "
                     + ", ".join(_fmt(v) for v in out["tracking_fraction"]) + " |")
    return "\n".join(lines) + "\n"


def plot(run: SwarmRun, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = run.t_s
    worst, _ = ring_errors(run)
    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(17, 5))
    for j in range(run.config.uavs):
        sel = run.alive[:, j]
        ax0.plot(run.own_ne_m[sel, j, 1], run.own_ne_m[sel, j, 0], lw=0.7, label=f"uav{j + 1}")
        rng = np.hypot(run.own_ne_m[:, j, 0] - run.target_ne_m[:, 0],
                       run.own_ne_m[:, j, 1] - run.target_ne_m[:, 1])
        ax1.plot(t[sel], rng[sel], lw=0.7, label=f"uav{j + 1}")
    ax0.plot(run.target_ne_m[:, 1], run.target_ne_m[:, 0], "k", lw=1.2, label="target")
    ax0.set_xlabel("east (m)")
    ax0.set_ylabel("north (m)")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.legend(fontsize=8)
    ax0.set_title(title)
    ax1.axhline(RADIUS_M, color="k", ls="--", lw=0.8)
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("range to target (m)")
    ax1.legend(fontsize=8)
    ax2.plot(t, np.degrees(worst), lw=0.8, label="largest ring phase error")
    ax2.axhline(SETTLE_BAND_DEG, color="g", ls="--", lw=0.8, label="10 deg")
    for te, what in run.events:
        ax2.axvline(te, color="r", lw=0.8, ls=":")
        ax2.text(te, ax2.get_ylim()[1] * 0.9, what, rotation=90, fontsize=7, va="top")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("deg")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _span(text: str) -> tuple[float, float]:
    a, _, b = text.partition(":")
    return float(a), float(b)


def _drop(text: str) -> tuple[int, float]:
    i, _, t = text.partition("@")
    return int(i), float(t)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The swarm variant's options (``companion demo --uavs N`` with N >= 2)."""
    parser.add_argument("--law", choices=("improved", "paper", "none"), default="improved",
                        help="swarm: coordination law (default improved)")
    parser.add_argument("--no-fusion", action="store_true",
                        help="swarm: guide on the own estimate only")
    parser.add_argument("--kill-broker", type=_span, default=None, metavar="T1:T2",
                        help="swarm: kill the broker at T1 and restart it at T2 (simulated s)")
    parser.add_argument("--drop-uav", type=_drop, default=None, metavar="SYSID@T",
                        help="swarm: stop that companion at T (simulated s)")
    parser.add_argument("--crash", action="store_true",
                        help="swarm: with --drop-uav, the companion crashes instead (no "
                             "goodbye: the broker publishes its last will)")


def main(args: argparse.Namespace) -> int:
    from companion.adapters.mqtt.broker import BrokerUnavailableError, MosquittoBroker

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    cfg = SwarmRunConfig(uavs=args.uavs, duration_s=args.duration, seed=args.seed,
                         speedup=args.speedup or 10.0, personality=args.personality, law=args.law,
                         fuse_estimates=not args.no_fusion, kill_broker=args.kill_broker,
                         drop_uav=args.drop_uav, drop_crash=args.crash,
                         dynamics=getattr(args, "dynamics", "kinematic"),
                         turn_rate_ratio=getattr(args, "turn_ratio", 1.0),
                         sensor=getattr(args, "sensor", "range_bearing"))
    try:
        with MosquittoBroker(broker_users(cfg.uavs)) as broker:
            run = run_bounded(fly_swarm(cfg, broker, getattr(args, "live", None)))
    except BrokerUnavailableError as exc:
        print(f"companion demo --uavs {cfg.uavs}: {exc}")
        return 1
    m = metrics(run)
    text = phase_table(run, m)
    print(text)
    (out / "summary.md").write_text(text)
    plot(run, out / "demo.png", f"paper-5.4, {cfg.uavs} companions over MQTT ({cfg.law})")
    blob = json.dumps(m, indent=2, default=str)
    (out / "demo.json").write_text(blob)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(blob)
    print(f"wrote {out / 'summary.md'}, {out / 'demo.json'}, {out / 'demo.png'}")
    return 0
