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
    phase_rad,
    phase_rate_rad_s,
    ring_phase_errors_rad,
)
from companion.core.estimation import ESTIMATOR_NAMES
from companion.core.guidance import (
    CommandLimits,
    IclglGains,
    OwnKinematics,
    TargetKinematics,
    make_command,
)
from companion.core.step import CoordinationName, StepConfig, StepInputs, decide
from companion.eval.closed_loop import EstimatorLoop, SensorConfig, to_detection
from companion.eval.coordination_report import SETTLE_BAND_DEG, plot, report_markdown
from companion.eval.metrics import settle_index
from companion.eval.parallel import ParallelError, map_runs
from companion.eval.parallel import add_arguments as add_parallel_arguments
from sim_bridge.dynamics.fixed_wing import AircraftState, AirframeParams, Controls, step
from sim_bridge.world.sensor import RangeBearingSensor
from sim_bridge.world.target import TargetTruth, straight_target

COORD_LAWS: tuple[CoordinationName, ...] = ("paper", "improved", "none")

BROADCAST_PERIOD_STEPS = 5  # 10 Hz at the 50 Hz step


@dataclass(frozen=True)
class CoordinationConfig:
    """One multi-UAV run."""

    law: CoordinationName = "improved"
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

    def step_config(self, uav_id: int) -> StepConfig:
        """One UAV's step as the service flies it: the improved law on the symmetric-inside
        ICLGL (this project's), the paper's law and ``none`` on the paper's eq. 21."""
        gains = (replace(self.iclgl_gains, inside="symmetric") if self.law == "improved"
                 else self.iclgl_gains)
        return StepConfig(guidance="iclgl", iclgl=gains, limits=self.limits,
                          coordination=self.law, coordination_gains=self.gains, uav_id=uav_id)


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


def _team(cfg: CoordinationConfig, rng: np.random.Generator, t0: float) -> list[_Uav]:
    """The UAVs at their start, each with its own sensor and estimator when not on truth."""
    sc = SensorConfig()
    team: list[_Uav] = []
    for i in range(cfg.uavs):
        u = _Uav(i, AircraftState(t0, 0.0, start_east_m(i), 1000.0, 0.0, 25.0))
        if cfg.estimator != "truth":
            u.estimator = EstimatorLoop(cfg.estimator, "cued",
                                        np.random.default_rng(rng.integers(2**63)))
            u.sensor = RangeBearingSensor(sigma_range_m=sc.sigma_range_m,
                                          sigma_bearing_rad=sc.sigma_bearing_rad,
                                          rate_hz=sc.rate_hz, seed=int(rng.integers(2**63)),
                                          sensor_id=i, t0_s=t0)
        team.append(u)
    return team


