"""Smoothed ODE: convergence to the exact solver, bounded creep while stuck."""

import jax.numpy as jnp
import numpy as np
import pytest

import granfric as gf

P = gf.FrictionParams.paper()
CASES = {
    "fig2": gf.Apparatus.paper_fig2(),
    "k1077_slow": gf.Apparatus.paper_fig5(5.67e-6),
    "k1077_oscillatory": gf.Apparatus.paper_fig5(5.67e-3),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_creep_during_a_stick_is_bounded(case):
    app = CASES[case]
    exact = gf.stick_slip_cycle(P, app)
    T, slip = float(exact.period), float(exact.slip_duration)
    stick = T - slip
    onset = float(gf.first_slip_onset(P, app))
    # The stick of the second cycle, away from the switching layers at either end.
    start = onset + T + slip + 0.01 * stick
    end = onset + 2 * T - 0.01 * stick
    traj = gf.simulate_smooth(P, app, jnp.linspace(start, end, 400))
    x = np.asarray(traj.x)
    creep = np.max(x) - np.min(x)
    slip_distance = float(app.V) * T  # the plate advances V T per cycle, nearly all in the slip
    assert creep <= 1e-3 * slip_distance, (creep, slip_distance)
    # ... and the plate really is stuck there in the exact solution.
    v_exact = np.asarray(gf.simulate_exact(P, app, jnp.linspace(start, end, 50)).v)
    assert np.all(v_exact == 0)


def test_period_and_amplitude_converge_as_smoothing_shrinks():
    app = CASES["fig2"]
    exact = gf.stick_slip_cycle(P, app, rtol=1e-12, atol=1e-14)
    errors = []
    for eps in (3e-2, 3e-3, 3e-4):
        c = gf.smooth_cycle(P, app, smoothing=eps, rtol=1e-10, atol=1e-12, t_end=9.0)
        errors.append(
            max(
                abs(float(c.period) / float(exact.period) - 1),
                abs(float(c.amplitude) / float(exact.amplitude) - 1),
            )
        )
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 2e-3, errors


def test_smooth_trajectory_obeys_its_equation_of_motion():
    """M ẍ = k δx − F holds along a smoothed slip (F is reported consistently).

    The sample spacing cannot resolve the switching layers themselves (a few µs), so the
    check covers the slip between them."""
    app = CASES["fig2"]
    onset = float(gf.first_slip_onset(P, app))
    slip = float(gf.stick_slip_cycle(P, app).slip_duration)
    ts = jnp.linspace(onset + 0.02 * slip, onset + 0.98 * slip, 4001)
    tr = gf.simulate_smooth(P, app, ts, rtol=1e-11, atol=1e-13)
    v, t = np.asarray(tr.v), np.asarray(ts)
    accel = np.gradient(v, t)
    force = float(app.k) * np.asarray(tr.dx) - np.asarray(tr.F)
    inner = slice(5, -5)
    scale = np.max(np.abs(force))
    np.testing.assert_allclose(float(app.M) * accel[inner], force[inner], atol=2e-3 * scale)


def test_steady_sliding_is_recognised():
    c = gf.smooth_cycle(P, gf.Apparatus.paper_fig5(12.4e-3))
    assert c.regime == "steady-sliding"
    assert np.isnan(float(c.period))
