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
- ``battery`` (not in the paper): ``--cases N`` seeded cases
  (``--battery-seed S``) of ``companion.eval.battery``: manoeuvring targets up
  to 0.6 of the airspeed, wind up to 0.3 of it with gusts, airspeed 22 or
  25 m/s, R 200 or 300 m, cw and ccw, random own start, 300 s each (the
  distributions: that module's docstring, or docs/guidance.md, "Scenario battery").
  The command-line wind, gust, direction and radius do not apply. A case is
  bank-limited when ``case_feasibility`` says the bank limit cannot hold its
  circle at some time of the run; the laws' summary rows are over the
  feasible cases only, the per-case table and the JSON keep every case.
  ``--plot-dir DIR`` writes, for each law, its 3 worst cases (radial RMS after
  capture) with every law overlaid, one PNG each.

``--turn-ratio X`` (every scenario): the kinematic aircraft turns at
``X g tan(bank) / V`` (``AirframeParams.turn_rate_ratio``, default 1).

``--sensor KIND`` (with ``--estimator`` other than truth): what feeds the
estimator, from the aircraft's true pose: ``range_bearing`` (default, the
paper's sensor), ``camera`` (the gimbal camera, its own tracker keeping the
target in the image, ``--altitude`` m above the ground, default 100),
``geo`` (that camera's geolocation) or ``cooperative`` (the target's own GNSS);
the error models are ``companion.eval.closed_loop``'s docstring. With a camera
the report's "in view" column is the fraction of frames with the target in the
image (``target_in_view_fraction``).

