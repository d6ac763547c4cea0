"""Notebook re-run benchmark (run: python benchmarks/bench_notebooks.py [NAME ...]
[--repeats N]).

Every notebook turns on granfric's compilation cache in its first cell
(``gf.enable_compilation_cache()``), so a notebook run again in a new kernel loads the
programs it compiled instead of compiling them. For each notebook (default: all of
notebooks/; NAME selects by prefix, e.g. ``05``) this runs it top to bottom in a fresh
kernel, as the test suite does (nbclient, the Agg backend, the kernel in notebooks/): once
with an empty temporary cache (cold), then ``--repeats`` times with the cache that run
filled (warm). It prints each run's wall time, the warm median and its ratio to the cold
run, and fails if a cell raised. Tracing still happens in a warm run (the cache keeps
executables); the notebooks' own work (sampling, plotting) is unchanged.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"


def run_notebook(path: Path, cache: Path) -> float:
    """Wall time of one top-to-bottom run of ``path`` in a fresh kernel using ``cache``
    (a cell that raises stops it: nbclient's ``CellExecutionError`` names the cell)."""
    nb = nbformat.read(path, as_version=4)
    os.environ["GRANFRIC_CACHE_DIR"] = str(cache)
    t = time.perf_counter()
    NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
    ).execute()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="notebook name prefixes (default: all)")
    ap.add_argument("--repeats", type=int, default=1, help="warm runs per notebook")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    paths = sorted(NOTEBOOKS.glob("*.ipynb"))
    if args.names:
        paths = [p for p in paths if any(p.name.startswith(n) for n in args.names)]
        if not paths:
            ap.error(f"no notebook in {NOTEBOOKS} starts with any of {args.names}")
    os.environ["MPLBACKEND"] = "Agg"
    os.environ.pop("XLA_FLAGS", None)  # as a user's kernel: no inherited XLA settings
    os.environ.pop("GRANFRIC_NO_CACHE", None)
    print(f"load average at start: {os.getloadavg()[0]:.1f}", flush=True)
    rows = []
    for path in paths:
        with tempfile.TemporaryDirectory(prefix="granfric-bench-nb-") as cache:
            cold = run_notebook(path, Path(cache))
            warm = [run_notebook(path, Path(cache)) for _ in range(args.repeats)]
        med = statistics.median(warm)
        rows.append((cold, med))
        print(
            f"{path.name:40s} cold {cold:6.1f} s   warm "
            + ", ".join(f"{w:.1f}" for w in warm)
            + f" s   warm/cold {med / cold:.2f}",
            flush=True,
        )
    cold_sum, warm_sum = (sum(col) for col in zip(*rows, strict=True))
    print(
        f"{'all':40s} cold {cold_sum:6.1f} s   warm {warm_sum:.1f} s   "
        f"warm/cold {warm_sum / cold_sum:.2f}"
    )
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    sys.exit(main())
