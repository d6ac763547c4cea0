"""``diffrax.diffeqsolve`` with a smaller program: the same solve, traced and compiled faster.

diffrax's integration loop (``diffrax._integrate.loop``) starts by computing
``t1_clip_floor``, the float 100 ULPs below ``t1``, as 100 chained calls of
``equinox.internal.prevbefore``. Each call lowers to about 30 HLO operations (the
bit-level ``nextafter`` and its special cases), so every solve carries some 3,000 of them,
and a further copy under each forward-mode tangent: in a fit's residual-and-Jacobian
program they are 43 % of all operations, and XLA compiles them all. diffrax has no option
that avoids them. Without them, tracing + compiling + a first call of granfric's largest
programs takes 0.70-0.91 of the time (``benchmarks/bench_compile.py``: the critical
velocity 0.70, a fit's model 0.83, an event fit's model 0.87), and later calls are as fast.

:func:`diffeqsolve` here is ``diffrax.diffeqsolve`` whose loop computes the same value in
closed form: for t1 > 2⁻¹⁰⁰⁰ (and +inf) the IEEE bit pattern of t1 minus 100, which is
what 100 steps of ``prevbefore`` give where every step stays a positive normal float; for
every other t1 (zero, subnormal, negative, NaN) the original 100 steps, in a loop, behind
a ``lax.cond`` that the batch takes only if one of its lanes needs it. Both are bitwise
identical to diffrax's own (``tests/test_diffeqsolve.py`` checks the value over every
class of float and whole solves against the unpatched diffrax).

The replacement loop is diffrax's own source with those three lines replaced, and it is
installed only while one of granfric's solves is being traced (diffrax's adjoints look
``diffrax._integrate.loop`` up at that moment): solves outside granfric keep diffrax's own
loop, except one traced by another thread at the same moment, which gets the same result.
When diffrax's source no longer holds those lines (another version), or with
``GRANFRIC_DIFFRAX_OWN_LOOP=1`` in the environment (``benchmarks/bench_compile.py`` times
both), nothing is replaced and the solves are diffrax's own.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import os
import threading

import diffrax
import diffrax._integrate as _integrate
import equinox.internal as eqxi
import jax
import jax.numpy as jnp

#: The lines of ``diffrax._integrate.loop`` that are replaced (diffrax 0.7).
_ORIGINAL = (
    "    t1_clip_floor = t1\n"
    "    for _ in range(100):\n"
    "        t1_clip_floor = eqxi.prevbefore(t1_clip_floor)\n"
)
_REPLACEMENT = "    t1_clip_floor = _granfric_prevbefore_100(t1)\n"
_ULPS = 100
#: Above this every one of the 100 steps below t1 is a positive normal float.
_FAST_FLOOR = 2.0**-1000


def _prevbefore_chain(x, n=_ULPS):
    """``n`` chained ``equinox.internal.prevbefore`` steps, as diffrax takes them."""
    return jax.lax.fori_loop(0, n, lambda _, y: eqxi.prevbefore(y), x)


@jax.custom_jvp
def prevbefore_100(x):
    """The float 100 ULPs below ``x``: 100 steps of ``equinox.internal.prevbefore``,
    bitwise, in a handful of operations where x > 2⁻¹⁰⁰⁰ (or +inf) in float64 (other
    dtypes take the 100 steps); its tangent is x's, as prevbefore's is."""
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return _prevbefore_chain(x)
    fast = x > _FAST_FLOOR  # False for NaN; True for +inf (whose step is the largest float)

    def closed_form(x):
        bits = jax.lax.bitcast_convert_type(x, jnp.int64)
        return jax.lax.bitcast_convert_type(bits - _ULPS, jnp.float64)

    def stepwise(x):
        return jnp.where(fast, closed_form(x), _prevbefore_chain(x))

    return jax.lax.cond(eqxi.unvmap_all(fast), closed_form, stepwise, x)


@prevbefore_100.defjvp
def _prevbefore_100_jvp(primals, tangents):
    (x,), (tx,) = primals, tangents
    return prevbefore_100(x), tx


@functools.cache
def _patched_loop():
    """diffrax's ``loop`` with the closed-form floor, or None if its source differs."""
    if os.environ.get("GRANFRIC_DIFFRAX_OWN_LOOP"):  # benchmarks/bench_compile.py compares
        return None
    original = _integrate.loop
    try:
        source = inspect.getsource(original)
    except (OSError, TypeError):
        return None
    if source.count(_ORIGINAL) != 1:
        return None
    namespace = dict(vars(_integrate))
    namespace["_granfric_prevbefore_100"] = prevbefore_100
    code = compile(source.replace(_ORIGINAL, _REPLACEMENT), inspect.getsourcefile(original), "exec")
    exec(code, namespace)  # noqa: S102 - diffrax's own source, three lines replaced
    patched = namespace["loop"]
    functools.update_wrapper(patched, original)
    return patched


_lock = threading.RLock()
_depth = 0  # solves being traced with the patched loop installed
_saved_loop = None  # what ``diffrax._integrate.loop`` was when the outermost one began


@contextlib.contextmanager
def _closed_form_floor():
    """Within this block diffrax's adjoints find the patched ``loop``."""
    global _depth, _saved_loop
    patched = _patched_loop()
    if patched is None:
        yield
        return
    with _lock:
        if _depth == 0:
            _saved_loop, _integrate.loop = _integrate.loop, patched
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _integrate.loop, _saved_loop = _saved_loop, None


def diffeqsolve(*args, **kwargs):
    """``diffrax.diffeqsolve(*args, **kwargs)``, traced with the closed-form ``t1_clip_floor``
    (see the module docstring): the same solution, bit for bit, from a smaller program."""
    with _closed_form_floor():
        return diffrax.diffeqsolve(*args, **kwargs)


def patch_applies() -> bool:
    """Whether this diffrax's loop holds the lines that are replaced (for the tests)."""
    return _patched_loop() is not None
