"""jit, vmap and grad pass through both solvers; a bad point in a batch is flagged, not fatal."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import reference_cycle, reference_trajectory

import granfric as gf

P = gf.FrictionParams.paper()

#: The three tests that share a batch of cycles and its compiled reverse-mode gradient run on
#: one xdist worker (--dist loadgroup): on two they compiled the gradient side by side, each
#: before the other had stored it in the session's cache (11 s of compilation each).
SHARED_BATCH = pytest.mark.xdist_group("test_vmap_shared_batch")


def _cycle_at(k, V, alpha):
    params = gf.FrictionParams(alpha=alpha, b=0.392, F0=0.44, F1=0.22)
    return gf.stick_slip_cycle(params, gf.Apparatus(k=k, M=0.0109, V=V))


def test_vmap_over_apparatus_matches_single_calls():
    Vs = jnp.array([20e-6, 113.33e-6, 1e-3])
    batch = jax.vmap(lambda V: gf.stick_slip_cycle(P, gf.Apparatus(k=134.7, M=0.0109, V=V)))(Vs)
    assert batch.period.shape == (3,)
    for i, V in enumerate(np.asarray(Vs)):
        single = gf.stick_slip_cycle(P, gf.Apparatus(k=134.7, M=0.0109, V=float(V)))
        for name in ("period", "amplitude", "v_max", "slip_duration"):
            np.testing.assert_allclose(
                float(getattr(batch, name)[i]), float(getattr(single, name)), rtol=1e-12
            )


def test_vmap_over_friction_parameters_and_pytree_inputs():
    """A FrictionParams pytree of two laws, every field batched (the signature of ``PAIR``
    below, so its tests share this compiled program)."""
    n = 2
    params = gf.FrictionParams(
        alpha=jnp.array([80.0, 300.0]),
        b=jnp.full(n, 0.392),
        F0=jnp.full(n, 0.44),
        F1=jnp.array([0.15, 0.3]),
        n=jnp.full(n, 2.0),
    )
    apparatus = gf.Apparatus.paper_fig2()
    batch = jax.vmap(gf.stick_slip_cycle, in_axes=(0, None))(params, apparatus)
    assert np.all(np.asarray(batch.status) == 0)
    single = gf.stick_slip_cycle(
        gf.FrictionParams(alpha=300.0, b=0.392, F0=0.44, F1=0.3), apparatus
    )
    np.testing.assert_allclose(float(batch.period[1]), float(single.period), rtol=1e-12)
    # Each element is its own parameter set: against the independent reference (the exact
    # solver matches it to < 5e-10, tests/test_against_reference.py).
    for i in range(n):
        p = {name: float(getattr(params, name)[i]) for name in ("alpha", "b", "F0", "F1", "n")}
        ref = reference_cycle(**p, k=134.7, M=0.0109, V=113.33e-6)
        for name in ("period", "amplitude"):
            np.testing.assert_allclose(float(getattr(batch, name)[i]), ref[name], rtol=5e-9)


def test_jit_of_a_user_function():
    f = jax.jit(lambda V: _cycle_at(134.7, V, 146.99).period)
    assert np.isclose(float(f(113.33e-6)), float(_cycle_at(134.7, 113.33e-6, 146.99).period))


@SHARED_BATCH
def test_invalid_point_in_a_batch_is_flagged_not_fatal():
    ks = jnp.array([134.7, -5.0, 1077.0, jnp.nan])
    batch = jax.vmap(lambda k: gf.stick_slip_cycle(P, gf.Apparatus(k=k, M=0.0109, V=113.33e-6)))(ks)
    status = np.asarray(batch.status)
    assert list(status) == [0, 1, 0, 1]
    assert list(batch.regime) == ["stick-slip", "invalid-input", "stick-slip", "invalid-input"]
    good = np.asarray(batch.period)[[0, 2]]
    assert np.all(np.isfinite(good))
    single = gf.stick_slip_cycle(P, gf.Apparatus(k=1077.0, M=0.0109, V=113.33e-6))
    np.testing.assert_allclose(good[1], float(single.period), rtol=1e-12)
    assert np.all(np.isnan(np.asarray(batch.period)[[1, 3]]))  # NaN, and flagged by status


@jax.jit
@jax.grad
def _grad_of_masked_total_period(alpha, ks):
    c = jax.vmap(lambda k: _cycle_at(k, 113.33e-6, alpha))(ks)
    return jnp.sum(jnp.where(c.status == 0, c.period, 0.0))


@SHARED_BATCH
def test_grad_through_vmap():
    """Reverse mode through a vmapped batch of cycles (the compiled gradient below, on two
    valid springs) equals central differences of the batch's total period. The differences
    take the valid points of the batch of test_invalid_point_in_a_batch_is_flagged_not_fatal
    (same shape, so the same compiled batch), and the gradient is the next test's program:
    nothing is compiled for this test alone."""
    g = float(_grad_of_masked_total_period(146.99, jnp.array([134.7, 1077.0])))
    ks = jnp.array([134.7, -5.0, 1077.0, jnp.nan])

    def total_period(alpha):
        c = jax.vmap(lambda k: _cycle_at(k, 113.33e-6, alpha))(ks)
        assert list(np.asarray(c.status)) == [0, 1, 0, 1]
        return float(jnp.sum(c.period[jnp.array([0, 2])]))

    h = 1e-3
    fd = (total_period(146.99 + h) - total_period(146.99 - h)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-4)


@SHARED_BATCH
def test_reverse_mode_grad_through_a_batch_holding_an_invalid_point():
    """The invalid point contributes nothing, not a crash or a NaN: the gradient equals the
    valid point's own (the same compiled function on a batch of two valid copies, halved)."""
    g_mixed = float(_grad_of_masked_total_period(146.99, jnp.array([134.7, -5.0])))
    g_valid = float(_grad_of_masked_total_period(146.99, jnp.array([134.7, 134.7]))) / 2
    assert np.isfinite(g_mixed) and g_valid != 0
    np.testing.assert_allclose(g_mixed, g_valid, rtol=1e-12)