Laws: ``mcg`` (moving-circle guidance, this project's law,
``companion.core.guidance.mcg``), ``iclgl`` (paper eq. 21), ``iclgl_sym`` (eq. 21 with the symmetric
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
import re
import sys
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from companion.core.guidance import (
    IclglGains,
    L1LoiterGains,
    LvfgGains,
    McgGains,
    dubins_time_to_circle_s,
    orbit_sign,
)
from companion.core.guidance.feasibility import Feasibility
from companion.eval.battery import (
    DURATION_S as BATTERY_DURATION_S,
)
from companion.eval.battery import (
    FEASIBILITY_MARGIN,
    BatteryCase,
    battery_cases,
    case_feasibility,
)
from companion.eval.closed_loop import (
    CAMERA_SENSORS,
    ESTIMATORS,
    LAWS,
    ClosedLoopConfig,
    ClosedLoopResult,
    LawName,
    metrics,
    run,
)
from companion.eval.estimation import SENSORS
from companion.eval.parallel import ParallelError, map_runs
from companion.eval.parallel import add_arguments as add_parallel_arguments
from sim_bridge.dynamics.fixed_wing import AirframeParams, turn_ratio_arg
from sim_bridge.world.target import WeavingTarget, static_target
from sim_bridge.world.wind import WindModel

SCENARIOS = ("paper-5.2", "paper-5.2-headings", "paper-5.2-eps", "paper-5.3", "inside-circle",
             "battery")
RADIUS_M = 200.0
WORST_CASES_PLOTTED = 3
# Plots of many cases keep every this many-th sample (10 Hz at 50 Hz): the figures
# look the same and the kept runs take a fifth of the memory.
PLOT_DIR_STRIDE = 5


@dataclass(frozen=True)
class Case:
    """One initial condition / gain set of a scenario; ``laws`` it applies to.

    ``battery`` and ``feasibility``: the battery case it flies and its worst-time
    bank feasibility (``case_feasibility``); None outside the battery.
    """

    label: str
    config: ClosedLoopConfig
    laws: tuple[LawName, ...] = LAWS
    battery: BatteryCase | None = None
    feasibility: Feasibility | None = None

    @property
    def bank_limited(self) -> bool:
        return self.feasibility is not None and not self.feasibility.feasible


@dataclass(frozen=True)
class Options:
    """Scenario options shared by the CLI, the bench and the tests.

    battery_cases, battery_seed: the ``battery`` scenario's size (>= 1) and seed.
    turn_rate_ratio: the kinematic aircraft's heading rate per ``g tan(bank) / V``,
    in [0.3, 1.5] (``AirframeParams.turn_rate_ratio``), every scenario.
    sensor: ``ClosedLoopConfig.sensor_kind`` of every case (other than
    range_bearing only with an estimator); altitude_m (> 0): the aircraft's, the
    camera's height above the ground.
    """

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
    battery_cases: int = 24
    battery_seed: int = 0
    turn_rate_ratio: float = 1.0
    sensor: str = "range_bearing"
    altitude_m: float = 100.0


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
        mcg_gains=McgGains(RADIUS_M, direction=direction),  # type: ignore[arg-type]
        lvfg_gains=LvfgGains(RADIUS_M, direction=direction),  # type: ignore[arg-type]
        l1_gains=L1LoiterGains(RADIUS_M, direction=direction),  # type: ignore[arg-type]
        wind=WindModel(opts.wind_ne_m_s[0], opts.wind_ne_m_s[1], opts.gust_sigma_m_s),
        alt_m=opts.altitude_m,
        estimator=opts.estimator,
        sensor_kind=opts.sensor,  # type: ignore[arg-type]
        track_init=opts.track_init,  # type: ignore[arg-type]
        dynamics=opts.dynamics,  # type: ignore[arg-type]
        airframe=replace(AirframeParams(), turn_rate_ratio=opts.turn_rate_ratio),
    )
    if name == "battery":
        if opts.battery_cases < 1:
            raise ValueError(f"battery_cases {opts.battery_cases} must be >= 1")
        return [battery_case(base, bc) for bc in battery_cases(
            opts.battery_cases, opts.battery_seed, opts.duration_s or BATTERY_DURATION_S)]
    if name == "paper-5.2":
        return [Case("heading 0 deg", base)]
    if name == "paper-5.2-headings":
        return [Case(f"heading {h:g} deg", replace(base, own_heading_rad=math.radians(h)))
                for h in np.arange(0.0, 360.0 + 1e-9, 22.5)]
    if name == "paper-5.2-eps":
        cases = [Case(f"eps {e:g}, k 10",
                      replace(base, iclgl_gains=replace(base.iclgl_gains, eps=e, k=10.0)),
                      ("iclgl", "iclgl_sym")) for e in (0.5, 1.0, 1.5)]
        return [*cases, Case("baseline", base, ("mcg", "lvfg", "l1"))]
    if name == "inside-circle":
        return [Case("100 m inside, on the tangent",
                     replace(base, own_north_m=700.0, own_east_m=600.0,
                             own_heading_rad=math.radians(90.0) * (1 if direction == "cw" else -1),
                             duration_s=opts.duration_s or 300.0))]
    return [Case("weave", replace(base, target=WeavingTarget(),
                                  duration_s=opts.duration_s or 400.0))]


def with_orbit(cfg: ClosedLoopConfig, radius_m: float, direction: str) -> ClosedLoopConfig:
    """``cfg`` with every law's gains (each ``*_gains`` field with a ``radius_m`` and a
    ``direction``) set to this circle, their other gains kept; every law must fly it."""
    changes = {f.name: replace(getattr(cfg, f.name), radius_m=radius_m, direction=direction)
               for f in fields(cfg) if f.name.endswith("_gains")
               and hasattr(getattr(cfg, f.name), "radius_m")
               and hasattr(getattr(cfg, f.name), "direction")}
    out = replace(cfg, **changes)
    for law in LAWS:
        if replace(out, law=law).radius_m != radius_m:
            raise ValueError(f"law {law!r}: its gains have no radius_m and direction to set")
    return out


