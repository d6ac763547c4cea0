"""Posterior sampling (fitting.sample_posterior) on data from the independent scipy reference.

Data: tests/reference.py (no granfric code) at parameters away from the paper's: two
slip-velocity curves, σ = 1 % of the range stated, no noise added (the expected data).
Checks: the 95 % HDIs hold the true values and the posterior standard deviations agree with
the Gauss–Newton errors where those are valid (α, b, F1: well determined, near-linear);
F0, which drops out of the slip dynamics, has its prior as posterior. The run is short (2
chains x 100 draws), so tolerances are set by its Monte-Carlo error (stated at each check).
"""

from __future__ import annotations

import math
import warnings

import arviz as az
import numpy as np
import pytest
import reference as ref
from helpers import assert_failed_diagnostics_are_warned, first_state_errors

import fitting
from fitting._posterior import PosteriorWarning, Prior, parse_prior

# Its module-scoped fixtures are costly: every test of the module runs on one xdist worker
# (--dist loadgroup), so they are computed once, not once per worker.
pytestmark = pytest.mark.xdist_group("test_posterior")

TRUE = dict(alpha=90.0, b=0.6, F0=0.35, F1=0.30, n=2.0)
M, G, K = 0.0109, 9.81, 134.7
FREE = ("alpha", "b", "F0", "F1")
SHORT = dict(chains=2, samples=100, warmup=100, seed=0)


def _write(path, curves):
    path.mkdir()
    lines = ['title = "posterior test data"', 'reference = "tests/reference.py"']
    for name, kind, x, y, extra in curves:
        np.savetxt(path / name, np.column_stack([x, y]), delimiter=",", fmt="%.12g")
        lines += ["", "[[curves]]", f'file = "{name}"', f'kind = "{kind}"']
        lines += [f"{key} = {float(value)!r}" for key, value in extra.items()]
        lines += ['x_unit = "m/s"' if kind.endswith("_vs_V") else 'x_unit = "s"']
        lines += [f'y_unit = "{dict(period_vs_V="s", amplitude_vs_V="m").get(kind, "m/s")}"']
    (path / "dataset.toml").write_text("\n".join(lines) + "\n")
    return fitting.load_dataset(path)


def _slip_curves():
    """Two slip-velocity curves, 40 points each, σ = 1 % of the range stated, no noise
    added: the expected data, so the posterior must be centred on the truth (a noise draw
    would move it by ~1σ and make "the 95 % interval holds the truth" a coin flip)."""
    out = []
    for V in (5e-5, 3e-4):
        t_onset = (TRUE["F0"] + TRUE["F1"]) * M * G / (K * V)
        cyc = ref.reference_cycle(**TRUE, k=K, M=M, V=V)
        tau = np.linspace(0.0, 1.1 * cyc["slip_duration"], 40)
        v = ref.reference_trajectory(**TRUE, k=K, M=M, V=V, t=t_onset + tau)["v"]
        sigma = 0.01 * np.ptp(v)
        out.append((f"slip_{V:g}.csv", "slip_velocity", tau, v, dict(k=K, M=M, V=V, sigma=sigma)))
    return out


@pytest.fixture(scope="module")
def kinematics(tmp_path_factory):
    """One short run shared by the tests below (compiling and sampling is the cost)."""
    ds = _write(tmp_path_factory.mktemp("post") / "kin", _slip_curves())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PosteriorWarning)
        post = fitting.sample_posterior(ds, FREE, **SHORT)
    return post, [str(w.message) for w in caught if w.category is PosteriorWarning]


