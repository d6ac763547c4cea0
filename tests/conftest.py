"""Test configuration: float64 everywhere, warnings are errors (see pyproject).

The command line turns JAX's compilation cache on (``granfric.enable_compilation_cache``),
and tests call it in-process and in subprocesses: point it at a directory of this test
session's own, so the suite neither reads nor fills the user's cache, and enable it from
the start, so the setting does not change half-way through the session. The suite runs
under pytest-xdist (``-n auto`` in pyproject): the controlling process loads this file
first and sets ``GRANFRIC_CACHE_DIR``, and its workers inherit it, so all workers (and the
command-line subprocesses they start) share one cache, and a function compiled by one is
loaded by the others.

The session also compiles the tests' own programs (a ``jax.grad``, ``jax.vmap`` or
``jax.jit`` of a granfric function, which granfric's compile options do not reach, see
granfric/_compile.py) with the XLA:CPU fusion emitters granfric's programs use
(``--xla_cpu_use_fusion_emitters=false`` in ``XLA_FLAGS``, set here for the workers and the
subprocesses to inherit). Most of the suite is compiling, and with them XLA compiled the
programs of four of its costliest modules (test_gradients, test_vmap, test_critical,
test_random_threshold) in 144 and 130 s against 200 and 189 s, runs alternated, with the
same results up to rounding; on the whole suite, whose compiling is mostly granfric's own
programs, the gain is a few per cent at most, within the machine's drift
(docs/architecture.md). The notebooks run in kernels without it, as a user's would.
"""

import atexit
import gc
import os
import shutil
import subprocess
import sys
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

if not os.environ.get("GRANFRIC_CACHE_DIR"):
    _session_cache = tempfile.mkdtemp(prefix="granfric-test-cache-")
    os.environ["GRANFRIC_CACHE_DIR"] = _session_cache
    atexit.register(shutil.rmtree, _session_cache, ignore_errors=True)

# Importing granfric starts no JAX backend (tests/test_compile.py), so XLA_FLAGS set below
# still take effect in this process.
import granfric  # noqa: E402
from granfric._compile import CPU_OPTIONS, TRACING_GC_THRESHOLDS  # noqa: E402

#: The XLA:CPU options of granfric's programs (CPU_OPTIONS: its classic fusion emitters),
#: as XLA_FLAGS entries.
CPU_OPTION_FLAGS = [f"--{name}={str(value).lower()}" for name, value in CPU_OPTIONS.items()]


def _classic_emitters_for_the_session():
    """Put CPU_OPTION_FLAGS into XLA_FLAGS, once, in the controlling process (the workers
    inherit it), unless the session runs with XLA's defaults or the user's XLA_FLAGS choose
    the emitters. A jaxlib that does not know the flag aborts at start-up where XLA_FLAGS
    hold it, so a short subprocess tries it first and the session goes without it if that
    fails."""
    flags = os.environ.get("XLA_FLAGS", "")
    if (
        os.environ.get("PYTEST_XDIST_WORKER")
        or os.environ.get("GRANFRIC_XLA_DEFAULTS") == "1"
        or any(name in flags for name in CPU_OPTIONS)
    ):
        return
    flags = " ".join([flags, *CPU_OPTION_FLAGS]).strip()
    probe = subprocess.run(
        [sys.executable, "-c", "import jax; jax.numpy.zeros(1).block_until_ready()"],
        env=dict(os.environ, XLA_FLAGS=flags),
        capture_output=True,
        timeout=300,
    )
    if probe.returncode == 0:
        os.environ["XLA_FLAGS"] = flags


_classic_emitters_for_the_session()

granfric.enable_compilation_cache()
# The collector runs as under the command line (granfric._compile.tracing_gc): most of the
# suite is tracing, and the default thresholds spent 15-20 % of a trace collecting.
gc.set_threshold(*TRACING_GC_THRESHOLDS)
