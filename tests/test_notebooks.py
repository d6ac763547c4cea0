"""Every notebook runs top to bottom in a fresh kernel (and is committed without outputs)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 3


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") for cell in nb.cells if cell.cell_type == "code")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # A fresh kernel sees the devices and XLA settings a user's would: not the extra CPU
    # devices that in-process command-line tests of this worker may have put into XLA_FLAGS
    # (fitting.cli.use_all_cpu_cores), which would make a notebook's numbers depend on
    # the order the tests ran in, nor the session's fusion emitters (conftest.py).
    # notebooks/05 sets granfric's XLA:CPU flag itself, in its first cell
    # (granfric.configure_xla_cpu), as a user's would.
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    # The kernel runs in notebooks/, as it would for a user; the notebooks write only to
    # temporary folders of their own.
    before = sorted(p.name for p in path.parent.iterdir())
    nb = nbformat.read(path, as_version=4)
    # The kernel shares the test session's compilation cache (GRANFRIC_CACHE_DIR, see
    # conftest.py), as the command line would, so what the unit tests compiled is loaded, not
    # compiled again; the cell is added in memory only, and is checked for errors as the rest.
    enable = "import granfric\ngranfric.enable_compilation_cache()"
    nb.cells.insert(0, nbformat.v4.new_code_cell(enable))
    client = NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "error"
    ]
    assert not errors
    assert sorted(p.name for p in path.parent.iterdir()) == before
