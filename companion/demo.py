"""``companion demo``: the main job on embedded defaults.

Until the onboard service and the emulator exist end to end, the demo runs the
estimation evaluation of the paper's scenario 5.1 and writes its table and plot.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out/demo"),
                        help="folder for the report, JSON and plot (default out/demo)")
    parser.add_argument("--runs", type=int, default=20, help="Monte Carlo runs (default 20)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")


def main(args: argparse.Namespace) -> int:
    from companion.eval import estimation

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    parser = argparse.ArgumentParser()
    estimation.add_arguments(parser)
    ev_args = parser.parse_args([
        "--scenario", "paper-5.1", "--runs", str(args.runs), "--seed", str(args.seed),
        "--json", str(out / "estimation.json"), "--report", str(out / "estimation.md"),
        "--plot", str(out / "estimation.png"),
    ])
    return estimation.main(ev_args)