def test_hdi_holds_truth_and_matches_gauss_newton(kinematics):
    post, _ = kinematics
    s, fit = post.summary, post.fit
    assert not s["noise_scale_sampled"]  # σ stated, l2: s = 1, as Gauss–Newton's s² = 1
    for name in ("alpha", "b", "F1"):  # where the Gauss–Newton errors are valid
        lo, hi = s["hdi_95"][name]
        assert lo < TRUE[name] < hi, (name, lo, hi, TRUE[name])
        gn = fit.stderr[name]
        assert fit.identifiable[name] and gn is not None
        # The Monte-Carlo error of this run's sd, from the chains (ArviZ's mcse of the sd:
        # 6-11 % of it in 200 draws, more than 1/sqrt(2 ess_bulk) because the sd rests on
        # the tails); allowed 4 of them, as for F0 below, plus 5 % for the model's
        # curvature, which Gauss-Newton ignores (ratios measured with seeds 0-3: 0.99-1.29,
        # mean 1.08). The prior (log-sd 1.1) is ~50x wider than the data's and moves the
        # width < 0.1 %. The run must be long enough for the check to mean something.
        mcse_sd = float(az.mcse(post.idata, var_names=[name], method="sd")[name])
        assert mcse_sd < 0.15 * gn, (name, mcse_sd, gn)
        assert abs(s["sd"][name] - gn) < 4 * mcse_sd + 0.05 * gn, (name, s["sd"][name], gn)
        # Mean within 0.3 Gauss–Newton errors of the truth (the least-squares fit of the
        # noise-free reference data recovers it to 1e-10 relative; MC error of a mean:
        # sd/sqrt(ess) ~ 0.07 sd; the rest is the curvature of the model).
        assert abs(s["mean"][name] - TRUE[name]) < 0.3 * gn, name


@pytest.mark.parametrize("loss", ["l2", "student-t"])
def test_the_chains_first_state_is_the_sampler_s_density_and_gradient(tmp_path, loss):
    """The chains' first state is assembled from the fit's compiled residuals and
    Jacobian (so the sampler's density is compiled once, in the NUTS chunk): at the centre
    and at whitened points 0.5 and 1 away it is the sampler's own log density and gradient
    (jax.value_and_grad of the traced density), with σ known (l2) and with the noise scale
    sampled (student-t), nuisance offsets included (measured: the same log density to the
    last bit, the gradient within 1.4e-11 of its largest component)."""

    from fitting._posterior import _build_target, _resolve_priors

    problem = fitting.FitProblem(_write(tmp_path / "kin", _slip_curves()), FREE)
    sample_noise = loss != "l2"
    prior = _resolve_priors(FREE, None, sample_noise)
    target = _build_target(problem, problem.theta0, loss, prior, sample_noise)
    assert target.D == len(problem.theta0) + sample_noise
    worst_value, worst_grad = first_state_errors(target)
    assert worst_value < 1e-14 and worst_grad < 1e-10, (worst_value, worst_grad)


def test_diagnostics_are_reported_and_warned(kinematics):
    post, caught = kinematics
    s = post.summary
    assert s["draws"] == SHORT["chains"] * SHORT["samples"]
    assert set(s) >= {"mean", "sd", "hdi_95", "prior_95", "rhat", "ess_bulk", "divergences"}
    assert post.warnings == caught  # every failed diagnostic was emitted, none hidden
    assert_failed_diagnostics_are_warned(s, caught, FREE, SHORT["chains"])
    assert post.idata.posterior["alpha"].shape == (SHORT["chains"], SHORT["samples"])
    assert s["timings"]["leapfrog_per_draw"] >= 1


