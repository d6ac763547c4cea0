"""Parameter pytrees: validation at construction, immutability, dimensionless conversion."""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import compilations

import granfric as gf

GOOD_FRICTION = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
GOOD_APPARATUS = dict(k=134.7, M=0.0109, V=113.33e-6, g=9.81)

FRICTION_CASES = [
    ("alpha", 0.0, "1/s"),
    ("alpha", -3.0, "1/s"),
    ("alpha", np.nan, "1/s"),
    ("alpha", np.inf, "1/s"),
    ("b", -0.1, "kg/s"),
    ("b", np.nan, "kg/s"),
    ("F0", -0.01, "Mg"),
    ("F0", np.inf, "Mg"),
    ("F1", -0.5, "Mg"),
    ("F1", np.nan, "Mg"),
    ("n", 0.0, ""),
    ("n", -2.0, ""),
    ("n", np.nan, ""),
]
APPARATUS_CASES = [
    ("k", 0.0, "N/m"),
    ("k", -134.7, "N/m"),
    ("k", np.nan, "N/m"),
    ("M", 0.0, "kg"),
    ("M", -0.01, "kg"),
    ("M", np.inf, "kg"),
    ("V", 0.0, "m/s"),
    ("V", -1e-4, "m/s"),
    ("V", np.nan, "m/s"),
    ("g", 0.0, "m/s^2"),
    ("g", -9.81, "m/s^2"),
]


@pytest.mark.parametrize("field,value,unit", FRICTION_CASES)
def test_invalid_friction_parameter_is_named(field, value, unit):
    kwargs = dict(GOOD_FRICTION, **{field: value})
    with pytest.raises(ValueError) as info:
        gf.FrictionParams(**kwargs)
    message = str(info.value)
    assert f"FrictionParams.{field}" in message
    assert repr(float(value)) in message
    assert "expected" in message
    if unit:
        assert unit in message


@pytest.mark.parametrize("field,value,unit", APPARATUS_CASES)
def test_invalid_apparatus_value_is_named(field, value, unit):
    kwargs = dict(GOOD_APPARATUS, **{field: value})
    with pytest.raises(ValueError) as info:
        gf.Apparatus(**kwargs)
    message = str(info.value)
    assert f"Apparatus.{field}" in message
    assert repr(float(value)) in message
    assert unit in message


def test_zero_total_friction_is_rejected():
    with pytest.raises(ValueError, match="F0 \\+ F1"):
        gf.FrictionParams(alpha=100.0, b=0.1, F0=0.0, F1=0.0)


def test_batched_invalid_value_reports_its_index():
    with pytest.raises(ValueError, match=r"Apparatus\.k\[2\] = -1\.0"):
        gf.Apparatus(k=np.array([1.0, 2.0, -1.0]), M=0.01, V=1e-4)


def test_boundary_values_are_accepted():
    gf.FrictionParams(alpha=1.0, b=0.0, F0=0.0, F1=0.3)
    gf.FrictionParams(alpha=1.0, b=0.0, F0=0.3, F1=0.0)


def test_paper_values():
    p = gf.FrictionParams.paper()
    assert (float(p.alpha), float(p.b), float(p.F0), float(p.F1), float(p.n)) == (
        146.99,
        0.392,
        0.44,
        0.22,
        2.0,
    )
    a = gf.Apparatus.paper_fig2()
    assert (float(a.k), float(a.M), float(a.V), float(a.g)) == (134.7, 0.0109, 113.33e-6, 9.81)
    assert float(gf.Apparatus.paper_fig5(5.67e-3).k) == 1077.0


def test_parameters_are_immutable_and_replaced_functionally():
    p = gf.FrictionParams.paper()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.alpha = 1.0
    q = eqx.tree_at(lambda t: t.alpha, p, jnp.asarray(100.0))
    r = dataclasses.replace(p, b=0.5)
    assert float(q.alpha) == 100.0 and float(p.alpha) == 146.99
    assert float(r.b) == 0.5
    with pytest.raises(ValueError, match="FrictionParams.b"):
        dataclasses.replace(p, b=-1.0)


def test_fields_are_float64_arrays():
    p = gf.FrictionParams.paper()
    assert all(getattr(p, f).dtype == jnp.float64 for f in ("alpha", "b", "F0", "F1", "n"))


def test_dimensionless_values_match_the_paper_definitions():
    p, a = gf.FrictionParams.paper(), gf.Apparatus.paper_fig2()
    d = gf.to_dimensionless(p, a)
    omega = np.sqrt(134.7 / 0.0109)
    assert np.isclose(float(d.a), 113.33e-6 / 9.81 * omega, rtol=1e-14)
    assert np.isclose(float(d.b), 0.392 / np.sqrt(0.0109 * 134.7), rtol=1e-14)
    assert np.isclose(float(d.alpha), 146.99 / omega, rtol=1e-14)
    assert np.isclose(float(gf.time_scale(a)), 1 / omega, rtol=1e-14)
    assert np.isclose(float(gf.length_scale(a)), 0.0109 * 9.81 / 134.7, rtol=1e-14)
    p2, a2 = gf.from_dimensionless(d, k=134.7, M=0.0109)
    for name in ("alpha", "b", "F0", "F1", "n"):
        assert np.isclose(float(getattr(p2, name)), float(getattr(p, name)), rtol=1e-13)
    assert np.isclose(float(a2.V), 113.33e-6, rtol=1e-13)


