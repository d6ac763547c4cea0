"""granfric._diffeqsolve: diffrax's solve with its t1 − 100 ULP floor in closed form gives
diffrax's own results bit for bit, from a program without the 100 chained ``nextafter``s.

The reference is diffrax and equinox themselves (``equinox.internal.prevbefore`` applied
100 times, ``diffrax.diffeqsolve`` with its own loop)."""

from __future__ import annotations

import diffrax
import diffrax._integrate
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from granfric import _diffeqsolve

TINY = np.finfo(np.float64).tiny
MAX = np.finfo(np.float64).max


def _chain(x):
    for _ in range(100):
        x = eqxi.prevbefore(x)
    return x


def _bits(x):
    return np.asarray(x, np.float64).view(np.int64)


def _floats():
    """Every class of float64: zeros, subnormals, the normal range's ends, values about
    the closed form's threshold 2⁻¹⁰⁰⁰, binade edges, random magnitudes, infinities, NaN."""
    rng = np.random.default_rng(0)
    edge = 2.0**-1000
    special = [0.0, -0.0, 5e-324, -5e-324, 1e-310, -1e-310, TINY, -TINY, 2 * TINY, -2 * TINY]
    special += [edge, -edge, np.nextafter(edge, 0), np.nextafter(edge, 1), 1e-300, -1e-300]
    special += [1.0, -1.0, 2.0, 0.5, np.nextafter(2.0, 0), 1e300, MAX, -MAX, np.inf, -np.inf]
    special += [np.nan]
    powers = 2.0 ** rng.integers(-1070, 1020, 200).astype(float)
    randoms = rng.standard_normal(200) * 10.0 ** rng.uniform(-300, 300, 200)
    return np.concatenate([special, powers, powers * (1 + 2**-52), randoms])


#: The diffrax release whose loop the replaced lines were read from.
CHECKED_DIFFRAX = "0.7.2"


def test_the_loop_of_this_diffrax_is_replaced():
    # Another diffrax may have changed the loop: its solves are then diffrax's own (the
    # tests below still hold, trivially) and granfric/_diffeqsolve.py needs a look.
    if diffrax.__version__ != CHECKED_DIFFRAX:
        pytest.skip(f"diffrax {diffrax.__version__}: the loop was read from {CHECKED_DIFFRAX}")
    assert _diffeqsolve.patch_applies()


def test_closed_form_equals_one_hundred_prevbefore_steps_for_every_float():
    x = jnp.asarray(_floats())
    got = np.asarray(jax.jit(jax.vmap(_diffeqsolve.prevbefore_100))(x))  # mixed batch
    want = np.asarray(jax.jit(jax.vmap(_chain))(x))
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(got), nan)
    np.testing.assert_array_equal(_bits(got[~nan]), _bits(want[~nan]))
    # one value at a time: the closed form alone where x > 2^-1000, the steps elsewhere
    single = jax.jit(_diffeqsolve.prevbefore_100)
    chain = jax.jit(_chain)
    for value in x[:40]:
        a, b = np.asarray(single(value)), np.asarray(chain(value))
        assert (np.isnan(a) and np.isnan(b)) or _bits(a) == _bits(b), float(value)


def test_tangent_passes_through_as_prevbefore_s_does():
    for x in (1.5, 1e-310, 0.0):
        _, t = jax.jvp(_diffeqsolve.prevbefore_100, (jnp.asarray(x),), (jnp.asarray(0.7),))
        _, t_ref = jax.jvp(_chain, (jnp.asarray(x),), (jnp.asarray(0.7),))
        assert float(t) == float(t_ref) == 0.7


def _oscillator_solve(solve, k, t1, ts):
    """A damped oscillator to an event (the velocity turning positive), saved at ts."""

    def field(t, y, args):
        return jnp.stack([y[1], -args * y[0] - 0.3 * y[1]])

    event = diffrax.Event(lambda t, y, args, **kw: y[1], direction=True)
    return solve(
        diffrax.ODETerm(field),
        diffrax.Dopri5(),
        0.0,
        t1,
        None,
        jnp.stack([1.0, 0.0]),
        args=k,
        stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-12),
        saveat=diffrax.SaveAt(ts=ts),
        event=event,
        adjoint=diffrax.ForwardMode(),
        max_steps=4096,
        throw=False,
    ).ys


def test_solves_and_their_jacobians_are_diffrax_s_own_bit_for_bit():
    # t1 = 3 takes the closed form; 1e-305 and 0 (a batch holding them) the stepwise floor
    t1 = jnp.asarray([3.0, 3.0, 1e-305, 0.0])
    k = jnp.asarray([2.0, 5.0, 9.0, 2.0])

    def run(solve):
        def f(k, t1):
            return _oscillator_solve(solve, k, t1, jnp.linspace(0.0, 1.0, 7) * t1)

        def values_and_jacobian(k, t1):
            return f(k, t1), jax.jacfwd(f)(k, t1)

        return [np.asarray(a) for a in jax.jit(jax.vmap(values_and_jacobian))(k, t1)]

    ours, theirs = run(_diffeqsolve.diffeqsolve), run(diffrax.diffeqsolve)
    # a real solve: finite saves before the event, the position moved from 1
    assert np.isfinite(ours[0][:2, :3]).all() and ours[0][0, 2, 0] < 0.9
    for a, b in zip(ours, theirs, strict=True):
        assert a.shape == b.shape
        assert np.array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_array_equal(_bits(a[~np.isnan(a)]), _bits(b[~np.isnan(b)]))


def test_the_program_loses_the_chained_nextafters_and_diffrax_keeps_its_loop():
    if not _diffeqsolve.patch_applies():  # another diffrax: see the first test
        pytest.skip(f"diffrax {diffrax.__version__}: its own loop is used")
    ts = jnp.linspace(0.0, 3.0, 7)

    def text(solve):
        return jax.jit(lambda k: _oscillator_solve(solve, k, 3.0, ts)).lower(2.0).as_text()

    original = diffrax._integrate.loop
    assert text(diffrax.diffeqsolve).count("next_after") >= 100
    assert text(_diffeqsolve.diffeqsolve).count("next_after") <= 2
    assert diffrax._integrate.loop is original  # installed only while granfric traces
