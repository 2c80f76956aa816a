"""The layering of ARCHITECTURE.md, enforced on the source's imports."""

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
