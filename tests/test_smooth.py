"""Smoothed ODE: convergence to the exact solver, bounded creep while stuck."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_close_pairs, compilations
from reference import reference_trajectory

import granfric as gf

P = gf.FrictionParams.paper()
# About 10x the worst differences measured (on the scales v_max and F_max): v 1.1e-7,
# F 2.1e-8 against the reference, F 2.3e-8 against the law (the smoothed τ starts at the
# smoothed onset).
SLIP_ATOL = {"v vs reference": 1e-6, "F vs reference": 2e-7, "F vs friction law": 2e-7}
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
    # 2-3e-5 measured at the default smoothing scale (docs/smoothing.md).
    assert creep <= 3e-4 * slip_distance, (creep, slip_distance)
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
    assert errors[2] < 1e-3, errors  # 1.1e-4 measured (docs/smoothing.md)


def test_smooth_slip_matches_the_reference_and_the_friction_law():
    """Along a smoothed slip, away from the switching layers: the velocity and friction
    force agree with the independent reference's trajectory, and the force is the friction
    law M g [F0 + F1 exp(−(α τ)^n)] + b v evaluated on the smoothed velocity (τ from the
    reference's slip onset; the smoothed onset lags it by the switching layer, ~µs)."""
    app = CASES["fig2"]
    p = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
    onset = float(gf.first_slip_onset(P, app))
    slip = float(gf.stick_slip_cycle(P, app).slip_duration)
    tau = np.linspace(0.02, 0.98, 201) * slip
    ts = onset + tau
    tr = gf.simulate_smooth(P, app, jnp.asarray(ts))
    want = reference_trajectory(**p, k=float(app.k), M=float(app.M), V=float(app.V), t=ts)
    Mg = float(app.M) * 9.81
    v = np.asarray(tr.v)
    law = Mg * (p["F0"] + p["F1"] * np.exp(-((p["alpha"] * tau) ** p["n"]))) + p["b"] * v
    v_scale, F_scale = float(np.max(want["v"])), (p["F0"] + p["F1"]) * Mg
    assert_close_pairs(
        {
            "v vs reference": (v, want["v"]),
            "F vs reference": (tr.F, want["F"]),
            "F vs friction law": (tr.F, law),
        },
        rtol=0.0,
        atol={
            "v vs reference": SLIP_ATOL["v vs reference"] * v_scale,
            "F vs reference": SLIP_ATOL["F vs reference"] * F_scale,
            "F vs friction law": SLIP_ATOL["F vs friction law"] * F_scale,
        },
    )


def test_steady_sliding_is_recognised():
    c = gf.smooth_cycle(P, gf.Apparatus.paper_fig5(12.4e-3))
    assert c.regime == "steady-sliding"
    assert np.isnan(float(c.period))


@pytest.mark.parametrize(
    "field, value",
    [("smoothing", 0.0), ("smoothing", -1e-3), ("smoothing", float("nan")), ("relaxation", 0.0)],
)
def test_invalid_smoothing_scale_is_an_error_naming_it(field, value):
    app = CASES["fig2"]
    with pytest.raises(ValueError, match=rf"{field} = {value!r} is invalid: expected a finite"):
        gf.smooth_cycle(P, app, **{field: value})
    with pytest.raises(ValueError, match=rf"{field} = {value!r} is invalid"):
        gf.simulate_smooth(P, app, jnp.linspace(0.0, 1.0, 3), **{field: value})


def test_every_smoothing_scale_and_tolerance_shares_one_compiled_solver():
    """ε and the tolerances are traced, not static: a convergence study or a fit at another
    ε compiles nothing."""
    app = CASES["fig2"]
    periods = [float(gf.smooth_cycle(P, app, smoothing=1e-2, t_end=9.0).period)]
    for kwargs in (dict(smoothing=2e-3), dict(smoothing=5e-4), dict(rtol=1e-7, atol=1e-9)):
        names, c = compilations(lambda kw=kwargs: gf.smooth_cycle(P, app, t_end=9.0, **kw))
        assert "jit(_smooth_cycle)" not in names, (kwargs, names)
        periods.append(float(c.period))
    assert len(set(periods)) == 4  # each setting does reach the solver
