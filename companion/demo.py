"""``companion demo``: the emulator and the onboard service in one process, end to end.

The ``paper-5.3`` scenario (the weaving ground target of the paper's section
5.3, standoff radius 200 m) flown by ``sim_bridge``'s emulated ArduPlane or PX4
and the tracking service talking MAVLink to it over UDP loopback, both on the
emulator's accelerated simulated clock. The service starts with the vehicle in
its own LOITER, builds a track from the TARGET_RELATIVE detections, engages
GUIDED (or OFFBOARD) itself and orbits the target. Radial errors are measured
on the emulator's truth, from the first capture of the +-5 % band around R (the
window of the paper's "maximum deviation less than 30 m"); the same scenario
and seed through the offline evaluation (``companion eval``, no MAVLink) are
shown beside them.

Writes into ``--out``: ``summary.md`` (the table printed), ``demo.json``,
``demo.png`` (plan view, range, bank), the emulator's ``truth.jsonl`` and the
service's flight record under ``record/`` (``flight.tlog``, ``ticks.jsonl``;
``companion replay out/demo/record --plot ...`` plots it).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.adapters.aio import run_bounded
from companion.core.step import GUIDANCE_NAMES
from sim_bridge.dynamics.fixed_wing import turn_ratio_arg

if TYPE_CHECKING:
    from sim_bridge.config import EmulatorConfig

RADIUS_M = 200.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--personality", choices=("ardupilot", "px4"), default="ardupilot",
                        help="autopilot personality of the emulator (default ardupilot)")
    parser.add_argument("--duration", type=float, default=300.0,
                        help="simulated seconds to fly (default 300)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("--speedup", type=float, default=None,
                        help="simulated seconds per wall second (default 20; 10 with --uavs, "
                             "where one process runs every vehicle and companion)")
    parser.add_argument("--out", type=Path, default=Path("out/demo"),
                        help="folder for the table, JSON, plot and records (default out/demo)")
    parser.add_argument("--json", type=Path, default=None,
                        help="also write the JSON summary here (default OUT/demo.json)")
    parser.add_argument("--no-offline", action="store_true",
                        help="skip the offline evaluation shown for comparison")
    parser.add_argument("--guidance", choices=("auto", *GUIDANCE_NAMES), default="auto",
                        help="the service's tracking.guidance (default auto: mcg, the "
                             "moving-circle guidance, for one UAV; iclgl: the paper's law)")
    parser.add_argument("--iclgl-inside", choices=("symmetric", "paper"), default="symmetric",
                        help="the service's tracking.iclgl_inside (default symmetric; "
                             "paper: eq. 21 as published)")
    parser.add_argument("--wind", type=_wind, default=(0.0, 0.0), metavar="N,E",
                        help="mean wind of the emulator's scenario, m/s toward north, east "
                             "(default 0,0)")
    parser.add_argument("--dynamics", choices=("kinematic", "jsbsim"), default="kinematic",
                        help="the emulator's aircraft: kinematic (fast) or jsbsim (the "
                             "paper's UAV as a 6-DOF airframe with its autopilot loops) "
                             "(default kinematic)")
    parser.add_argument("--turn-ratio", type=turn_ratio_arg, default=1.0, metavar="X",
                        help="heading rate flown per g tan(bank)/V (kinematic aircraft; "
                             "default 1.0): the emulator's aircraft turning less than its bank "
                             "implies, as an ArduPlane was measured to (0.7); in [0.3, 1.5]")
    parser.add_argument("--sensor", choices=("range_bearing", "camera", "geo", "cooperative"),
                        default="range_bearing",
                        help="what detects the target (docs/sensors.md): the emulator's sensor "
                             "and the service's sensor.kind; camera and geo start pointed at "
                             "the target, as an operator's designation would (default "
                             "range_bearing)")
    parser.add_argument("--geo-as-sight", action="store_true",
                        help="with --sensor geo: the service's sensor.geo_as_sight (each "
                             "geolocated point as the sight to it, the gimbal bias estimated)")
    parser.add_argument("--no-wind-estimate", action="store_true",
                        help="the service flies on calm air (tracking.wind_estimate = false)")
    parser.add_argument("--live", nargs="?", const="127.0.0.1:8321", default=None,
                        type=live_address, metavar="HOST:PORT",
                        help="serve the live view during the flight (a web page of the "
                             "aircraft, estimates, truth and status; docs/live.md) on "
                             "HOST:PORT (default 127.0.0.1:8321; port 0: any free one); "
                             "watch it with --speedup 1")
    parser.add_argument("--uavs", type=int, default=1,
                        help="2 or more: the swarm demo (paper-5.4, that many companions "
                             "coordinating over a private Mosquitto; companion.demo_swarm)")
    from companion import demo_swarm

    demo_swarm.add_arguments(parser)


def live_address(text: str) -> tuple[str, int]:
    """``--live``'s HOST:PORT, :PORT or PORT (loopback without a host)."""
    from companion.adapters.live.address import AddressError, parse_address

    try:
        return parse_address(text)
    except AddressError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def announce_live(url: str) -> None:
    print(f"live view at {url}", flush=True)


