"""Both command lines say their version, with what a bug report needs beside it."""

from __future__ import annotations

from importlib.metadata import version

import pytest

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
