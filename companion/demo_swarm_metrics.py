"""The swarm demo's figures, taken on the emulator's truth (``companion demo --uavs N``).

As ``companion eval coordination`` defines them: ring phase error (gap between
phase-adjacent UAVs minus 2 pi / N_alive, true phases around the true target),
settled from when the largest stays within 10 deg (the second half of the run
before any fault when it never does), radial error RMS per UAV over the same
window; the fused and the own-only estimate's position RMSE on the same samples.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.core.coordination import phase_rad, ring_phase_errors_rad
from companion.eval.metrics import settle_index

if TYPE_CHECKING:
    from companion.demo_swarm import SwarmRun

RADIUS_M = 200.0
SETTLE_BAND_DEG = 10.0


def ring_errors(run: SwarmRun) -> tuple[np.ndarray, list[list[float]]]:
    """Largest |ring phase error| (rad) of the UAVs alive and tracking, per sample."""
    worst = np.full(len(run.t_s), np.nan)
    all_errs: list[list[float]] = []
    for k in range(len(run.t_s)):
        tn, te = run.target_ne_m[k]
        members = [j for j in range(run.config.uavs) if run.alive[k, j]]
        phases = [phase_rad(run.own_ne_m[k, j, 0], run.own_ne_m[k, j, 1], tn, te)
                  for j in members]
        e = ring_phase_errors_rad(phases)
        all_errs.append(e)
        worst[k] = max((abs(x) for x in e), default=0.0)
    return worst, all_errs


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def settled_window(run: SwarmRun, worst: np.ndarray, band_rad: float
                   ) -> tuple[int | None, int | None, np.ndarray]:
    """(settle index, recovery index, mask of the samples the statistics cover).

    Settled: from when the largest ring error stays within the band until the
    first fault; never settled: the second half before any fault, as ``companion
    eval`` does; after the last fault, from when it is back within the band.
    """
    t, n_s = run.t_s, len(run.t_s)
    first_event = min([e[0] for e in run.events], default=math.inf)
    stop = int(np.searchsorted(t, first_event)) if math.isfinite(first_event) else n_s
    settle = settle_index(worst, 0, stop, band_rad)
    window = np.zeros(n_s, dtype=bool)
    if settle is not None:
        window[settle:stop] = True
    else:
        window[min(n_s // 2, stop):stop] = True
    recover = None
    if run.events:
        recover = settle_index(worst, int(np.searchsorted(t, run.events[-1][0])), n_s, band_rad)
        if recover is not None:
            window[recover:] = True
    return settle, recover, window


def min_separation_m(run: SwarmRun) -> float:
    """Closest horizontal approach between two UAVs that are both tracking."""
    sep = math.inf
    for k in range(len(run.t_s)):
        idx = [j for j in range(run.config.uavs) if run.alive[k, j] and run.tracking[k, j]]
        for a in idx:
            for b in idx:
                if a < b:
                    sep = min(sep, float(np.hypot(*(run.own_ne_m[k, a] - run.own_ne_m[k, b]))))
    return sep


def broker_outage(run: SwarmRun, rng: np.ndarray, worst: np.ndarray) -> dict[str, Any] | None:
    """While the broker was down (``--kill-broker``): each companion on its own orbit."""
    cfg, t = run.config, run.t_s
    if cfg.kill_broker is None:
        return None
    sel = (t >= cfg.kill_broker[0]) & (t < cfg.kill_broker[1])
    return {
        "radial_error_rms_m": [_rms(rng[sel, j] - RADIUS_M) for j in range(cfg.uavs)],
        "radial_error_max_m": [float(np.max(np.abs(rng[sel, j] - RADIUS_M)))
                               if sel.any() else None for j in range(cfg.uavs)],
        "tracking_fraction": [float(np.mean(run.tracking[sel, j])) if sel.any() else None
                              for j in range(cfg.uavs)],
        "connected_fraction": float(np.mean(run.connected[sel])) if sel.any() else None,
        "phase_error_max_deg": float(np.degrees(np.max(worst[sel]))) if sel.any() else None,
    }


def companion_counters(svc: Any, uavs: int) -> dict[str, Any]:
    """One companion's service, bus and swarm counters, and its peers' clock offsets."""
    sw = svc.swarm
    bus = sw.bus.stats if sw is not None else None
    return {
        "uav_id": sw.uav_id if sw is not None else None,
        "commands_sent": svc.stats.commands_sent, "non_finite": svc.stats.non_finite,
        "detections_used": svc.stats.detections_used,
        "health": asdict(svc.stats.health),
        "mqtt_connects": bus.connects if bus else 0,
        "mqtt_connection_failures": bus.connection_failures if bus else 0,
        "mqtt_rejected": dict(bus.rejected) if bus else {},
        "states_published": sw.stats.states_published if sw is not None else 0,
        "fusions": sw.stats.fusions if sw is not None else 0,
        "airspeed_commands": sw.stats.airspeed_commands if sw is not None else 0,
        "clock_offset_estimates_s": {
            f"uav{i}": sw.peers.offset_s(f"uav{i}") for i in range(1, uavs + 1)
            if sw is not None and f"uav{i}" != sw.uav_id},
    }


def metrics(run: SwarmRun) -> dict[str, Any]:
    """Phase, radial and estimation figures (see the module docstring)."""
    cfg, t = run.config, run.t_s
    band = math.radians(SETTLE_BAND_DEG)
    worst, errs = ring_errors(run)
    settle, recover, window = settled_window(run, worst, band)
    ring = [x for k in np.flatnonzero(window) for x in errs[k]]
    rng = np.hypot(run.own_ne_m[:, :, 0] - run.target_ne_m[:, None, 0],
                   run.own_ne_m[:, :, 1] - run.target_ne_m[:, None, 1])
    radial: list[float | None] = []
    for j in range(cfg.uavs):
        sel = window & run.alive[:, j]
        radial.append(_rms(rng[sel, j] - RADIUS_M))
    own_err = np.hypot(run.own_est_ne_m[..., 0] - run.target_ne_m[:, None, 0],
                       run.own_est_ne_m[..., 1] - run.target_ne_m[:, None, 1])
    fused_err = np.hypot(run.fused_est_ne_m[..., 0] - run.target_ne_m[:, None, 0],
                         run.fused_est_ne_m[..., 1] - run.target_ne_m[:, None, 1])
    # Same samples for both: where a fused estimate existed (peers heard) after 30 s.
    both = np.isfinite(own_err) & np.isfinite(fused_err) & (t[:, None] >= 30.0) & run.alive
    svc_stats = [companion_counters(svc, cfg.uavs) for svc in run.services]
    sep = min_separation_m(run)
    outage = broker_outage(run, rng, worst)
    return {
        "scenario": "paper-5.4", "uavs": cfg.uavs, "law": cfg.law, "seed": cfg.seed,
        "sensor": cfg.sensor,
        "duration_s": cfg.duration_s, "speedup": cfg.speedup, "personality": cfg.personality,
        "radius_m": RADIUS_M, "events": run.events,
        "settled": settle is not None,
        "settle_time_s": float(t[settle]) if settle is not None else None,
        "recover_time_s": (float(t[recover]) - run.events[-1][0]
                           if recover is not None else None),
        "phase_error_rms_deg": float(np.degrees(np.sqrt(np.mean(np.square(ring)))))
        if ring else None,
        "phase_error_max_deg": float(np.degrees(np.max(worst[window]))) if window.any()
        else None,
        "radial_error_rms_m": radial,
        "min_separation_m": sep if math.isfinite(sep) else None,
        "airspeed_min_m_s": float(np.min(run.airspeed_m_s)),
        "airspeed_max_m_s": float(np.max(run.airspeed_m_s)),
        "estimate_rmse_own_m": [_rms(own_err[both[:, j], j]) for j in range(cfg.uavs)],
        "estimate_rmse_fused_m": [_rms(fused_err[both[:, j], j]) for j in range(cfg.uavs)],
        "broker_outage": outage,
        "companions": svc_stats,
        "wall_s": run.wall_s, "cpu_s": run.cpu_s,
        "achieved_speedup": run.achieved_speedup,
        "clock_slowed_wall_s": run.clock_slowed_wall_s,
        "cpu_s_per_sim_s": run.cpu_s / cfg.duration_s,
    }