def turn_bank_limit_rad(cfg: ClosedLoopConfig) -> float:
    """The bank limit as a turn capability: the command's and the airframe's, the
    smaller, seen through the kinematic aircraft's turn-rate ratio (the bank that
    would give the same heading rate in a coordinated turn), rad."""
    limit = min(cfg.limits.bank_limit_rad, cfg.airframe.bank_limit_rad)
    if cfg.dynamics != "kinematic":
        return limit
    return math.atan(cfg.airframe.turn_rate_ratio * math.tan(limit))


def battery_case(base: ClosedLoopConfig, bc: BatteryCase) -> Case:
    """Battery case ``bc`` flown from ``base`` (a scenario's config, whose estimator,
    dynamics, airframe and the laws' other gains it keeps), with its feasibility."""
    cfg = replace(with_orbit(base, bc.radius_m, bc.direction), target=bc.target(),
                  wind=bc.wind(), airspeed_m_s=bc.airspeed_m_s, own_north_m=bc.own_north_m,
                  own_east_m=bc.own_east_m, own_heading_rad=bc.own_heading_rad,
                  duration_s=bc.duration_s)
    return Case(bc.label, cfg, battery=bc,
                feasibility=case_feasibility(bc, turn_bank_limit_rad(cfg)))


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
    if key == "radial_error_mean_m":
        return float(min(nums, key=lambda x: -abs(x)))
    lowest_is_worst = key in ("radial_error_min_after_capture_m", "target_in_view_fraction")
    return float(min(nums)) if lowest_is_worst else float(max(nums))


@dataclass(frozen=True, slots=True)
class RunOutcome:
    """One closed-loop run's metrics, and its time series when the plot keeps it."""

    metrics: dict[str, float | bool | None]
    detections: int
    rejected: int
    result: ClosedLoopResult | None


def thinned(result: ClosedLoopResult, every: int) -> ClosedLoopResult:
    """Every ``every``-th row of the time series (copies, so the full run can be freed)."""
    if every <= 1:
        return result
    return replace(result, **{f.name: getattr(result, f.name)[::every].copy()
                              for f in fields(result)
                              if isinstance(getattr(result, f.name), np.ndarray)
                              and getattr(result, f.name).size})


def run_task(task: tuple[ClosedLoopConfig, int]) -> RunOutcome:
    """One run (its seed in its config) and its metrics, in whichever process runs it.

    The task's second item: 0 (or False) drops the time series, 1 (True) keeps it,
    ``n > 1`` keeps every ``n``-th row (the metrics are always of the full run).
    """
    config, keep = task
    res = run(config)
    return RunOutcome(metrics(res), res.detections, res.rejected,
                      thinned(res, int(keep)) if keep else None)


def run_plan(cases: list[Case], laws: tuple[LawName, ...]) -> list[tuple[LawName, Case]]:
    """(law, case) in the order ``evaluate`` flies and keeps them."""
    return [(law, case) for law in laws for case in cases if law in case.laws]


def feasibility_json(f: Feasibility) -> dict[str, Any]:
    """JSON-ready (infinities as None)."""
    def num(v: float) -> float | None:
        return v if math.isfinite(v) else None

    return {"feasible": f.feasible, "peak_accel_m_s2": num(f.peak_accel_m_s2),
            "usable_accel_m_s2": num(f.usable_accel_m_s2), "min_radius_m": num(f.min_radius_m)}


