"""granfric's XLA compile options (granfric/_compile.py): which options, and that they
change no result."""

import gc
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import granfric as gf
from granfric._compile import (
    CPU_OPTIONS,
    TRACING_GC_THRESHOLDS,
    XLA_CPU_FLAG,
    compiler_options,
    tracing_gc,
)


def test_cpu_programs_get_the_options_unless_told_not_to(monkeypatch):
    if jax.default_backend() == "cpu":
        assert compiler_options() == CPU_OPTIONS  # this jaxlib has them: the probe compiled
    else:
        assert compiler_options() == {}
    monkeypatch.setenv("GRANFRIC_XLA_DEFAULTS", "1")
    assert compiler_options.__wrapped__() == {}


CYCLE_NAMES = ("period", "amplitude", "dx_max", "dx_min", "v_max", "slip_duration")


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
    for name in CYCLE_NAMES:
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


def _python(code, **env_changes):
    """Run ``code`` in a fresh Python, with the environment changed (None: removed); its
    stdout, stripped."""
    env = dict(os.environ)
    for name, value in env_changes.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    return out.stdout.strip()


#: Code that sets ``hoisted``: whether XLA compiled a small while loop into one kernel.
#: (Indented as the snippets it is joined to, which ``_python`` dedents.)
_SMALL_LOOP = """
        import jax, jax.numpy as jnp
        def f(x):
            body = lambda c: (c[0] + 1, jnp.sin(c[1]) * 1.0001)
            return jax.lax.while_loop(lambda c: c[0] < 9, body, (0, x))[1]
        hoisted = "xla_cpu_small_call" in jax.jit(f).lower(jnp.ones(64)).compile().as_text()
"""


def test_importing_granfric_and_fitting_starts_no_backend():
    """configure_xla_cpu works after the imports: they make no JAX array."""
    code = """
        import granfric, fitting, fitting.cli
        from jax._src import xla_bridge
        print(xla_bridge.backends_are_initialized())
    """
    assert _python(code) == "False"


def test_configure_xla_cpu_before_and_after_the_backend_starts():
    """Before the first computation the flag goes into XLA_FLAGS and XLA compiles a small
    loop into one kernel (a ``xla_cpu_small_call``; without the flag it does not); again
    later, it is a no-op. Once the backend has started without it, the call says why it
    cannot take effect; the user's own extra options and GRANFRIC_XLA_DEFAULTS=1 are left
    alone."""
    before = _python(
        """
        import os
        import granfric as gf
        print(gf.configure_xla_cpu(), os.environ["XLA_FLAGS"])
        """
        + _SMALL_LOOP
        + """
        print(hoisted, gf.configure_xla_cpu())
        """,
        XLA_FLAGS=None,
        GRANFRIC_XLA_DEFAULTS=None,
    ).splitlines()
    assert before == [f"True {XLA_CPU_FLAG}", "True True"]
    after = _python(
        """
        import os
        import granfric as gf
        """
        + _SMALL_LOOP
        + """
        try:
            gf.configure_xla_cpu()
        except RuntimeError as exc:
            print(hoisted, "XLA_FLAGS" in os.environ, str(exc))
        os.environ["XLA_FLAGS"] = "--xla_backend_extra_options=a=1"
        print(gf.configure_xla_cpu(), os.environ["XLA_FLAGS"])
        os.environ["XLA_FLAGS"] = ""
        os.environ["GRANFRIC_XLA_DEFAULTS"] = "1"
        print(gf.configure_xla_cpu(), repr(os.environ["XLA_FLAGS"]))
        """,
        XLA_FLAGS=None,
        GRANFRIC_XLA_DEFAULTS=None,
    ).splitlines()
    assert after[0].startswith("False False granfric.configure_xla_cpu() was called after JAX")
    assert "call it before the first JAX computation" in after[0]
    assert after[1:] == ["False --xla_backend_extra_options=a=1", "False ''"]


def test_the_program_s_posterior_runs_and_event_fits_set_the_loop_kernels_and_no_other():
    """``granfric fit --posterior`` and ``granfric fit --events`` (``main()``, as the
    program calls it) put the flag into XLA_FLAGS before JAX starts its backend;
    ``main(argv)`` called from Python, a fit of curves, and a process whose backend has
    started (where the flag could no longer take effect) are left without it. Each run
    stops at a bad ``--chains`` or a missing dataset (exit 2), after the setting is made; the
    program without arguments says how to call it (exit 2) and sets nothing."""

    def runs(last, start_backend=False):
        code = f"""
            import jax, os, sys
            from fitting.cli import main
            def run(*argv, program=True):
                sys.argv = ["granfric", *argv]
                rc = main() if program else main(list(argv))
                print(rc, {XLA_CPU_FLAG!r} in os.environ.get("XLA_FLAGS", "").split())
            bad = ["fit", "no-such-dataset", "--chains", "0"]
            run()
            run(*bad, "--posterior", program=False)
            run(*bad, "--events", program=False)
            run(*bad)
            if {start_backend}:
                jax.numpy.zeros(1).block_until_ready()
            run(*bad, {last!r})
        """
        return _python(code, XLA_FLAGS=None, GRANFRIC_XLA_DEFAULTS=None).splitlines()

    left = ["2 False"] * 4
    assert runs("--posterior") == [*left, "2 True"]
    assert runs("--events") == [*left, "2 True"]
    assert runs("--posterior", start_backend=True) == [*left, "2 False"]


def test_small_loop_kernels_change_no_result():
    """With the flag (a fresh process that calls configure_xla_cpu) a jit of the cycle has
    its solver loops compiled into single kernels, and gives the cycle of this process
    (XLA's defaults: the suite runs without the flag) bit for bit."""
    assert XLA_CPU_FLAG not in os.environ.get("XLA_FLAGS", "").split()
    own = gf.stick_slip_cycle(gf.FrictionParams.paper(), gf.Apparatus.paper_fig2())
    code = """
        import jax
        import granfric as gf
        assert gf.configure_xla_cpu()
        p, a = gf.FrictionParams.paper(), gf.Apparatus.paper_fig2()
        c = gf.stick_slip_cycle(p, a)
        text = jax.jit(gf.stick_slip_cycle).lower(p, a).compile().as_text()
        print("xla_cpu_small_call" in text, int(c.status))
        print(repr([float(getattr(c, n)) for n in NAMES]))
    """.replace("NAMES", repr(CYCLE_NAMES))
    hoisted, values = _python(code, XLA_FLAGS=None, GRANFRIC_XLA_DEFAULTS=None).splitlines()[-2:]
    assert hoisted == "True 0" and int(own.status) == 0
    assert eval(values) == [float(getattr(own, n)) for n in CYCLE_NAMES]  # noqa: S307
