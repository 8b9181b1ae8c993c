"""Packaging: the core imports no simulator, doctests hold, the console script runs anywhere."""

from __future__ import annotations

import ast
import doctest
import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

CORE_MODULES = [
    "esovg_drive.geometry",
    "esovg_drive.visibility",
    "esovg_drive.search",
    "esovg_drive.planner",
    "esovg_drive.solve",
    "esovg_drive.plan_result",
    "esovg_drive.graph",
    "esovg_drive.freespace",
    "esovg_drive.cspace",
    "esovg_drive.control",
]
CORE_ALLOWED = {"numpy", "shapely", "esovg_drive", "__future__"}


def test_importing_the_package_does_not_import_the_simulator() -> None:
    code = (
        "import sys, esovg_drive, esovg_drive.planner; "
        "bad = [m for m in ('highway_env', 'pygame', 'pandas') if m in sys.modules]; "
        "print(','.join(bad)); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, f"import esovg_drive imported {proc.stdout.strip()}"


@pytest.mark.parametrize("name", CORE_MODULES)
def test_core_modules_import_only_numpy_and_shapely(name: str) -> None:
    module = importlib.import_module(name)
    tree = ast.parse(Path(module.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split(".")[0])
    foreign = imported - CORE_ALLOWED - set(sys.stdlib_module_names)
    assert not foreign, f"{name} imports {sorted(foreign)}"


@pytest.mark.parametrize("name", CORE_MODULES)
def test_doctests(name: str) -> None:
    module = importlib.import_module(name)
    failures, _ = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert failures == 0


def test_package_ships_py_typed() -> None:
    import esovg_drive

    assert (Path(esovg_drive.__file__).parent / "py.typed").exists()


def test_console_script_from_another_directory(tmp_path: Path) -> None:
    exe = shutil.which("esovg-drive")
    if exe is None:
        pytest.skip("the package is not installed (no esovg-drive on PATH)")
    proc = subprocess.run(
        [exe, "bench", "static", "--help"], cwd=tmp_path, capture_output=True, text=True
    )
    assert proc.returncode == 0
    assert "--sizes" in proc.stdout