#: The paper's friction law as a batch of two, every field batched: the tests below that
#: vmap a friction law over two points build theirs from it inside vmap, so they share one
#: compiled program with test_vmap_over_friction_parameters_and_pytree_inputs (the batched
#: inputs of a jit inside vmap are part of its signature).
PAIR = {name: jnp.full(2, getattr(P, name)) for name in ("alpha", "b", "F0", "F1", "n")}


def _cycles_of_laws(fields, apparatus):
    """Cycles of the friction laws built, inside vmap, from a batch of their fields."""
    return jax.vmap(lambda f: gf.stick_slip_cycle(gf.FrictionParams(**f), apparatus))(fields)


def test_invalid_friction_point_flagged_in_batch():
    alphas = jnp.array([146.99, -1.0])
    batch = _cycles_of_laws(PAIR | {"alpha": alphas}, gf.Apparatus.paper_fig2())
    assert list(np.asarray(batch.status)) == [0, 1]


def test_smooth_solver_vmaps_and_flags_invalid_points():
    Vs = jnp.array([113.33e-6, -1.0])
    batch = jax.vmap(lambda V: gf.smooth_cycle(P, gf.Apparatus(k=134.7, M=0.0109, V=V), t_end=8.0))(
        Vs
    )
    assert list(np.asarray(batch.status)) == [0, 1]
    exact = gf.stick_slip_cycle(P, gf.Apparatus.paper_fig2())
    np.testing.assert_allclose(float(batch.period[0]), float(exact.period), rtol=2e-3)


def test_trajectories_vmap():
    ts = jnp.linspace(0.0, 10.0, 1000)  # 10 ms apart: samples inside each slip
    Vs = jnp.array([100e-6, 113.33e-6])
    traj = jax.vmap(lambda V: gf.simulate_exact(P, gf.Apparatus(k=134.7, M=0.0109, V=V), ts))(Vs)
    assert traj.x.shape == (2, 1000)
    # Each row against the independent reference trajectory, to 1e-7 of the largest value
    # (tests/test_against_reference.py measures ~1e-8).
    p = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
    for i, V in enumerate(np.asarray(Vs)):
        want = reference_trajectory(**p, k=134.7, M=0.0109, V=float(V), t=np.asarray(ts))
        for name in ("x", "v", "dx", "F"):
            got = np.asarray(getattr(traj, name)[i])
            np.testing.assert_allclose(got, want[name], atol=1e-7 * np.max(np.abs(want[name])))
        assert np.any(want["v"] > 0) and np.any(want["v"] == 0)  # both phases are sampled


@pytest.mark.parametrize(
    "field, bad", [("b", -0.1), ("n", 0.0), ("F0", 0.0)], ids=["b<0", "n=0", "F0+F1=0"]
)
def test_invalid_friction_law_in_vmap_and_sweep_is_flagged(field, bad):
    """b < 0, n = 0 and F0 + F1 = 0 (with F1 = 0) cannot be built concretely; inside vmap, or
    in a batch changed with eqx.tree_at (which skips the check), they are flagged."""
    values = jnp.array([0.392 if field == "b" else 2.0 if field == "n" else 0.44, bad])
    fields = PAIR | {field: values}
    if field == "F0":
        fields["F1"] = jnp.zeros(2)
    app = gf.Apparatus.paper_fig2()
    batch = _cycles_of_laws(fields, app)
    assert list(np.asarray(batch.status)) == [0, 1]
    assert np.isfinite(float(batch.dx_steady[0])) and np.isnan(float(batch.dx_steady[1]))
    two = gf.FrictionParams(
        alpha=146.99, b=0.392, F0=0.44, F1=0.0 if field == "F0" else 0.22, n=jnp.full(2, 2.0)
    )
    two = eqx.tree_at(lambda q: getattr(q, field), two, values)
    swept = gf.sweep(two, app, chunk_size=2, progress=False)
    assert list(np.asarray(swept.status)) == [0, 1]
    np.testing.assert_allclose(float(swept.dx_steady[0]), float(batch.dx_steady[0]), rtol=1e-12)
