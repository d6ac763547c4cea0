"""Runtime checks of the libraries below granfric, where granfric reports failures itself.

diffrax, optimistix and lineax guard some results with ``equinox.error_if``; by default
(``EQX_ON_ERROR=raise``) each guard is a host callback in the compiled program, which
raises from inside it. A callback keeps an executable out of JAX's persistent compilation
cache (``_cache.py``), and under ``jax.vmap`` one failing point raises for the whole batch.
granfric's solvers run with ``throw=False`` and report failures in their ``status`` codes
or as NaN; inside :func:`status_reported_checks` the guards are traced switched off
(``on_error="off"``). The guards this concerns, found by listing the host callbacks of the
compiled cycle, trajectory, critical-velocity, sweep and fit functions (tests/test_cache.py
checks there are none), and why nothing is lost:

- diffrax's checks that ``SaveAt(ts=...)`` is sorted and inside [t0, t1], in
  :func:`simulate_exact` and :func:`simulate_smooth`. Both sort their save times and
  integrate from 0 to the last one; the exact solver clips them at 0; the smooth one
  refuses negative times (ValueError) when they are concrete and returns NaN at a
  negative traced time.
- lineax's check in optimistix's implicit differentiation of an event time (forward mode,
  as fits use it): it fires only when the tangent of the event time is not finite, and
  then that point's derivative is already NaN or inf, for that point alone (with the check
  on, the whole batch raised). Callers check finiteness (``FitProblem.value_and_jacobian``
  raises on a non-finite Jacobian). In reverse mode JAX builds that derivative after the
  public function returned, outside the block; the exact solver's slip (``_exact._slip``)
  is therefore a custom VJP whose backward pass enters the block itself.
"""

from __future__ import annotations

import contextlib

import equinox._errors as _eqx_errors
import jax


@contextlib.contextmanager
def status_reported_checks():
    """Trace equinox runtime checks switched off (``on_error="off"``) inside the block.

    Affects only what is traced inside the block, where the default mode is read (a check's
    mode is fixed when it is traced), and nothing when the user chose a mode other than the
    default "raise" through ``EQX_ON_ERROR`` (e.g. "breakpoint" for debugging). Not
    thread-safe: equinox keeps the default mode in a module global.
    """
    previous = getattr(_eqx_errors, "EQX_ON_ERROR", None)
    if previous != "raise":
        yield
        return
    _eqx_errors.EQX_ON_ERROR = "off"
    try:
        yield
    finally:
        _eqx_errors.EQX_ON_ERROR = previous


def each_point(fn, *batch, vmapped: bool):
    """``fn`` over the leading axis of ``batch``: one vmapped call (``vmapped``) or one point
    after another (``jax.lax.map``), traced inside :func:`status_reported_checks`.

    The solvers trace their checks off inside their own calls, but the derivatives and
    batching of a loop around them (a caller's ``jax.jacfwd`` of a ``lax.map``: the scan's
    JVP and batching rules) are traced when the loop is bound, here; outside the block
    they carried lineax's check as a host callback (see the module docstring)."""
    with status_reported_checks():
        if vmapped:
            return jax.vmap(fn)(*batch)
        return jax.lax.map(lambda point: fn(*point), batch)
