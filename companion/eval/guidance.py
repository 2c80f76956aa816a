"""``companion eval guidance``: ICLGL, LVFG and ArduPlane's L1 loiter in closed loop.

Scenarios (paper sections 5.2-5.3; R = 200 m, UAV at the origin, 25 m/s):

- ``paper-5.2``: static target at (600 m N, 600 m E), initial heading 0, 200 s.
- ``paper-5.2-headings``: the same from initial headings 0..360 deg in 22.5 deg
  steps (17 cases).
- ``paper-5.2-eps``: ICLGL with eps 0.5, 1.0, 1.5 and k = 10 (the baselines,
  which have no eps, are flown once).
- ``paper-5.3``: the weaving target (start 200 m N, 200 m E, velocity
  (8, 4 pi cos(pi t / 250)) m/s), 400 s.
- ``inside-circle`` (not in the paper): static target at (600, 600) m, the UAV
  100 m north of it flying the tangent (heading 90 deg), 300 s: recovery from
  inside the circle.

Laws: ``iclgl`` (paper eq. 21), ``iclgl_sym`` (eq. 21 with the symmetric
inside branch, this project's variant, see ``companion.core.guidance.iclgl``),
``lvfg``, ``l1``.

Aircraft (``--dynamics``): ``kinematic``, the documented defaults of ``sim_bridge``:
first-order bank response, time constant 0.5 s, bank limit 45 deg, roll-rate
limit 60 deg/s; or ``jsbsim``, the paper's UAV (section 5.3, Table 2) as a
6-DOF JSBSim airframe flown by its roll, energy and yaw loops (``sim_bridge``'s
``sixdof``), with the same bank limit; its aileron deflection is reported and
plotted. The command's own bank-rate limiter is 60 deg/s. ``dubins_min_time_s`` is the turn-then-
straight minimum time onto the circle at the bank limit in still air
(``companion.core.guidance.dubins``); for a moving target it assumes the target
keeps its initial velocity.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from companion.core.guidance import (
    IclglGains,
    L1LoiterGains,
    LvfgGains,
    dubins_time_to_circle_s,
    orbit_sign,
)
from companion.eval.closed_loop import (
    ESTIMATORS,
    LAWS,
    ClosedLoopConfig,
    ClosedLoopResult,
    LawName,
    metrics,
    run,
)
from companion.eval.parallel import ParallelError, map_runs
from companion.eval.parallel import add_arguments as add_parallel_arguments
from sim_bridge.world.target import WeavingTarget, static_target
from sim_bridge.world.wind import WindModel

SCENARIOS = ("paper-5.2", "paper-5.2-headings", "paper-5.2-eps", "paper-5.3", "inside-circle")
RADIUS_M = 200.0


@dataclass(frozen=True)
class Case:
    """One initial condition / gain set of a scenario; ``laws`` it applies to."""

    label: str
    config: ClosedLoopConfig
    laws: tuple[LawName, ...] = LAWS


@dataclass(frozen=True)
class Options:
    """Scenario options shared by the CLI, the bench and the tests."""

    estimator: str = "truth"
    track_init: str = "cued"
    wind_ne_m_s: tuple[float, float] = (0.0, 0.0)
    gust_sigma_m_s: float = 0.0
    direction: str = "cw"
    eps: float = 1.0
    k: float = 10.0
    turn_feedforward: bool = False
    dt_s: float = 0.02
    duration_s: float | None = None
    dynamics: str = "kinematic"


def scenario_cases(name: str, opts: Options) -> list[Case]:
    """The cases of a named scenario (law set to ICLGL; ``Case.laws`` says which apply)."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    direction = opts.direction
    base = ClosedLoopConfig(
        law="iclgl",
        target=static_target(600.0, 600.0),
        duration_s=opts.duration_s or 200.0,
        dt_s=opts.dt_s,
        iclgl_gains=IclglGains(RADIUS_M, opts.eps, opts.k, direction,  # type: ignore[arg-type]
                               opts.turn_feedforward),
        lvfg_gains=LvfgGains(RADIUS_M, direction=direction),  # type: ignore[arg-type]
        l1_gains=L1LoiterGains(RADIUS_M, direction=direction),  # type: ignore[arg-type]
        wind=WindModel(opts.wind_ne_m_s[0], opts.wind_ne_m_s[1], opts.gust_sigma_m_s),
        estimator=opts.estimator,
        track_init=opts.track_init,  # type: ignore[arg-type]
        dynamics=opts.dynamics,  # type: ignore[arg-type]
    )
    if name == "paper-5.2":
        return [Case("heading 0 deg", base)]
    if name == "paper-5.2-headings":
        return [Case(f"heading {h:g} deg", replace(base, own_heading_rad=math.radians(h)))
                for h in np.arange(0.0, 360.0 + 1e-9, 22.5)]
    if name == "paper-5.2-eps":
        cases = [Case(f"eps {e:g}, k 10",
                      replace(base, iclgl_gains=replace(base.iclgl_gains, eps=e, k=10.0)),
                      ("iclgl", "iclgl_sym")) for e in (0.5, 1.0, 1.5)]
        return [*cases, Case("baseline", base, ("lvfg", "l1"))]
    if name == "inside-circle":
        return [Case("100 m inside, on the tangent",
                     replace(base, own_north_m=700.0, own_east_m=600.0,
                             own_heading_rad=math.radians(90.0) * (1 if direction == "cw" else -1),
                             duration_s=opts.duration_s or 300.0))]
    return [Case("weave", replace(base, target=WeavingTarget(),
                                  duration_s=opts.duration_s or 400.0))]


