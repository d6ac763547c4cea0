"""Test configuration: float64 everywhere, warnings are errors (see pyproject).

The command line turns JAX's compilation cache on (``granfric.enable_compilation_cache``),
and tests call it in-process and in subprocesses: point it at a directory of this test
session's own, so the suite neither reads nor fills the user's cache, and enable it from
the start, so the setting does not change half-way through the session.
"""

import atexit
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

granfric.enable_compilation_cache()
