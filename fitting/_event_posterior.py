"""Posterior of the random-threshold model given the slips of recordings (NUTS, blackjax).

The event-conditioned fit (``fitting._event_fit``) holds each recorded slip against the
model slip from rest at that event's own threshold F0 + F1_i. Here the same residuals are
the likelihood, and the thresholds are given the distribution of the random-threshold
model (``granfric.random_threshold_slips``):

    F1_i ~ Normal(F1, F1_sd) truncated to F1_i > 0,

so the posterior is that of the model's five parameters (α, b, F0, F1, F1_sd) given the
recorded slips, each slip's threshold F1_i and onset shift δt_i sampled with them (2 per
event). Likelihood, with r the weighted residuals (model − data)/σ_rec of every sample in
every window and s a noise scale (always sampled: σ_rec is estimated from the recording):

    l2: −½ Σ (r/s)² − N log s;  huber: −Σ ρ_c(r/s) − N log s;  student-t: as in
    ``fitting._posterior``.

The model slip is the event fit's with one change at the boundary where a slip stops
re-sticking (below some threshold, depending on α, b, F0, the slip never stops): the fit
gives such a slip the constant residual ``PENALTY``, a cliff no Hamiltonian trajectory can
cross (every draw near it diverges). Here its force is the sliding plate's over the window
(``_threshold_slip_force(..., slide_on=True)``), equal to the re-sticking slip's up to the
re-stick and departing from it only after (tests/test_event_posterior.py measures how
much), and the recorded fact that the slip stopped enters as one more Gaussian residual
per event: the model slip's smallest velocity after its fastest, over
``RESTICK_VELOCITY_SD`` × V (0 for a slip that has stopped within the window).

Priors (overridable by name): α and b log-normal around the paper's dimensionless values
on the first recording's rig (α √(M/k) = 1.32, b/√(M k) = 0.32), F0 and F1 around the
paper's values, each a factor ``PRIOR_FACTOR`` wide; F1_sd log-normal around
``F1_SD_PRIOR``; the onset shift δt_i = D_i tanh(u_i) uniform on (−D_i, D_i) (the window
margin: a density ∝ sech²(u_i) on u_i); s as ``fitting._posterior.NOISE_PRIOR``.

**Sampled, not profiled.** The per-event nuisances are sampled like the shared parameters:
their posterior is what the thresholds' distribution is inferred from, and each costs two
more forward-mode tangents of that event's own slip only (the Jacobian is block-arrow: an
event's residuals depend on the shared parameters and its own two), so one gradient of
the whole log density is one evaluation of the event fit's residuals and Jacobian blocks.

The slip solves run at ``SAMPLER_RTOL`` and ``SAMPLER_ATOL``, coarser than the fit's.

The chains start at the posterior mode, found from the least-squares optimum of
``fitting.fit_events`` by Levenberg–Marquardt on −log posterior (``_posterior_mode``: the
fit's compiled residuals and Jacobian, nothing compiled anew), and run in the coordinates
whitened by the Laplace covariance there (Gauss–Newton Hessian of the likelihood plus the
priors' Hessian), through the same adaptation and chunked NUTS program as
``fitting.sample_posterior``, the step size adapted to a mean acceptance of
``TARGET_ACCEPTANCE``. Where least squares runs off to an edge the data do not bound (α → ∞,
b → 0 on real slips), the mode is where the priors pull it back, inside the posterior's
bulk (docs/event-fit.md, "Where the chains start").

**Per-event levels** (``random_F0``): each slip also has its own dynamic level F0_i (it
slides against F0_i + F1_i (1 − θ) + b ẋ), F0_i ~ Normal(F0, F0_sd) truncated to
F0_i > 0, sampled like F1_i; F0 and F0_sd are then hyperparameters (priors: F0 as the
shared F0's, F0_sd log-normal around ``F0_SD_PRIOR``). See docs/event-fit.md, "Posterior".
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.stats import norm

from granfric import _compile as gf_compile
from granfric._checks import status_reported_checks
from granfric._exact import SolverOptions

from ._event_fit import (
    DEFAULT_EVENT_FREE,
    EVENT_PARAM_UNITS,
    START_ALPHA_TILDE,
    START_B_TILDE,
    EventProblem,
    _evaluate,
    fit_events,
)
from ._posterior import (
    NOISE_PRIOR,
    PAPER_VALUES,
    PRIOR_FACTOR,
    PosteriorResult,
    PosteriorWarning,
    Prior,
    _arviz,
    _check_sampler_args,
    _log_likelihood,
    _run_chains,
    _Say,
    _short_warmup,
    _summarise,
    _with_gradient,
    override_priors,
    parse_prior,
)

#: Default prior of the thresholds' spread F1_sd (M g): median and factor per sd.
F1_SD_PRIOR = (0.05, 5.0)
#: Default prior of the dynamic levels' spread F0_sd (M g), with ``random_F0``.
F0_SD_PRIOR = (0.05, 5.0)
#: Hyperparameters of the threshold distribution, after the shared parameters.
HYPER_NAMES = ("F1", "F1_sd")
#: ... and of the dynamic levels' distribution, with ``random_F0``.
LEVEL_NAMES = ("F0", "F0_sd")
#: Dimensionless tolerances of the slip solves inside the sampler's likelihood. The
#: least-squares fit solves at granfric's defaults (1e-10, 1e-12); a leapfrog step needs
#: the log density to far less than one unit, and at these tolerances the weighted
#: residuals move by under 1e-5 of the noise (tests/test_event_posterior.py bounds it)
#: while a leapfrog step costs about 0.55x as much (2.9-3.7 against 5.3-6.5 ms on the 4
#: slips of notebooks/05_posterior.ipynb). docs/event-fit.md, "Solver tolerance in the
#: likelihood", has the measurements, divergent draws included.
SAMPLER_RTOL = 1e-8
SAMPLER_ATOL = 1e-10


def hyper_names(random_F0: bool) -> tuple[str, ...]:
    """The sampled hyperparameters: the thresholds', and the levels' with ``random_F0``."""
    return HYPER_NAMES + (LEVEL_NAMES if random_F0 else ())


def default_event_priors(problem: EventProblem) -> dict[str, Prior]:
    """The documented default priors of an event posterior (module docstring)."""
    r0 = problem.recordings[int(problem.event_recording[0])]
    t0 = math.sqrt(r0.M / r0.k)
    medians = dict(
        alpha=START_ALPHA_TILDE / t0,
        b=START_B_TILDE * math.sqrt(r0.M * r0.k),
        F0=PAPER_VALUES["F0"],
        n=PAPER_VALUES["n"],
        F1=PAPER_VALUES["F1"],
    )
    out = {name: Prior("lognormal", medians[name], PRIOR_FACTOR) for name in problem.free}
    out["F1"] = Prior("lognormal", medians["F1"], PRIOR_FACTOR)
    out["F1_sd"] = Prior("lognormal", *F1_SD_PRIOR)
    if problem.random_F0:
        out["F0"] = Prior("lognormal", medians["F0"], PRIOR_FACTOR)
        out["F0_sd"] = Prior("lognormal", *F0_SD_PRIOR)
    out["noise_scale"] = parse_prior(NOISE_PRIOR)
    return out


def _block_arrow_gradient(Jg, Je, dr, n_hyper, dls):
    """The gradient in x of a log likelihood with derivative ``dr`` (E, K) in the
    residuals and ``dls`` in log s, through the block-arrow Jacobian: ``Jg`` (E, K, nf) for
    the shared parameters, ``Je`` (E, K, P) for each event's own; 0 for the
    hyperparameters, which the likelihood does not see."""
    return jnp.concatenate(
        [
            jnp.einsum("ekp,ek->p", Jg, dr),
            jnp.einsum("ekp,ek->ep", Je, dr).ravel(),
            jnp.zeros(n_hyper),
            jnp.reshape(dls, (1,)),
        ]
    )


def _log_cosh(u):
    return jnp.logaddexp(u, -u) - math.log(2.0)


def _likelihood_blocks(problem: EventProblem, rtol=SAMPLER_RTOL, atol=SAMPLER_ATOL):
    """The sampler's likelihood model of ``problem``: θ -> (r, J_shared, J_event, ok), the
    residuals with each event's re-stick row, both Jacobian blocks and the flags
    (``_evaluate`` with ``slide_on``) at the data's times, in the posterior's runs of events
    (``EventProblem._groups`` as they are now), with the slip solver at ``rtol``, ``atol``."""
    args = problem._data()
    free, rF0 = problem.free, problem.random_F0
    groups = problem._groups  # at the data's times, as here

    def blocks(theta):
        # args: τ, y, τ mask, weights, rig, onset-shift bounds, start (EventProblem._data)
        r, Jg, Je, ok, _, _ = _evaluate(
            theta,
            jnp.inf,
            *args,
            rtol,
            atol,
            free=free,
            slide_on=True,
            random_F0=rF0,
            # The posterior's runs (EventProblem._groups: on CPU one per recording,
            # its slips vmapped, its windows cut to its longest; see there), though
            # the chains are vmapped too: benchmarks/bench_event_map.py.
            groups=groups,
        )
        return r, Jg, Je, ok

    return blocks


class _EventTarget:
    """The log density in whitened coordinates z (x = center + L z) and its pieces.

    x = [log p (free shared), (log F1_i, u_i[, log F0_i]) per event, log F1, log F1_sd,
    [log F0, log F0_sd,] log s] (the bracketed parts with ``random_F0``).
    """

    def __init__(
        self, problem: EventProblem, theta_star, loss, prior, rtol=SAMPLER_RTOL, atol=SAMPLER_ATOL
    ):
        self.problem, self.loss = problem, loss
        nf, E, P = problem.n_free, problem.n_events, problem.n_per_event
        rF0 = problem.random_F0
        self.nt = nf + P * E  # the event problem's θ
        self.n_hyper = 4 if rF0 else 2
        self.D = self.nt + self.n_hyper + 1
        free = problem.free
        real = jnp.asarray(np.flatnonzero(problem.mask.ravel()))
        self.n_real = int(problem.mask.sum())
        blocks = _likelihood_blocks(problem, rtol, atol)

        def loglik_and_grad(x):
            """Log likelihood and its gradient in x, assembled from the block-arrow
            Jacobian (nf + n_per_event forward-mode tangents per event, not D)."""
            r, Jg, Je, _ = blocks(x[: self.nt])
            log_s = x[-1]

            def ll(r, ls):
                # the data's residuals, then each event's re-stick residual (Gaussian, not
                # scaled by s: a tolerance on the model, not noise of the data)
                return _log_likelihood(r[:, :-1].ravel()[real], ls, loss) - 0.5 * jnp.sum(
                    r[:, -1] ** 2
                )

            value, (dr, dls) = jax.value_and_grad(ll, argnums=(0, 1))(r, log_s)
            return value, _block_arrow_gradient(Jg, Je, dr, self.n_hyper, dls)

        loglik = _with_gradient(loglik_and_grad)

        shared_priors = [prior[name] for name in free]
        hyper_priors = [prior[name] for name in hyper_names(rF0)]
        p_s = prior["noise_scale"]
        nt = self.nt

        def truncated_normal(log_v, log_mean, log_sd):
            """Σ log density of v_i ~ Normal(mean, sd) truncated to v_i > 0, in log v_i
            (with the Jacobian, + log v_i)."""
            mean, sd = jnp.exp(log_mean), jnp.exp(log_sd)
            zs = (jnp.exp(log_v) - mean) / sd
            return jnp.sum(-0.5 * zs * zs - log_sd + log_v) - E * norm.logcdf(mean / sd)

        def log_prior(x):
            lp = sum(pr.logpdf(x[j]) for j, pr in enumerate(shared_priors))
            ev = x[nf:nt].reshape(-1, P)
            hyper = x[nt : nt + self.n_hyper]
            lp = lp + truncated_normal(ev[:, 0], hyper[0], hyper[1])  # thresholds F1_i
            if rF0:
                lp = lp + truncated_normal(ev[:, 2], hyper[2], hyper[3])  # levels F0_i
            # δt_i uniform on (−D_i, D_i): density ∝ sech²(u_i) on u_i
            lp = lp - 2.0 * jnp.sum(_log_cosh(ev[:, 1]))
            lp = lp + sum(pr.logpdf(hyper[j]) for j, pr in enumerate(hyper_priors))
            return lp + p_s.logpdf(x[-1])

        self.log_prior = log_prior
        self.loglik = loglik
        self.blocks = blocks

        # ---- centre and Laplace whitening
        theta_star = np.asarray(theta_star, float)
        # Where every model slip re-sticks (a converged least-squares fit), its sliding
        # continuation is the re-sticking slip itself, so the least-squares fit's own
        # residuals and Jacobian, compiled already, are the likelihood's: no compilation of
        # the model for this alone. A slip that slides on at the start needs the
        # continuation.
        r0, Jg0, Je0, ok0 = problem.blocks(theta_star)
        if not np.all(ok0):
            out = gf_compile.jit(blocks)(jnp.asarray(theta_star))
            r0, Jg0, Je0, _ = (np.asarray(t) for t in out)
            r0, Jg0, Je0 = r0[:, :-1], Jg0[:, :-1], Je0[:, :-1]  # the data's rows
        rr = r0[problem.mask]
        if loss == "l2":
            s0 = math.sqrt(float(rr @ rr) / max(rr.size - self.nt, 1))
        else:
            s0 = 1.4826 * float(np.median(np.abs(rr)))
        ev_star = theta_star[nf:].reshape(-1, P)

        def spread_start(values):
            """log mean and log sd of per-event values, a start for their hyperparameters"""
            sd = float(np.std(values, ddof=1)) if E > 1 else 0.1 * float(values[0])
            mean = float(np.mean(values))
            return [math.log(mean), math.log(max(sd, 1e-3 * mean))]

        hyper0 = spread_start(np.exp(ev_star[:, 0]))
        if rF0:
            hyper0 += spread_start(np.exp(ev_star[:, 2]))
        start = np.concatenate([theta_star, hyper0, [math.log(max(s0, 1e-12))]])
        mask = problem.mask
        n_real = self.n_real
        prior_value_and_grad = jax.jit(jax.value_and_grad(log_prior))
        prior_hessian = jax.jit(jax.hessian(log_prior))
        lik_value_and_grad = jax.jit(
            jax.value_and_grad(lambda r, ls: _log_likelihood(r, ls, loss), argnums=(0, 1))
        )

        def hessian(x, Jg, Je):
            """Gauss–Newton Hessian of −log posterior at x, from the Jacobian blocks there."""
            Jfull = np.zeros((E, problem.K, self.nt))
            Jfull[:, :, :nf] = Jg
            for e in range(E):
                Jfull[e, :, nf + P * e : nf + P * e + P] = Je[e]
            Jm = Jfull[mask]
            H = np.zeros((self.D, self.D))
            H[: self.nt, : self.nt] = Jm.T @ Jm * math.exp(-2.0 * x[-1])
            H[-1, -1] = 2.0 * n_real
            H -= np.asarray(prior_hessian(jnp.asarray(x)))
            return 0.5 * (H + H.T)

        def value_and_gradient(x, first=None):
            """(−log posterior, its gradient, the Jacobian blocks) at x, from the
            least-squares fit's compiled residuals and Jacobian (``first``: those at x,
            already computed); the value is +inf where a model slip does not re-stick."""
            r, Jg, Je, ok = first if first is not None else problem.blocks(x[: self.nt])
            if not np.all(ok) or not np.all(np.isfinite(r[mask])):
                return math.inf, None, None
            ll, (dr, dls) = lik_value_and_grad(jnp.asarray(r[mask]), x[-1])
            lp, dlp = prior_value_and_grad(jnp.asarray(x))
            dR = np.zeros(r.shape)
            dR[mask] = np.asarray(dr)
            grad = np.asarray(_block_arrow_gradient(Jg, Je, dR, self.n_hyper, dls))
            return -float(ll + lp), -(grad + np.asarray(dlp)), (Jg, Je)

        def laplace(x, first=None):
            """(−log posterior, its gradient, its Gauss–Newton Hessian) at x (as
            ``value_and_gradient``)."""
            f, grad, jac = value_and_gradient(x, first)
            return (f, grad, None) if jac is None else (f, grad, hessian(x, *jac))

        # The chains start at the posterior mode, searched from the least-squares optimum
        # by ``_posterior_mode``. Where a slip slides on at the optimum the search cannot
        # run (the fit's residuals give it the constant penalty), and the chains start at
        # the optimum itself.
        center, steps, gain = start, 0, 0.0
        if np.all(ok0):
            f0, grad, H = laplace(start, (r0, Jg0, Je0, ok0))
            center, f, grad, H, steps = _posterior_mode(laplace, start, f0, grad, H)
            gain = f0 - f
        else:
            H = hessian(start, Jg0, Je0)
        self.start_report = dict(
            mode_steps=steps,
            mode_found=bool(np.all(ok0) and steps >= 0),
            log_posterior_gain=float(gain),
            values={
                name: float(np.exp(center[j]))
                for j, name in [
                    *enumerate(problem.free),
                    *((self.nt + j, n) for j, n in enumerate(hyper_names(rF0))),
                    (self.D - 1, "noise_scale"),
                ]
            },
        )
        evals, evecs = np.linalg.eigh(H)
        floor = 1e-8 * evals.max()
        self.L = evecs / np.sqrt(np.maximum(evals, floor))
        self.center = center
        center_j, L_j = jnp.asarray(center), jnp.asarray(self.L)

        def logdensity(z):
            x = center_j + L_j @ z
            value = loglik(x) + log_prior(x)
            return jnp.where(jnp.isnan(value), -jnp.inf, value)

        def start_state(z):
            """The log density and its gradient in z at one point from the least-squares
            fit's compiled model (the chains' first state, ``_run_chains``); None where a
            model slip does not re-stick there (the fit's residuals do not follow the
            sampler's sliding continuation)."""
            f, grad, _ = value_and_gradient(self.center + self.L @ z)
            return None if grad is None else (-f, -(self.L.T @ grad))

        self.logdensity = logdensity
        self.start_state = start_state


#: Most Levenberg–Marquardt steps of the search for the posterior mode the chains start at.
MODE_MAX_STEPS = 60
#: ... which stops when a step would lower, or an accepted step did lower, −log posterior
#: by less than this: a start that close to the mode is as good as the mode itself to a
#: sampler (the log density of the draws varies by about one unit per two dimensions).
#: Along a direction the data barely bound (log α at the prior's edge) the Gauss–Newton
#: steps converge linearly, a few 1e-2 per step near the end.
MODE_TOLERANCE = 1e-2
#: Mean acceptance the event posterior's step-size adaptation aims at (Stan's
#: ``adapt_delta``). Above Stan's 0.8, as Stan advises for hierarchical posteriors: the
#: spreads F1_sd (and F0_sd) make a funnel. From the posterior mode, on the 4 real slips of
#: notebooks/05_posterior.ipynb (2 chains × 150 draws), the adaptation at 0.8 chose steps
#: that diverged in 5, 2 and 3 draws of 300 (seeds 0–2); at 0.9 in 0 1 0 0 0 0 0 8 (seeds
#: 0–7); at 0.95 in 0 1 1 1 0 0 0 2 (docs/event-fit.md, "Where the chains start").
TARGET_ACCEPTANCE = 0.95


def _posterior_mode(laplace, x, f, grad, H):
    """The mode of the posterior from ``x``: Levenberg–Marquardt on −log posterior with the
    Gauss–Newton Hessian (``laplace`` gives value, gradient and Hessian; +inf where the
    model fails, which rejects the step). Returns (x, f, grad, H, steps taken), steps −1
    when ``MODE_MAX_STEPS`` were not enough (the last accepted point is returned).

    Hand-written rather than optimistix: each step is one call of the least-squares fit's
    compiled residuals and Jacobian, assembled with the priors in numpy, so the search
    compiles nothing of the model (an optimistix solver would trace it again)."""
    lam = 1e-3
    for step in range(MODE_MAX_STEPS):
        diag = np.maximum(np.diag(H), 1e-12)
        try:
            delta = -np.linalg.solve(H + lam * np.diag(diag), grad)
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        if -float(grad @ delta) < MODE_TOLERANCE:  # the predicted decrease
            return x, f, grad, H, step
        f_new, grad_new, H_new = laplace(x + delta)
        if f_new < f:
            done = f - f_new < MODE_TOLERANCE  # the actual decrease
            x, f, grad, H = x + delta, f_new, grad_new, H_new
            if done:
                return x, f, grad, H, step + 1
            lam = max(lam / 3.0, 1e-9)
        else:
            lam *= 4.0
            if lam > 1e8:  # no step of any length lowers it: a mode at the model's edge
                return x, f, grad, H, step
    return x, f, grad, H, -1


def sample_event_posterior(
    recordings: Sequence,
    events: Sequence,
    free: Sequence[str] = DEFAULT_EVENT_FREE,
    init: Mapping[str, float] | None = None,
    *,
    loss: str = "huber",
    priors: Mapping[str, str | Prior] | None = None,
    chains: int = 4,
    samples: int = 500,
    warmup: int = 500,
    seed: int = 0,
    max_doublings: int = 8,
    fit_result=None,
    problem: EventProblem | None = None,
    g: float = 9.81,
    progress: bool = False,
    devices=None,
    random_F0: bool = False,
    rtol: float = SAMPLER_RTOL,
    atol: float = SAMPLER_ATOL,
    target_acceptance: float = TARGET_ACCEPTANCE,
) -> PosteriorResult:
    """Sample the posterior of α, b, F0, F1, F1_sd given the slips of recordings (NUTS).

    Model, likelihood and priors: module docstring of ``fitting._event_posterior`` and
    docs/event-fit.md. The least-squares event fit (:func:`fitting.fit_events`, same loss;
    Huber for ``student-t``) is run first unless ``fit_result`` is given.

    Args:
        recordings, events, free, init, g: as :func:`fitting.fit_events`.
        loss: "huber" (default), "l2" or "student-t" likelihood of the weighted residuals.
        priors: name -> prior (``"lognormal(100, 3)"`` text or :class:`fitting.Prior`) for
            any of the free shared parameters, ``F1``, ``F1_sd``, ``noise_scale``.
        chains, samples, warmup, seed, max_doublings, progress, devices: as
            :func:`fitting.sample_posterior`.
        fit_result: a finished :func:`fitting.fit_events` result of the same problem.
        problem: a prebuilt :class:`fitting.EventProblem`.
        rtol, atol: dimensionless tolerances of the slip solves in the likelihood (default
            ``SAMPLER_RTOL``, ``SAMPLER_ATOL``: coarser than the least-squares fit's, which
            halves the cost of a draw and moves the residuals by under 1e-5 of the noise).
        target_acceptance: the mean acceptance the step size is adapted to, in (0, 1)
            (default ``TARGET_ACCEPTANCE``, 0.95).

    Returns:
        A :class:`fitting.PosteriorResult`; ``idata.posterior`` holds the free shared
        parameters, F1, F1_sd, noise_scale and per event (dimension ``event``) ``F1_i``
        (M g) and ``t_onset`` (s). Failed diagnostics are warned as
        :class:`fitting.PosteriorWarning` and listed in ``warnings``.
    """
    t_begin = time.monotonic()
    _check_sampler_args(loss, chains, samples, warmup, max_doublings)
    SolverOptions(rtol=rtol, atol=atol)  # refuses a tolerance that is not > 0, naming it
    if not (isinstance(target_acceptance, int | float) and 0.0 < target_acceptance < 1.0):
        raise ValueError(f"target_acceptance must be a number in (0, 1), got {target_acceptance!r}")
    if problem is None:
        problem = EventProblem(recordings, events, free, init, g=g, random_F0=random_F0)
    elif random_F0 and not problem.random_F0:
        raise ValueError("random_F0=True needs a problem built with random_F0=True")
    prior = override_priors(default_event_priors(problem), priors)
    if fit_result is None:
        fit_loss = "l2" if loss == "l2" else "huber"
        fit_result = fit_events(
            recordings, events, loss=fit_loss, problem=problem, progress=progress
        )
    elif fit_result.settings.get("random_F0", False) != problem.random_F0:
        raise ValueError("fit_result and problem differ in random_F0")
    say = _Say(progress)
    with status_reported_checks():
        target = _EventTarget(problem, fit_result.theta, loss, prior, rtol, atol)
        run = _run_chains(
            target,
            chains,
            warmup,
            samples,
            seed,
            max_doublings,
            progress,
            say,
            devices,
            target_acceptance,
        )
    z, lp, diverging, n_steps, accept = run.draws
    x = target.center + z @ target.L.T
    nf, nt, P = problem.n_free, target.nt, problem.n_per_event
    posterior = {name: np.exp(x[..., j]) for j, name in enumerate(problem.free)}
    for j, name in enumerate(hyper_names(problem.random_F0)):
        posterior[name] = np.exp(x[..., nt + j])
    posterior["noise_scale"] = np.exp(x[..., -1])
    ev = x[..., nf:nt].reshape(chains, samples, -1, P)
    posterior["F1_i"] = np.exp(ev[..., 0])
    posterior["t_onset"] = problem.t_onset0 + problem.shift_max * np.tanh(ev[..., 1])
    per_event = ["F1_i", "t_onset"]
    if problem.random_F0:
        posterior["F0_i"] = np.exp(ev[..., 2])
        per_event.append("F0_i")
    event_names = [
        f"{problem.recordings[int(i)].name}#{int(j)}"
        for i, j in zip(problem.event_recording, problem.event_index, strict=True)
    ]
    az = _arviz()
    idata = az.from_dict(
        posterior=posterior,
        sample_stats=dict(diverging=diverging, n_steps=n_steps, acceptance_rate=accept, lp=lp),
        coords={"event": event_names},
        dims={name: ["event"] for name in per_event},
        attrs=dict(
            priors=str({name: str(p) for name, p in prior.items()}),
            loss=loss,
            model="random-threshold slips (event-conditioned)",
        ),
    )
    reported = [*problem.free, *hyper_names(problem.random_F0), "noise_scale"]
    summary, messages = _summarise(az, idata, reported, prior, chains, samples)
    if not fit_result.converged:
        messages.insert(
            0,
            f"the least-squares event fit the chains start from did not converge "
            f"({fit_result.message})",
        )
    messages = _short_warmup(warmup) + messages
    units = dict(EVENT_PARAM_UNITS, F1="Mg", F1_sd="Mg", F0_sd="Mg", noise_scale="")
    summary.update(
        units={name: units[name] for name in reported},
        priors={name: str(prior[name]) for name in reported},
        n_events=problem.n_events,
        n_points=problem.n_points,
        settings=dict(
            chains=chains,
            samples=samples,
            warmup=warmup,
            seed=seed,
            loss=loss,
            max_doublings=max_doublings,
            random_F0=problem.random_F0,
            rtol=float(rtol),
            atol=float(atol),
            target_acceptance=float(target_acceptance),
        ),
        start=target.start_report,
        timings=run.timings(t_begin),
    )
    for message in messages:
        warnings.warn(message, PosteriorWarning, stacklevel=2)
    return PosteriorResult(
        idata=idata, summary=summary, warnings=messages, fit=fit_result, priors=prior
    )
