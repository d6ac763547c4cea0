"""XLA compile options of granfric's own programs.

On CPU, granfric compiles its programs with XLA's classic fusion emitters (LLVM IR) instead
of its MLIR fusion emitters, XLA:CPU's default: for these programs (ODE solves inside while
loops, on arrays of a few elements) they compile faster (a fit's model reaches its first
result in 0.82 of the time), run as fast, and give the same results to rounding (bit for
bit for the cycle, within 1.3e-13 of the largest value for the event fit's model):
``benchmarks/bench_compile.py --emitters`` and docs/architecture.md. ``GRANFRIC_XLA_DEFAULTS=1``
compiles with XLA's defaults.

The options go to each program through ``jax.jit``'s ``compiler_options``, not through
``XLA_FLAGS``: importing granfric changes no global setting, the user's own programs are
compiled as the user asks (a granfric function inside a user's ``jax.jit`` is compiled with
it, with the user's options), and a jaxlib that lacks the option is detected by compiling a
one-line probe (an unknown option is a ``JaxRuntimeError``, where an unknown ``XLA_FLAGS``
entry aborts the process), so it gets no options instead of failing. The probe runs at the
first call of a granfric program, not at import: it needs JAX's backend, which must not be
initialised before a user's or the command line's ``XLA_FLAGS`` take effect.

One setting cannot go through ``compiler_options``: the size below which XLA:CPU compiles
a while loop into one kernel, a map-valued debug option that JAX passes only from
``XLA_FLAGS``. :func:`configure_xla_cpu` puts it there, opt-in (notebooks/05 calls it, and
the command line does for posterior sampling and event fits), before JAX starts its backend.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import os

import equinox as eqx
import jax

#: The XLA:CPU options granfric's programs are compiled with (module docstring).
CPU_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


def on_cpu() -> bool:
    """Whether JAX's default backend is the CPU, the one test of the backend that granfric's
    choices depend on: the compile options (``CPU_OPTIONS``) and how the fits and the
    posterior lay out their solves (``fitting.FitProblem``, ``fitting.EventProblem``)."""
    return jax.default_backend() == "cpu"


@functools.cache
def compiler_options() -> dict:
    """The options for granfric's programs here: ``CPU_OPTIONS`` on a CPU backend whose
    jaxlib knows them, else none (other backends, ``GRANFRIC_XLA_DEFAULTS=1``)."""
    if os.environ.get("GRANFRIC_XLA_DEFAULTS") == "1" or not on_cpu():
        return {}
    try:
        jax.jit(lambda x: x + 1, compiler_options=CPU_OPTIONS).lower(1.0).compile()
    except Exception:  # noqa: BLE001 - an option this jaxlib lacks: compile with none
        return {}
    return dict(CPU_OPTIONS)


class _LazyJit:
    """A jitted function compiled with :func:`compiler_options` where it is a program of its
    own, and as part of the caller's program where it is called inside a transformation.

    JAX refuses compiler options on a jit staged into another program (inside ``jax.jit``,
    ``make_jaxpr``, the linearization of an eager ``jax.grad``): a call whose arguments hold
    a tracer therefore goes to the plain jit. One with concrete arguments that JAX still
    refuses (a granfric function of constants inside a user's ``jax.jit``) raises a
    ``ValueError`` when staged, and goes to the plain jit too; an error of the function
    itself recurs there. (Trying the options first under every transformation would trace
    an ``eqx.filter_jit`` function twice where it is refused: its two jits share no trace
    cache.) The options are resolved at the first call (module docstring: not at import).
    """

    def __init__(self, fun, make):
        functools.update_wrapper(self, fun)
        self._make = make
        self._plain = make(None)
        self._with_options = None

    def _top_level(self):
        if self._with_options is None:
            options = compiler_options()
            self._with_options = self._make(options) if options else self._plain
        return self._with_options

    def __call__(self, *args, **kwargs):
        if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves((args, kwargs))):
            return self._plain(*args, **kwargs)
        try:
            return self._top_level()(*args, **kwargs)
        except ValueError:  # options refused in a staged call; any other error recurs below
            return self._plain(*args, **kwargs)

    def __getattr__(self, name):  # .lower, .trace, ... of the top-level program
        return getattr(self._top_level(), name)


def jit(fun=None, **kwargs):
    """``jax.jit(fun, **kwargs)`` compiled with granfric's options at top level (see
    ``_LazyJit``); a decorator without ``fun``."""
    if fun is None:
        return functools.partial(jit, **kwargs)
    return _LazyJit(fun, lambda options: jax.jit(fun, compiler_options=options, **kwargs))


def filter_jit(fun=None, **kwargs):
    """``eqx.filter_jit(fun, **kwargs)`` compiled with granfric's options at top level
    (see ``_LazyJit``); a decorator without ``fun``."""
    if fun is None:
        return functools.partial(filter_jit, **kwargs)
    return _LazyJit(fun, lambda options: eqx.filter_jit(fun, compiler_options=options, **kwargs))


#: XLA:CPU compiles a while loop whose iteration touches at most this many bytes into one
#: kernel (its ``SmallWhileLoopHoistingPass``; XLA's default 1024). See ``configure_xla_cpu``.
SMALL_LOOP_BYTES = 1 << 24
_SMALL_LOOP_OPTION = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold="
#: The ``XLA_FLAGS`` entry of :func:`configure_xla_cpu`.
XLA_CPU_FLAG = f"{_SMALL_LOOP_OPTION}{SMALL_LOOP_BYTES}"
#: The same entry at XLA's own threshold (1 KiB): a process started with it keeps XLA's
#: default, where the command line would set ``XLA_CPU_FLAG`` (the user's extra options win
#: in :func:`configure_xla_cpu`); the benchmarks' ``--xla-flag`` modes compare the two.
XLA_DEFAULT_LOOP_FLAG = f"{_SMALL_LOOP_OPTION}{1 << 10}"


def _backend_started() -> bool:
    # JAX has no public test of this; the private one is guarded (an older or newer JAX
    # without it is taken as not started, and the flag then does what XLA makes of it).
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # pragma: no cover - depends on the JAX version
        return False


def xla_cpu_configured() -> bool:
    """Whether ``XLA_FLAGS`` hold the flag of :func:`configure_xla_cpu` (XLA reads it when JAX
    starts its backend, and :func:`configure_xla_cpu` adds it only before that)."""
    return XLA_CPU_FLAG in os.environ.get("XLA_FLAGS", "").split()


def configure_xla_cpu() -> bool:
    """Let XLA:CPU compile granfric's solver loops into single kernels (opt-in, global).

    XLA:CPU runs a program one kernel per operation, at a fixed cost of about a
    microsecond each, and a solver's while loops on arrays of a few elements are dozens of
    operations per step: that fixed cost, not the arithmetic, was most of a model
    evaluation. A loop whose iteration touches at most ``SMALL_LOOP_BYTES`` (16 MiB; XLA's
    default is 1 KiB) is compiled instead into one kernel. The later calls of a fit's model,
    the critical velocity, a cycle's gradient and an event fit's model then take 0.37–0.44
    of the time, with the same results to rounding (within 5.3e-15 of the largest value;
    bit for bit for the gradient and the event model), and their first calls 0.93–1.02
    (``python benchmarks/bench_compile.py --xla-flag``); a NUTS leapfrog step of the event
    posterior of notebooks/05 took 4.0 ms against 6.9 (docs/architecture.md). It pays
    where running dominates: ``granfric fit --posterior`` sets it (a leapfrog step took 0.33
    of the time, the whole process 0.48: ``python benchmarks/bench_posterior.py
    --xla-flag``), and so does ``granfric fit --events`` (0.51 of the time on the 410 slips
    of data/colas2019: ``python benchmarks/bench_event_fit.py --xla-flag``). A sweep, whose
    loops run 4096 lanes at once, gained less (0.84–0.97 of the steady-state time: ``python
    benchmarks/bench_sweep.py --xla-flag``) and keeps XLA's defaults. The test suite,
    mostly compilation, runs without it, as the library does by default (it took 685 and
    687 s with it against 560 and 642 s without, fresh clones run one after another, and
    530 against 535 s in a later pair).

    The setting is XLA's, read once when JAX starts its backend, and applies to every
    program of the process, the user's own included: so importing granfric does not make
    it. Call it in a script or a notebook before the first JAX computation.
    ``XLA_FLAGS`` that already hold ``--xla_backend_extra_options`` are left as they are,
    and ``GRANFRIC_XLA_DEFAULTS=1`` turns it off (as it does granfric's compile options).

    Returns:
        True when the flag is in effect or will be when JAX starts; False when
        ``GRANFRIC_XLA_DEFAULTS=1`` or the user's ``XLA_FLAGS`` set XLA's extra options.

    Raises:
        RuntimeError: JAX's backend has started already without the flag (it can no longer
            take effect in this process).
    """
    if os.environ.get("GRANFRIC_XLA_DEFAULTS") == "1":
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if xla_cpu_configured():
        return True
    if "xla_backend_extra_options" in flags:
        return False  # the user's own extra options win
    if not _backend_started():
        os.environ["XLA_FLAGS"] = f"{flags} {XLA_CPU_FLAG}".strip()
        return True
    raise RuntimeError(
        "granfric.configure_xla_cpu() was called after JAX started its backend, which reads "
        "XLA_FLAGS only once: call it before the first JAX computation (or set XLA_FLAGS="
        f"{XLA_CPU_FLAG} before starting Python)"
    )


#: Python's garbage-collector thresholds while the command line runs (``tracing_gc``), and
#: in the test suite. Tracing a solver builds millions of short-lived objects, and with
#: Python's defaults (700, 10, 10) the collector's passes over the growing heap took 15-20 %
#: of a trace: ``python benchmarks/bench_compile.py --gc`` (docs/architecture.md).
TRACING_GC_THRESHOLDS = (100_000, 50, 100)


@contextlib.contextmanager
def tracing_gc():
    """Collect garbage less often (``TRACING_GC_THRESHOLDS``) inside the block, then restore
    the thresholds found. Only the frequency of collection changes: every unreachable
    object is still freed, at a later pass. Not thread-safe (the thresholds are global);
    granfric's functions do not use it, its command line does."""
    previous = gc.get_threshold()
    gc.set_threshold(*TRACING_GC_THRESHOLDS)
    try:
        yield
    finally:
        gc.set_threshold(*previous)