def test_kinematics_only_F0_posterior_is_its_prior(kinematics):
    post, _ = kinematics
    s = post.summary
    assert not post.fit.identifiable["F0"]  # Gauss–Newton can only say "not identifiable"
    chains = np.log(np.asarray(post.idata.posterior["F0"]))  # (chain, draw)
    mu, sd = math.log(0.44), math.log(3.0)  # the default prior: lognormal(0.44, 3)
    # The Monte-Carlo errors of this run's mean and sd of log F0, from the chains (ArviZ's
    # mcse of each: the sd's rests on the tails, whose effective draws are fewer than the
    # bulk's, so sd/sqrt(2 ess_bulk) would understate it); allowed 4 of them.
    mcse_mean = float(az.mcse(chains, method="mean"))
    mcse_sd = float(az.mcse(chains, method="sd"))
    assert mcse_sd < 0.15 * sd, (mcse_sd, sd)  # long enough for the check to mean something
    assert abs(chains.mean() - mu) < 4 * mcse_mean, (chains.mean(), mu, mcse_mean)
    assert abs(chains.std() - sd) < 4 * mcse_sd, (chains.std(), sd, mcse_sd)
    assert s["prior_95"]["F0"] == pytest.approx([0.44 / 3**1.959964, 0.44 * 3**1.959964])
    for name in ("alpha", "b", "F1"):
        # tight: the data fix log p to a few per cent, against the prior's 1.1
        assert np.log(np.asarray(post.idata.posterior[name])).std() < 0.05, name


@pytest.mark.parametrize(
    "text, kind, a, b",
    [
        ("lognormal(150, 3)", "lognormal", 150, 3),
        (" loguniform( 1e-2 ,2 ) ", "loguniform", 0.01, 2),
    ],
)
def test_parse_prior(text, kind, a, b):
    assert parse_prior(text) == Prior(kind, a, b)


@pytest.mark.parametrize(
    "text, match",
    [
        ("__import__('os').system('ls')", "expected kind"),
        ("__import__('os')", "two numbers"),
        ("lognormal(150)", "two numbers"),
        ("lognormal(1, x)", "must be numbers"),
        ("cauchy(1, 2)", "unknown prior"),
        ("lognormal(150, 0.5)", "factor > 1"),
        ("uniform(3, 1)", "lo < hi"),
    ],
)
def test_parse_prior_rejects(text, match):
    with pytest.raises(ValueError, match=match):
        parse_prior(text)


@pytest.mark.parametrize(
    "prior", [Prior("lognormal", 2.0, 3.0), Prior("uniform", 0.5, 4.0), Prior("normal", 1.0, 2.0)]
)
def test_prior_interval_matches_its_draws(prior):
    draws = prior.sample(np.random.default_rng(0), 200_000)
    lo, hi = prior.interval(0.95)
    # binomial sd of a 2.5 % tail fraction from 2e5 draws: 3.5e-4
    assert abs(np.mean(draws < lo) - 0.025) < 2e-3
    assert abs(np.mean(draws > hi) - 0.025) < 2e-3


def test_prior_logpdf_is_the_density_of_log_p():
    """exp(logpdf(θ)), normalised on a grid, against the histogram of log(draws)."""
    import jax.numpy as jnp

    for prior in (Prior("lognormal", 2.0, 3.0), Prior("normal", 1.0, 2.0)):
        theta = np.linspace(-6, 4, 2001)
        dens = np.exp(np.asarray(prior.logpdf(jnp.asarray(theta))))
        dens /= np.trapezoid(dens, theta)
        logs = np.log(prior.sample(np.random.default_rng(1), 400_000))
        hist, edges = np.histogram(logs, bins=50, range=(-3, 3), density=True)
        mid = 0.5 * (edges[1:] + edges[:-1])
        frac = np.mean((logs > -3) & (logs < 3))
        assert np.allclose(hist * frac, np.interp(mid, theta, dens), atol=0.02)


