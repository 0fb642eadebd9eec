"""The example notebooks run top to bottom in a fresh kernel, and match their generator.

``notebooks/*.ipynb`` are written by ``scripts/make_notebooks.py`` without outputs; this test
executes each one with nbclient (kernel ``python3`` of the running interpreter) in a temporary
working directory and fails on the first cell error.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

nbclient = pytest.importorskip("nbclient")
nbformat = pytest.importorskip("nbformat")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = ("01_recursive_vs_hqp.ipynb", "02_bop_mission.ipynb", "03_campaign.ipynb")
CELL_TIMEOUT_S = 300  # per cell; a hang fails instead of blocking CI


def _generator():
    spec = importlib.util.spec_from_file_location(
        "make_notebooks", ROOT / "scripts/make_notebooks.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_notebooks", module)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_matches_generator(name: str) -> None:
    """The committed notebook is exactly what scripts/make_notebooks.py writes (no outputs)."""
    generator = _generator()
    path = NOTEBOOK_DIR / name
    assert path.is_file(), f"{path} missing: run scripts/make_notebooks.py"
    assert path.read_text(encoding="utf-8") == generator.render(generator.NOTEBOOKS[name]), (
        f"{path} is out of date or hand-edited: run .venv/bin/python scripts/make_notebooks.py"
    )
    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None, (
                f"{name}: committed with outputs"
            )


@pytest.mark.slow
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_executes(name: str, tmp_path: Path) -> None:
    """Every cell runs without error in a fresh kernel started in an empty folder."""
    notebook = nbformat.read(NOTEBOOK_DIR / name, as_version=4)
    client = nbclient.NotebookClient(
        notebook,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as error:
        pytest.fail(f"{name}: a cell failed:\n{error}")
    for index, cell in enumerate(notebook.cells):
        if cell.cell_type != "code":
            continue
        errors = [output for output in cell.outputs if output.get("output_type") == "error"]
        assert not errors, f"{name}: cell {index} raised {errors[0].get('ename')}"
    assert any(
        output.get("output_type") == "display_data" and "image/png" in output.get("data", {})
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.outputs
    ), f"{name}: no figure was produced"