class _PeerLink:
    """The peer link: each report to each peer lost with ``loss``, delivered ``delay_s`` later."""

    def __init__(self, cfg: CoordinationConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.inbox: list[list[PeerReport]] = [[] for _ in range(cfg.uavs)]
        self.in_flight: list[tuple[float, int, PeerReport]] = []

    def deliver(self, t_s: float, team: list[_Uav]) -> None:
        """Hand over the reports due by ``t_s`` (latest wins in the receiver's table)."""
        due = [m for m in self.in_flight if m[0] <= t_s + 1e-9]
        self.in_flight = [m for m in self.in_flight if m[0] > t_s + 1e-9]
        for _, rx, rep in due:
            if team[rx].alive:
                box = [p for p in self.inbox[rx] if p.uav_id != rep.uav_id]
                self.inbox[rx] = [*box, rep]

    def broadcast(self, u: _Uav, t_s: float, seen: TargetKinematics) -> None:
        ac, cfg = u.ac, self.cfg
        ph = phase_rad(ac.north_m, ac.east_m, seen.north_m, seen.east_m)
        rate = phase_rate_rad_s(ac.north_m - seen.north_m, ac.east_m - seen.east_m,
                                ac.vel_north_m_s - seen.vel_north_m_s,
                                ac.vel_east_m_s - seen.vel_east_m_s)
        vel = (ac.vel_north_m_s, ac.vel_east_m_s) if cfg.report_velocity \
            else (math.nan, math.nan)
        rep = PeerReport(u.uav_id, t_s, ph, rate, ac.north_m, ac.east_m, *vel)
        for rx in range(cfg.uavs):
            if rx != u.uav_id and self.rng.random() >= cfg.loss:
                self.in_flight.append((t_s + cfg.delay_s, rx, rep))


def _seen(u: _Uav, t_s: float, truth: TargetTruth, truth_kin: TargetKinematics
          ) -> TargetKinematics:
    """What the UAV's guidance sees of the target: its own estimate, or truth."""
    if u.estimator is None or u.sensor is None:
        return truth_kin
    det = u.sensor.measure(t_s, u.ac.north_m, u.ac.east_m, truth)
    if det is not None:
        u.estimator.feed(to_detection(det), truth)
    seen = u.estimator.kinematics_at(t_s)
    return seen if seen is not None else truth_kin  # cued: the first detection comes at t0


def _fly(u: _Uav, cfg: CoordinationConfig, step_cfg: StepConfig, t_s: float,
         seen: TargetKinematics, peers: list[PeerReport]) -> float:
    """One step of one UAV through the service's step; returns the bank commanded."""
    ac = u.ac
    own = OwnKinematics(ac.north_m, ac.east_m, ac.vel_north_m_s, ac.vel_east_m_s,
                        ac.airspeed_m_s, ac.heading_rad, u.airspeed_rate_m_s2)
    out = decide(step_cfg, StepInputs(t_s, own, seen, (0.0, 0.0), ac.bank_rad, u.prev_bank,
                                      cfg.dt_s, peers))
    cmd = out.command or make_command(t_s, out.accel_m_s2, ac.airspeed_m_s, cfg.limits,
                                      u.prev_bank, cfg.dt_s)
    u.prev_bank = cmd.bank_rad
    v_cmd = cmd.airspeed_m_s or cfg.gains.nominal_airspeed_m_s
    u.ac = step(ac, Controls(cmd.bank_rad, v_cmd, 1000.0), (0.0, 0.0), cfg.dt_s, cfg.airframe)
    # What an IMU gives: the along-track acceleration over the last step.
    u.airspeed_rate_m_s2 = (u.ac.airspeed_m_s - ac.airspeed_m_s) / cfg.dt_s
    return cmd.bank_rad


class _Series:
    """The run's time series, one row per step (after the step)."""

    def __init__(self, n: int, uavs: int) -> None:
        self.t = np.empty(n)
        self.pos = np.full((n, uavs, 2), np.nan)
        self.tgt = np.empty((n, 2))
        self.rng = np.full((n, uavs), np.nan)
        self.bank = np.full((n, uavs), np.nan)
        self.va = np.full((n, uavs), np.nan)
        self.err_max = np.empty(n)
        self.errs: list[list[float]] = []
        self.sep = np.full(n, np.inf)

    def record(self, k: int, t_s: float, truth: TargetTruth, team: list[_Uav],
               sign: float) -> None:
        self.t[k] = t_s
        self.tgt[k] = (truth.north_m, truth.east_m)
        alive = [u for u in team if u.alive]
        for u in alive:
            self.pos[k, u.uav_id] = (u.ac.north_m, u.ac.east_m)
            self.rng[k, u.uav_id] = math.hypot(u.ac.north_m - truth.north_m,
                                               u.ac.east_m - truth.east_m)
            self.va[k, u.uav_id] = u.ac.airspeed_m_s
        e = ring_phase_errors_rad([sign * phase_rad(u.ac.north_m, u.ac.east_m, truth.north_m,
                                                    truth.east_m) for u in alive])
        self.errs.append(e)
        self.err_max[k] = max((abs(x) for x in e), default=0.0)
        for i, a_ in enumerate(alive):
            for b_ in alive[i + 1:]:
                self.sep[k] = min(self.sep[k], math.hypot(a_.ac.north_m - b_.ac.north_m,
                                                          a_.ac.east_m - b_.ac.east_m))


def run(cfg: CoordinationConfig) -> CoordinationResult:
    """Fly the team; deterministic for a given seed."""
    rng = np.random.default_rng(cfg.seed)
    link = _PeerLink(cfg, np.random.default_rng(rng.integers(2**63)))
    script = straight_target(200.0, 200.0, math.pi / 2, cfg.target_speed_m_s)
    truth: TargetTruth = script.initial()
    t0 = truth.t_s
    team = _team(cfg, rng, t0)
    n = round(cfg.duration_s / cfg.dt_s)
    out = _Series(n, cfg.uavs)
    step_cfgs = [cfg.step_config(i) for i in range(cfg.uavs)]
    for k in range(n):
        t = t0 + k * cfg.dt_s
        if cfg.drop is not None and t >= cfg.drop[1] and team[cfg.drop[0]].alive:
            team[cfg.drop[0]].alive = False
        link.deliver(t, team)
        truth_kin = TargetKinematics(truth.north_m, truth.east_m, truth.vel_north_m_s,
                                     truth.vel_east_m_s, truth.turn_rate_rad_s)
        for u in team:
            if not u.alive:
                continue
            seen = _seen(u, t, truth, truth_kin)
            if k % BROADCAST_PERIOD_STEPS == 0:
                link.broadcast(u, t, seen)
            out.bank[k, u.uav_id] = _fly(u, cfg, step_cfgs[u.uav_id], t, seen,
                                         link.inbox[u.uav_id])
        truth = script.advance(truth, cfg.dt_s)
        out.record(k, t + cfg.dt_s, truth, team, cfg.gains.direction_sign)
    return CoordinationResult(cfg, out.t, out.pos, out.tgt, out.rng, out.bank, out.va,
                              out.err_max, out.errs, out.sep)


def metrics(res: CoordinationResult) -> dict[str, Any]:
    cfg = res.config
    t = res.t_s
    n = len(t)
    band = math.radians(SETTLE_BAND_DEG)
    drop_idx = n if cfg.drop is None else int(np.searchsorted(t, cfg.drop[1]))
    settle = settle_index(res.phase_error_rad, 0, drop_idx, band)
    respace = None
    if cfg.drop is not None and drop_idx < n:
        respace = settle_index(res.phase_error_rad, drop_idx, n, band)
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
    """``N@T``: UAV N, numbered from 1 as the demo's system ids, lost at T s (0-based inside)."""
    try:
        n, t = text.split("@")
        uav, at_s = int(n), float(t)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--drop-uav wants N@T, got {text!r}") from exc
    if uav < 1:
        raise argparse.ArgumentTypeError(f"--drop-uav {text!r}: UAVs are numbered from 1")
    return uav - 1, at_s


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", choices=("paper-5.4",), default="paper-5.4",
                        help="the paper's coordination scenario (default paper-5.4)")
    parser.add_argument("--uavs", type=int, default=3, help="number of UAVs (default 3)")
    parser.add_argument("--law", choices=(*COORD_LAWS, "all"), default="all",
                        help="coordination law, or all of them side by side (default all)")
    parser.add_argument("--estimator", choices=("truth", *ESTIMATOR_NAMES), default="truth",
                        help="each UAV's target estimate: the truth, or its own estimator "
                             "fed by its own sensor (default truth)")
    parser.add_argument("--delay-s", type=float, default=0.0, help="peer message delay, s")
    parser.add_argument("--loss", type=float, default=0.0, help="peer message loss probability")
    parser.add_argument("--drop-uav", type=_drop, default=None, metavar="N@T",
                        help="UAV N (1..--uavs, as the demo's system ids) is lost at T s")
    parser.add_argument("--min-separation", type=float, default=50.0,
                        help="separation guard of the improved law, m (default 50)")
    parser.add_argument("--no-peer-velocity", action="store_true",
                        help="peer reports without ground velocity (reactive avoidance only)")
    parser.add_argument("--k-phase", type=float, default=CoordinationGains().k_phase_1_s,
                        help="paper law gain k2 = k3 of eq. 35, 1/s (the paper gives none)")
    parser.add_argument("--k-speed", type=float, default=CoordinationGains().k_speed_1_s,
                        help="improved law consensus gain, 1/s")
    parser.add_argument("--duration", type=float, default=300.0,
                        help="simulated seconds per run (default 300)")
    parser.add_argument("--runs", type=int, default=1,
                        help="Monte Carlo runs per law, seeds SEED.. (default 1)")
    parser.add_argument("--seed", type=int, default=1, help="first run's seed (default 1)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    parser.add_argument("--report", type=Path, default=None,
                        help="write the Markdown table here")
    parser.add_argument("--plot", type=Path, default=None, help="write a PNG plot here")
    add_parallel_arguments(parser)