@pytest.mark.parametrize(
    "flags, match",
    [
        (["--posterior", "--prior", "alpha=eval(1,2)"], "unknown prior"),
        (["--posterior", "--prior", "alpha"], "expected name=dist"),
        (["--posterior", "--prior", "gamma=lognormal(1,3)"], "not sampled"),
        (["--posterior", "--chains", "0"], "--chains"),
        (["--posterior", "--max-doublings", "0"], "--max-doublings"),
        (["--posterior", "--max-doublings", "16"], "--max-doublings"),
        (["--posterior", "--samples", "2"], "--samples"),
        (["--loss", "student-t"], "needs --posterior"),
    ],
)
def test_cli_bad_posterior_flags_exit_2(tmp_path, flags, match, capsys):
    from fitting.cli import main

    _write(tmp_path / "d", _slip_curves())
    assert main(["fit", str(tmp_path / "d"), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err and match in err, err


def test_samples_in_slips_counts_the_reference_slips():
    """Against the reference trajectory: a sample is inside a slip where the plate moves."""
    from fitting._posterior import samples_in_slips

    cyc = ref.reference_cycle(**TRUE, k=K, M=M, V=3e-4)
    t_onset = (TRUE["F0"] + TRUE["F1"]) * M * G / (K * 3e-4)
    T, ts = cyc["period"], cyc["slip_duration"]
    for step in (0.13 * ts, 0.9 * T / 7, 2.7 * ts):  # finer than a slip, coarser, between
        t = t_onset + 0.0123 * ts + step * np.arange(int(3 * T / step))
        moving = ref.reference_trajectory(**TRUE, k=K, M=M, V=3e-4, t=t)["v"] > 0
        assert samples_in_slips(t, t_onset, T, ts) == np.count_nonzero(moving), step


@pytest.mark.parametrize("loss", ["l2", "student-t"])
def test_log_likelihood_is_the_stated_density(loss):
    """Differences of log L between noise scales and residual vectors equal those of
    scipy's normal and Student-t (ν = 4) log densities of the residuals at scale s."""
    import jax.numpy as jnp
    from scipy import stats

    from fitting._posterior import STUDENT_NU, _log_likelihood

    rng = np.random.default_rng(3)
    dist = stats.norm if loss == "l2" else stats.t(STUDENT_NU)
    cases = [(rng.standard_normal(30) * a, s) for a, s in ((1.0, 1.0), (3.0, 0.7), (0.2, 2.5))]
    ours = [float(_log_likelihood(jnp.asarray(r), jnp.log(s), loss)) for r, s in cases]
    theirs = [float(np.sum(dist.logpdf(r / s)) - r.size * np.log(s)) for r, s in cases]
    assert np.allclose(np.diff(ours), np.diff(theirs), rtol=1e-12, atol=1e-9)


def test_cli_posterior_student_t_writes_draws_plots_and_warnings(tmp_path, capsys):
    """End to end: `granfric fit --posterior --loss student-t --json --out` on the
    fixture's two curves (so the fit's model is the program the fixture compiled, loaded
    from the session's compilation cache); a run this short must warn (too few effective
    draws) on stderr, not hide it. Trees of depth 4 at most: in a warmup this short, most
    of the time would go to trees of depth 8 (docs/fitting.md, "Tree depth")."""
    import json

    import arviz

    from fitting.cli import main

    _write(tmp_path / "d", _slip_curves())
    out = tmp_path / "out"
    argv = ["fit", str(tmp_path / "d"), "--posterior", "--loss", "student-t", "--json"]
    argv += ["--quiet", "--chains", "2", "--samples", "20", "--warmup", "20", "--out", str(out)]
    argv += ["--max-doublings", "4"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    post = json.loads(captured.out)["posterior"]
    assert post["draws"] == 40 and post["settings"]["loss"] == "student-t"
    assert post["settings"]["max_doublings"] == 4
    assert post["timings"]["leapfrog_per_draw"] <= 15  # 2**4 - 1
    assert post["noise_scale_sampled"]  # not l2: s is sampled
    for key in ("mean", "sd", "hdi_95", "prior_95", "rhat", "ess_bulk"):
        assert set(post[key]) == {*FREE, "noise_scale"}, key
    assert "granfric fit: warning: only" in captured.err  # ess far below 100 per chain
    assert "warmup of 20 steps is shorter than the 150" in captured.err
    idata = arviz.from_netcdf(out / "posterior.nc")
    assert idata.posterior["alpha"].shape == (2, 20)
    for name in ("posterior_corner.png", "posterior_trace.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "posterior.json").read_text())["draws"] == 40
