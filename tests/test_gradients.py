"""Autodiff gradients of period and amplitude against central finite differences (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import granfric as gf

NAMES = ("alpha", "b", "F0", "F1", "n", "k", "M", "V")
THETA0 = np.array([146.99, 0.392, 0.44, 0.22, 2.0, 134.7, 0.0109, 113.33e-6])


def _model(theta):
    alpha, b, F0, F1, n, k, M, V = theta
    return gf.FrictionParams(alpha=alpha, b=b, F0=F0, F1=F1, n=n), gf.Apparatus(k=k, M=M, V=V)


def exact_observables(theta, rtol=1e-8, atol=1e-10):
    c = gf.stick_slip_cycle(*_model(theta), rtol=rtol, atol=atol)
    return jnp.stack([c.period, c.amplitude])


def smooth_observables(theta, smoothing):
    c = gf.smooth_cycle(*_model(theta), smoothing=smoothing, rtol=1e-10, atol=1e-12, t_end=9.0)
    return jnp.stack([c.period, c.amplitude])


@pytest.fixture(scope="module")
def finite_differences():
    """Central differences of the exact solver at tight tolerance, step 1e-5 relative."""
    f = jax.jit(lambda th: exact_observables(th, rtol=1e-12, atol=1e-14))
    cols = []
    for i in range(len(THETA0)):
        h = 1e-5 * THETA0[i]
        up, down = THETA0.copy(), THETA0.copy()
        up[i] += h
        down[i] -= h
        cols.append((np.asarray(f(jnp.asarray(up))) - np.asarray(f(jnp.asarray(down)))) / (2 * h))
    return np.stack(cols, axis=1)  # (2 observables, 6 parameters)


def _relative_errors(jac, reference):
    # F0 cancels from the slip dynamics (k δx = F_max at onset), so period and amplitude do
    # not depend on it; zero derivatives are compared on the scale observable/parameter.
    values = np.asarray(exact_observables(jnp.asarray(THETA0)))[:, None]
    scale = np.maximum(np.abs(reference), 1e-6 * np.abs(values) / THETA0[None, :])
    return np.abs(jac - reference) / scale


def test_exact_gradients_match_finite_differences(finite_differences):
    jac = np.asarray(jax.jacrev(exact_observables)(jnp.asarray(THETA0)))
    err = _relative_errors(jac, finite_differences)
    failures = {
        f"d{obs}/d{name}": float(err[i, j])
        for i, obs in enumerate(("period", "amplitude"))
        for j, name in enumerate(NAMES)
        if not err[i, j] <= 1e-3
    }
    assert not failures, failures
    f0 = NAMES.index("F0")
    others = [j for j in range(len(NAMES)) if j != f0]
    assert np.all(np.abs(finite_differences[:, others]) > 0)  # these parameters matter
    # ... and F0 does not: relative sensitivity below 1e-8.
    values = np.asarray(exact_observables(jnp.asarray(THETA0)))
    assert np.all(np.abs(jac[:, f0]) * THETA0[f0] / values < 1e-8)


def test_exact_forward_mode_agrees_with_reverse_mode():
    import diffrax

    def fwd(theta):
        c = gf.stick_slip_cycle(*_model(theta), adjoint=diffrax.ForwardMode())
        return jnp.stack([c.period, c.amplitude])

    jf = np.asarray(jax.jacfwd(fwd)(jnp.asarray(THETA0)))
    jr = np.asarray(jax.jacrev(exact_observables)(jnp.asarray(THETA0)))
    np.testing.assert_allclose(jf, jr, rtol=1e-4, atol=1e-12 * np.max(np.abs(jr)))


def test_smooth_gradients_within_one_percent_and_converge(finite_differences):
    """For alpha, b, F1, k, M, V. (The exact period does not depend on F0, while the
    smoothing widths do, so the smoothed dT/dF0 is a spurious O(ε) number: 2e-5 relative
    sensitivity at the default scale.)"""
    checked = [NAMES.index(name) for name in ("alpha", "b", "F1", "k", "M", "V")]
    worst = {}
    for smoothing in (1e-2, 1e-4):
        jac = np.asarray(
            jax.jacrev(lambda th: smooth_observables(th, smoothing))(jnp.asarray(THETA0))
        )
        err = _relative_errors(jac, finite_differences)[:, checked]
        worst[smoothing] = float(np.max(err))
    assert worst[1e-4] <= 1e-2, worst
    assert worst[1e-4] < worst[1e-2], worst
