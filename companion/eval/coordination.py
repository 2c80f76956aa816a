"""``companion eval coordination``: N UAVs spread in phase around one target (paper 5.4).

Scenario ``paper-5.4``: the target drives a straight line from (200 m N, 200 m E)
at 8 m/s heading east (the paper gives no speed); UAVs start at (0, 0),
(0, 100), (0, -100) m, further ones at (0, +-200), (0, +-300), ... m, all heading
north at 25 m/s and 1000 m altitude; R = 200 m, clockwise. Every UAV flies
ICLGL on its own view of the target (truth, or its own OTSCKF fed by its own
sensor) plus a coordination law: ``paper`` (eqs. 35/37 on N, lateral),
``improved`` (ring consensus of the relative phase rate through airspeed) or
``none`` (ICLGL alone, for reference).

The improved law also flies ``predictive_avoidance`` on its guidance command
(look-ahead on the peers' reported velocities; ``--no-peer-velocity`` leaves the
velocities out of the reports, as a link without them would, and the reactive
``separation_avoidance`` takes over).

Peer link: each UAV broadcasts its phase, phase rate, position and ground
velocity at 10 Hz; each message to each peer is lost with probability ``--loss``
and delivered ``--delay-s`` later (seeded). ``--drop-uav I@T``: UAV I stops flying and
talking at T; the others notice by the peer timeout.

Metrics (true phases, i.e. bearings from the true target): ring phase error =
each gap between phase-adjacent alive UAVs minus 2 pi / N_alive. ``settle_time_s``:
from when the largest |error| stays within 10 deg (until a drop, if any);
``respace_time_s``: after a drop, from the drop until it stays within 10 deg of
2 pi / (N - 1) again. Phase statistics are taken over settled time (the
second half of the run if it never settles), leaving out the re-spacing
transient after a drop.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from companion.core.coordination import (
    CoordinationGains,
    PeerReport,
    improved_airspeed,
    paper_phase_accel,
    phase_rad,
    phase_rate_rad_s,
    predictive_avoidance,
    ring_phase_errors_rad,
)
from companion.core.geometry import GRAVITY_M_S2
from companion.core.guidance import (
    CommandLimits,
    IclglGains,
    OwnKinematics,
    TargetKinematics,
    iclgl,
    make_command,
)
from companion.eval.closed_loop import EstimatorLoop, SensorConfig, to_detection
from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams, Controls, step
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import TargetTruth, straight_target

COORD_LAWS = ("paper", "improved", "none")
SETTLE_BAND_DEG = 10.0
BROADCAST_PERIOD_STEPS = 5  # 10 Hz at the 50 Hz step


@dataclass(frozen=True)
class CoordinationConfig:
    """One multi-UAV run."""

    law: str = "improved"
    uavs: int = 3
    duration_s: float = 300.0
    dt_s: float = 0.02
    estimator: str = "truth"
    delay_s: float = 0.0
    loss: float = 0.0
    drop: tuple[int, float] | None = None
    gains: CoordinationGains = field(default_factory=CoordinationGains)
    iclgl_gains: IclglGains = field(default_factory=IclglGains)
    limits: CommandLimits = field(default_factory=CommandLimits)
    airframe: AirframeParams = field(default_factory=AirframeParams)
    target_speed_m_s: float = 8.0
    seed: int = 0
    report_velocity: bool = True  # peers' reports carry their ground velocity

    def __post_init__(self) -> None:
        if self.law not in COORD_LAWS:
            raise ValueError(f"law {self.law!r} not in {COORD_LAWS}")
        if self.uavs < 1:
            raise ValueError("need at least one UAV")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError("loss must be in [0, 1)")
        if self.delay_s < 0.0:
            raise ValueError("delay_s must be >= 0")
        if self.drop is not None and not 0 <= self.drop[0] < self.uavs:
            raise ValueError(f"drop-uav index {self.drop[0]} not in 0..{self.uavs - 1}")


def start_east_m(i: int) -> float:
    """(0, 0), (0, 100), (0, -100), then (0, +-200), (0, +-300), ... m east."""
    if i == 0:
        return 0.0
    k = (i + 1) // 2
    return 100.0 * k * (1.0 if i % 2 else -1.0)


@dataclass
class _Uav:
    uav_id: int
    ac: AircraftState
    prev_bank: float = math.nan
    airspeed_rate_m_s2: float = 0.0
    estimator: EstimatorLoop | None = None
    sensor: RangeBearingSensor | None = None
    alive: bool = True


@dataclass(frozen=True)
class CoordinationResult:
    config: CoordinationConfig
    t_s: np.ndarray
    own_ne_m: np.ndarray  # (steps, uavs, 2), NaN once dropped
    target_ne_m: np.ndarray  # (steps, 2)
    range_m: np.ndarray  # (steps, uavs)
    bank_cmd_rad: np.ndarray  # (steps, uavs)
    airspeed_m_s: np.ndarray  # (steps, uavs)
    phase_error_rad: np.ndarray  # (steps,) largest |ring error| among alive UAVs
    ring_errors_rad: list[list[float]]
    min_separation_m: np.ndarray  # (steps,)


def run(cfg: CoordinationConfig) -> CoordinationResult:
    """Fly the team; deterministic for a given seed."""
    rng = np.random.default_rng(cfg.seed)
    link_rng = np.random.default_rng(rng.integers(2**63))
    script = straight_target(200.0, 200.0, math.pi / 2, cfg.target_speed_m_s)
    truth: TargetTruth = script.initial()
    t0 = truth.t_s
    sc = SensorConfig()
    team: list[_Uav] = []
    for i in range(cfg.uavs):
        ac = AircraftState(t0, 0.0, start_east_m(i), 1000.0, 0.0, 25.0)
        u = _Uav(i, ac)
        if cfg.estimator != "truth":
            u.estimator = EstimatorLoop(cfg.estimator, "cued",
                                        np.random.default_rng(rng.integers(2**63)))
            u.sensor = RangeBearingSensor(sigma_range_m=sc.sigma_range_m,
                                          sigma_bearing_rad=sc.sigma_bearing_rad,
                                          rate_hz=sc.rate_hz, seed=int(rng.integers(2**63)),
                                          sensor_id=i, t0_s=t0)
        team.append(u)
    inbox: list[list[PeerReport]] = [[] for _ in range(cfg.uavs)]
    in_flight: list[tuple[float, int, PeerReport]] = []
    n = round(cfg.duration_s / cfg.dt_s)
    t_out = np.empty(n)
    pos = np.full((n, cfg.uavs, 2), np.nan)
    tgt = np.empty((n, 2))
    rng_m = np.full((n, cfg.uavs), np.nan)
    bank = np.full((n, cfg.uavs), np.nan)
    va = np.full((n, cfg.uavs), np.nan)
    err_max = np.empty(n)
    errs: list[list[float]] = []
    sep = np.full(n, np.inf)
    wind = (0.0, 0.0)
    sym_gains = replace(cfg.iclgl_gains, inside="symmetric")
    for k in range(n):
        t = t0 + k * cfg.dt_s
        if cfg.drop is not None and t >= cfg.drop[1] and team[cfg.drop[0]].alive:
            team[cfg.drop[0]].alive = False
        # Deliver due messages (latest wins in the receiver's table).
        due = [m for m in in_flight if m[0] <= t + 1e-9]
        in_flight = [m for m in in_flight if m[0] > t + 1e-9]
        for _, rx, rep in due:
            if team[rx].alive:
                box = [p for p in inbox[rx] if p.uav_id != rep.uav_id]
                inbox[rx] = [*box, rep]
        truth_kin = TargetKinematics(truth.north_m, truth.east_m, truth.vel_north_m_s,
                                     truth.vel_east_m_s, truth.turn_rate_rad_s)
        for u in team:
            if not u.alive:
                continue
            ac = u.ac
            if u.estimator is not None and u.sensor is not None:
                det = u.sensor.measure(t, ac.north_m, ac.east_m, truth)
                if det is not None:
                    u.estimator.feed(to_detection(det), truth)
                seen = u.estimator.kinematics_at(t)
            else:
                seen = truth_kin
            if seen is None:
                seen = truth_kin  # cued start: the first detection arrives at t0 anyway
            own = OwnKinematics(ac.north_m, ac.east_m, ac.vel_north_m_s, ac.vel_east_m_s,
                                ac.airspeed_m_s, ac.heading_rad, u.airspeed_rate_m_s2)
            ph = phase_rad(ac.north_m, ac.east_m, seen.north_m, seen.east_m)
            # The improved law flies the symmetric-inside ICLGL (this project's), the
            # paper's law and "none" the paper's eq. 21.
            gains_l = sym_gains if cfg.law == "improved" else cfg.iclgl_gains
            a = iclgl(own, seen, wind, gains_l).lateral_accel_m_s2
            v_cmd = cfg.gains.nominal_airspeed_m_s
            if cfg.law == "paper":
                a += paper_phase_accel(u.uav_id, ph, inbox[u.uav_id], t, cfg.gains) \
                    .lateral_accel_m_s2
            elif cfg.law == "improved":
                lim = cfg.limits.lateral_accel_limit_m_s2
                avoid = predictive_avoidance(u.uav_id, ac.north_m, ac.east_m,
                                             ac.vel_north_m_s, ac.vel_east_m_s, a,
                                             inbox[u.uav_id], t, cfg.gains, lim,
                                             GRAVITY_M_S2 * math.tan(ac.bank_rad))
                a = (1.0 - avoid.weight) * min(max(a, -lim), lim) + avoid.lateral_accel_m_s2
                v_cmd = improved_airspeed(u.uav_id, ph, inbox[u.uav_id], t, cfg.gains,
                                          ac.north_m, ac.east_m,
                                          (seen.vel_north_m_s, seen.vel_east_m_s),
                                          wind).airspeed_m_s
            cmd = make_command(t, a, ac.airspeed_m_s, cfg.limits, u.prev_bank, cfg.dt_s)
            u.prev_bank = cmd.bank_rad
            if k % BROADCAST_PERIOD_STEPS == 0:
                rate = phase_rate_rad_s(ac.north_m - seen.north_m, ac.east_m - seen.east_m,
                                        ac.vel_north_m_s - seen.vel_north_m_s,
                                        ac.vel_east_m_s - seen.vel_east_m_s)
                vel = (ac.vel_north_m_s, ac.vel_east_m_s) if cfg.report_velocity \
                    else (math.nan, math.nan)
                rep = PeerReport(u.uav_id, t, ph, rate, ac.north_m, ac.east_m, *vel)
                for rx in range(cfg.uavs):
                    if rx != u.uav_id and link_rng.random() >= cfg.loss:
                        in_flight.append((t + cfg.delay_s, rx, rep))
            u.ac = step(ac, Controls(cmd.bank_rad, v_cmd, 1000.0), wind, cfg.dt_s,
                        cfg.airframe)
            # What an IMU gives: the along-track acceleration over the last step.
            u.airspeed_rate_m_s2 = (u.ac.airspeed_m_s - ac.airspeed_m_s) / cfg.dt_s
            bank[k, u.uav_id] = cmd.bank_rad
        truth = script.advance(truth, cfg.dt_s)
        t_out[k] = t + cfg.dt_s
        tgt[k] = (truth.north_m, truth.east_m)
        alive = [u for u in team if u.alive]
        for u in alive:
            pos[k, u.uav_id] = (u.ac.north_m, u.ac.east_m)
            rng_m[k, u.uav_id] = math.hypot(u.ac.north_m - truth.north_m,
                                            u.ac.east_m - truth.east_m)
            va[k, u.uav_id] = u.ac.airspeed_m_s
        phases = [cfg.gains.direction_sign * phase_rad(u.ac.north_m, u.ac.east_m,
                                                       truth.north_m, truth.east_m)
                  for u in alive]
        e = ring_phase_errors_rad(phases)
        errs.append(e)
        err_max[k] = max((abs(x) for x in e), default=0.0)
        for i, a_ in enumerate(alive):
            for b_ in alive[i + 1:]:
                sep[k] = min(sep[k], math.hypot(a_.ac.north_m - b_.ac.north_m,
                                                a_.ac.east_m - b_.ac.east_m))
    return CoordinationResult(cfg, t_out, pos, tgt, rng_m, bank, va, err_max, errs, sep)


def _settle(t: np.ndarray, err: np.ndarray, start: int, stop: int, band_rad: float
            ) -> int | None:
    """Index from which err[start:stop] stays within the band; None if it ends outside."""
    seg = err[start:stop]
    outside = np.flatnonzero(seg > band_rad)
    if outside.size == 0:
        return start
    last = int(outside[-1]) + start
    return None if last >= stop - 1 else last + 1


def metrics(res: CoordinationResult) -> dict[str, Any]:
    cfg = res.config
    t = res.t_s
    n = len(t)
    band = math.radians(SETTLE_BAND_DEG)
    drop_idx = n if cfg.drop is None else int(np.searchsorted(t, cfg.drop[1]))
    settle = _settle(t, res.phase_error_rad, 0, drop_idx, band)
    respace = None
    if cfg.drop is not None and drop_idx < n:
        respace = _settle(t, res.phase_error_rad, drop_idx, n, band)
    window = np.zeros(n, dtype=bool)
    if settle is not None:
        window[settle:drop_idx] = True
    else:
        window[n // 2:drop_idx] = True
    if cfg.drop is not None and drop_idx < n:
        window[respace if respace is not None else max(drop_idx, n // 2):] = True
    ring = [x for i in np.flatnonzero(window) for x in res.ring_errors_rad[i]]
    r = cfg.gains.radius_m
    radial = []
    for j in range(cfg.uavs):
        seg = res.range_m[window, j]
        seg = seg[np.isfinite(seg)]
        radial.append(float(np.sqrt(np.mean((seg - r) ** 2))) if seg.size else None)
    bank_deg = np.degrees(np.abs(res.bank_cmd_rad[np.isfinite(res.bank_cmd_rad)]))
    speeds = res.airspeed_m_s[np.isfinite(res.airspeed_m_s)]
    return {
        "settled": settle is not None,
        "settle_time_s": float(t[settle]) if settle is not None else None,
        "respace_time_s": (float(t[respace] - cfg.drop[1])
                           if respace is not None and cfg.drop is not None else None),
        "phase_error_max_deg": float(np.degrees(np.max(res.phase_error_rad[window])))
        if window.any() else None,
        "phase_error_rms_deg": float(np.degrees(np.sqrt(np.mean(np.square(ring)))))
        if ring else None,
        "radial_error_rms_m": radial,
        "min_separation_m": float(np.min(res.min_separation_m)),
        "bank_max_deg": float(np.max(bank_deg)),
        "bank_rms_deg": float(np.sqrt(np.mean(bank_deg**2))),
        "airspeed_min_m_s": float(np.min(speeds)),
        "airspeed_max_m_s": float(np.max(speeds)),
    }


def _drop(text: str) -> tuple[int, float]:
    try:
        i, t = text.split("@")
        return int(i), float(t)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--drop-uav wants I@T, got {text!r}") from exc


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", choices=("paper-5.4",), default="paper-5.4")
    parser.add_argument("--uavs", type=int, default=3, help="number of UAVs (default 3)")
    parser.add_argument("--law", choices=(*COORD_LAWS, "all"), default="all")
    parser.add_argument("--estimator", choices=("truth", "otsckf"), default="truth")
    parser.add_argument("--delay-s", type=float, default=0.0, help="peer message delay, s")
    parser.add_argument("--loss", type=float, default=0.0, help="peer message loss probability")
    parser.add_argument("--drop-uav", type=_drop, default=None, metavar="I@T",
                        help="UAV I (0-based) is lost at time T s")
    parser.add_argument("--min-separation", type=float, default=50.0,
                        help="separation guard of the improved law, m (default 50)")
    parser.add_argument("--no-peer-velocity", action="store_true",
                        help="peer reports without ground velocity (reactive avoidance only)")
    parser.add_argument("--k-phase", type=float, default=CoordinationGains().k_phase_1_s,
                        help="paper law gain k2 = k3 of eq. 35, 1/s (the paper gives none)")
    parser.add_argument("--k-speed", type=float, default=CoordinationGains().k_speed_1_s,
                        help="improved law consensus gain, 1/s")
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--report", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None)


def _mean(vals: list[Any]) -> Any:
    if vals and isinstance(vals[0], list):
        return [_mean([v[j] for v in vals]) for j in range(len(vals[0]))]
    nums = [float(v) for v in vals if v is not None and not isinstance(v, bool)]
    return float(np.mean(nums)) if nums else None


def evaluate(base: CoordinationConfig, laws: tuple[str, ...], runs: int, seed: int
             ) -> tuple[dict[str, Any], dict[str, CoordinationResult]]:
    seeds = np.random.SeedSequence(seed).generate_state(runs)
    out: dict[str, Any] = {}
    first: dict[str, CoordinationResult] = {}
    for law in laws:
        ms = []
        for i in range(runs):
            res = run(replace(base, law=law, seed=int(seeds[i])))
            if i == 0:
                first[law] = res
            ms.append(metrics(res))
        keys = [k for k in ms[0] if k != "settled"]
        out[law] = {**{k: _mean([m[k] for m in ms]) for k in keys},
                    "settled_runs": sum(bool(m["settled"]) for m in ms), "runs": runs,
                    "worst": {"phase_error_max_deg": max((m["phase_error_max_deg"] or 0.0)
                                                         for m in ms),
                              "phase_error_rms_deg": max((m["phase_error_rms_deg"] or 0.0)
                                                         for m in ms),
                              "min_separation_m": min(m["min_separation_m"] for m in ms)}}
    return out, first


def report_markdown(summary: dict[str, Any]) -> str:
    lines = [f"### {summary['scenario']}: {summary['uavs']} UAVs, estimator "
             f"{summary['estimator']}, delay {summary['delay_s']} s, loss {summary['loss']}, "
             f"drop {summary['drop_uav']}, {summary['runs']} run(s), seed {summary['seed']}", "",
             "| law | settled | settle s | respace s | phase err max deg | phase err rms deg "
             "| radial rms m (per UAV) | min sep m | bank max deg | airspeed m/s |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3g}"

    for law, m in summary["laws"].items():
        radial = ", ".join(f(x) for x in m["radial_error_rms_m"])
        lines.append(f"| {law} | {m['settled_runs']}/{m['runs']} | {f(m['settle_time_s'])} | "
                     f"{f(m['respace_time_s'])} | {f(m['phase_error_max_deg'])} | "
                     f"{f(m['phase_error_rms_deg'])} | {radial} | {f(m['min_separation_m'])} | "
                     f"{f(m['bank_max_deg'])} | {f(m['airspeed_min_m_s'])}-"
                     f"{f(m['airspeed_max_m_s'])} |")
    lines += ["", f"Phase error: gap between phase-adjacent UAVs minus 2 pi / N, after "
              f"settling (within {SETTLE_BAND_DEG:g} deg for good; second half of the run if "
              "never); means over runs."]
    return "\n".join(lines) + "\n"


def plot(results: dict[str, CoordinationResult], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 3, figsize=(16, 4.5 * len(results)), squeeze=False)
    for row, (law, res) in enumerate(results.items()):
        ax = axes[row]
        for j in range(res.config.uavs):
            ax[0].plot(res.own_ne_m[:, j, 1], res.own_ne_m[:, j, 0], lw=0.7, label=f"UAV {j}")
            ax[1].plot(res.t_s, res.range_m[:, j], lw=0.7, label=f"UAV {j}")
        ax[0].plot(res.target_ne_m[:, 1], res.target_ne_m[:, 0], "k--", lw=1.0, label="target")
        ax[1].axhline(res.config.gains.radius_m, color="k", lw=0.8)
        ax[2].plot(res.t_s, np.degrees(res.phase_error_rad), lw=0.8)
        ax[2].axhline(SETTLE_BAND_DEG, color="k", lw=0.8, ls=":")
        ax[0].set(xlabel="east m", ylabel="north m", title=f"{law}: paths", aspect="equal")
        ax[1].set(xlabel="t s", ylabel="distance to target m", title=f"{law}: distances")
        ax[2].set(xlabel="t s", ylabel="largest |gap - 2pi/N| deg",
                  title=f"{law}: phase error")
        for a in ax:
            a.grid(True, alpha=0.3)
        ax[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    if args.runs < 1 or args.uavs < 1:
        print("companion eval coordination: --runs and --uavs must be >= 1", file=sys.stderr)
        return 2
    base = CoordinationConfig(
        uavs=args.uavs, duration_s=args.duration, estimator=args.estimator,
        delay_s=args.delay_s, loss=args.loss, drop=args.drop_uav,
        report_velocity=not args.no_peer_velocity,
        gains=CoordinationGains(min_separation_m=args.min_separation, k_phase_1_s=args.k_phase,
                                k_speed_1_s=args.k_speed))
    laws = COORD_LAWS if args.law == "all" else (args.law,)
    out, first = evaluate(base, laws, args.runs, args.seed)
    summary = {"scenario": args.scenario, "uavs": args.uavs, "estimator": args.estimator,
               "delay_s": args.delay_s, "loss": args.loss,
               "drop_uav": None if args.drop_uav is None else list(args.drop_uav),
               "runs": args.runs, "seed": args.seed, "radius_m": base.gains.radius_m,
               "target_speed_m_s": base.target_speed_m_s, "k_phase_1_s": args.k_phase,
               "k_speed_1_s": args.k_speed, "min_separation_m": args.min_separation,
               "peer_velocity": not args.no_peer_velocity,
               "laws": out}
    text = report_markdown(summary)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    if args.report:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(text)
    if args.plot:
        plot(first, args.plot, f"{args.scenario}, {args.uavs} UAVs")
    return 0
