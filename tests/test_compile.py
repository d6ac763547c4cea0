"""granfric's XLA compile options (granfric/_compile.py): which options, and that they
change no result."""

import gc

import jax
import numpy as np
import pytest

import granfric as gf
from granfric._compile import CPU_OPTIONS, TRACING_GC_THRESHOLDS, compiler_options, tracing_gc


def test_cpu_programs_get_the_options_unless_told_not_to(monkeypatch):
    if jax.default_backend() == "cpu":
        assert compiler_options() == CPU_OPTIONS  # this jaxlib has them: the probe compiled
    else:
        assert compiler_options() == {}
    monkeypatch.setenv("GRANFRIC_XLA_DEFAULTS", "1")
    assert compiler_options.__wrapped__() == {}


def test_the_options_change_no_result_and_a_staged_call_compiles_without_them():
    """The cycle as granfric's own program (its options) and as a user's jit of it (XLA's
    defaults; the same computation, the inputs arguments of both) agree bit for bit. A
    call with constant inputs inside a user's jit is staged, where JAX refuses compiler
    options, and falls back to the plain jit: the same values to rounding (XLA folds the
    constants into that program)."""
    p, a = gf.FrictionParams.paper(), gf.Apparatus.paper_fig2()
    own = gf.stick_slip_cycle(p, a)
    defaults = jax.jit(gf.stick_slip_cycle)(p, a)
    staged = jax.jit(lambda: gf.stick_slip_cycle(p, a))()
    for name in ("period", "amplitude", "dx_max", "dx_min", "v_max", "slip_duration"):
        x, y, z = (float(getattr(c, name)) for c in (own, defaults, staged))
        assert np.isfinite(x) and x == y, (name, x, y)
        # measured: up to 9 ulp (1.8e-15 relative, the amplitude)
        assert abs(z - x) <= 1e-14 * abs(x), (name, x, z)
    assert int(own.status) == int(defaults.status) == int(staged.status) == 0


def test_tracing_gc_sets_its_thresholds_and_restores_the_callers_even_on_error():
    before = gc.get_threshold()
    try:
        gc.set_threshold(700, 10, 10)
        with tracing_gc():
            assert gc.get_threshold() == TRACING_GC_THRESHOLDS
        assert gc.get_threshold() == (700, 10, 10)
        with pytest.raises(RuntimeError, match="inside"), tracing_gc():
            raise RuntimeError("inside")
        assert gc.get_threshold() == (700, 10, 10)
    finally:
        gc.set_threshold(*before)


def test_the_command_line_leaves_the_gc_thresholds_as_it_found_them(capsys):
    from fitting.cli import main

    before = gc.get_threshold()
    try:
        gc.set_threshold(700, 10, 10)
        assert main(["simulate", "--k", "0", "--M", "1", "--V", "1"]) == 2
        assert gc.get_threshold() == (700, 10, 10)
    finally:
        gc.set_threshold(*before)
    assert "Apparatus.k = 0.0 N/m is invalid" in capsys.readouterr().err
