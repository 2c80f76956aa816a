"""The command lines: their version, help on every option, one numbering of UAVs."""

from __future__ import annotations

import argparse
from importlib.metadata import version

import pytest

from companion.cli import build_parser as build_companion_parser
from companion.cli import main as companion_main
from sim_bridge.cli import build_parser


def test_companion_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        companion_main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"companion {version('companion')} (pymavlink 2.4.50, Python 3.")


def test_sim_bridge_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"sim-bridge {version('companion')} (pymavlink ")


@pytest.mark.parametrize("argv", [["run"], ["demo"], ["replay"], ["eval", "estimation"],
                                  ["eval", "guidance"], ["eval", "coordination"]])
def test_every_option_has_help_text(argv: list[str]) -> None:
    parser = build_companion_parser(argv)
    for name in argv:
        (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        parser = sub.choices[name]
    missing = [a.option_strings or a.dest for a in parser._actions if not a.help]
    assert missing == [], missing


def test_drop_uav_counts_from_one_in_eval_as_in_the_demo() -> None:
    from companion.eval.coordination import _drop

    assert _drop("1@40") == (0, 40.0)
    with pytest.raises(argparse.ArgumentTypeError, match="numbered from 1"):
        _drop("0@40")
