"""Autodiff gradients of the cycle observables against central finite differences (float64).

Every observable with a derivative (period, amplitude, v_max, slip duration, dx_min) in every
input (the friction law's α, b, F0, F1, n and the apparatus' k, M, V, g), for both solvers;
and the time derivative of the exact trajectory through a slip onset against its analytic
value.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import granfric as gf

# Its module-scoped fixtures are costly: every test of the module runs on one xdist worker
# (--dist loadgroup), so they are computed once, not once per worker.
pytestmark = pytest.mark.xdist_group("test_gradients")

OBSERVABLES = ("period", "amplitude", "v_max", "slip_duration", "dx_min")
# About 10x the worst error measured (exact: 3.5e-5, d(amplitude)/dV, of a central difference
# with step 1e-5; forward vs reverse mode: 3.5e-5).
EXACT_TOL = 4e-4
FORWARD_TOL = 1e-4
# Smoothed solver at ε = 1e-4 (worst measured: 3.4e-5, d(period)/dk). Its slip duration
# ends where ẋ falls through the smoothing velocity, whose derivative in V and g is 7.7e-2
# off the exact one (2e-1 at ε = 1e-2): a quantity of the switching layer, checked loosely.
SMOOTH_TOL = {name: 3e-4 for name in OBSERVABLES} | {"slip_duration": 0.2}
NAMES = ("alpha", "b", "F0", "F1", "n", "k", "M", "V", "g")
THETA0 = np.array([146.99, 0.392, 0.44, 0.22, 2.0, 134.7, 0.0109, 113.33e-6, 9.81])


def _model(theta):
    alpha, b, F0, F1, n, k, M, V, g = theta
    return gf.FrictionParams(alpha=alpha, b=b, F0=F0, F1=F1, n=n), gf.Apparatus(k=k, M=M, V=V, g=g)


def _stack(c):
    return jnp.stack([getattr(c, name) for name in OBSERVABLES])


def exact_observables(theta, rtol=1e-8, atol=1e-10):
    return _stack(gf.stick_slip_cycle(*_model(theta), rtol=rtol, atol=atol))


def smooth_observables(theta, smoothing):
    c = gf.smooth_cycle(*_model(theta), smoothing=smoothing, rtol=1e-10, atol=1e-12, t_end=9.0)
    return _stack(c)


@pytest.fixture(scope="module")
def values():
    return np.asarray(exact_observables(jnp.asarray(THETA0)))


@pytest.fixture(scope="module")
def finite_differences():
    """Central differences of the exact solver at tight tolerance, step 1e-5 relative (the
    solver's own compiled cycle: its tolerances are arguments, so it is the program the
    fixture above compiled)."""

    def f(th):
        return exact_observables(th, rtol=1e-12, atol=1e-14)

    cols = []
    for i in range(len(THETA0)):
        h = 1e-5 * THETA0[i]
        up, down = THETA0.copy(), THETA0.copy()
        up[i] += h
        down[i] -= h
        cols.append((np.asarray(f(jnp.asarray(up))) - np.asarray(f(jnp.asarray(down)))) / (2 * h))
    return np.stack(cols, axis=1)  # (observables, parameters)


def _relative_errors(jac, reference, values):
    # F0 cancels from the slip dynamics (k δx = F_max at onset), so only dx_min depends on
    # it; zero derivatives are compared on the scale observable/parameter.
    scale = np.maximum(np.abs(reference), 1e-6 * np.abs(values)[:, None] / THETA0[None, :])
    return np.abs(jac - reference) / scale


def _failures(err, tol):
    return {
        f"d{obs}/d{name}": float(err[i, j])
        for i, obs in enumerate(OBSERVABLES)
        for j, name in enumerate(NAMES)
        if not err[i, j] <= tol
    }


def test_exact_gradients_match_finite_differences(finite_differences, values):
    jac = np.asarray(jax.jacrev(exact_observables)(jnp.asarray(THETA0)))
    f0 = NAMES.index("F0")
    dx_min = OBSERVABLES.index("dx_min")
    depends = np.ones_like(jac, dtype=bool)
    depends[:, f0] = False
    depends[dx_min, f0] = True  # dx_min = F_max M g/k minus the slip: F0 enters directly
    # Where the derivative is zero a central difference is rounding noise: checked below.
    err = np.where(depends, _relative_errors(jac, finite_differences, values), 0.0)
    assert not _failures(err, EXACT_TOL), _failures(err, EXACT_TOL)
    assert np.all(np.abs(finite_differences[depends]) > 0)  # these parameters matter
    # ... and F0 does not move the slip: relative sensitivity below 1e-8.
    rel_f0 = np.abs(jac[:, f0]) * THETA0[f0] / np.abs(values)
    assert np.all(rel_f0[np.arange(len(OBSERVABLES)) != dx_min] < 1e-8), rel_f0


def test_exact_forward_mode_agrees_with_reverse_mode():
    import diffrax

    def fwd(theta):
        return _stack(gf.stick_slip_cycle(*_model(theta), adjoint=diffrax.ForwardMode()))

    jf = np.asarray(jax.jacfwd(fwd)(jnp.asarray(THETA0)))
    jr = np.asarray(jax.jacrev(exact_observables)(jnp.asarray(THETA0)))
    np.testing.assert_allclose(jf, jr, rtol=FORWARD_TOL, atol=1e-12 * np.max(np.abs(jr)))


def test_the_spring_stretches_at_V_through_a_slip_onset_even_exactly_on_it():
    """d(δx)/dt of the exact trajectory (forward mode in t) at the 17 floats within 8 ulp of
    the second slip onset, where the plate is still at rest and the spring stretches at V.
    Two of them fall exactly on the onset (phase 0), where the derivative was half of V
    (``jnp.clip``'s derivative is split at a tie), which halved a series fit's Jacobian at
    its first sample: the fit's start puts that sample on an onset (granfric/_exact.py)."""
    import diffrax

    p, a = gf.FrictionParams.paper(), gf.Apparatus.paper_fig2()
    cycle = gf.stick_slip_cycle(p, a)
    d = gf.to_dimensionless(p, a)
    onset = float(d.F_max / d.a * gf.time_scale(a)) + float(cycle.period)
    near = onset + np.arange(-8, 9) * np.spacing(onset)
    # with times through the rest of the slip, so the solver takes steps of its usual size
    ts = np.concatenate([near, onset + np.linspace(0.05, 0.95, 19) * float(cycle.slip_duration)])

    def dx(t):
        return gf.simulate_exact(p, a, t, adjoint=diffrax.ForwardMode()).dx

    _, rate = jax.jvp(dx, (jnp.asarray(ts),), (jnp.ones(ts.size),))
    rate = np.asarray(rate)[: near.size] / float(a.V)
    # measured: within 2.2e-16 of 1 (before, 0.5 at two of them)
    assert np.all(np.abs(rate - 1.0) < 2e-15), rate


def test_smooth_gradients_match_and_converge_as_smoothing_shrinks(finite_differences, values):
    """For every input but F0: the exact slip does not depend on F0, while the smoothing
    widths do, so the smoothed d(slip)/dF0 is a spurious O(ε) number."""
    checked = [j for j, name in enumerate(NAMES) if name != "F0"]
    worst = {}
    for smoothing in (1e-2, 1e-4):
        jac = np.asarray(
            jax.jacrev(lambda th: smooth_observables(th, smoothing))(jnp.asarray(THETA0))
        )
        err = _relative_errors(jac, finite_differences, values)[:, checked]
        worst[smoothing] = dict(zip(OBSERVABLES, np.max(err, axis=1).tolist(), strict=True))
    for name in OBSERVABLES:
        assert worst[1e-4][name] <= SMOOTH_TOL[name], (name, worst)
        assert worst[1e-4][name] < worst[1e-2][name], (name, worst)
