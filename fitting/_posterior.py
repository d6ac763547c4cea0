"""Posterior sampling of the friction parameters with NUTS (blackjax), diagnostics by ArviZ.

The likelihood is the least-squares fit's own residual model (``FitProblem``): with r(θ)
the weighted residuals (model − data)/σ of every real data point and s a noise scale,

    l2:         log L = −½ Σ (r/s)²              − N log s
    huber:      log L = −Σ ρ_c(r/s)              − N log s   (ρ_c: Huber, c = HUBER_C)
    student-t:  log L = −(ν+1)/2 Σ log(1 + (r/s)²/ν) − N log s   (ν = STUDENT_NU)

up to constants. s = 1 is fixed when every curve states its σ and the loss is l2 (the
case where the Gauss–Newton errors use s² = 1); otherwise s is sampled ("noise_scale",
its prior ``NOISE_PRIOR``), which is the Bayesian counterpart of the reduced-χ² rescaling.

Parameters are sampled in θ = (log p for the free friction parameters, the problem's scaled
nuisance parameters, log s). The nuisance parameters (time origins, slip-onset offsets,
position offsets) are **sampled**, not profiled: profiling would need an inner optimisation
and its implicit derivative at every gradient, while sampling them costs one more column
of the same forward-mode Jacobian, and it carries their uncertainty into α, b, F0, F1
(profiling would understate it). Their priors are Gaussians around the least-squares
values (``NUISANCE_PRIOR_SD``, in the problem's units: a quarter period for a time origin),
weak against the data but needed: a periodic series is unchanged by a shift of one period,
so a flat prior on its time origin would make the posterior improper.

NUTS runs in whitened coordinates z, θ = θ* + L z, with θ* the least-squares optimum and
L Lᵀ the Laplace covariance (the Gauss–Newton Hessian plus the prior's curvature), so the
sampler sees a near-unit-covariance target; blackjax's window adaptation then tunes the
step size and a diagonal mass matrix per chain, chains vmapped. Gradients are forward mode
(the solvers run with ``diffrax.ForwardMode``), handed to blackjax through a custom VJP.
See docs/fitting.md, "Posterior sampling".
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import re
import statistics
import sys
import time
import warnings
from collections.abc import Mapping

import jax
import jax.extend.core
import jax.numpy as jnp
import numpy as np

from granfric import _compile as gf_compile

from ._problem import PARAM_UNITS

#: Medians of the default log-normal priors: the paper's values (Furukawa & Hayakawa).
PAPER_VALUES = {"alpha": 146.99, "b": 0.392, "F0": 0.44, "F1": 0.22, "n": 2.0}
#: Width of the default priors: log p ~ Normal(log p_paper, log PRIOR_FACTOR), so the
#: central 95 % of the prior spans a factor PRIOR_FACTOR**1.96 ≈ 8.6 either side.
PRIOR_FACTOR = 3.0
#: Default prior of the noise scale s (when sampled): median 1 (the σ as given or
#: defaulted), a factor 100 per standard deviation.
NOISE_PRIOR = "lognormal(1, 100)"
#: Prior standard deviation of each nuisance kind around its least-squares value, in the
#: problem's nuisance units (time origin: the start's period; slip-onset offset: its slip
#: duration; position offset: the curve's y range).
NUISANCE_PRIOR_SD = {"t_offset": 0.25, "tau_offset": 0.3, "x_offset": 1.0}
#: Degrees of freedom of the Student-t likelihood.
STUDENT_NU = 4.0
#: Huber threshold in units of s (as the fit's HUBER_C in units of its robust scale).
HUBER_C = 1.345
#: Diagnostics that trigger a warning.
RHAT_MAX = 1.01
ESS_PER_CHAIN_MIN = 100
#: Shortest warmup holding Stan's default adaptation windows (75 + 25 + 50 steps).
WARMUP_MIN = 150
#: Largest NUTS tree-depth limit accepted (2**15 − 1 leapfrog steps per draw at most).
MAX_DOUBLINGS_LIMIT = 15
LOSSES = ("l2", "huber", "student-t")


class PosteriorWarning(UserWarning):
    """A posterior diagnostic failed (R-hat, effective draws or divergences)."""


# ---------------------------------------------------------------------- priors
_PRIOR_RE = re.compile(r"^\s*([A-Za-z_]\w*)\s*\(\s*([^()]*)\)\s*$")


@dataclasses.dataclass(frozen=True)
class Prior:
    """A prior on a positive parameter p, evaluated on θ = log p.

    Kinds (arguments in the parameter's own unit):
        lognormal(median, factor): log p ~ Normal(log median, log factor), factor > 1.
        loguniform(lo, hi): log p ~ Uniform(log lo, log hi), 0 < lo < hi.
        uniform(lo, hi): p ~ Uniform(lo, hi), 0 <= lo < hi.
        normal(mean, sd): p ~ Normal(mean, sd) restricted to p > 0.
    """

    kind: str
    a: float
    b: float

    def __post_init__(self):
        a, b = self.a, self.b
        ok = {
            "lognormal": a > 0 and b > 1,
            "loguniform": 0 < a < b,
            "uniform": 0 <= a < b,
            "normal": b > 0,
        }
        if self.kind not in ok:
            raise ValueError(f"unknown prior {self.kind!r}; expected one of {', '.join(ok)}")
        if not (math.isfinite(a) and math.isfinite(b) and ok[self.kind]):
            need = {
                "lognormal": "median > 0 and factor > 1",
                "loguniform": "0 < lo < hi",
                "uniform": "0 <= lo < hi",
                "normal": "sd > 0",
            }[self.kind]
            raise ValueError(f"prior {self}: arguments must satisfy {need}")

    def __str__(self):
        return f"{self.kind}({self.a:g}, {self.b:g})"

    def logpdf(self, theta):
        """Log density of θ = log p (Jacobian of p -> log p included), up to a constant."""
        if self.kind == "lognormal":
            mu, s = math.log(self.a), math.log(self.b)
            return -0.5 * ((theta - mu) / s) ** 2
        p = jnp.exp(theta)
        if self.kind == "normal":
            return -0.5 * ((p - self.a) / self.b) ** 2 + theta
        lo = -jnp.inf if self.a == 0 else math.log(self.a)
        inside = (theta >= lo) & (theta <= math.log(self.b))
        value = jnp.zeros_like(theta) if self.kind == "loguniform" else theta
        return jnp.where(inside, value, -jnp.inf)

    def curvature(self) -> float:
        """A typical −∂² logpdf/∂θ² (preconditioning only): 1/(prior sd of θ)²."""
        lo, hi = self.interval(0.6827)
        return 1.0 / (0.5 * math.log(hi / lo)) ** 2

    def interval(self, mass: float = 0.95) -> tuple[float, float]:
        """Central interval of p holding ``mass`` of the prior."""
        q_lo, q_hi = 0.5 * (1 - mass), 0.5 * (1 + mass)
        if self.kind == "lognormal":
            z = statistics.NormalDist().inv_cdf(q_hi)
            return self.a / self.b**z, self.a * self.b**z
        if self.kind == "loguniform":
            r = self.b / self.a
            return self.a * r**q_lo, self.a * r**q_hi
        if self.kind == "uniform":
            w = self.b - self.a
            return self.a + q_lo * w, self.a + q_hi * w
        nd = statistics.NormalDist(self.a, self.b)
        c0 = nd.cdf(0.0)
        return tuple(nd.inv_cdf(c0 + q * (1 - c0)) for q in (q_lo, q_hi))

    def sample(self, rng, size) -> np.ndarray:
        """Draws of p (numpy)."""
        if self.kind == "lognormal":
            return self.a * self.b ** rng.standard_normal(size)
        if self.kind == "loguniform":
            return self.a * (self.b / self.a) ** rng.uniform(size=size)
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, size)
        nd = statistics.NormalDist(self.a, self.b)
        c0 = nd.cdf(0.0)
        return np.array([nd.inv_cdf(c0 + u * (1 - c0)) for u in rng.uniform(size=size)])


def parse_prior(text: str) -> Prior:
    """A prior from ``kind(a, b)`` text, e.g. ``lognormal(150, 3)`` (no eval: a regular
    expression and ``float``)."""
    m = _PRIOR_RE.match(text)
    if not m:
        raise ValueError(f"prior {text!r}: expected kind(a, b), e.g. lognormal(150, 3)")
    kind, args = m.group(1).lower(), [t.strip() for t in m.group(2).split(",")]
    if len(args) != 2:
        raise ValueError(f"prior {text!r}: {kind} takes two numbers, got {len(args)}")
    try:
        a, b = (float(t) for t in args)
    except ValueError:
        raise ValueError(f"prior {text!r}: arguments must be numbers") from None
    return Prior(kind, a, b)


def default_priors(free) -> dict[str, Prior]:
    """The documented default priors: log-normal around the paper's values, factor 3."""
    return {name: Prior("lognormal", PAPER_VALUES[name], PRIOR_FACTOR) for name in free}


def _resolve_priors(free, priors, sample_noise) -> dict[str, Prior]:
    out = default_priors(free)
    if sample_noise:
        out["noise_scale"] = parse_prior(NOISE_PRIOR)
    return override_priors(out, priors)


def override_priors(defaults, priors) -> dict[str, Prior]:
    """``defaults`` (name -> Prior) with the given ``priors`` (Prior or ``kind(a, b)`` text)
    in place of theirs; a name that is not sampled is refused."""
    out, known = dict(defaults), tuple(defaults)
    for name, value in (priors or {}).items():
        if name not in known:
            raise ValueError(
                f"prior given for {name!r}, which is not sampled here; sampled: {', '.join(known)}"
            )
        out[name] = value if isinstance(value, Prior) else parse_prior(str(value))
    return out


# ---------------------------------------------------------------------- diagnostics
def samples_in_slips(t, onset, period, slip_duration) -> int:
    """How many of the times ``t`` fall inside a slip of a limit cycle whose slips begin at
    ``onset + m·period`` (any integer m) and last ``slip_duration``."""
    phase = np.mod(np.asarray(t, float) - onset, period)
    return int(np.count_nonzero(phase < slip_duration))


def unresolved_series(problem, theta) -> list[str]:
    """Warnings for force and deflection series with no sample inside a slip of the model
    at θ. Such a series sees only stick ramps; a ramp raised by ΔF0 is the same ramp moved
    in time by ΔF0·M g/(k V), so F0 and the series' time origin are tied, held only where a
    sample would cross a slip: a box with steep walls, which NUTS crosses in many small
    steps, with divergences."""
    out = problem.evaluate(theta)
    values = problem.nuisance_values(theta)
    messages = []
    for k, n in enumerate(problem.nuisances):
        c = problem.curves[n.curve]
        if n.name != "t_offset" or c.kind not in ("force_series", "deflection_series"):
            continue
        f, j = problem._where[n.curve]
        block = out[problem.families[f].name]
        period, slip = float(block["period"][j]), float(block["slip_duration"][j])
        if not (math.isfinite(period) and math.isfinite(slip) and period > 0 and slip > 0):
            continue
        if samples_in_slips(c.x, values[k], period, slip) == 0:
            spacing = float(np.median(np.diff(np.sort(c.x)))) if c.x.size > 1 else math.nan
            messages.append(
                f"{c.file}: no sample falls inside a slip of the fitted model (slips last "
                f"{slip:.3g} s, samples are {spacing:.3g} s apart): F0 and this series' time "
                "origin are tied, and NUTS needs many small steps; give the series at a "
                "resolution finer than the slip, or fix F0"
            )
    return messages


# ---------------------------------------------------------------------- result
@dataclasses.dataclass
class PosteriorResult:
    """The outcome of :func:`sample_posterior`.

    Attributes:
        idata: ArviZ ``InferenceData``: group ``posterior`` holds the free friction
            parameters (SI / M g), ``noise_scale`` if sampled and the nuisance parameters
            (``nuisance`` dimension, s or m); ``sample_stats`` holds ``diverging``,
            ``n_steps`` (leapfrog steps per draw), ``acceptance_rate``, ``lp``.
        summary: the ``"posterior"`` JSON object: mean, sd, hdi_95, prior_95, rhat,
            ess_bulk (name -> value), draws, divergences, plus settings and timings.
        warnings: the failed diagnostics, as printed.
        fit: the least-squares :class:`fitting.FitResult` the chains started from.
        priors: name -> :class:`Prior`.
    """

    idata: object
    summary: dict
    warnings: list
    fit: object
    priors: dict


# ---------------------------------------------------------------------- log density
def _log_likelihood(r, log_s, loss):
    u = r * jnp.exp(-log_s)
    if loss == "l2":
        terms = 0.5 * u * u
    elif loss == "huber":
        a = jnp.abs(u)
        terms = jnp.where(a <= HUBER_C, 0.5 * u * u, HUBER_C * (a - 0.5 * HUBER_C))
    else:
        terms = 0.5 * (STUDENT_NU + 1.0) * jnp.log1p(u * u / STUDENT_NU)
    return -jnp.sum(terms) - r.size * log_s


def _check_sampler_args(loss, chains, samples, warmup, max_doublings=8) -> None:
    """The samplers' common settings, refused with a clear error before any work."""
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {', '.join(LOSSES)}, got {loss!r}")
    for name, value, low in (("chains", chains, 1), ("samples", samples, 4), ("warmup", warmup, 0)):
        if not (isinstance(value, int | np.integer) and value >= low):
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if not (
        isinstance(max_doublings, int | np.integer) and 1 <= max_doublings <= MAX_DOUBLINGS_LIMIT
    ):
        raise ValueError(
            f"max_doublings must be an integer from 1 to {MAX_DOUBLINGS_LIMIT}, "
            f"got {max_doublings!r}"
        )


def _with_gradient(value_and_grad, value=None):
    """A scalar function whose reverse-mode derivative is the gradient ``value_and_grad``
    returns with its value (one call), for samplers that call ``jax.value_and_grad``;
    ``value`` (default: ``value_and_grad``'s value) computes the value alone."""

    @jax.custom_vjp
    def wrapped(z):
        return value(z) if value is not None else value_and_grad(z)[0]

    def bwd(g, ct):
        return (ct * g,)

    wrapped.defvjp(value_and_grad, bwd)
    return wrapped


def _forward_value_and_grad(f):
    """f: R^D -> R as a function whose reverse-mode derivative is computed in forward mode
    (D tangents in one vmapped JVP), for samplers that call ``jax.value_and_grad``."""

    def value_and_grad(z):
        def twice(x):
            y = f(x)
            return y, y

        g, v = jax.jacfwd(twice, has_aux=True)(z)
        return v, g

    return _with_gradient(value_and_grad, f)


@dataclasses.dataclass(frozen=True)
class _Target:
    """The sampled density in whitened coordinates z (x = center + L z), and what maps its
    draws back: ``logdensity`` (value with a forward-mode custom VJP, for blackjax),
    D = len(z)."""

    logdensity: object
    center: np.ndarray
    L: np.ndarray
    D: int
    sample_noise: bool
    #: z -> (log density, its gradient in z) at one point, numpy, from the least-squares
    #: fit's compiled model; None where that model cannot give them (see ``_run_chains``).
    start_state: object = None


def _build_target(problem, theta_star, loss, prior, sample_noise) -> _Target:
    """Log posterior of the whitened coordinates z (module docstring): the likelihood of
    the problem's real residuals, the priors, and the Laplace whitening at ``theta_star``."""
    free, nf = tuple(problem.free), problem.n_free
    # Real residuals (padding has r = 0 and a zero Jacobian row) and the Laplace scale.
    r0, J0 = problem.value_and_jacobian(theta_star)
    real = np.flatnonzero(np.any(J0 != 0, axis=1) | (r0 != 0))
    r0, J0 = r0[real], J0[real]
    n_real = real.size
    if sample_noise:
        if loss == "l2":
            s0 = math.sqrt(float(r0 @ r0) / max(n_real - theta_star.size, 1))
        else:
            s0 = 1.4826 * float(np.median(np.abs(r0)))
        log_s0 = math.log(max(s0, 1e-12))
    nuis_sd = np.array([NUISANCE_PRIOR_SD[n.name] for n in problem.nuisances], float)
    D = theta_star.size + int(sample_noise)
    center = np.concatenate([theta_star, [log_s0] if sample_noise else []])
    H = np.zeros((D, D))
    scale2 = math.exp(2 * log_s0) if sample_noise else 1.0
    H[: theta_star.size, : theta_star.size] = J0.T @ J0 / scale2
    prior_curv = [prior[name].curvature() for name in free] + list(1.0 / nuis_sd**2)
    if sample_noise:
        H[-1, -1] = 2.0 * n_real
        prior_curv.append(prior["noise_scale"].curvature())
    H += np.diag(prior_curv)
    evals, evecs = np.linalg.eigh(H)
    L = evecs / np.sqrt(np.maximum(evals, 1e-12 * evals.max()))  # L Lᵀ = H⁻¹

    residual = problem.residual_function()
    real_j = jnp.asarray(real)
    center_j, L_j = jnp.asarray(center), jnp.asarray(L)
    nuis_center = jnp.asarray(theta_star[nf:])
    nuis_sd_j = jnp.asarray(nuis_sd)
    free_priors = [prior[name] for name in free]
    noise_prior = prior.get("noise_scale")

    def log_prior(x):
        lp = sum(pr.logpdf(x[j]) for j, pr in enumerate(free_priors))
        lp = lp - 0.5 * jnp.sum(((x[nf : theta_star.size] - nuis_center) / nuis_sd_j) ** 2)
        if sample_noise:
            lp = lp + noise_prior.logpdf(x[-1])
        return lp

    def given_residuals(r, x):
        """The log posterior at x given the real residuals r there."""
        return _log_likelihood(r, x[-1] if sample_noise else jnp.zeros(()), loss) + log_prior(x)

    def log_posterior_x(x):
        return given_residuals(residual(x[: theta_star.size])[real_j], x)

    def to_x(z):
        return center_j + L_j @ z

    def log_density_z(z):
        value = log_posterior_x(to_x(z))
        return jnp.where(jnp.isnan(value), -jnp.inf, value)

    logdensity = _forward_value_and_grad(log_density_z)

    # The same density at one point from the fit's compiled residuals and Jacobian (the
    # chains' first state, see ``_run_chains``): the density given r, and the chain rule
    # through J, so only this small function of (r, x) is compiled anew.
    given_residuals_grad = jax.jit(jax.value_and_grad(given_residuals, argnums=(0, 1)))

    def start_state(z):
        x = center + L @ z
        try:
            r, J = problem.value_and_jacobian(x[: theta_star.size])
        except FloatingPointError:  # a Jacobian that is not finite there
            return None
        value, (dr, dx) = given_residuals_grad(jnp.asarray(r[real]), jnp.asarray(x))
        grad_x = np.array(dx)
        grad_x[: theta_star.size] += J[real].T @ np.asarray(dr)
        return float(value), L.T @ grad_x

    return _Target(logdensity, center, L, D, sample_noise, start_state)


# ---------------------------------------------------------------------- sampler
def sample_posterior(
    dataset,
    free=None,
    init: Mapping[str, float] | None = None,
    *,
    method: str = "exact",
    loss: str = "l2",
    priors: Mapping[str, str | Prior] | None = None,
    chains: int = 4,
    samples: int = 500,
    warmup: int = 500,
    seed: int = 0,
    max_doublings: int = 8,
    fit_result=None,
    problem=None,
    progress: bool = False,
    devices=None,
):
    """Sample the posterior of the free friction parameters with NUTS.

    The least-squares fit (``fitting.fit``, same loss; Huber for ``student-t``) is run
    first unless ``fit_result`` is given; the chains start near its optimum. Model and
    likelihood: module docstring of ``fitting._posterior`` and docs/fitting.md.

    Args:
        dataset: a :class:`fitting.Dataset`.
        free: parameters to sample (default α, b, F0, F1).
        init: start values of the least-squares fit (and values of the fixed parameters).
        method: "exact" or "smooth" solver.
        loss: "l2" (Gaussian), "huber" or "student-t" likelihood of the weighted residuals.
        priors: name -> prior (``"lognormal(150, 3)"`` text or :class:`Prior`), overriding
            the defaults (``default_priors``; ``NOISE_PRIOR`` for ``noise_scale``).
        chains: independent chains, vmapped (each adapts its own step size and mass matrix).
        samples: draws kept per chain.
        warmup: window-adaptation steps per chain (discarded).
        seed: seed of the chains.
        max_doublings: NUTS tree-depth limit, 1 to ``MAX_DOUBLINGS_LIMIT`` (at most
            2**max_doublings − 1 leapfrog steps per draw; Stan's ``max_treedepth``). A lower
            limit bounds the cost of each step, most of all early in a short warmup, where
            the step size and mass matrix are not yet adapted and trees run to the limit.
        fit_result: a finished least-squares fit of the same problem (skips the fit).
        problem: a prebuilt :class:`fitting.FitProblem` (reuses its compiled functions).
        progress: progress bars on stderr (tqdm).
        devices: JAX devices to split the chains over (default: the local devices; as many
            as divide ``chains``). The command line exposes each CPU core as a device.

    Returns:
        A :class:`PosteriorResult`. Failed diagnostics (R-hat > ``RHAT_MAX``, ess_bulk <
        ``ESS_PER_CHAIN_MIN`` per chain, any divergence) are also emitted as
        :class:`PosteriorWarning`.
    """

    from ._optimise import fit
    from ._problem import DEFAULT_FREE, FitProblem

    t_begin = time.monotonic()
    _check_sampler_args(loss, chains, samples, warmup, max_doublings)
    free = tuple(DEFAULT_FREE if free is None else free)
    if problem is None:
        problem = FitProblem(dataset, free, init, method=method)
    free = tuple(problem.free)
    fit_loss = "l2" if loss == "l2" else "huber"
    if fit_result is None:
        fit_result = fit(dataset, free, init, loss=fit_loss, problem=problem, progress=progress)
    theta_star = np.asarray(fit_result.theta, float)
    sigma_known = all(c.sigma is not None for c in problem.curves)
    sample_noise = not (loss == "l2" and sigma_known)
    prior = _resolve_priors(free, priors, sample_noise)

    target = _build_target(problem, theta_star, loss, prior, sample_noise)
    center, L = target.center, target.L

    # ---- warmup and sampling: one compiled chunk program, chains sharded over devices
    say = _Say(progress)
    run = _run_chains(target, chains, warmup, samples, seed, max_doublings, progress, say, devices)
    z, lp, diverging, n_steps, accept = run.draws

    # ---- back to physical parameters, ArviZ
    x = center + z @ L.T
    posterior = {name: np.exp(x[..., j]) for j, name in enumerate(free)}
    if sample_noise:
        posterior["noise_scale"] = np.exp(x[..., -1])
    nuis_names = [f"{n.name}:{problem.curves[n.curve].file}" for n in problem.nuisances]
    if problem.nuisances:
        theta_draws = x[..., : theta_star.size]
        flat = theta_draws.reshape(-1, theta_star.size)
        vals = np.array([problem.nuisance_values(t) for t in flat])
        posterior["nuisance"] = vals.reshape(chains, samples, -1)
    az = _arviz()
    idata = az.from_dict(
        posterior=posterior,
        sample_stats=dict(diverging=diverging, n_steps=n_steps, acceptance_rate=accept, lp=lp),
        coords={"nuisance_name": nuis_names} if nuis_names else None,
        dims={"nuisance": ["nuisance_name"]} if nuis_names else None,
        attrs=dict(
            priors=str({name: str(p) for name, p in prior.items()}),
            loss=loss,
            method=problem.method,
        ),
    )
    reported = list(free) + (["noise_scale"] if sample_noise else [])
    summary, messages = _summarise(az, idata, reported, prior, chains, samples)
    if "F0" in free:
        messages = unresolved_series(problem, theta_star) + messages
    messages = _short_warmup(warmup) + messages
    summary.update(
        units={name: PARAM_UNITS.get(name, "") for name in reported},
        priors={name: str(prior[name]) for name in reported},
        nuisance_prior_sd={name: NUISANCE_PRIOR_SD[name.split(":")[0]] for name in nuis_names},
        noise_scale_sampled=sample_noise,
        settings=dict(
            chains=chains,
            samples=samples,
            warmup=warmup,
            seed=seed,
            loss=loss,
            method=problem.method,
            max_doublings=max_doublings,
        ),
        timings=run.timings(t_begin),
    )
    for message in messages:
        warnings.warn(message, PosteriorWarning, stacklevel=2)
    return PosteriorResult(
        idata=idata, summary=summary, warnings=messages, fit=fit_result, priors=prior
    )


@dataclasses.dataclass(frozen=True)
class _ChainRun:
    draws: tuple  # z, lp, diverging, n_steps, accept; each (chains, samples, ...)
    step_size: np.ndarray  # per chain, after warmup
    warmup_s: float
    sampling_s: float
    compile_s: float
    n_devices: int
    warmup_leapfrog: float  # mean leapfrog steps per warmup step
    warmup_divergences: int
    groups: tuple  # the chain indices of each device's group

    def leapfrog_step_s(self) -> float:
        """Sampling wall time per leapfrog step: what one gradient of the log density costs
        inside the sampler, NUTS's bookkeeping included. A device's vmapped chains build
        their trees in lockstep (each draw takes as many steps as its longest tree in the
        group) and the devices run side by side, so the wall time is that of the group with
        the most lockstep steps. (Measured from the run: timing a gradient apart would cost
        one more compilation of the model, seconds to tens of seconds.)"""
        steps = np.asarray(self.draws[3])
        lockstep = max(int(np.sum(np.max(steps[g], axis=0))) for g in self.groups)
        return self.sampling_s / max(lockstep, 1)

    def timings(self, t_begin) -> dict:
        """The summary's ``timings`` object (``t_begin``: ``time.monotonic()`` at the start)."""
        return dict(
            leapfrog_step_s=self.leapfrog_step_s(),
            step_size=[float(t) for t in self.step_size],
            devices=self.n_devices,
            compile_s=self.compile_s,
            leapfrog_per_draw=float(np.mean(self.draws[3])),
            leapfrog_per_warmup_step=self.warmup_leapfrog,
            warmup_divergences=self.warmup_divergences,
            warmup_s=self.warmup_s,
            sampling_s=self.sampling_s,
            total_s=time.monotonic() - t_begin,
            xla_loop_kernels=gf_compile.xla_cpu_configured(),
        )


def _short_warmup(warmup) -> list[str]:
    """The warning for a warmup too short for the adaptation's windows (or none)."""
    if 0 < warmup < WARMUP_MIN:
        return [
            f"warmup of {warmup} steps is shorter than the {WARMUP_MIN} of the adaptation's "
            "windows (75 fast + 25 slow + 50 fast): the step size may be far from tuned"
        ]
    return []


#: Steps per call of the compiled chunk program (warmup and sampling alike); a shorter
#: last chunk is padded with steps that leave the chains where they are.
CHUNK = 25


def _chain_devices(devices, chains):
    """The devices the chains are split over: as many of ``devices`` (default: the local
    CPU devices, one per core under ``--xla_force_host_platform_device_count``) as divide
    the number of chains evenly."""
    devices = list(jax.local_devices() if devices is None else devices)
    n = max(d for d in range(1, len(devices) + 1) if chains % d == 0)
    return devices[:n]


def _first_states(z0, start_state):
    """The chains' first NUTS states at ``z0`` (chains, D) from ``start_state``, or None
    when there is none or it fails (None, or a value or gradient that is not finite) at any
    chain's starting point."""
    if start_state is None:
        return None
    import blackjax.mcmc.hmc

    got = [start_state(np.asarray(z, float)) for z in np.asarray(z0)]
    if any(g is None or not (np.isfinite(g[0]) and np.all(np.isfinite(g[1]))) for g in got):
        return None
    return blackjax.mcmc.hmc.HMCState(
        jnp.asarray(z0),
        jnp.asarray([g[0] for g in got], jnp.float64),
        jnp.asarray(np.stack([g[1] for g in got]), jnp.float64),
    )


def _run_chains(
    target,
    chains,
    warmup,
    samples,
    seed,
    max_doublings,
    progress,
    say,
    devices=None,
    target_acceptance=0.8,
):
    """Window adaptation and NUTS sampling of ``chains`` chains in whitened coordinates.

    ``target``: the sampled density (``_Target``, ``_EventTarget``): its ``logdensity`` of
    z, dimension ``D`` and ``start_state``.

    The adaptation is Stan's (blackjax's ``build_schedule`` windows; dual averaging of the
    step size towards acceptance 0.8, a diagonal inverse mass matrix from each slow window's
    Welford estimate), written here from blackjax's public pieces rather than with
    ``blackjax.window_adaptation`` so that warmup and sampling run through ONE compiled
    program (a chunk of ``CHUNK`` steps whose per-step inputs say whether to adapt): one
    compilation instead of two, and progress during the warmup too. Chains are vmapped
    within a group, one group per device (see the comment at the compilation below).
    ``target_acceptance``: the mean acceptance the dual averaging tunes the step size to
    (Stan's ``adapt_delta``; 0.8 as Stan and blackjax by default).

    ``target.start_state``: z -> (log density, gradient) at one point, or None, computed
    without compiling ``logdensity`` (from the least-squares fit's compiled model). When it
    gives finite values at every chain's starting point they are the chains' first state;
    otherwise the first state is ``blackjax.nuts.init``'s, which compiles the log density's
    gradient once more, in a program of its own, besides the chunk (10–20 s on 2 cores).
    Where the sampler's likelihood solves at coarser tolerances than the fit
    (the event posterior), the first state's values are the fit's, a few 1e-6 of the noise
    away: the first warmup step's acceptance sees that difference, and the draws, taken
    after the warmup, do not.
    """
    import blackjax
    from blackjax.adaptation.mass_matrix import mass_matrix_adaptation
    from blackjax.adaptation.step_size import dual_averaging_adaptation
    from blackjax.adaptation.window_adaptation import build_schedule

    logdensity, D = target.logdensity, target.D

    da_init, da_update, da_final = dual_averaging_adaptation(target_acceptance)
    mm_init, mm_update, mm_final = mass_matrix_adaptation(True)
    kernel = blackjax.nuts.build_kernel()

    def one_step(carry, inp):
        """One NUTS step of one chain, then (when ``adapt``) one adaptation update."""
        state, da, mm, eps, imm = carry
        key, stage, window_end, adapt, active = inp
        new_state, info = kernel(key, state, logdensity, eps, imm, max_num_doublings=max_doublings)
        acc = jnp.where(jnp.isnan(info.acceptance_rate), 0.0, info.acceptance_rate)
        da_new = da_update(da, acc)
        mm_new = jax.lax.cond(
            stage == 1, lambda m: mm_update(m, new_state.position), lambda m: m, mm
        )
        eps_new, imm_new = jnp.exp(da_new.log_step_size), imm

        def window_close(args):
            da_w, mm_w = args
            mm_w = mm_final(mm_w)
            da_w = da_init(da_final(da_w))
            return da_w, mm_w, jnp.exp(da_w.log_step_size), mm_w.inverse_mass_matrix

        da_new, mm_new, eps_new, imm_new = jax.lax.cond(
            window_end, window_close, lambda a: (*a, eps_new, imm_new), (da_new, mm_new)
        )
        adapted = (new_state, da_new, mm_new, eps_new, imm_new)
        sampled = (new_state, da, mm, eps, imm)
        out = jax.tree.map(lambda a, b: jnp.where(adapt, a, b), adapted, sampled)
        out = jax.tree.map(lambda a, b: jnp.where(active, a, b), out, carry)
        record = (
            new_state.position,
            new_state.logdensity,
            info.is_divergent,
            info.num_integration_steps,
            acc,
        )
        return out, record

    def chunk_one_chain(carry, keys, stage, window_end, adapt, active):
        return jax.lax.scan(one_step, carry, (keys, stage, window_end, adapt, active))

    devs = _chain_devices(devices, chains)
    groups = np.array_split(np.arange(chains), len(devs))

    def chunk_local(carry, keys, stage, window_end, adapt, active):
        return jax.vmap(chunk_one_chain, in_axes=(0, 0, None, None, None, None))(
            carry, keys, stage, window_end, adapt, active
        )

    key = jax.random.PRNGKey(seed)
    k_init, k_run = jax.random.split(key)
    z0 = 0.5 * jax.random.normal(k_init, (chains, D))
    states = _first_states(z0, target.start_state)
    if states is None:
        # One compiled program (an eager vmap would run the log density op by op, compiling
        # each operation and the model once more on its own).
        states = gf_compile.jit(jax.vmap(lambda x: blackjax.nuts.init(x, logdensity)))(z0)
    da0 = jax.vmap(da_init)(jnp.ones(chains))
    mm0 = jax.vmap(lambda _: mm_init(D))(jnp.arange(chains))
    carry0 = (states, da0, mm0, jnp.ones(chains), jnp.ones((chains, D)))

    n_total = warmup + samples
    schedule = np.zeros((n_total, 2), int)
    if warmup:
        schedule[:warmup] = np.asarray(build_schedule(warmup), int)
    adapt_flags = np.arange(n_total) < warmup
    keys = np.asarray(jax.random.split(k_run, n_total * chains)).reshape(chains, n_total, -1)

    def args_for(g, lo, hi):
        n = hi - lo
        idx = np.concatenate([np.arange(lo, hi), np.full(CHUNK - n, hi - 1, int)])
        active = np.arange(CHUNK) < n
        return (
            keys[groups[g]][:, idx],
            schedule[idx, 0],
            schedule[idx, 1].astype(bool) & active,
            adapt_flags[idx],
            active,
        )

    # One group of chains per device, each an independent single-device program dispatched
    # asynchronously, so the devices (CPU cores) run side by side and each one's while loops
    # stop when its own chains are done. (Not jax.shard_map: equinox's closure-converted
    # functions inside the solvers' implicit derivatives refuse the manual-axis shardings
    # of its tracers.) The chunk is traced once, to a jaxpr, and compiled for each device in
    # parallel threads.
    say(
        f"NUTS: {chains} chains on {len(devs)} device(s), {warmup} warmup + {samples} draws "
        "(compiling first)"
    )
    t0 = time.monotonic()
    carries = [
        jax.device_put(jax.tree.map(lambda x, ix=ix: x[ix], carry0), d)
        for ix, d in zip(groups, devs, strict=True)
    ]
    closed, out_shape = jax.make_jaxpr(chunk_local, return_shape=True)(
        carries[0], *args_for(0, 0, min(CHUNK, n_total))
    )
    flat_chunk = gf_compile.jit(jax.extend.core.jaxpr_as_fun(closed))
    out_tree = jax.tree.structure(out_shape)

    def placed_args(g, lo, hi):
        """The flat arguments of group g's chunk of steps lo..hi, on its device."""
        flat = jax.tree.leaves((carries[g], args_for(g, lo, hi)))
        return [jax.device_put(x, devs[g]) for x in flat]

    def compile_for(g):
        return flat_chunk.lower(*placed_args(g, 0, min(CHUNK, n_total))).compile()

    with concurrent.futures.ThreadPoolExecutor(len(devs)) as pool:
        compiled = list(pool.map(compile_for, range(len(devs))))
    compile_s = time.monotonic() - t0

    def run_chunk(g, lo, hi):
        return jax.tree.unflatten(out_tree, compiled[g](*placed_args(g, lo, hi)))

    records = []
    warm_steps, warm_div = [], []
    timings = {}
    for phase, lo, hi, desc in (
        ("warmup", 0, warmup, "NUTS warmup (steps per chain)"),
        ("sampling", warmup, n_total, "NUTS sampling (draws per chain)"),
    ):
        t = time.monotonic()
        bar = _bar(progress, hi - lo, desc)
        if phase == "sampling":
            # the adapted step size: dual averaging's running average, as Stan and blackjax
            for g in range(len(devs)):
                st, da, mm, _, imm = carries[g]
                carries[g] = (st, da, mm, jax.vmap(da_final)(da), imm)
        for a in range(lo, hi, CHUNK):
            b = min(a + CHUNK, hi)
            outs = [run_chunk(g, a, b) for g in range(len(devs))]  # dispatched, not awaited
            carries = [o[0] for o in outs]
            if phase == "sampling":
                rec = [jax.tree.map(lambda x, n=b - a: np.asarray(x)[:, :n], o[1]) for o in outs]
                records.append(jax.tree.map(lambda *xs: np.concatenate(xs), *rec))
            else:
                for o in outs:
                    warm_steps.append(np.asarray(o[1][3])[:, : b - a])
                    warm_div.append(np.asarray(o[1][2])[:, : b - a])
            bar.update(b - a)
        bar.close()
        timings[phase] = time.monotonic() - t
    draws = tuple(np.concatenate(p, axis=1) for p in zip(*records, strict=True))
    step_size = np.concatenate([np.asarray(c[3]) for c in carries])
    return _ChainRun(
        draws=draws,
        step_size=step_size,
        warmup_s=timings["warmup"],
        sampling_s=timings["sampling"],
        compile_s=compile_s,
        n_devices=len(devs),
        warmup_leapfrog=float(np.mean(np.concatenate(warm_steps, axis=None)))
        if warm_steps
        else 0.0,
        warmup_divergences=int(sum(np.sum(d) for d in warm_div)),
        groups=tuple(groups),
    )


def _arviz():
    # ArviZ 0.23 announces its 1.0 refactor with a FutureWarning on import; the API used
    # here (InferenceData, hdi, rhat, ess) is the 0.x one, pinned below 1 in pyproject.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        import arviz

    return arviz


def _summarise(az, idata, names, prior, chains, samples):
    post = idata.posterior
    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        # a chain that never moved has zero variance: ArviZ divides by it; the failed
        # diagnostic is reported below in words instead
        warnings.simplefilter("ignore", RuntimeWarning)
        hdi = az.hdi(idata, hdi_prob=0.95, var_names=names)
        rhat = az.rhat(idata, var_names=names)
        ess = az.ess(idata, var_names=names, method="bulk")
    div = int(np.asarray(idata.sample_stats["diverging"]).sum())
    out = dict(mean={}, sd={}, hdi_95={}, prior_95={}, rhat={}, ess_bulk={})
    for name in names:
        v = np.asarray(post[name])
        out["mean"][name] = float(v.mean())
        out["sd"][name] = float(v.std(ddof=1))
        out["hdi_95"][name] = [float(t) for t in np.asarray(hdi[name])]
        out["prior_95"][name] = [float(t) for t in prior[name].interval(0.95)]
        out["rhat"][name] = _finite(float(rhat[name]))  # None with one chain
        out["ess_bulk"][name] = _finite(float(ess[name]))
    out["draws"] = int(chains * samples)
    out["divergences"] = div
    messages = []
    if chains < 2:
        messages.append("one chain: R-hat cannot be computed; run --chains 2 or more")
    for name in names:
        if chains >= 2 and out["rhat"][name] is None:
            messages.append(
                f"R-hat of {name} cannot be computed (a chain did not move); "
                "run longer (--warmup, --samples)"
            )
        elif chains >= 2 and not out["rhat"][name] <= RHAT_MAX:
            messages.append(
                f"R-hat of {name} is {out['rhat'][name]:.3f} > {RHAT_MAX}: "
                "the chains disagree; run longer (--warmup, --samples)"
            )
        if not (out["ess_bulk"][name] or 0.0) >= ESS_PER_CHAIN_MIN * chains:
            messages.append(
                f"only {out['ess_bulk'][name] or 0:.0f} effective draws of {name} "
                f"(want {ESS_PER_CHAIN_MIN} per chain, {ESS_PER_CHAIN_MIN * chains}); "
                "run longer (--samples)"
            )
    if div:
        messages.append(
            f"{div} divergent transitions of {chains * samples} draws: the intervals may be "
            "biased; more --warmup, or a tighter prior"
        )
    return out, messages


def _finite(x):
    return x if math.isfinite(x) else None


class _Say:
    def __init__(self, enabled):
        self.enabled = enabled

    def __call__(self, text):
        if self.enabled:
            sys.stderr.write(f"[granfric fit] {text}\n")
            sys.stderr.flush()


def _bar(enabled, total, desc):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, file=sys.stderr, leave=False)


