"""Runtime checks of the libraries below granfric, where granfric reports failures itself.

diffrax, optimistix and lineax guard their results with ``equinox.error_if``; by default
(``EQX_ON_ERROR=raise``) each guard is a host callback in the compiled program, which
raises from inside it. granfric's solvers run with ``throw=False`` and report every
failure in their ``status``/``result`` codes (a NaN observable with a nonzero status), so
these guards add nothing there, and a callback keeps an executable out of JAX's
persistent compilation cache (``_cache.py``). Inside :func:`status_reported_checks` the
guards traced instead put NaN into the value they guard (``on_error="nan"``): the
failure still shows, as a NaN the status codes and the callers' finiteness checks catch.

The guards this concerns, found by listing the callbacks of the compiled cycle, sweep and
fit functions:

- diffrax's checks that ``SaveAt(ts=...)`` is sorted and inside [t0, t1], in
  :func:`simulate_exact` and :func:`simulate_smooth`: both sort their save times and
  integrate from 0 to the last; the exact solver clips them at 0, and the smooth one
  refuses negative times with a ValueError when they are concrete (a negative time inside
  a traced computation gives NaN);
- lineax's check in optimistix's implicit differentiation of an event time: the event
  function's time derivative is zero (a grazing event, where the event time has no
  derivative) or not finite. The derivative is then NaN.
"""

from __future__ import annotations

import contextlib

import equinox._errors as _eqx_errors


@contextlib.contextmanager
def status_reported_checks():
    """Trace equinox runtime checks as NaN-producing instead of as raising host callbacks.

    Affects only what is traced inside the block (a check's mode is fixed when it is
    traced), and nothing when the user chose a mode other than the default "raise" through
    ``EQX_ON_ERROR`` (e.g. "breakpoint" for debugging). Not thread-safe: equinox keeps the
    mode in a module global.
    """
    previous = getattr(_eqx_errors, "EQX_ON_ERROR", None)
    if previous != "raise":
        yield
        return
    _eqx_errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        _eqx_errors.EQX_ON_ERROR = previous