def evaluate(scenario: str, laws: tuple[LawName, ...], runs: int, seed: int, opts: Options,
             keep: int = 1, jobs: int = 1, scheduler: str | None = None,
             progress: bool = True, keep_stride: int = 1, cases: list[Case] | None = None
             ) -> tuple[dict[str, Any], dict[str, list[ClosedLoopResult]]]:
    """Run every case x run for each law; JSON-ready summary and up to ``keep`` runs per case.

    Run ``i`` of every case flies on the ``i``-th word of ``SeedSequence(seed)``,
    and the runs are gathered in order, so ``jobs`` (worker processes, 0: one per
    CPU) and ``scheduler`` (a Dask scheduler's address) change the time only.
    Kept runs are in ``run_plan`` order, every ``keep_stride``-th sample.
    ``cases``: the scenario's cases when already built (``scenario_cases(scenario, opts)``).
    Cases with a feasibility (the battery) carry it; a law's summary is then
    over the feasible cases only, with ``bank_limited_cases`` and
    ``feasible_cases`` counted.
    """
    if cases is None:
        cases = scenario_cases(scenario, opts)
    seeds = np.random.SeedSequence(seed).generate_state(runs)
    plan = run_plan(cases, laws)
    tasks = [(replace(case.config, law=law, seed=int(seeds[i])),
              max(1, keep_stride) if i < keep else 0)
             for law, case in plan for i in range(runs)]
    outcomes = map_runs(run_task, tasks, jobs, scheduler, "guidance", progress)
    out: dict[str, Any] = {}
    kept: dict[str, list[ClosedLoopResult]] = {law: [] for law in laws}
    per_case: dict[str, list[dict[str, Any]]] = {law: [] for law in laws}
    all_runs: dict[str, list[dict[str, Any]]] = {law: [] for law in laws}
    counted: dict[str, list[dict[str, Any]]] = {law: [] for law in laws}
    limited: dict[str, int] = dict.fromkeys(laws, 0)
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
        if case.bank_limited:
            limited[law] += 1
        else:
            counted[law].extend(case_runs)
        summary = {k: _mean([m[k] for m in case_runs]) for k in case_runs[0]
                   if k != "converged"}
        summary["converged_runs"] = sum(bool(m["converged"]) for m in case_runs)
        entry: dict[str, Any] = {"label": case.label, "runs": runs, **summary}
        if case.feasibility is not None:
            entry["bank_limited"] = case.bank_limited
            entry["feasibility"] = feasibility_json(case.feasibility)
        per_case[law].append(entry)
    with_feasibility = any(c.feasibility is not None for c in cases)
    for law in laws:
        keys = [k for k in all_runs[law][0] if k != "converged"]
        over = counted[law]
        out[law] = {
            **{k: _mean([m[k] for m in over]) for k in keys},
            "converged_runs": sum(bool(m["converged"]) for m in over),
            "total_runs": len(over),
            "worst": {k: _worst(k, [m[k] for m in over]) for k in keys},
            "cases": per_case[law],
        }
        if with_feasibility:
            out[law]["bank_limited_cases"] = limited[law]
            out[law]["feasible_cases"] = len(per_case[law]) - limited[law]
    return out, kept


_TABLE_COLS = (
    ("converged", None), ("converge_time_s", "t_conv s"), ("dubins_min_time_s", "Dubins s"),
    ("radial_error_rms_m", "rms m"), ("radial_error_max_m", "max m"),
    ("radial_error_mean_m", "mean m"), ("radial_error_rms_after_capture_m", "rms cap. m"),
    ("radial_error_max_after_capture_m", "max cap. m"),
    ("bank_rate_rms_after_capture_deg_s", "bank rate cap. deg/s"), ("bank_max_deg", "bank max deg"),
    ("bank_rms_deg", "bank rms deg"), ("roll_rate_p99_deg_s", "p99 roll deg/s"),
    ("saturated_fraction", "sat."), ("aileron_rms_deg", "ail. rms deg"),
    ("aileron_max_deg", "ail. max deg"),
)
_IN_VIEW_COL = ("target_in_view_fraction", "in view")