def dubins_bound_s(cfg: ClosedLoopConfig) -> float:
    """Still-air CS minimum time onto the circle from the case's initial condition."""
    tgt = cfg.target.initial()
    return dubins_time_to_circle_s(
        (cfg.own_north_m, cfg.own_east_m), cfg.own_heading_rad, cfg.airspeed_m_s,
        cfg.limits.bank_limit_rad, (tgt.north_m, tgt.east_m), cfg.radius_m,
        orbit_sign(cfg.iclgl_gains.direction), (tgt.vel_north_m_s, tgt.vel_east_m_s))


def _mean(values: list[Any]) -> float | None:
    nums = [float(v) for v in values if v is not None and not isinstance(v, bool)]
    return float(np.mean(nums)) if nums else None


def _worst(key: str, values: list[Any]) -> float | None:
    nums = [float(v) for v in values if v is not None and not isinstance(v, bool)]
    if not nums:
        return None
    return float(min(nums, key=lambda x: -abs(x))) if key == "radial_error_mean_m" \
        else float(max(nums))


@dataclass(frozen=True, slots=True)
class RunOutcome:
    """One closed-loop run's metrics, and its time series when the plot keeps it."""

    metrics: dict[str, float | bool | None]
    detections: int
    rejected: int
    result: ClosedLoopResult | None


def run_task(task: tuple[ClosedLoopConfig, bool]) -> RunOutcome:
    """One run (its seed in its config) and its metrics, in whichever process runs it."""
    config, keep = task
    res = run(config)
    return RunOutcome(metrics(res), res.detections, res.rejected, res if keep else None)


def evaluate(scenario: str, laws: tuple[LawName, ...], runs: int, seed: int, opts: Options,
             keep: int = 1, jobs: int = 1, scheduler: str | None = None,
             progress: bool = True
             ) -> tuple[dict[str, Any], dict[str, list[ClosedLoopResult]]]:
    """Run every case x run for each law; JSON-ready summary and up to ``keep`` runs per case.

    Run ``i`` of every case flies on the ``i``-th word of ``SeedSequence(seed)``,
    and the runs are gathered in order, so ``jobs`` (worker processes, 0: one per
    CPU) and ``scheduler`` (a Dask scheduler's address) change the time only.
    """
    cases = scenario_cases(scenario, opts)
    seeds = np.random.SeedSequence(seed).generate_state(runs)
    plan = [(law, case) for law in laws for case in cases if law in case.laws]
    tasks = [(replace(case.config, law=law, seed=int(seeds[i])), i < keep)
             for law, case in plan for i in range(runs)]
    outcomes = map_runs(run_task, tasks, jobs, scheduler, "guidance", progress)
    out: dict[str, Any] = {}
    kept: dict[str, list[ClosedLoopResult]] = {law: [] for law in laws}
    per_case: dict[str, list[dict[str, Any]]] = {law: [] for law in laws}
    all_runs: dict[str, list[dict[str, Any]]] = {law: [] for law in laws}
    for j, (law, case) in enumerate(plan):
        bound_s = dubins_bound_s(case.config)
        bound = bound_s if math.isfinite(bound_s) else None
        case_runs = []
        for o in outcomes[j * runs:(j + 1) * runs]:
            case_runs.append({**o.metrics, "dubins_min_time_s": bound,
                              "detections": o.detections, "rejected_detections": o.rejected})
            if o.result is not None:
                kept[law].append(o.result)
        all_runs[law].extend(case_runs)
        summary = {k: _mean([m[k] for m in case_runs]) for k in case_runs[0]
                   if k != "converged"}
        summary["converged_runs"] = sum(bool(m["converged"]) for m in case_runs)
        per_case[law].append({"label": case.label, "runs": runs, **summary})
    for law in laws:
        keys = [k for k in all_runs[law][0] if k != "converged"]
        out[law] = {
            **{k: _mean([m[k] for m in all_runs[law]]) for k in keys},
            "converged_runs": sum(bool(m["converged"]) for m in all_runs[law]),
            "total_runs": len(all_runs[law]),
            "worst": {k: _worst(k, [m[k] for m in all_runs[law]]) for k in keys},
            "cases": per_case[law],
        }
    return out, kept


