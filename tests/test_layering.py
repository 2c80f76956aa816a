"""The layering (README, "Layout"), enforced on the source's imports."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


FORBIDDEN_IN_CORE = ("companion.adapters", "companion.service", "companion.eval", "sim_bridge",
                     "asyncio", "socket", "logging.config", "aiomqtt", "pymavlink", "time")


@pytest.mark.parametrize("path", _files("companion/core"), ids=lambda p: str(p.relative_to(ROOT)))
def test_core_imports_no_adapter_service_or_emulator(path: Path) -> None:
    bad = {name for name in _imports(path)
           if any(name == f or name.startswith(f + ".") for f in FORBIDDEN_IN_CORE)}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", _files("sim_bridge"), ids=lambda p: str(p.relative_to(ROOT)))
def test_sim_bridge_imports_nothing_from_companion(path: Path) -> None:
    bad = {name for name in _imports(path) if name == "companion" or name.startswith("companion.")}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_the_checker_sees_a_forbidden_import(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("import asyncio\nfrom companion.service import daemon\n")
    assert {"asyncio", "companion.service"} <= _imports(probe)


FORBIDDEN_IN_ADAPTERS = ("companion.service", "companion.eval", "companion.demo",
                         "companion.demo_swarm", "sim_bridge")
FORBIDDEN_IN_EVAL = ("companion.adapters", "companion.service", "asyncio", "socket")
FORBIDDEN_IN_SERVICE = ("companion.eval", "sim_bridge")


def _bad(path: Path, forbidden: tuple[str, ...]) -> set[str]:
    return {name for name in _imports(path)
            if any(name == f or name.startswith(f + ".") for f in forbidden)}


@pytest.mark.parametrize("path", _files("companion/adapters"),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_adapters_import_no_service_eval_or_emulator(path: Path) -> None:
    assert not _bad(path, FORBIDDEN_IN_ADAPTERS), f"{path.relative_to(ROOT)}"


@pytest.mark.parametrize("path", _files("companion/eval"), ids=lambda p: str(p.relative_to(ROOT)))
def test_eval_runs_offline_on_core_and_the_emulator_only(path: Path) -> None:
    assert not _bad(path, FORBIDDEN_IN_EVAL), f"{path.relative_to(ROOT)}"


@pytest.mark.parametrize("path", _files("companion/service"),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_service_imports_no_eval_or_emulator(path: Path) -> None:
    assert not _bad(path, FORBIDDEN_IN_SERVICE), f"{path.relative_to(ROOT)}"


# The one path that flies: only core.step composes guidance, coordination and the
# limited command; the service and the offline evaluation call it, not the laws.
STEP_PARTS = {"iclgl", "lvfg", "l1_loiter", "make_command", "paper_phase_accel",
              "improved_airspeed", "predictive_avoidance", "separation_avoidance"}
STEP_USERS = ("companion/service/shaper.py", "companion/eval/closed_loop.py",
              "companion/eval/coordination.py")


def _calls(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            out.add(f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute)
                    else "")
    return out


@pytest.mark.parametrize("rel", STEP_USERS)
def test_the_service_and_the_evaluation_fly_through_core_step(rel: str) -> None:
    path = ROOT / rel
    assert "companion.core.step" in _imports(path), f"{rel} does not use core.step"
    calls = _calls(path) & STEP_PARTS
    # A wings-level command without a track, or for a non-finite demand, is no step.
    calls.discard("make_command")
    assert not calls, f"{rel} composes the step itself: calls {sorted(calls)}"


@pytest.mark.parametrize("path", [p for d in ("companion/service", "companion/eval")
                                  for p in _files(d)], ids=lambda p: str(p.relative_to(ROOT)))
def test_no_other_module_composes_the_step(path: Path) -> None:
    calls = (_calls(path) & STEP_PARTS) - {"make_command"}
    assert not calls, f"{path.relative_to(ROOT)} calls {sorted(calls)}"