def _wind(text: str) -> tuple[float, float]:
    try:
        north, east = (float(x) for x in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: expected N,E in m/s") from exc
    if not (math.isfinite(north) and math.isfinite(east)):
        raise argparse.ArgumentTypeError(f"{text!r}: wind must be finite")
    return north, east


def _after(t_s: np.ndarray, range_m: np.ndarray, start_s: float | None
           ) -> tuple[float | None, float | None]:
    if start_s is None:
        return None, None
    err = range_m[t_s >= start_s] - RADIUS_M
    return float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))


def radial_metrics(t_s: np.ndarray, range_m: np.ndarray) -> dict[str, float | None]:
    """Capture / convergence times and radial errors, as ``companion eval`` defines them."""
    from companion.eval.closed_loop import capture_time_s, converge_time_s

    t_cap = capture_time_s(t_s, range_m, RADIUS_M)
    t_conv = converge_time_s(t_s, range_m, RADIUS_M)
    rms_cap, max_cap = _after(t_s, range_m, t_cap)
    rms_conv, max_conv = _after(t_s, range_m, t_conv)
    return {"capture_time_s": t_cap, "converge_time_s": t_conv,
            "radial_error_rms_m": rms_cap, "radial_error_max_m": max_cap,
            "radial_error_rms_after_convergence_m": rms_conv,
            "radial_error_max_after_convergence_m": max_conv}


def _sample(emu: Any, svc: Any) -> tuple[float, ...]:
    """t, own north/east, target north/east (truth), the estimate's, bank (deg)."""
    st, tg, est = emu.vehicles[1].state, emu.target_truth, svc.last_estimate
    return (emu.clock.now_s(), st.north_m, st.east_m, tg.north_m, tg.east_m,
            est.north_m if est is not None else math.nan,
            est.east_m if est is not None else math.nan, math.degrees(st.bank_rad))