def _mean(vals: list[Any]) -> Any:
    if vals and isinstance(vals[0], list):
        return [_mean([v[j] for v in vals]) for j in range(len(vals[0]))]
    nums = [float(v) for v in vals if v is not None and not isinstance(v, bool)]
    return float(np.mean(nums)) if nums else None


def run_task(task: tuple[CoordinationConfig, bool]) -> tuple[dict[str, Any],
                                                        CoordinationResult | None]:
    """One run (its seed in its config) and its metrics, in whichever process runs it."""
    config, keep = task
    res = run(config)
    return metrics(res), res if keep else None


def evaluate(base: CoordinationConfig, laws: tuple[CoordinationName, ...], runs: int, seed: int,
             jobs: int = 1, scheduler: str | None = None, progress: bool = True
             ) -> tuple[dict[str, Any], dict[str, CoordinationResult]]:
    """Every law over ``runs``; run ``i`` flies on the ``i``-th word of ``SeedSequence(seed)``.

    The runs are gathered in order, so ``jobs`` (worker processes, 0: one per
    CPU) and ``scheduler`` (a Dask scheduler's address) change the time only.
    """
    seeds = np.random.SeedSequence(seed).generate_state(runs)
    tasks = [(replace(base, law=law, seed=int(seeds[i])), i == 0)
             for law in laws for i in range(runs)]
    outcomes = map_runs(run_task, tasks, jobs, scheduler, "coordination", progress)
    out: dict[str, Any] = {}
    first: dict[str, CoordinationResult] = {}
    for j, law in enumerate(laws):
        ms = []
        for m, res in outcomes[j * runs:(j + 1) * runs]:
            if res is not None:
                first[law] = res
            ms.append(m)
        keys = [k for k in ms[0] if k != "settled"]
        out[law] = {**{k: _mean([m[k] for m in ms]) for k in keys},
                    "settled_runs": sum(bool(m["settled"]) for m in ms), "runs": runs,
                    "worst": {"phase_error_max_deg": max((m["phase_error_max_deg"] or 0.0)
                                                         for m in ms),
                              "phase_error_rms_deg": max((m["phase_error_rms_deg"] or 0.0)
                                                         for m in ms),
                              "min_separation_m": min(m["min_separation_m"] for m in ms)}}
    return out, first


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
    try:
        out, first = evaluate(base, laws, args.runs, args.seed, jobs=args.jobs,
                              scheduler=args.scheduler, progress=not args.no_progress)
    except ParallelError as exc:
        print(f"companion eval coordination: {exc}", file=sys.stderr)
        return 2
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
