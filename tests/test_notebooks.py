"""The notebooks: each runs top to bottom in QUICK mode and saves its figures; all are committed
without outputs.

Every ``notebooks/*.ipynb`` is executed with nbclient in a temporary working directory (so it
imports the installed package and finds no results of earlier runs), with
``ESOVG_NOTEBOOK_QUICK=1`` and ``ESOVG_NOTEBOOK_OUT`` pointing into that directory. The kernel
is this interpreter (``sys.executable``), whatever kernelspecs the machine has installed.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
#: Seconds any one cell may take in QUICK mode before the run fails.
CELL_TIMEOUT_S = 120
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: Figures a notebook promises under ESOVG_NOTEBOOK_OUT; every notebook saves at least one PNG.
EXPECTED_FIGURES = {
    "01_quickstart": {"01_plan.png", "01_trajectory.png", "01_latency.png", "01_obstacles.png"},
    "02_paper_reproduction": {"02_fig4_esovg_rho.png", "02_fig5_vg_vs_esovg.png"},
}
KERNEL_NAME = "esovg-drive-test"


def _read(path: Path):
    return nbformat.read(path, as_version=4)


@pytest.fixture(scope="module")
def kernel_dirs(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    """A kernelspec folder whose one kernel runs this interpreter's ipykernel."""
    kernels = tmp_path_factory.mktemp("kernels")
    spec = kernels / KERNEL_NAME
    spec.mkdir()
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": f"Python ({sys.executable})",
                "language": "python",
            }
        )
    )
    return [str(kernels)]


def test_there_are_notebooks() -> None:
    assert {p.stem for p in NOTEBOOKS} >= set(EXPECTED_FIGURES)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_committed_clean(path: Path) -> None:
    """No outputs or execution counts, valid nbformat, and the shared first code cell."""
    nb = _read(path)
    nbformat.validate(nb)
    for k, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"cell {k} has outputs: clear them before committing"
            assert cell.execution_count is None, f"cell {k} has an execution count"
    assert nb.metadata.get("kernelspec", {}).get("language") == "python"
    # The shared convention: the first code cell reads QUICK and OUT from the environment.
    first = next(c.source for c in nb.cells if c.cell_type == "code")
    assert "ESOVG_NOTEBOOK_QUICK" in first and "ESOVG_NOTEBOOK_OUT" in first


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_quick(
    path: Path, tmp_path: Path, kernel_dirs: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import AsyncKernelManager

    out = tmp_path / "out"
    monkeypatch.setenv("ESOVG_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("ESOVG_NOTEBOOK_OUT", str(out))
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = _read(path)
    km = AsyncKernelManager(
        kernel_name=KERNEL_NAME, kernel_spec_manager=KernelSpecManager(kernel_dirs=kernel_dirs)
    )
    client = nbclient.NotebookClient(
        nb,
        km=km,
        timeout=CELL_TIMEOUT_S,
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()  # raises CellExecutionError, naming the cell, if any cell fails
    assert km.kernel_spec is not None and km.kernel_spec.argv[0] == sys.executable

    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"
    ]
    assert not errors
    images = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if "image/png" in o.get("data", {})
    ]
    saved = {p.relative_to(out).as_posix(): p for p in out.rglob("*.png")}
    assert saved, "the notebook saved no PNG under ESOVG_NOTEBOOK_OUT"
    assert images, "the notebook shows no figure inline"
    missing = EXPECTED_FIGURES.get(path.stem, set()) - set(saved)
    assert not missing, f"figures not saved: {sorted(missing)}"
    for name, png in saved.items():
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000, f"{name} is not a drawn PNG"