def _sensor_label(summary: dict[str, Any]) -> str:
    """``camera at 100 m``, ``range_bearing``; ``none`` when guidance sees the truth."""
    if summary.get("estimator") == "truth":
        return "none"
    kind = str(summary.get("sensor", "range_bearing"))
    if kind in CAMERA_SENSORS and "altitude_m" in summary:
        return f"{kind} at {summary['altitude_m']:g} m"
    return kind


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def report_markdown(summary: dict[str, Any]) -> str:
    """Markdown tables: one row per law, and one per case for multi-case scenarios.

    With feasibility (the battery): the law rows are over the feasible cases and
    count the bank-limited ones; each law's cases are listed in two tables,
    feasible and bank-limited, with the peak demand against the usable one.
    """
    laws = summary["laws"]
    battery = any("bank_limited_cases" in m for m in laws.values())
    cols = (*_TABLE_COLS, _IN_VIEW_COL) if summary.get("sensor") in CAMERA_SENSORS \
        else _TABLE_COLS
    head = ["law", "converged"] + [t for _, t in cols[1:] if t]
    if battery:
        head.append("bank-limited cases")
    wind = "per case" if battery else f"{summary['wind_ne_m_s']} m/s"
    lines = [f"### {summary['scenario']} (estimator {summary['estimator']}, sensor "
             f"{_sensor_label(summary)}, wind "
             f"{wind}, {summary['runs']} run(s), seed {summary['seed']}, "
             f"{summary.get('dynamics', 'kinematic')} aircraft, turn-rate ratio "
             f"{summary.get('turn_rate_ratio', 1.0):g})",
             "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for law, m in laws.items():
        row = [law, f"{m['converged_runs']}/{m['total_runs']}"]
        row += [_fmt(m[k]) for k, _ in cols[1:]]
        if battery:
            row.append(f"{m['bank_limited_cases']}/{m['bank_limited_cases'] + m['feasible_cases']}")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append("Means over runs and cases. rms/max/mean: radial error r - R after "
                 "convergence (from which |r - R| stays within 5 % of R; second half of the "
                 "run when it never converges); 'cap.': from the first entry into that band. "
                 "'bank rate': RMS of the commanded bank's rate. "
                 "'ail.': aileron deflection after capture (6-DOF aircraft only). "
                 + ("'in view': fraction of the camera's frames with the target in the "
                    "image. " if cols is not _TABLE_COLS else "")
                 + "Worst cases are in the JSON under `worst`.")
    if battery:
        lines.append("")
        lines.append("Battery: the law rows are over the feasible cases only. A case is "
                     "bank-limited when, at some time of the run, the peak lateral demand of "
                     "its circle (effective wind |w - v_t| + 2 sigma_gust, plus the target's "
                     f"V_t |omega_t|) exceeds {FEASIBILITY_MARGIN:g} g tan(bank limit); its "
                     "figures are in its table and the JSON.")
    for law, m in laws.items():
        if len(m["cases"]) <= 1 and not battery:
            continue
        if not battery:
            lines += ["", f"{law} per case:", "", *_case_table(m["cases"], False, cols)]
            continue
        for title, lim in (("feasible cases", False), ("bank-limited cases", True)):
            chosen = [c for c in m["cases"] if c["bank_limited"] == lim]
            if chosen:
                lines += ["", f"{law}, {title}:", "", *_case_table(chosen, True, cols)]
    return "\n".join(lines) + "\n"


def _case_table(cases: list[dict[str, Any]], feasibility: bool,
                cols: tuple[tuple[str, str | None], ...] = _TABLE_COLS) -> list[str]:
    head = ["case", "converged", *(t for _, t in cols[1:] if t)]
    if feasibility:
        head += ["bank-limited", "peak/usable m/s^2"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in cases:
        row = [c["label"], f"{c['converged_runs']}/{c['runs']}"]
        row += [_fmt(c[k]) for k, _ in cols[1:]]
        if feasibility:
            f = c["feasibility"]
            peak = "inf" if f["peak_accel_m_s2"] is None else _fmt(f["peak_accel_m_s2"])
            row += ["yes" if c["bank_limited"] else "no",
                    f"{peak}/{_fmt(f['usable_accel_m_s2'])}"]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def plot(kept: dict[str, list[ClosedLoopResult]], path: Path, title: str) -> None:
    """Per law, as the paper's Figs. 11-14: paths in the plane, distance to the target,
    the bank command against the bank flown, and the aileron deflection (6-DOF only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid = plt.subplots(2, 2, figsize=(14, 10))
    axes = grid.ravel()
    colours = {"mcg": "tab:red", "iclgl": "tab:blue", "iclgl_sym": "tab:purple",
               "lvfg": "tab:orange", "l1": "tab:green"}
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


def file_stem(label: str) -> str:
    """A case label as a file-name part: runs of other characters than letters, digits,
    '.', '+' and '-' become '_'."""
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", label).strip("_")


def plot_worst_cases(laws_out: dict[str, Any], kept: dict[str, list[ClosedLoopResult]],
                     cases: list[Case], directory: Path, title: str,
                     worst: int = WORST_CASES_PLOTTED) -> list[Path]:
    """For each law, its ``worst`` cases by radial RMS after capture, one PNG each with
    every law that flew the case overlaid (``plot``), named ``<case>_<law>.png``.

    ``kept``: one run per (law, case) in ``run_plan`` order (``evaluate(keep=1)``).
    """
    by_case: dict[str, dict[str, ClosedLoopResult]] = {}
    for law, results in kept.items():
        flown = [c for c in cases if law in c.laws]
        if len(results) != len(flown):
            raise ValueError(f"{law}: {len(results)} kept runs for {len(flown)} cases; "
                             "keep exactly one run per case")
        for case, res in zip(flown, results, strict=True):
            by_case.setdefault(case.label, {})[law] = res
    feasibility = {c.label: c.feasibility for c in cases}
    written = []
    for law, m in laws_out.items():
        ranked = sorted((c for c in m["cases"]
                         if c.get("radial_error_rms_after_capture_m") is not None),
                        key=lambda c: -float(c["radial_error_rms_after_capture_m"]))
        for rank, c in enumerate(ranked[:worst], start=1):
            label = c["label"]
            f = feasibility.get(label)
            note = "" if f is None else (", bank-limited" if not f.feasible else ", feasible")
            path = directory / f"{file_stem(label)}_{law}.png"
            plot({name: [res] for name, res in by_case[label].items()}, path,
                 f"{title}: {label}{note}; {law}'s worst #{rank} (rms after capture "
                 f"{float(c['radial_error_rms_after_capture_m']):.3g} m)")
            written.append(path)
    return written


def _wind(text: str) -> tuple[float, float]:
    try:
        n, e = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"wind must be N,E in m/s, got {text!r}") from exc
    return (n, e)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", choices=SCENARIOS, default="paper-5.2",
                        help="the paper's scenario, inside-circle, or the seeded battery "
                             "(default paper-5.2)")
    parser.add_argument("--law", choices=(*LAWS, "all"), default="all",
                        help="guidance law, or all of them side by side (default all)")
    parser.add_argument("--estimator", choices=ESTIMATORS, default="truth",
                        help="target state for guidance: truth, or an estimator fed by the "
                             "simulated --sensor")
    parser.add_argument("--sensor", choices=SENSORS, default="range_bearing",
                        help="with an estimator: what measures the target, from the "
                             "aircraft: range_bearing (default; sigma_r 20 m, sigma_phi "
                             "0.01 rad, 10 Hz), camera (gimbal camera and its tracker, 1 deg "
                             "gimbal bias + 0.1 deg noise per axis, 2 px, 10 Hz), geo (its "
                             "geolocation) or cooperative (the target's GNSS, 3 m, 5 Hz)")
    parser.add_argument("--altitude", type=float, default=100.0,
                        help="the aircraft's height above the ground, m; the camera's "
                             "(default 100)")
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
    parser.add_argument("--cases", type=_positive_int, default=24, metavar="N",
                        help="battery: number of cases (default 24)")
    parser.add_argument("--battery-seed", type=int, default=0, metavar="S",
                        help="battery: the seed the cases are drawn from (default 0)")
    parser.add_argument("--turn-ratio", type=turn_ratio_arg, default=1.0, metavar="X",
                        help="kinematic aircraft's heading rate per g tan(bank)/V, in "
                             "[0.3, 1.5] (default 1.0: a coordinated turn)")
    parser.add_argument("--plot-dir", type=Path, default=None, metavar="DIR",
                        help=f"for each law, its {WORST_CASES_PLOTTED} worst cases (radial "
                             "RMS after capture) as one PNG each in DIR, every law overlaid; "
                             "named <case>_<law>.png")
    add_parallel_arguments(parser)


def main(args: argparse.Namespace) -> int:
    laws: tuple[LawName, ...] = LAWS if args.law == "all" else (args.law,)
    opts = Options(estimator=args.estimator, track_init=args.init, wind_ne_m_s=args.wind,
                   gust_sigma_m_s=args.gust, direction=args.direction, eps=args.eps, k=args.k,
                   turn_feedforward=args.feedforward, duration_s=args.duration,
                   dynamics=args.dynamics, battery_cases=args.cases,
                   battery_seed=args.battery_seed, turn_rate_ratio=args.turn_ratio,
                   sensor=args.sensor, altitude_m=args.altitude)
    if args.runs < 1:
        print("companion eval guidance: --runs must be >= 1", file=sys.stderr)
        return 2
    if args.sensor != "range_bearing" and args.estimator == "truth":
        print(f"companion eval guidance: --sensor {args.sensor} needs an estimator in the "
              "loop (--estimator otsckf, ckf_aug, ckf_cv or imm); with --estimator truth "
              "guidance sees the target itself", file=sys.stderr)
        return 2
    if not (math.isfinite(args.altitude) and args.altitude > 0.0):
        print("companion eval guidance: --altitude must be > 0", file=sys.stderr)
        return 2
    cases = scenario_cases(args.scenario, opts)
    # --plot wants the full time series; --plot-dir alone can do with a thinned one.
    stride = 1 if args.plot else PLOT_DIR_STRIDE
    try:
        laws_out, kept = evaluate(args.scenario, laws, args.runs, args.seed, opts,
                                  keep=1 if (args.plot or args.plot_dir) else 0,
                                  jobs=args.jobs, scheduler=args.scheduler,
                                  progress=not args.no_progress, keep_stride=stride,
                                  cases=cases)
    except ParallelError as exc:
        print(f"companion eval guidance: {exc}", file=sys.stderr)
        return 2
    summary = {
        "scenario": args.scenario, "estimator": args.estimator, "track_init": args.init,
        "sensor": args.sensor, "altitude_m": args.altitude,
        "wind_ne_m_s": list(args.wind),
        "gust_sigma_m_s": args.gust, "direction": args.direction, "runs": args.runs,
        "seed": args.seed, "radius_m": RADIUS_M, "dt_s": opts.dt_s,
        "dynamics": args.dynamics,
        "iclgl": {"eps": args.eps, "k": args.k, "turn_feedforward": args.feedforward},
        "turn_rate_ratio": args.turn_ratio,
        "laws": laws_out,
    }
    if args.scenario == "battery":
        summary["battery"] = battery_summary(cases, args.cases, args.battery_seed)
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
    if args.plot_dir:
        plot_worst_cases(laws_out, kept, cases, args.plot_dir,
                         f"{args.scenario}, estimator {args.estimator}, "
                         f"{args.dynamics} aircraft")
    return 0


def battery_summary(cases: list[Case], n_cases: int, seed: int) -> dict[str, Any]:
    """The battery's cases for the JSON: parameters, bank-limited or not, feasibility."""
    return {
        "cases": n_cases, "seed": seed, "feasibility_margin": FEASIBILITY_MARGIN,
        "bank_limited_cases": sum(c.bank_limited for c in cases),
        "case_list": [
            {**asdict(c.battery), "bank_limited": c.bank_limited,
             "turn_bank_limit_deg": math.degrees(turn_bank_limit_rad(c.config)),
             "feasibility": None if c.feasibility is None else feasibility_json(c.feasibility)}
            for c in cases if c.battery is not None],
    }


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from exc
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def _json_default(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v)}")
