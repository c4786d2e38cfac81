"""The chapter notebooks run top to bottom in test mode without a cell error.

Each notebook in ``notebooks/`` is executed with nbclient (kernel ``python3``) with
``IRAS_TEST_MODE=1`` (shortened runs, see :mod:`iras_drake.notebook_utils`) in a temporary working
directory, so whatever a notebook writes lands there. The notebooks are stored without outputs.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from iras_drake.conventions import repo_root

NOTEBOOKS = sorted((repo_root() / "notebooks").glob("[0-9][0-9]_*.ipynb"))
EXPECTED = ["01_trainer_and_control", "02_friction_and_haptics", "03_skill_learning",
            "04_intention_recognition", "05_evaluation"]


def test_every_chapter_has_a_notebook_stored_without_outputs():
    names = [p.stem for p in NOTEBOOKS]
    assert names == [n for n in EXPECTED if n in names], names
    missing = [n for n in EXPECTED if n not in names]
    assert not missing, f"missing notebooks: {missing}"
    for p in NOTEBOOKS:
        nb = nbformat.read(p, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code and all(not c.get("outputs") and c.get("execution_count") is None for c in code), p.name
        flag = any("test_mode" in c.source or "pick(" in c.source for c in code)
        assert flag, f"{p.name}: no test-mode flag"


@pytest.mark.timeout(400)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_test_mode(path: Path, tmp_path, monkeypatch):
    monkeypatch.setenv("IRAS_TEST_MODE", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    monkeypatch.chdir(tmp_path)
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, kernel_name="python3", timeout=300,
                            resources={"metadata": {"path": str(tmp_path)}})
    try:
        client.execute()
    except CellExecutionError as exc:
        pytest.fail(f"{path.name}: a cell failed:\n{exc}")
    code = [c for c in nb.cells if c.cell_type == "code"]
    errors = [o for c in code for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, errors
    images = sum("image/png" in o.get("data", {}) for c in code for o in c.get("outputs", []))
    assert images >= 1, f"{path.name}: no inline plot"