def _flight_figures(a: np.ndarray, winds: list[tuple[float, float]],
                    engaged_s: float | None) -> dict[str, Any]:
    """Radial figures after engagement, the estimate's error and the wind estimate's."""
    rng = np.hypot(a[:, 1] - a[:, 3], a[:, 2] - a[:, 4])
    est_err = np.hypot(a[:, 5] - a[:, 3], a[:, 6] - a[:, 4])
    est_err = est_err[np.isfinite(est_err)]
    werr = np.hypot(*np.array(winds[len(winds) // 2:]).T) if winds else np.array([])
    engaged = a[:, 0] >= engaged_s if engaged_s is not None else np.ones(len(a), dtype=bool)
    return {
        "wind_error_rms_m_s_last_half": float(np.sqrt(np.mean(werr**2))) if werr.size else None,
        "engaged_s": None if engaged_s is None else engaged_s - a[0, 0],
        **radial_metrics(a[engaged, 0], rng[engaged]),
        "estimate_error_rms_m": float(np.sqrt(np.mean(est_err**2))) if est_err.size else None,
    }


def emulator_config(personality: str, speedup: float, seed: int, out: Path,
                    wind_ne_m_s: tuple[float, float] = (0.0, 0.0),
                    dynamics: str = "kinematic", sensor: str = "range_bearing",
                    turn_rate_ratio: float = 1.0) -> EmulatorConfig:
    """The emulator's side of the flight: paper-5.3 with that mean wind (m/s toward
    north, east), aircraft and sensor, its truth log in ``out``."""
    from sim_bridge.config import EmulatorConfig
    from sim_bridge.scenario import load_scenario

    scenario = load_scenario("paper-5.3")
    scenario = replace(scenario, wind=replace(scenario.wind, mean_north_m_s=wind_ne_m_s[0],
                                              mean_east_m_s=wind_ne_m_s[1]))
    return EmulatorConfig(scenario=scenario, personality=personality,  # type: ignore[arg-type]
                          speedup=speedup, seed=seed, truth_path=str(out / "truth.jsonl"),
                          dynamics=dynamics,  # type: ignore[arg-type]
                          turn_rate_ratio=turn_rate_ratio, sensor_kind=sensor)


async def fly(personality: str, duration_s: float, seed: int, speedup: float,
              out: Path, tracking: dict[str, Any] | None = None,
              wind_ne_m_s: tuple[float, float] = (0.0, 0.0),
              live: tuple[str, int] | None = None,
              dynamics: str = "kinematic", sensor: str = "range_bearing",
              turn_rate_ratio: float = 1.0, geo_as_sight: bool = False) -> dict[str, Any]:
    """One end-to-end flight; returns the summary and the sampled series.

    ``live``: serve the live view on that (host, port) during the flight.
    """
    from companion.service.live import LiveView, serving
    from companion.service.loop import TrackingService
    from companion.service.recorder import FlightRecorder
    from companion.service.settings import settings_from_dict
    from sim_bridge.autopilot.vehicle import RegionOfInterest
    from sim_bridge.endpoint import Emulator

    cfg = emulator_config(personality, speedup, seed, out, wind_ne_m_s, dynamics, sensor,
                          turn_rate_ratio)
    series: list[tuple[float, ...]] = []
    winds: list[tuple[float, float]] = []  # service's wind - truth
    engaged_s: float | None = None  # capture counts from here: the loiter before may cross
    wall0, cpu0 = time.perf_counter(), time.process_time()
    async with Emulator(cfg) as emu:
        host, port = emu.address(1)
        settings = settings_from_dict({
            "vehicle": {"connection": f"udpout://{host}:{port}", "personality": personality},
            "engage": {"auto_engage": True}, "tracking": dict(tracking or {}),
            "sensor": {"kind": sensor, "geo_as_sight": geo_as_sight}})
        if sensor in ("camera", "geo"):
            # The operator designates the target at the start: the camera looks there and
            # its tracker locks on; the service points it at its estimate from then on.
            truth = emu.target_truth
            emu.vehicles[1].sim.roi = RegionOfInterest(truth.north_m, truth.east_m, 0.0)
        with FlightRecorder(out / "record", emu.clock.now_s()) as recorder:
            svc = TrackingService(settings, emu.clock, recorder=recorder)
            view = LiveView([svc], lambda: (emu.target_truth.north_m, emu.target_truth.east_m),
                            source="companion demo")
            async with serving(view, live, announce_live):
                task = asyncio.create_task(svc.run(duration_s))
                while not task.done():
                    await emu.clock.sleep(0.1)
                    if engaged_s is None and svc.supervisor.state.value == "tracking":
                        engaged_s = emu.clock.now_s()
                    w = svc.shaper.wind_ne_m_s(emu.clock.now_s())
                    winds.append((w[0] - emu.wind_ne_m_s[0], w[1] - emu.wind_ne_m_s[1]))
                    series.append(_sample(emu, svc))
                stats = await task
        await emu.clock.sleep(0.2)  # the emulator reads the last datagrams in flight
        emu_stats = emu.stats
        mode = emu.vehicles[1].mode_name
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    a = np.array(series)
    summary: dict[str, Any] = {
        "scenario": "paper-5.3", "personality": personality, "seed": seed,
        "duration_s": duration_s, "speedup": speedup, "radius_m": RADIUS_M,
        "dynamics": dynamics, "turn_rate_ratio": turn_rate_ratio, "sensor": sensor,
        "geo_as_sight": geo_as_sight,
        "roi_commands": stats.roi_commands,
        "bank_limited_commands": stats.bank_limited_ticks,
        "guidance": settings.guidance,
        "iclgl_inside": settings.tracking.iclgl_inside,
        "wind_ne_m_s": list(wind_ne_m_s), "wind_estimate": settings.tracking.wind_estimate,
        **_flight_figures(a, winds, engaged_s),
        "commands_sent": stats.commands_sent,
        "commands_received_by_autopilot": emu_stats.set_attitude_target[1],
        "commands_used_by_autopilot": emu_stats.set_attitude_target_used[1],
        "detections_sent": emu_stats.detections[1],
        "detections_used": stats.detections_used,
        "detections_rejected": stats.detections_rejected,
        "final_mode": mode, "supervisor_state": svc.supervisor.state.value,
        "health": asdict(stats.health),
        "wall_s": wall, "cpu_s": cpu,
    }
    if sensor in ("camera", "geo"):
        summary["target_in_image_fraction"] = in_image_fraction(out / "truth.jsonl",
                                                                engaged_s)
    return {"summary": summary, "series": a}


def in_image_fraction(truth_path: Path, from_s: float | None) -> float | None:
    """The fraction of the camera's frames from ``from_s`` (tracking) on that had the target
    in the image, from the emulator's truth records; None before tracking or with no frame."""
    if from_s is None:
        return None
    seen = frames = 0
    with truth_path.open() as f:
        for line in f:
            if '"camera_frame"' not in line:
                continue
            rec = json.loads(line)
            if rec.get("kind") == "camera_frame" and rec["image_t_s"] >= from_s:
                frames += 1
                seen += bool(rec["in_image"])
    return seen / frames if frames else None


def offline(duration_s: float, seed: int, guidance: str = "auto", inside: str = "symmetric",
            wind_ne_m_s: tuple[float, float] = (0.0, 0.0),
            dynamics: str = "kinematic", turn_rate_ratio: float = 1.0) -> dict[str, Any]:
    """The same scenario and seed through ``companion eval``'s offline closed loop.

    ``guidance`` is the service's ``tracking.guidance``; for "iclgl", ``inside``
    (``tracking.iclgl_inside``) "paper" flies eval's ``iclgl``, "symmetric" its
    ``iclgl_sym``.
    """
    from companion.eval.closed_loop import LawName, run
    from companion.eval.guidance import Options, scenario_cases
    from companion.service.settings import TrackingSettings

    # The estimator the service flies by default (tracking.estimator).
    case = scenario_cases("paper-5.3", Options(estimator=TrackingSettings().estimator,
                                               wind_ne_m_s=wind_ne_m_s,
                                               dynamics=dynamics,
                                               turn_rate_ratio=turn_rate_ratio))[0].config
    guidance = "mcg" if guidance == "auto" else guidance  # one UAV
    law: LawName = (guidance if guidance != "iclgl"  # type: ignore[assignment]
                    else "iclgl" if inside == "paper" else "iclgl_sym")
    r = run(replace(case, seed=seed, duration_s=duration_s, law=law))
    return radial_metrics(r.t_s, r.range_m)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.2f}"
    return str(v)


def table(summary: dict[str, Any], off: dict[str, Any] | None) -> str:
    rows = [("radial error RMS after capture (m)", "radial_error_rms_m"),
            ("radial error max after capture (m)", "radial_error_max_m"),
            ("capture time, +-5 % band (s)", "capture_time_s"),
            ("converge time, stays in band (s)", "converge_time_s"),
            ("radial error RMS after convergence (m)", "radial_error_rms_after_convergence_m")]
    ratio = summary.get("turn_rate_ratio", 1.0)
    turn = f" turning at {ratio:g} g tan(bank)/V" if ratio != 1.0 else ""
    guidance = summary.get("guidance", "iclgl")
    law = (f"ICLGL inside {summary['iclgl_inside']}" if guidance == "iclgl"
           else f"guidance {guidance}")
    lines = [f"## companion demo: paper-5.3, {summary['personality']}, seed {summary['seed']}, "
             f"{summary['duration_s']:g} s at x{summary['speedup']:g}, {law}, "
             f"{summary.get('dynamics', 'kinematic')} aircraft{turn}, "
             f"{summary.get('sensor', 'range_bearing')} sensor"
             f"{' (its points as sights)' if summary.get('geo_as_sight') else ''}", "",
             "| figure | end to end (MAVLink/UDP) | offline evaluation |", "|---|---|---|"]
    for label, key in rows:
        lines.append(f"| {label} | {_fmt(summary.get(key))} | "
                     f"{_fmt(off.get(key)) if off else '-'} |")
    for label, key in (("SET_ATTITUDE_TARGET sent", "commands_sent"),
                       ("... received / flown by the autopilot",
                        "commands_received_by_autopilot"),
                       ("detections sent by the sensor", "detections_sent"),
                       ("detections used by the estimator", "detections_used"),
                       ("target estimate error RMS (m)", "estimate_error_rms_m"),
                       ("camera frames with the target in the image, tracking",
                        "target_in_image_fraction"),
                       ("final mode / supervisor state", "final_mode"),
                       ("detections late / stale / dropped", "health"),
                       ("ticks late / longest gap between ticks (s)", "ticks_late"),
                       ("wall / CPU seconds", "wall_s")):
        if key == "target_in_image_fraction" and key not in summary:
            continue
        value = _fmt(summary.get(key))
        if key == "commands_received_by_autopilot":
            value += f" / {summary['commands_used_by_autopilot']}"
        elif key == "final_mode":
            value += f" / {summary['supervisor_state']}"
        elif key == "wall_s":
            value += f" / {summary['cpu_s']:.2f}"
        elif key == "health":
            h = summary["health"]
            value = f"{h['late']} / {h['stale']} / {h['dropped']} of {h['detections']}"
        elif key == "ticks_late":
            h = summary["health"]
            value = f"{h['ticks_late']} of {h['ticks']} / {h['max_tick_gap_s']:.2f}"
        lines.append(f"| {label} | {value} | |")
    return "\n".join(lines) + "\n"


def plot(series: np.ndarray, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = series[:, 0]
    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(16, 5))
    ax0.plot(series[:, 2], series[:, 1], lw=0.8, label="UAV (truth)")
    ax0.plot(series[:, 4], series[:, 3], lw=1.2, label="target (truth)")
    ax0.plot(series[:, 6], series[:, 5], lw=0.6, ls="--", label="target estimate")
    ax0.set_xlabel("east (m)")
    ax0.set_ylabel("north (m)")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.legend()
    ax0.set_title(title)
    rng = np.hypot(series[:, 1] - series[:, 3], series[:, 2] - series[:, 4])
    ax1.plot(t, rng, lw=0.8, label="range to target (truth)")
    ax1.axhline(RADIUS_M, color="k", ls="--", lw=0.8, label="R = 200 m")
    ax1.axhspan(RADIUS_M - 30, RADIUS_M + 30, color="g", alpha=0.1, label="+-30 m")
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("m")
    ax1.legend()
    ax2.plot(t, series[:, 7], lw=0.8, label="bank (truth)")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("deg")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    if args.turn_ratio != 1.0 and args.dynamics != "kinematic":
        print("companion demo: --turn-ratio applies to the kinematic aircraft only; the 6-DOF "
              "airframe turns as its physics says", file=sys.stderr)
        return 2
    from companion.service.logs import configure_logging

    # The service's warnings (a bank-limited orbit, a restarted track) as the daemon
    # writes them, not as Python's bare last-resort line.
    configure_logging("kv", "warning")
    if args.uavs > 1:
        from companion import demo_swarm

        return demo_swarm.main(args)
    if args.speedup is None:
        args.speedup = 20.0
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    result = run_bounded(fly(args.personality, args.duration, args.seed, args.speedup, out,
                             {"guidance": args.guidance, "iclgl_inside": args.iclgl_inside,
                              "wind_estimate": not args.no_wind_estimate}, args.wind,
                             args.live, args.dynamics, args.sensor, args.turn_ratio,
                             args.geo_as_sight))
    summary = result["summary"]
    # The offline evaluation flies the range-bearing sensor only.
    off = None if (args.no_offline or args.sensor != "range_bearing") else offline(
        args.duration, args.seed, args.guidance, args.iclgl_inside, args.wind, args.dynamics,
        args.turn_ratio)
    if off is not None:
        summary["offline"] = off
    text = table(summary, off)
    print(text)
    (out / "summary.md").write_text(text)
    plot(result["series"], out / "demo.png",
         f"paper-5.3 over MAVLink ({args.personality}, {args.dynamics} aircraft, "
         f"seed {args.seed})")
    blob = json.dumps(summary, indent=2, default=str)
    (out / "demo.json").write_text(blob)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(blob)
    print(f"wrote {out / 'summary.md'}, {out / 'demo.json'}, {out / 'demo.png'}, "
          f"{out / 'record'}/, {out / 'truth.jsonl'}")
    return 0
