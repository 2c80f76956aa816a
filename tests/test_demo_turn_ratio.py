"""``companion demo --turn-ratio X``: parsed, checked, and handed to the emulator.

Parse-level only: no flight is flown (the demo itself is tested in
test_demo_service.py and test_demo_swarm.py).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from companion import demo
from companion.cli import build_parser
from companion.cli import main as companion_main
from companion.demo_swarm import SwarmRunConfig


def _demo_args(*extra: str) -> argparse.Namespace:
    argv = ["demo", *extra]
    return build_parser(argv).parse_args(argv)


def test_turn_ratio_parses_and_reaches_the_emulator_config(tmp_path: Path) -> None:
    args = _demo_args("--turn-ratio", "0.7")
    assert args.turn_ratio == 0.7
    cfg = demo.emulator_config(args.personality, 20.0, args.seed, tmp_path, args.wind,
                               args.dynamics, args.sensor, args.turn_ratio)
    assert cfg.turn_rate_ratio == 0.7 and cfg.dynamics == "kinematic"
    swarm = SwarmRunConfig(uavs=3, turn_rate_ratio=args.turn_ratio)
    assert swarm.emulator_config().turn_rate_ratio == 0.7
    with pytest.raises(ValueError, match="kinematic aircraft only"):
        SwarmRunConfig(dynamics="jsbsim", turn_rate_ratio=0.7)


def test_turn_ratio_defaults_to_the_coordinated_turn(tmp_path: Path) -> None:
    args = _demo_args()
    assert args.turn_ratio == 1.0
    assert demo.emulator_config("ardupilot", 20.0, 1, tmp_path).turn_rate_ratio == 1.0
    assert SwarmRunConfig().emulator_config().turn_rate_ratio == 1.0


@pytest.mark.parametrize("value", ["0.2", "1.6", "nan"])
def test_bad_turn_ratios_exit_2(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        companion_main(["demo", "--turn-ratio", value])
    assert exc.value.code == 2
    assert "--turn-ratio" in capsys.readouterr().err


def test_turn_ratio_with_the_six_dof_aircraft_exits_2_before_flying(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert companion_main(["demo", "--dynamics", "jsbsim", "--turn-ratio", "0.7",
                           "--out", str(out)]) == 2
    assert "kinematic aircraft only" in capsys.readouterr().err
    assert not out.exists()
