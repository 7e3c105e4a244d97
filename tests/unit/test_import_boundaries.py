"""The three apps never import each other; the shared core imports none of them.

Checked twice: statically (every import statement in every source file, lazy ones included) and
at run time (every module of each package imported in a fresh interpreter).
"""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2]
APPS = ("companion", "groundstation", "sim_vehicle_stub")
CORE = "swarmcore"


def _forbidden_for(package: str) -> set[str]:
    return set(APPS) - {package} if package in APPS else set(APPS)


def _imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", [*APPS, CORE])
def test_no_forbidden_import_statements(package: str) -> None:
    forbidden = _forbidden_for(package)
    offenders = [
        f"{path.relative_to(SRC)} imports {sorted(bad)}"
        for path in sorted((SRC / package).rglob("*.py"))
        if (bad := _imported_top_levels(path) & forbidden)
    ]
    assert not offenders, "; ".join(offenders)


@pytest.mark.parametrize("package", [*APPS, CORE])
def test_no_forbidden_modules_loaded_at_run_time(package: str) -> None:
    modules = [
        info.name
        for info in pkgutil.walk_packages([str(SRC / package)], prefix=f"{package}.")
        if not info.name.endswith(".__main__")  # runs the program when imported
    ]
    script = (
        "import importlib, sys\n"
        f"for name in {[package, *modules]!r}:\n"
        "    importlib.import_module(name)\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=False
    )
    assert result.returncode == 0, result.stderr
    loaded = set(result.stdout.split())
    assert not loaded & _forbidden_for(package)
