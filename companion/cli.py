"""``companion``: the command line (run | demo | eval | replay).

Each sub-command lives in its own module, which exposes
``add_arguments(parser)`` and ``main(args) -> int``; they are imported only
when chosen, so ``companion --help`` stays fast and one broken optional
dependency cannot take the others down.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# name -> (module, one-line help)
EVALUATIONS: dict[str, tuple[str, str]] = {
    "estimation": (
        "companion.eval.estimation",
        "OTSCKF against its peers on the paper's scenario 5.1",
    ),
    "guidance": ("companion.eval.guidance", "ICLGL, LVFG and L1 in closed loop (5.2, 5.3)"),
    "coordination": ("companion.eval.coordination", "N-UAV phase separation (5.4)"),
}
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("companion.service.daemon", "the onboard tracking daemon"),
    "demo": ("companion.demo", "the main job on embedded defaults"),
    "replay": ("companion.service.replay", "plot a flight record"),
}


def _add_module(sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str,
                module: str, help_text: str) -> None:
    parser = sub.add_parser(name, help=help_text, description=help_text)
    parser.set_defaults(_module=module)
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module.startswith(exc.name):
            parser.set_defaults(_missing=f"'{name}' is not available in this build ({exc})")
            return
        raise
    mod.add_arguments(parser)


def version_text() -> str:
    """``companion 0.1.0 (pymavlink 2.4.50, Python 3.11.7)``: what a bug report needs."""
    from importlib.metadata import PackageNotFoundError, version

    def of(dist: str) -> str:
        try:
            return version(dist)
        except PackageNotFoundError:
            return "not installed"

    return (f"%(prog)s {of('companion')} (pymavlink {of('pymavlink')}, "
            f"Python {sys.version.split()[0]})")


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="companion", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=version_text())
    sub = parser.add_subparsers(dest="command", required=True)
    wanted = list(argv[:2])
    for name, (module, help_text) in COMMANDS.items():
        if name in wanted or not wanted or wanted[0].startswith("-"):
            _add_module(sub, name, module, help_text)
        else:
            sub.add_parser(name, help=help_text)
    ev = sub.add_parser("eval", help="offline evaluation of the paper's scenarios")
    ev_sub = ev.add_subparsers(dest="evaluation", required=True)
    # The evaluations' modules (numpy, scipy.optimize, the estimators) are imported only
    # for ``companion eval ...`` or the top-level help: ``companion run`` starts without them.
    for name, (module, help_text) in EVALUATIONS.items():
        if not wanted or wanted[0].startswith("-") or (wanted[0] == "eval" and (
                len(wanted) < 2 or wanted[1] == name or wanted[1].startswith("-"))):
            _add_module(ev_sub, name, module, help_text)
        else:
            ev_sub.add_parser(name, help=help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(args_list).parse_args(args_list)
    missing = getattr(args, "_missing", None)
    if missing:
        print(f"companion: {missing}", file=sys.stderr)
        return 2
    mod = importlib.import_module(args._module)
    return int(mod.main(args))


if __name__ == "__main__":
    raise SystemExit(main())
