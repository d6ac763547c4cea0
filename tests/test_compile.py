"""granfric's XLA compile options (granfric/_compile.py): which options, and that they
change no result."""

import jax
import numpy as np

import granfric as gf
from granfric._compile import CPU_OPTIONS, compiler_options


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