def test_fluidization_is_avrami():
    tau = jnp.array([0.0, 1e-3, 1 / 146.99, 0.05])
    theta = gf.fluidization(tau, 146.99, 2.0)
    expected = 1 - np.exp(-((146.99 * np.asarray(tau)) ** 2))
    np.testing.assert_allclose(np.asarray(theta), expected, rtol=1e-14, atol=0)
    assert float(gf.fluidization(-1.0, 146.99)) == 0.0
    # Finite derivatives at τ = 0, also with respect to the exponent.
    grads = jax.grad(lambda n: gf.fluidization(0.0, 146.99, n))(2.0)
    assert np.isfinite(float(grads))


@pytest.mark.parametrize("n", [1.0, 1.5, 2.0, 3.0])
def test_fluidization_exponent_term_is_the_power_with_its_derivatives(n):
    """(α τ)^n and its derivatives in τ, α and n against the closed forms (numpy's power)."""
    from granfric._friction import avrami_exponent_term

    alpha = 146.99
    tau = np.array([1e-6, 1e-4, 1 / alpha, 0.01, 0.04])
    x = alpha * tau
    np.testing.assert_allclose(
        np.asarray(avrami_exponent_term(jnp.asarray(tau), alpha, n)), x**n, rtol=1e-14, atol=0
    )
    d_tau, d_alpha, d_n = jax.vmap(
        jax.grad(avrami_exponent_term, argnums=(0, 1, 2)), in_axes=(0, None, None)
    )(jnp.asarray(tau), alpha, n)
    np.testing.assert_allclose(np.asarray(d_tau), n * alpha * x ** (n - 1), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(d_alpha), n * tau * x ** (n - 1), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(d_n), np.log(x) * x**n, rtol=1e-14, atol=0)


def test_parameters_pass_through_vmap_and_grad():
    two = jnp.ones(2)
    ps = gf.FrictionParams(
        alpha=jnp.array([100.0, 150.0]), b=0.3 * two, F0=0.4 * two, F1=0.2 * two, n=2 * two
    )
    out = jax.vmap(lambda p: gf.fluidization(0.01, p.alpha, p.n))(ps)
    assert out.shape == (2,)
    g = jax.grad(lambda p: gf.fluidization(0.01, p.alpha, p.n))(gf.FrictionParams.paper())
    assert isinstance(g, gf.FrictionParams) and float(g.alpha) > 0


@pytest.mark.parametrize("field, value", [("rtol", 0.0), ("atol", -1e-9), ("rtol", math.nan)])
def test_invalid_solver_tolerance_is_an_error_naming_it(field, value):
    app = gf.Apparatus.paper_fig2()
    params = gf.FrictionParams.paper()
    for solve in (gf.stick_slip_cycle, gf.smooth_cycle, gf.sweep):
        with pytest.raises(ValueError, match=rf"{field} = {value!r} is invalid: expected a"):
            solve(params, app, **{field: value})


def test_every_tolerance_shares_one_compiled_cycle_solver():
    params, app = gf.FrictionParams.paper(), gf.Apparatus.paper_fig2()
    periods = [float(gf.stick_slip_cycle(params, app, rtol=1e-6, atol=1e-8).period)]
    for rtol in (1e-7, 1e-9):
        names, cycle = compilations(
            lambda r=rtol: gf.stick_slip_cycle(params, app, rtol=r, atol=1e-2 * r)
        )
        assert "jit(_cycle_si)" not in names, rtol
        periods.append(float(cycle.period))
    assert len(set(periods)) == 3  # the tolerance does reach the solver


@pytest.mark.parametrize("simulate", [gf.simulate_exact, gf.simulate_smooth])
def test_time_grids_of_similar_length_share_one_compiled_trajectory(simulate):
    """Grids of 17 to 32 times are padded to one length: a second grid compiles nothing,
    and the padding does not change the values at the requested times."""
    params, app = gf.FrictionParams.paper(), gf.Apparatus.paper_fig2()
    ts = np.linspace(0.5, 4.0, 30)
    solver = {gf.simulate_exact: "jit(_trajectory)", gf.simulate_smooth: "jit(_simulate)"}
    first = simulate(params, app, ts[:20])
    names, second = compilations(lambda: simulate(params, app, ts))
    assert solver[simulate] not in names, names  # (small array ops may compile)
    assert second.x.shape == (30,) and first.x.shape == (20,)
    np.testing.assert_array_equal(np.asarray(second.t), ts)
    for name in ("x", "v", "dx", "F"):
        a, b = np.asarray(getattr(first, name)), np.asarray(getattr(second, name))[:20]
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=name)
