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
    # Every notebook turns on granfric's compilation cache in its first cell, so that a
    # notebook run again in a new kernel loads its compiled programs instead of compiling
    # them. The kernel inherits GRANFRIC_CACHE_DIR, the test session's cache (conftest.py),
    # so it also loads what the tests before it compiled; a last cell, added in memory only
    # and checked for errors as the rest, asserts that the notebook turned the cache on there.
    monkeypatch.delenv("GRANFRIC_NO_CACHE", raising=False)
    check = (
        "import os\nfrom pathlib import Path\n\nimport granfric._cache\n\n"
        "active = granfric._cache.active_cache_dir()\n"
        "assert active == Path(os.environ['GRANFRIC_CACHE_DIR']), f'cache at {active}'"
    )
    nb.cells.append(nbformat.v4.new_code_cell(check))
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