# ---------------------------------------------------------------------- output
def _label(name):
    # F1_sd, F0_sd: the event posterior's spreads of the thresholds and levels
    unit = {**PARAM_UNITS, "F1_sd": "Mg", "F0_sd": "Mg"}.get(name, "")
    return f"{name} ({unit})" if unit else name


def _prior_density(prior, p):
    """Prior density of p (1/unit) at ``p``: exp(logpdf(log p))/p, normalised over the
    prior's 99.99 % interval."""
    lo, hi = prior.interval(0.9999)
    grid = np.linspace(math.log(max(lo, 1e-300)), math.log(hi), 4001)
    dens = np.exp(np.asarray(prior.logpdf(jnp.asarray(grid))))
    norm = np.trapezoid(dens, grid)
    p = np.asarray(p, float)
    out = np.zeros_like(p)
    pos = p > 0
    out[pos] = np.exp(np.asarray(prior.logpdf(jnp.asarray(np.log(p[pos]))))) / p[pos] / norm
    return out


def plot_corner(result) -> bytes:
    """Corner plot (PNG bytes) of the reported parameters: histograms of each marginal with
    its prior density and 95 % HDI on the diagonal, pairwise draws below.

    Hand-written rather than ``arviz.plot_pair``: it overlays the prior on each marginal
    (the comparison the posterior exists for) and labels the axes with units.
    """
    import io

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    names = list(result.summary["mean"])
    post = result.idata.posterior
    draws = {n: np.asarray(post[n]).ravel() for n in names}
    k = len(names)
    fig, axes = plt.subplots(k, k, figsize=(2.3 * k + 0.6, 2.3 * k + 0.6), squeeze=False)
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            ax = axes[i, j]
            if j > i:
                ax.set_axis_off()
                continue
            if i == j:
                v = draws[a]
                lo, hi = np.quantile(v, [0.001, 0.999])
                pad = 0.1 * (hi - lo) or 0.1 * abs(lo) or 1.0
                edges = np.linspace(lo - pad, hi + pad, 40)
                ax.hist(v, bins=edges, density=True, color="C0", alpha=0.7, label="posterior")
                ax.plot(edges, _prior_density(result.priors[a], edges), color="C1", label="prior")
                for t in result.summary["hdi_95"][a]:
                    ax.axvline(t, color="k", lw=0.8, ls="--")
                ax.set_yticks([])
                ax.set_ylabel("density" if j == 0 else "")
                if i == 0:
                    ax.legend(fontsize=7, loc="upper right")
            else:
                ax.plot(draws[b], draws[a], ".", ms=1.5, alpha=0.3, color="C0")
                ax.set_ylabel(_label(a) if j == 0 else "")
            ax.set_xlabel(_label(b) if i == k - 1 else "")
            ax.tick_params(labelsize=7)
    fig.suptitle("Posterior (NUTS draws, all chains); prior in orange, 95 % HDI dashed")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def plot_traces(result) -> bytes:
    """Trace plot (PNG bytes): each reported parameter against draw number, one line per
    chain, divergent draws marked (the ArviZ trace layout, with units on the axes)."""
    import io

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    names = list(result.summary["mean"])
    post = result.idata.posterior
    div = np.asarray(result.idata.sample_stats["diverging"], bool)
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.8 * len(names) + 0.6), squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        v = np.asarray(post[name])
        for c in range(v.shape[0]):
            ax.plot(v[c], lw=0.6, color=f"C{c % 10}", label=f"chain {c}")
            d = np.flatnonzero(div[c])
            ax.plot(d, v[c, d], "x", color="r", ms=4)
        ax.set_ylabel(_label(name))
        ax.set_title(
            f"{name}: R-hat {result.summary['rhat'][name] or math.nan:.3f}, "
            f"ess_bulk {result.summary['ess_bulk'][name] or math.nan:.0f}",
            fontsize=8,
        )
    axes[-1, 0].set_xlabel("draw (after warmup)")
    axes[0, 0].legend(fontsize=7, ncol=4, loc="upper right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def write_posterior(out_dir, result, *, force: bool = False):
    """Write ``posterior.nc`` (ArviZ netCDF), ``posterior.json`` (the summary),
    ``posterior_corner.png`` and ``posterior_trace.png`` into ``out_dir``, atomically.

    Returns:
        The list of paths written.
    """
    import json
    import os
    import tempfile
    from pathlib import Path

    from granfric._io import _new_file_mode, atomic_write_bytes, atomic_write_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / n for n in ("posterior.nc", "posterior.json", "posterior_corner.png")]
    paths.append(out / "posterior_trace.png")
    if not force:
        for p in paths:
            if p.exists():
                raise FileExistsError(f"{p} exists; pass --force to overwrite it")
    fd, tmp = tempfile.mkstemp(prefix=".posterior.", suffix=".nc.tmp", dir=out)
    os.close(fd)
    try:
        result.idata.to_netcdf(tmp)
        os.chmod(tmp, _new_file_mode())  # mkstemp's file is owner-only; a plain open()'s is not
        os.replace(tmp, paths[0])
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    atomic_write_text(paths[1], json.dumps(result.summary, indent=2) + "\n", force=True)
    atomic_write_bytes(paths[2], plot_corner(result), force=True)
    atomic_write_bytes(paths[3], plot_traces(result), force=True)
    return paths


def summary_table(result) -> str:
    """Plain-text table of the posterior summary (the CLI's non-JSON output)."""
    s = result.summary
    lines = [
        f"posterior: NUTS, {s['settings']['chains']} chains x {s['settings']['samples']} draws "
        f"(warmup {s['settings']['warmup']}), {s['divergences']} divergences, "
        f"{s['timings']['leapfrog_per_draw']:.1f} leapfrog steps per draw",
        f"  {'param':<12} {'mean':>11} {'sd':>10} {'95% HDI':>25} {'prior 95%':>25} "
        f"{'R-hat':>6} {'ess':>6}",
    ]
    for name in s["mean"]:
        h, p = s["hdi_95"][name], s["prior_95"][name]
        lines.append(
            f"  {name:<12} {s['mean'][name]:11.5g} {s['sd'][name]:10.3g} "
            f"{'[' + format(h[0], '.4g') + ', ' + format(h[1], '.4g') + ']':>25} "
            f"{'[' + format(p[0], '.4g') + ', ' + format(p[1], '.4g') + ']':>25} "
            f"{s['rhat'][name] or math.nan:6.3f} {s['ess_bulk'][name] or math.nan:6.0f}"
        )
    return "\n".join(lines)