_TABLE_COLS = (
    ("converged", None), ("converge_time_s", "t_conv s"), ("dubins_min_time_s", "Dubins s"),
    ("radial_error_rms_m", "rms m"), ("radial_error_max_m", "max m"),
    ("radial_error_mean_m", "mean m"), ("radial_error_rms_after_capture_m", "rms cap. m"),
    ("radial_error_max_after_capture_m", "max cap. m"), ("bank_max_deg", "bank max deg"),
    ("bank_rms_deg", "bank rms deg"), ("roll_rate_p99_deg_s", "p99 roll deg/s"),
    ("saturated_fraction", "sat."), ("aileron_rms_deg", "ail. rms deg"),
    ("aileron_max_deg", "ail. max deg"),
)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def report_markdown(summary: dict[str, Any]) -> str:
    """Markdown tables: one row per law, and one per case for multi-case scenarios."""
    head = ["law", "converged"] + [t for _, t in _TABLE_COLS[1:] if t]
    lines = [f"### {summary['scenario']} (estimator {summary['estimator']}, wind "
             f"{summary['wind_ne_m_s']} m/s, {summary['runs']} run(s), seed {summary['seed']}, "
             f"{summary.get('dynamics', 'kinematic')} aircraft)",
             "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for law, m in summary["laws"].items():
        row = [law, f"{m['converged_runs']}/{m['total_runs']}"]
        row += [_fmt(m[k]) for k, _ in _TABLE_COLS[1:]]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append("Means over runs and cases. rms/max/mean: radial error r - R after "
                 "convergence (from which |r - R| stays within 5 % of R; second half of the "
                 "run when it never converges); 'cap.': from the first entry into that band. "
                 "'ail.': aileron deflection after capture (6-DOF aircraft only). "
                 "Worst cases are in the JSON under `worst`.")
    for law, m in summary["laws"].items():
        if len(m["cases"]) <= 1:
            continue
        lines += ["", f"{law} per case:", "", "| case | converged | "
                  + " | ".join(t for _, t in _TABLE_COLS[1:] if t) + " |",
                  "|" + "---|" * (len(_TABLE_COLS) + 1)]
        for c in m["cases"]:
            row = [c["label"], f"{c['converged_runs']}/{c['runs']}"]
            row += [_fmt(c[k]) for k, _ in _TABLE_COLS[1:]]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def plot(kept: dict[str, list[ClosedLoopResult]], path: Path, title: str) -> None:
    """Per law, as the paper's Figs. 11-14: paths in the plane, distance to the target,
    the bank command against the bank flown, and the aileron deflection (6-DOF only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid = plt.subplots(2, 2, figsize=(14, 10))
    axes = grid.ravel()
    colours = {"iclgl": "tab:blue", "iclgl_sym": "tab:purple", "lvfg": "tab:orange",
               "l1": "tab:green"}
    for law, results in kept.items():
        for j, res in enumerate(results):
            label = law if j == 0 else None
            lw = 1.2 if len(results) == 1 else 0.6
            c = colours.get(law)
            axes[0].plot(res.own_ne_m[:, 1], res.own_ne_m[:, 0], color=c, lw=lw, label=label)
            axes[1].plot(res.t_s, res.range_m, color=c, lw=lw, label=label)
            axes[2].plot(res.t_s, np.degrees(res.bank_cmd_rad), color=c, lw=lw, label=label)
            axes[2].plot(res.t_s, np.degrees(res.bank_rad), color=c, lw=lw, ls=":")
            if res.aileron_rad.size and np.all(np.isfinite(res.aileron_rad)):
                axes[3].plot(res.t_s, np.degrees(res.aileron_rad), color=c, lw=lw, label=label)
    first = next(iter(kept.values()))
    if first:
        tgt = first[0].target_ne_m
        axes[0].plot(tgt[:, 1], tgt[:, 0], "k--", lw=1.0, label="target")
        r = first[0].config.radius_m
        axes[1].axhline(r, color="k", lw=0.8)
        axes[1].axhspan(0.95 * r, 1.05 * r, color="k", alpha=0.08)
    axes[0].set(xlabel="east m", ylabel="north m", title="paths", aspect="equal")
    axes[1].set(xlabel="t s", ylabel="distance to target m", title="distance")
    axes[2].set(xlabel="t s", ylabel="bank deg",
                title="bank command (solid) and bank flown (dotted)")
    axes[3].set(xlabel="t s", ylabel="aileron deg", title="aileron deflection")
    if not axes[3].lines:
        axes[3].text(0.5, 0.5, "kinematic aircraft: no control surfaces",
                     ha="center", va="center", transform=axes[3].transAxes)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _wind(text: str) -> tuple[float, float]:
    try:
        n, e = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"wind must be N,E in m/s, got {text!r}") from exc
    return (n, e)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", choices=SCENARIOS, default="paper-5.2",
                        help="the paper's scenario (default paper-5.2)")
    parser.add_argument("--law", choices=(*LAWS, "all"), default="all",
                        help="guidance law, or all of them side by side (default all)")
    parser.add_argument("--estimator", choices=ESTIMATORS, default="truth",
                        help="target state for guidance: truth, or an estimator fed by the "
                             "simulated sensor (sigma_r 20 m, sigma_phi 0.01 rad, 10 Hz)")
    parser.add_argument("--init", choices=("cued", "cold"), default="cued",
                        help="estimator track start: 'cued' = first detection plus a speed/"
                             "heading prior 3 m/s / 0.3 rad (1 sigma) off the truth, as a "
                             "hand-over gives; 'cold' = the estimator's uninformative default")
    parser.add_argument("--wind", type=_wind, default=(0.0, 0.0), metavar="N,E",
                        help="mean wind, m/s (the laws get it as their wind estimate)")
    parser.add_argument("--gust", type=float, default=0.0, metavar="SIGMA",
                        help="gust standard deviation per axis, m/s (default 0)")
    parser.add_argument("--direction", choices=("cw", "ccw"), default="cw",
                        help="orbit direction seen from above (default cw)")
    parser.add_argument("--eps", type=float, default=1.0, help="ICLGL eps (default 1.0)")
    parser.add_argument("--k", type=float, default=10.0, help="ICLGL k (default 10)")
    parser.add_argument("--feedforward", action="store_true",
                        help="ICLGL: feed forward the target's turn (V_t omega_t)")
    parser.add_argument("--duration", type=float, default=None, help="seconds (scenario default)")
    parser.add_argument("--dynamics", choices=("kinematic", "jsbsim"), default="kinematic",
                        help="the aircraft: kinematic (first-order lags) or jsbsim (the "
                             "paper's UAV as a 6-DOF airframe with its autopilot loops; "
                             "slower) (default kinematic)")
    parser.add_argument("--runs", type=int, default=1, help="Monte Carlo runs per case")
    parser.add_argument("--seed", type=int, default=1, help="first run's seed (default 1)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    parser.add_argument("--report", type=Path, default=None,
                        help="write the Markdown table here")
    parser.add_argument("--plot", type=Path, default=None, help="write a PNG plot here")
    add_parallel_arguments(parser)


def main(args: argparse.Namespace) -> int:
    laws: tuple[LawName, ...] = LAWS if args.law == "all" else (args.law,)
    opts = Options(estimator=args.estimator, track_init=args.init, wind_ne_m_s=args.wind,
                   gust_sigma_m_s=args.gust, direction=args.direction, eps=args.eps, k=args.k,
                   turn_feedforward=args.feedforward, duration_s=args.duration,
                   dynamics=args.dynamics)
    if args.runs < 1:
        print("companion eval guidance: --runs must be >= 1", file=sys.stderr)
        return 2
    try:
        laws_out, kept = evaluate(args.scenario, laws, args.runs, args.seed, opts,
                                  keep=1 if args.plot else 0, jobs=args.jobs,
                                  scheduler=args.scheduler, progress=not args.no_progress)
    except ParallelError as exc:
        print(f"companion eval guidance: {exc}", file=sys.stderr)
        return 2
    summary = {
        "scenario": args.scenario, "estimator": args.estimator, "track_init": args.init,
        "wind_ne_m_s": list(args.wind),
        "gust_sigma_m_s": args.gust, "direction": args.direction, "runs": args.runs,
        "seed": args.seed, "radius_m": RADIUS_M, "dt_s": opts.dt_s,
        "dynamics": args.dynamics,
        "iclgl": {"eps": args.eps, "k": args.k, "turn_feedforward": args.feedforward},
        "laws": laws_out,
    }
    text = report_markdown(summary)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2, allow_nan=False,
                                        default=_json_default) + "\n")
    if args.report:
        args.report.parent.mkdir(parents=True, exist_ok=True)
        args.report.write_text(text)
    if args.plot:
        plot(kept, args.plot, f"{args.scenario}, estimator {args.estimator}, "
                              f"{args.dynamics} aircraft")
    return 0


def _json_default(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v)}")
