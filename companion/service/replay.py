"""``companion replay RECORD --plot out.png``: plot and summarise a flight record.

RECORD is a folder holding ``ticks.jsonl`` (and ``flight.tlog``) written by the
service, or the JSONL file itself. The plot shows the plan view (own track and
target estimate), the range to the estimate against the standoff radius with
the supervisor state, and the bank command, against the time since the record
started (its UTC start is in the summary: the tlog's clock). The summary counts ticks, commands
and detections and gives the radial error statistics against the estimate
(the record holds no truth; the demo and the evaluations compare with truth).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from companion.service.recorder import read_jsonl


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("record", type=Path, help="flight record folder or its ticks.jsonl")
    parser.add_argument("--plot", type=Path, default=None, help="write a PNG plot here")
    parser.add_argument("--json", type=Path, default=None, help="write the summary as JSON")


def start_of(records: list[dict[str, Any]]) -> tuple[float, float | None]:
    """(service-clock t_s, UNIX s) of the record's start; the first record without one."""
    first = next((r for r in records if r.get("kind") == "start"), None)
    if first is None:
        first = next((r for r in records if "t_s" in r), {"t_s": 0.0})
    return float(first["t_s"]), first.get("unix_s")


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    ticks = [r for r in records if r.get("kind") == "tick"]
    dets = [r for r in records if r.get("kind") == "detection"]
    radial = [r["radial_error_m"] for r in ticks
              if r.get("sent") and r.get("radial_error_m") is not None]
    states: dict[str, int] = {}
    for r in ticks:
        states[r["state"]] = states.get(r["state"], 0) + 1
    out: dict[str, Any] = {
        "ticks": len(ticks),
        "commands_sent": sum(1 for r in ticks if r.get("sent")),
        "detections": len(dets),
        "detections_used": sum(1 for r in dets if r.get("outcome") in ("accepted",
                                                                         "slotted_in")),
        "states": states,
        "duration_s": (ticks[-1]["t_s"] - ticks[0]["t_s"]) if ticks else 0.0,
    }
    _, unix_s = start_of(records)
    if unix_s is not None:  # where the tlog's clock (and mavlogdump's times) starts
        out["start_utc"] = datetime.fromtimestamp(unix_s, UTC).isoformat(timespec="milliseconds")
    if radial:
        out["radial_error_to_estimate_rms_m"] = math.sqrt(sum(x * x for x in radial)
                                                          / len(radial))
        out["radial_error_to_estimate_max_m"] = max(abs(x) for x in radial)
    return out


def plot(records: list[dict[str, Any]], path: Path, title: str = "flight record") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0_s, _ = start_of(records)
    ticks = [{**r, "t_s": r["t_s"] - t0_s} for r in records
             if r.get("kind") == "tick" and "own" in r]
    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(16, 5))
    own = [(r["own"]["east_m"], r["own"]["north_m"]) for r in ticks]
    est = [(r["est"]["east_m"], r["est"]["north_m"]) for r in ticks if "est" in r]
    if own:
        ax0.plot(*zip(*own, strict=True), lw=0.8, label="own")
    if est:
        ax0.plot(*zip(*est, strict=True), lw=0.8, label="target estimate")
    ax0.set_xlabel("east (m)")
    ax0.set_ylabel("north (m)")
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.legend()
    ax0.set_title(title)
    rng = [(r["t_s"], r["range_m"]) for r in ticks if r.get("range_m") is not None]
    if rng:
        ax1.plot(*zip(*rng, strict=True), lw=0.8, label="range to estimate")
    radial = [(r["t_s"], r["range_m"] - r["radial_error_m"]) for r in ticks
              if r.get("range_m") is not None and r.get("radial_error_m") is not None]
    if radial:
        ax1.plot(*zip(*radial, strict=True), "k--", lw=0.8, label="standoff radius")
    off = [(r["t_s"], 0.0) for r in ticks if not r.get("sent")]
    if off:
        ax1.plot(*zip(*off, strict=True), "r|", ms=6, label="no command")
    ax1.set_xlabel("time since start (s)")
    ax1.set_ylabel("m")
    ax1.legend()
    bank = [(r["t_s"], math.degrees(r["bank_cmd_rad"])) for r in ticks
            if r.get("sent") and r.get("bank_cmd_rad") is not None]
    roll = [(r["t_s"], math.degrees(r["own"]["roll_rad"])) for r in ticks
            if r["own"].get("roll_rad") is not None]
    if bank:
        ax2.plot(*zip(*bank, strict=True), lw=0.8, label="bank command")
    if roll:
        ax2.plot(*zip(*roll, strict=True), lw=0.8, label="roll (telemetry)")
    ax2.set_xlabel("time since start (s)")
    ax2.set_ylabel("deg")
    ax2.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    try:
        records = read_jsonl(args.record)
    except (OSError, json.JSONDecodeError) as exc:
        print(f"companion replay: cannot read {args.record}: {exc}", file=sys.stderr)
        return 2
    summary = summarise(records)
    for key, value in summary.items():
        print(f"{key:34s} {value:.2f}" if isinstance(value, float) else f"{key:34s} {value}")
    if args.plot is not None:
        plot(records, args.plot, title=str(args.record))
        print(f"plot written to {args.plot}")
    if args.json is not None:
        args.json.write_text(json.dumps(summary, indent=2))
    return 0
