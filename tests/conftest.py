"""Test configuration: float64 everywhere, warnings are errors (see pyproject).

The command line turns JAX's compilation cache on (``granfric.enable_compilation_cache``),
and tests call it in-process and in subprocesses: point it at a directory of this test
session's own, so the suite neither reads nor fills the user's cache, and enable it from
the start, so the setting does not change half-way through the session. The suite runs
under pytest-xdist (``-n auto`` in pyproject): the controlling process loads this file
first and sets ``GRANFRIC_CACHE_DIR``, and its workers inherit it, so all workers (and the
command-line subprocesses they start) share one cache, and a function compiled by one is
loaded by the others.
"""

import atexit
import gc
import os
import shutil
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

if not os.environ.get("GRANFRIC_CACHE_DIR"):
    _session_cache = tempfile.mkdtemp(prefix="granfric-test-cache-")
    os.environ["GRANFRIC_CACHE_DIR"] = _session_cache
    atexit.register(shutil.rmtree, _session_cache, ignore_errors=True)

import granfric  # noqa: E402
from granfric._compile import TRACING_GC_THRESHOLDS  # noqa: E402

granfric.enable_compilation_cache()
# The collector runs as under the command line (granfric._compile.tracing_gc): most of the
# suite is tracing, and the default thresholds spent 15-20 % of a trace collecting.
gc.set_threshold(*TRACING_GC_THRESHOLDS)
