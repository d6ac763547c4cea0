"""Posterior of the random-threshold model given recorded slips (fitting.sample_event_posterior).

Truths it did not produce: a scipy integration of the sliding plate (below, no granfric
code) for the sliding continuation the likelihood uses, and recordings from the
independent scipy generator tests/recordings.py for the posterior itself.
"""

from __future__ import annotations

import json
import math
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_failed_diagnostics_are_warned, first_state_errors
from recordings import synthetic_recording
from scipy.integrate import solve_ivp

import fitting
import fitting._event_posterior as fitting_event_posterior
import granfric as gf
from granfric._exact import SolverOptions
from granfric._random_threshold import _threshold_slip_force

# Its module-scoped fixtures are costly: every test of the module runs on one xdist worker
# (--dist loadgroup), so they are computed once, not once per worker.
pytestmark = pytest.mark.xdist_group("test_event_posterior")

G = 9.81
# A rig and law whose slip from a small threshold does not re-stick (found on the Colas
# k168_V1100 fit: α = 34 1/s, b = 1.18 kg/s, F0 = 0.264).
RIG = dict(k=168.0, M=0.0307, V=1.1e-3)
LAW = dict(alpha=34.0, b=1.18, F0=0.264)


def _slide(F1_i, tau):
    """Scipy: force (M g) and velocity (units of V) of the plate sliding from rest at
    F0 + F1_i, never re-sticking, at times tau (s) since the onset."""
    k, M, V = RIG["k"], RIG["M"], RIG["V"]
    alpha, b = LAW["alpha"], LAW["b"]

    def rhs(t, y):  # y = (F/(M g), plate velocity in m/s)
        F, v = y
        theta = -math.expm1(-((alpha * t) ** 2))
        friction = LAW["F0"] + F1_i * (1.0 - theta)
        return [k * (V - v) / (M * G), G * (F - friction) - b * v / M]

    sol = solve_ivp(
        rhs,
        (0.0, tau[-1]),
        [LAW["F0"] + F1_i, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=tau,
        dense_output=True,
    )
    return sol.y[0], sol.y[1] / V


# Compiled once per length of tau: called eagerly, the slip's scan over its segments is a
# new program at every call (about 2 s of compilation each), and the bisection below calls
# it some fifty times.
@eqx.filter_jit
def _slide_jit(p, a, F_onset, tau):
    return _threshold_slip_force(p, a, F_onset, tau, SolverOptions(), slide_on=True)


def _granfric_slide(F1_i, tau):
    p = gf.FrictionParams(alpha=LAW["alpha"], b=LAW["b"], F0=LAW["F0"], F1=1.0)
    a = gf.Apparatus(k=RIG["k"], M=RIG["M"], V=RIG["V"], g=G)
    F, T, status, v_min = _slide_jit(p, a, jnp.asarray(LAW["F0"] + F1_i), jnp.asarray(tau))
    return np.asarray(F), float(T), int(status), float(v_min)


def test_sliding_continuation_follows_scipy():
    tau = np.linspace(0.0, 0.06, 121)
    F, T, status, v_min = _granfric_slide(0.039, tau)
    assert status != 0 and math.isnan(T)  # it does not re-stick: undetermined, no duration
    F_ref, v_ref = _slide(0.039, tau)
    assert np.max(np.abs(F - F_ref)) < 1e-8
    after = np.arange(tau.size) >= np.argmax(v_ref)
    assert v_min > 0.0
    assert abs(v_min - v_ref[after].min()) < 1e-6


def test_across_the_restick_boundary_the_force_departs_only_after_the_touch():
    """Either side of the threshold F1_c below which the slip stops re-sticking: the same
    force up to the re-stick, where ẋ touches zero; after it the stuck plate ramps while
    the sliding one creeps on, a difference that grows from zero (measured: 4e-14 M g at
    the re-stick, 3.7e-4 at 10 % of the slip duration later, 4.6e-3 at 25 %, the fit
    window's margin). The re-stick residual's velocity is 0 on the stuck side and tends
    to 0 on the sliding side (2e-4 V at 1e-5 M g below F1_c, 2e-2 V at 1e-3)."""
    tau = np.linspace(0.0, 0.5, 1001)  # long enough to hold the boundary slip's re-stick
    lo, hi = 0.039, 0.08  # no re-stick / re-stick
    assert _granfric_slide(lo, tau)[2] != 0 and _granfric_slide(hi, tau)[2] == 0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _granfric_slide(mid, tau)[2] == 0 else (mid, hi)
    T = _granfric_slide(hi, tau)[1]
    assert hi - lo < 1e-12 and T < tau[-1]
    for margin, low, high in ((0.0, 0.0, 1e-12), (0.1, 1.2e-4, 1.1e-3), (0.25, 1.5e-3, 1.4e-2)):
        t = np.linspace(0.0, T * (1.0 + margin), 801)
        F_slide, _, s_slide, _ = _granfric_slide(lo, t)
        F_stick, _, s_stick, v_stick = _granfric_slide(hi, t)
        assert s_slide != 0 and s_stick == 0
        diff = np.max(np.abs(F_slide - F_stick))
        assert low <= diff < high, (margin, diff)
        if margin > 0:
            assert v_stick == 0.0
    t = np.linspace(0.0, 1.25 * T, 801)
    v = [_granfric_slide(lo - eps, t)[3] for eps in (1e-3, 1e-5)]
    assert 2e-3 < v[0] < 2e-1 and 2e-5 < v[1] < 2e-3


# ---------------------------------------------------------------------- the posterior
SYN_RIG = dict(k=168.0, M=0.0307, V=1e-4)
TRUE = dict(alpha=98.0, b=0.73, F0=0.30, F1=0.12, F1_sd=0.02)


@pytest.fixture(scope="module")
def synthetic():
    rec = synthetic_recording(**SYN_RIG, **TRUE, n_events=8, noise=1e-3, seed=3)
    recs = [dict(t=rec["t"], F=rec["F"], **SYN_RIG)]
    evs = [rec["events"]]
    problem = fitting.EventProblem(recs, evs)
    fit = fitting.fit_events(recs, evs, problem=problem)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        post = fitting.sample_event_posterior(
            recs, evs, problem=problem, fit_result=fit, chains=2, warmup=150, samples=150
        )
    return rec, fit, post, [str(w.message) for w in caught]


def test_intervals_hold_the_truth_and_match_gauss_newton(synthetic):
    rec, fit, post, messages = synthetic
    s = post.summary
    assert fit.converged and s["divergences"] == 0, messages
    for name in ("alpha", "b", "F0", "F1", "F1_sd"):
        lo, hi = s["hdi_95"][name]
        assert lo < TRUE[name] < hi, (name, lo, hi)
        # R-hat of two chains of 150 draws varies with the chains drawn, i.e. with the seed
        # and with any change of rounding (another CPU, another release): over seeds 0-7 the
        # largest R-hat was 1.011 to 1.035 (chains from the posterior mode, acceptance 0.95;
        # 1.008 to 1.056 from the least-squares optimum at 0.8), with no divergent draw and
        # every interval holding the truth in every run. What holds in every run: chains
        # that broadly agree, and a value above 1.01 said in a warning (below).
        assert s["rhat"][name] < 1.1, (name, s["rhat"][name])
    assert_failed_diagnostics_are_warned(s, messages, ("alpha", "b", "F0", "F1", "F1_sd"), 2)
    for name in ("alpha", "b", "F0"):
        ratio = s["sd"][name] / fit.stderr[name]
        assert 0.6 < ratio < 1.6, (name, ratio)
    # Gaussian noise, weighted by its own estimate: the noise scale is about 1
    assert 0.8 < s["mean"]["noise_scale"] < 1.25
    F1_i = np.asarray(post.idata.posterior["F1_i"]).reshape(-1, 8).mean(0)
    assert np.max(np.abs(F1_i - np.asarray(rec["F1"]))) < 2e-3


def test_the_sampler_s_coarser_solves_move_the_likelihood_by_a_fraction_of_the_noise(synthetic):
    """The likelihood's slip solves run at SAMPLER_RTOL/ATOL, the least-squares fit's at
    granfric's defaults: the weighted residuals (units of the noise) differ by about a
    millionth of the noise and their Jacobian by a few 1e-7 of its size (measured: 1.9e-6
    and 3.4e-7, at the optimum and at 3 points 0.05 away in every coordinate)."""
    from fitting._event_posterior import SAMPLER_ATOL, SAMPLER_RTOL, _likelihood_blocks

    rec, fit, post, _ = synthetic
    assert post.summary["settings"]["rtol"] == SAMPLER_RTOL == 1e-8
    problem = fitting.EventProblem([dict(t=rec["t"], F=rec["F"], **SYN_RIG)], [rec["events"]])
    # the residual blocks the sampler's log density is built on, at each pair of tolerances
    coarse_blocks, fine_blocks = (
        _likelihood_blocks(problem, rtol, atol)
        for rtol, atol in ((SAMPLER_RTOL, SAMPLER_ATOL), (1e-10, 1e-12))
    )

    rng = np.random.default_rng(0)
    for step in (0.0, 0.05, 0.05, 0.05):
        theta = jnp.asarray(fit.theta + step * rng.standard_normal(fit.theta.size))
        coarse = [np.asarray(x) for x in coarse_blocks(theta)]
        fine = [np.asarray(x) for x in fine_blocks(theta)]
        assert coarse[3].all() and fine[3].all()
        dr = np.abs(coarse[0] - fine[0])[:, :-1][problem.mask]
        assert 0.0 < dr.max() < 1e-5, dr.max()
        for J_coarse, J_fine in zip(coarse[1:3], fine[1:3], strict=True):
            assert np.abs(J_coarse - J_fine).max() < 3e-6 * np.abs(J_fine).max()


def test_the_likelihood_of_several_recordings_runs_equals_one_vmapped_run(synthetic):
    """The sampler's likelihood solves the slips in the posterior's runs (on CPU one vmapped
    run per recording, its windows cut to the recording's longest; the least-squares fit
    keeps one run): the fixture's recording
    given as two recordings of 4 slips, its windows padded 32 samples past the longest (so
    both runs are cut), its blocks (residuals with the re-stick row after the padding, both
    Jacobian blocks, flags) equal those of one vmapped run of all 8 slips up to rounding,
    at the start and at two points 0.05 away in every coordinate (measured, relative to
    each block's largest value: r 4.6e-14, J_shared 1.3e-13, J_event 6.3e-13; the batches'
    rounding differs)."""
    from fitting._event_posterior import _likelihood_blocks

    rec = synthetic[0]
    one = dict(t=rec["t"], F=rec["F"], **SYN_RIG)
    longest = fitting.EventProblem([one], [rec["events"]]).K
    problem = fitting.EventProblem(
        [one, one], [rec["events"][:4], rec["events"][4:]], pad_to=longest + 32
    )
    assert len(problem._groups) == 2 and all(w < problem.K for *_, w in problem._groups)
    runs = _likelihood_blocks(problem)  # the sampler's tolerances, its runs
    problem._groups = None  # one run of every slip at full width, as on other backends
    one_run = _likelihood_blocks(problem)
    rng = np.random.default_rng(1)
    worst = np.zeros(3)
    for step in (0.0, 0.05, 0.05):
        theta = jnp.asarray(problem.theta0 + step * rng.standard_normal(problem.theta0.size))
        a = [np.asarray(x) for x in runs(theta)]
        b = [np.asarray(x) for x in one_run(theta)]
        np.testing.assert_array_equal(a[3], b[3])
        assert a[3].all()
        for i in range(3):
            worst[i] = max(worst[i], np.abs(a[i] - b[i]).max() / np.abs(b[i]).max())
    assert np.all(worst <= [4e-13, 1e-12, 5e-12]), worst


def test_summary_has_the_documented_keys(synthetic):
    _, _, post, _ = synthetic
    s = post.summary
    for key in ("mean", "sd", "hdi_95", "prior_95", "rhat", "ess_bulk", "draws", "divergences"):
        assert key in s
    assert set(s["mean"]) == {"alpha", "b", "F0", "F1", "F1_sd", "noise_scale"}
    assert s["draws"] == 300 and s["n_events"] == 8
    json.dumps(s)  # plain JSON
    assert post.idata.posterior["t_onset"].shape == (2, 150, 8)


def test_unknown_prior_and_bad_settings_are_refused(synthetic):
    rec, fit, _, _ = synthetic
    recs = [dict(t=rec["t"], F=rec["F"], **SYN_RIG)]
    with pytest.raises(ValueError, match="prior given for 'F2'"):
        fitting.sample_event_posterior(recs, [rec["events"]], priors={"F2": "lognormal(1, 2)"})
    with pytest.raises(ValueError, match="chains must be an integer >= 1, got 0"):
        fitting.sample_event_posterior(recs, [rec["events"]], chains=0)
    for bad in (0, 16, 4.0):
        match = rf"max_doublings must be an integer from 1 to 15, got {bad!r}"
        with pytest.raises(ValueError, match=match):
            fitting.sample_event_posterior(recs, [rec["events"]], max_doublings=bad)
    with pytest.raises(ValueError, match=r"rtol = 0.0 is invalid: expected a finite value > 0"):
        fitting.sample_event_posterior(recs, [rec["events"]], rtol=0.0)
    for bad in (1.0, 0.0, "0.9"):
        match = rf"target_acceptance must be a number in \(0, 1\), got {bad!r}"
        with pytest.raises(ValueError, match=match):
            fitting.sample_event_posterior(recs, [rec["events"]], target_acceptance=bad)


def test_the_chains_start_at_the_posterior_mode(synthetic):
    """With a converged fit of well-measured slips the mode is near the least-squares
    optimum (the priors are weak against 8 slips): found, and uphill of it in posterior
    density, the friction parameters within a small part of a standard error."""
    _, fit, post, _ = synthetic
    start = post.summary["start"]
    assert start["mode_found"] and start["mode_steps"] >= 1
    assert start["log_posterior_gain"] > 0
    assert (
        post.summary["settings"]["target_acceptance"] == fitting_event_posterior.TARGET_ACCEPTANCE
    )
    for name in ("alpha", "b", "F0"):
        assert abs(start["values"][name] - fit.params[name]) < 0.3 * fit.stderr[name], name


def test_the_chains_first_state_is_the_sampler_s_density_and_gradient(synthetic):
    """The chains' first state is assembled from the least-squares fit's compiled
    residuals and Jacobian (so the sampler's density is compiled once, in the NUTS chunk):
    at the centre and at whitened points 0.5 and 1 away it is the sampler's own log density
    and gradient (jax.value_and_grad through the sliding-continuation likelihood), here at
    the fit's tolerances, where the two differ only by rounding (measured: 5.3e-14 of the
    log density, 9.2e-11 of the largest gradient component)."""
    from fitting._event_posterior import _EventTarget, default_event_priors

    rec, fit, _, _ = synthetic
    problem = fitting.EventProblem([dict(t=rec["t"], F=rec["F"], **SYN_RIG)], [rec["events"]])
    options = SolverOptions()
    target = _EventTarget(
        problem,
        fit.theta,
        "huber",
        default_event_priors(problem),
        float(options.rtol),
        float(options.atol),
    )
    worst_value, worst_grad = first_state_errors(target)
    assert worst_value < 5e-13 and worst_grad < 9e-10, (worst_value, worst_grad)


def _curve_problem():
    """−log posterior of y = a exp(−c t) + noise with Gaussian priors on (log a, log c),
    infinite where c > 40 (a model that fails there, as a slip that does not re-stick): its
    value, gradient and Gauss–Newton Hessian, written here from the formula."""
    t = np.linspace(0.0, 1.0, 40)
    y = 2.0 * np.exp(-3.0 * t) + 0.05 * np.sin(37.0 * t)  # a fixed "noise"
    sigma, mu, tau = 0.05, np.array([0.0, 0.0]), np.array([1.0, 2.0])

    def parts(x):
        a, c = np.exp(x)
        model = a * np.exp(-c * t)
        r = (model - y) / sigma
        J = np.stack([model, -c * t * model], axis=1) / sigma
        return r, J

    def f(x):
        if np.exp(x[1]) > 40.0:
            return math.inf
        r, _ = parts(x)
        return 0.5 * r @ r + 0.5 * np.sum(((x - mu) / tau) ** 2)

    def laplace(x):
        value = f(x)
        if not math.isfinite(value):
            return value, None, None
        r, J = parts(x)
        return value, J.T @ r + (x - mu) / tau**2, J.T @ J + np.diag(1.0 / tau**2)

    return f, laplace


@pytest.mark.parametrize("x0", [(0.0, 0.0), (0.0, -3.0)], ids=["near", "overshooting"])
def test_posterior_mode_search_matches_scipy(x0, monkeypatch):
    """The mode search against scipy's BFGS on the same function: to the optimiser's
    precision with a tight tolerance, and within a few MODE_TOLERANCE of the minimum with
    the default one; steps into the region where the model fails are refused."""
    from scipy.optimize import minimize

    f, plain = _curve_problem()
    refused = [0]

    def laplace(x):
        out = plain(x)
        refused[0] += not math.isfinite(out[0])
        return out

    x0 = np.array(x0)
    ref = minimize(
        f, np.zeros(2), jac=lambda x: laplace(x)[1], method="BFGS", options=dict(gtol=1e-10)
    )
    assert np.max(np.abs(laplace(ref.x)[1])) < 1e-6  # converged, whatever its message
    value, grad, H = laplace(x0)
    x, fx, _, _, steps = fitting_event_posterior._posterior_mode(laplace, x0, value, grad, H)
    assert steps >= 1 and math.isfinite(fx)
    assert 0 <= fx - ref.fun < fitting_event_posterior.MODE_TOLERANCE  # measured: 4e-8
    monkeypatch.setattr(fitting_event_posterior, "MODE_TOLERANCE", 1e-12)
    x, fx, grad, _, steps = fitting_event_posterior._posterior_mode(laplace, x0, value, grad, H)
    assert steps >= 1
    # measured: |x - x_scipy| <= 5e-9, f - f_scipy <= 4e-14, |gradient| <= 1.3e-5
    assert np.max(np.abs(x - ref.x)) < 5e-8 and abs(fx - ref.fun) < 5e-13
    assert np.max(np.abs(grad)) < 1e-4
    if x0[1] < -1.0:  # from c = 0.05, the first Gauss–Newton steps overshoot to c > 40
        assert refused[0] > 0


def test_cli_events_posterior_writes_draws_and_warns(tmp_path, capsys):
    """`granfric fit DATASET --events --random-F0 --posterior --json --out` on a catalogued
    recording whose slips have their own levels: the JSON's fit and posterior objects, the
    draws read back by ArviZ, both figures, and a run this short warned about on stderr; a
    prior on an unknown name, and --random-F0 without --events, refused in one line."""
    import arviz

    from fitting.cli import main

    rec = synthetic_recording(**SYN_RIG, **TRUE, F0_sd=0.02, n_events=6, noise=1e-3, seed=5)
    data = tmp_path / "data"
    data.mkdir()
    np.savetxt(
        data / "rec.csv",
        np.column_stack([rec["t"], rec["F"]]),
        delimiter=",",
        header="t_s,F_over_Mg",
        comments="",
    )
    (data / "dataset.toml").write_text(
        'title = "synthetic"\nreference = "tests/recordings.py"\n\n[[curves]]\n'
        'file = "rec.csv"\nkind = "force_series"\nx_unit = "s"\ny_unit = "1"\n'
        f"k = {SYN_RIG['k']}\nM = {SYN_RIG['M']}\nV = {SYN_RIG['V']}\n"
    )
    bad = ["fit", str(data), "--events", "--posterior", "--prior", "F2=lognormal(1, 2)"]
    assert main(bad) == 2
    assert "'F2' is not sampled" in capsys.readouterr().err
    assert main(["fit", str(data), "--random-F0"]) == 2
    assert "--random-F0 needs --events" in capsys.readouterr().err
    out = tmp_path / "out"
    argv = ["fit", str(data), "--events", "--random-F0", "--posterior", "--json", "--quiet"]
    argv += ["--out", str(out)]
    argv += ["--chains", "2", "--samples", "20", "--warmup", "20", "--max-doublings", "4"]
    argv += ["--prior", "F1_sd=lognormal(0.02, 3)"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    post = report["posterior"]
    assert set(report["params"]) == {"alpha", "b"} and report["level"]["F0_sd"] > 0
    assert post["draws"] == 40 and post["priors"]["F1_sd"] == "lognormal(0.02, 3)"
    assert post["settings"]["max_doublings"] == 4
    assert post["timings"]["leapfrog_per_warmup_step"] <= 15  # 2**4 - 1
    assert set(post["hdi_95"]) == {"alpha", "b", "F0", "F0_sd", "F1", "F1_sd", "noise_scale"}
    assert "warmup of 20 steps is shorter than the 150" in captured.err
    idata = arviz.from_netcdf(out / "posterior.nc")
    assert idata.posterior["F1_i"].shape[:2] == idata.posterior["F0_i"].shape[:2] == (2, 20)
    for name in ("posterior_corner.png", "posterior_trace.png", "event_fit.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # every file gets the mode a plain open() gives (the netCDF is staged by mkstemp)
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir()}
    assert len(set(modes.values())) == 1, modes
