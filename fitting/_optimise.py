"""Fitting α, b, F0, F1 (and optionally n) to a dataset.

``fit(dataset, ...)`` builds a :class:`~fitting.FitProblem`, starts the nuisance
parameters on a grid (``FitProblem.init_nuisances``), minimises with Levenberg–Marquardt
(default) or Adam then L-BFGS (optax), re-grids the nuisances at the fitted
parameters and refits if that lowers the loss (a periodic signal's time offset can lock
onto the wrong cycle from a poor start), optionally from several starts, and returns a
:class:`FitResult` with Gauss–Newton uncertainties (``fitting._uncertainty``).
Details and the measurements behind the defaults: docs/fitting.md.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence

import jax.numpy as jnp
import numpy as np
import optimistix as optx

from granfric._progress import progress_bar

from ._problem import DEFAULT_FREE, PARAM_NAMES, PARAM_UNITS, FitProblem
from ._uncertainty import gauss_newton

#: Huber threshold in units of the robust residual scale 1.4826·median|r| (95 % efficiency
#: for Gaussian noise).
HUBER_C = 1.345
#: Levenberg–Marquardt stopping tolerances (see ``_run_lm``).
LM_RTOL = 1e-8
LM_ATOL = 1e-8
#: Perturbation of a multi-start: each free parameter times exp(U(−ln 2, ln 2)).
START_SPREAD = math.log(2.0)


@dataclasses.dataclass
class FitResult:
    """The outcome of :func:`fit` (plain Python values, SI / M g units).

    Attributes:
        params: every friction parameter (fitted and fixed), name -> value.
        free: names of the fitted parameters.
        stderr: fitted name -> standard error, or None where not identifiable.
        identifiable: fitted name -> bool.
        correlation: fitted name -> fitted name -> correlation (None where undefined).
        loss: ½ Σ r̃² at the optimum (r̃: weighted residuals, Huber-transformed for
            ``loss="huber"``).
        converged: the optimiser's stopping criterion was met.
        iterations: optimiser iterations of the best start (all passes).
        grad_norm: ‖Jᵀr̃‖∞ at the optimum (θ: log parameters and scaled nuisances).
        rel_step: the last step's max |Δθ|/(1+|θ|).
        n_points: number of data points.
        curves: per-curve residual summaries (see ``FitProblem.curve_summaries``).
        nuisances: list of dicts (file, name, value, unit).
        uncertainty: the full output of ``fitting._uncertainty.gauss_newton``.
        settings: method, optimizer, loss, huber_scale, starts, init, seed.
        theta: the optimum θ (for ``FitProblem`` evaluations).
        elapsed_s: wall time of the fit.
    """

    params: dict
    free: tuple
    stderr: dict
    identifiable: dict
    correlation: dict
    loss: float
    converged: bool
    iterations: int
    grad_norm: float
    rel_step: float
    n_points: int
    curves: list
    nuisances: list
    uncertainty: dict
    settings: dict
    theta: np.ndarray
    elapsed_s: float

    def as_json(self) -> dict:
        """The CLI's ``--json`` object (see docs/fitting.md)."""
        fitted = {name: self.params[name] for name in self.free}
        return dict(
            params=fitted,
            stderr=dict(self.stderr),
            identifiable=dict(self.identifiable),
            correlation=self.correlation,
            fixed={k: v for k, v in self.params.items() if k not in self.free},
            units={name: PARAM_UNITS[name] for name in self.params},
            loss=self.loss,
            converged=self.converged,
            iterations=self.iterations,
            grad_norm=self.grad_norm,
            rel_step=self.rel_step,
            n_points=self.n_points,
            s2=self.uncertainty["s2"],
            curves=self.curves,
            nuisances=self.nuisances,
            settings=self.settings,
            elapsed_s=self.elapsed_s,
        )


class _Progress:
    """The fit's status on one tqdm line on stderr: run, iteration and loss.

    The optimisers report free text (their iteration and loss), so the line is tqdm's
    description-only form rather than a bar; tqdm handles the terminal (off when
    stderr is not one, see ``granfric._progress``) and the refresh rate.
    """

    def __init__(self, enabled: bool):
        self.bar = progress_bar(
            None,
            "[granfric fit]",
            enabled=enabled,
            delay=0.5,
            bar_format="{desc} [{elapsed}]",
        )

    def update(self, text: str, force: bool = False):
        self.bar.set_description_str(f"[granfric fit] {text}", refresh=False)
        self.bar.update(1)
        if force:
            self.bar.refresh()

    def close(self):
        self.bar.close()


# ---------------------------------------------------------------------- optimisers
# Both optimisers run on the host, calling the problem's one compiled model (the value, or
# the value and its forward-mode Jacobian, chosen at run time). Handing the model to
# optimistix or to optax's line search instead would trace it into their own compiled loops
# (or, behind a jax.pure_callback, call JAX from inside a callback, which can deadlock): a
# second model compilation, about 10–20 s on 2 cores, a third of a whole fit's time budget
# (docs/fitting.md). The iterations themselves are a 12-column least-squares problem, cheap
# in numpy. "optimistix-lm" pays that compilation once, of the model with its Jacobian
# (FitProblem.residual_function_with_jacobian), not of JAX's linearization of the solvers.


def _run_lm(problem, theta, scale, max_steps, progress, label):
    """Levenberg–Marquardt with Marquardt's diagonal scaling and Nielsen's damping update.

    Each step solves min ‖J δ + r‖² + μ ‖D δ‖² (D² = diag JᵀJ) by least squares on the
    augmented system; a step is accepted when the gain ratio ρ (actual over predicted
    decrease of ½‖r‖²) is positive. Converged when max|δ_i|/(rtol(1+|θ_i|)) <= 1
    (relative step), or ‖Jᵀr‖∞ <= atol (1 + ½‖r‖²), or an accepted step lowers ½‖r‖² by
    less than rtol² relative.
    """
    theta = np.array(theta, float)
    r, J = problem.value_and_jacobian(theta, scale)
    f = 0.5 * float(r @ r)
    JtJ = J.T @ J
    d2 = np.maximum(np.diag(JtJ), 1e-12 * max(np.max(np.diag(JtJ)), 1e-300))
    mu, nu = 1e-3, 2.0
    converged, rel_step, steps = False, math.nan, 0
    for steps in range(1, max_steps + 1):
        g = J.T @ r
        if np.max(np.abs(g)) <= LM_ATOL * (1.0 + f):
            converged = True
            break
        A = np.vstack([J, np.diag(np.sqrt(mu * d2))])
        rhs = np.concatenate([-r, np.zeros(theta.size)])
        delta = np.linalg.lstsq(A, rhs, rcond=None)[0]
        rel_step = float(np.max(np.abs(delta) / (1.0 + np.abs(theta))))
        if rel_step <= LM_RTOL:
            converged = True
            break
        trial = theta + delta
        r_new = problem.residuals(trial, scale)
        f_new = 0.5 * float(r_new @ r_new)
        predicted = -(g @ delta + 0.5 * delta @ (JtJ @ delta))
        rho = (f - f_new) / predicted if predicted > 0 else -1.0
        if np.isfinite(f_new) and rho > 0:
            small = (f - f_new) <= LM_RTOL**2 * f
            theta = trial
            r, J = problem.value_and_jacobian(theta, scale)
            f = 0.5 * float(r @ r)
            JtJ = J.T @ J
            d2 = np.maximum(d2, np.diag(JtJ))
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if small:
                converged = True
                break
        else:
            mu *= nu
            nu *= 2.0
        if progress is not None:
            progress.update(f"{label} LM iter {steps:3d}  loss {f:.6g}  damping {mu:.1e}")
    return theta, converged, steps, rel_step


def _run_adam_lbfgs(
    problem, theta, scale, max_steps, progress, label, adam_steps=100, adam_lr=0.02, gtol=1e-6
):
    """Adam (``adam_steps`` steps), then L-BFGS (optax's ``scale_by_lbfgs`` direction with
    a backtracking Armijo line search) on ½‖r‖², the gradient Jᵀr from the forward-mode
    Jacobian. Converged when ‖∇‖∞ <= gtol (1 + loss), or a step changes θ by less than
    1e-10 relative and the loss by less than 1e-14 relative."""
    import optax  # only this optimiser uses it; not imported for every ``granfric fit``

    def value_and_grad(y):
        r, J = problem.value_and_jacobian(y, scale)
        return 0.5 * float(r @ r), J.T @ r

    def value(y):
        r = problem.residuals(y, scale)
        return 0.5 * float(r @ r)

    y = jnp.asarray(theta, float)
    adam = optax.adam(adam_lr)
    opt_state = adam.init(y)
    steps = 0
    for i in range(adam_steps):
        f, grad = value_and_grad(np.asarray(y))
        updates, opt_state = adam.update(jnp.asarray(grad), opt_state, y)
        y = optax.apply_updates(y, updates)
        steps += 1
        if progress is not None:
            progress.update(f"{label} Adam iter {i + 1:3d}  loss {f:.6g}")
    lbfgs = optax.scale_by_lbfgs()
    opt_state = lbfgs.init(y)
    converged, rel_step = False, math.nan
    f, grad = value_and_grad(np.asarray(y))
    for i in range(max_steps):
        direction, opt_state = lbfgs.update(jnp.asarray(grad), opt_state, y)
        direction = -np.asarray(direction)
        slope = float(grad @ direction)
        if slope >= 0:  # not a descent direction: fall back to steepest descent
            direction, slope = -grad, -float(grad @ grad)
        step = 1.0
        for _ in range(30):
            f_try = value(np.asarray(y) + step * direction)
            if np.isfinite(f_try) and f_try <= f + 1e-4 * step * slope:
                break
            step *= 0.5
        y_new = jnp.asarray(np.asarray(y) + step * direction)
        f_new, grad = value_and_grad(np.asarray(y_new))
        rel_step = float(jnp.max(jnp.abs(y_new - y) / (1.0 + jnp.abs(y))))
        rel_loss = abs(f - f_new) / max(abs(f), 1e-300)
        y, f = y_new, f_new
        steps += 1
        if progress is not None:
            progress.update(f"{label} L-BFGS iter {i + 1:3d}  loss {f:.6g}")
        if np.max(np.abs(grad)) < gtol * (1.0 + abs(f)) or (rel_step < 1e-10 and rel_loss < 1e-14):
            converged = True
            break
    return np.asarray(y), converged, steps, rel_step


def _run_optimistix_lm(problem, theta, scale, max_steps, progress, label):
    """optimistix's Levenberg–Marquardt (``optx.least_squares``) on the residual vector.

    The whole solve is one compiled optimistix loop, so it shows no per-iteration progress
    and pays a second compilation of the model (10–20 s on 2 cores); the result is the same
    minimum as ``"lm"``. optimistix linearizes the residuals at each step; it gets them as
    ``FitProblem.residual_function_with_jacobian``, whose derivative is the model's forward
    Jacobian, so its loop carries the model once and its steps use the Jacobian ``"lm"``
    uses (``python benchmarks/bench_fit.py --optimistix``). Converged when optimistix's
    Cauchy criterion holds with rtol = LM_RTOL, atol = LM_ATOL.
    """
    if progress is not None:
        progress.update(f"{label} optimistix LM (compiling, then solving)", force=True)
    residual = problem.residual_function_with_jacobian(None if not math.isfinite(scale) else scale)
    solver = optx.LevenbergMarquardt(rtol=LM_RTOL, atol=LM_ATOL)
    sol = optx.least_squares(
        lambda th, _: residual(th),
        solver,
        jnp.asarray(theta, float),
        max_steps=max_steps,
        throw=False,
    )
    converged = bool(sol.result == optx.RESULTS.successful)
    steps = int(sol.stats["num_steps"])
    new = np.asarray(sol.value)
    rel_step = float(np.max(np.abs(new - theta) / (1.0 + np.abs(theta))))
    return new, converged, steps, rel_step


OPTIMIZERS = {"lm": _run_lm, "adam-lbfgs": _run_adam_lbfgs, "optimistix-lm": _run_optimistix_lm}


def _robust_scale(problem, theta):
    r = problem.residuals(theta)
    r = r[r != 0]
    return float(HUBER_C * 1.4826 * np.median(np.abs(r))) if r.size else 1.0


def _loss(problem, theta, scale):
    r = problem.residuals(theta, None if scale is None else float(scale))
    return 0.5 * float(r @ r)


# ---------------------------------------------------------------------- fit
def fit(
    dataset,
    free: Sequence[str] = DEFAULT_FREE,
    init: Mapping[str, float] | None = None,
    *,
    method: str = "exact",
    optimizer: str = "lm",
    loss: str = "l2",
    starts: int = 1,
    seed: int = 0,
    max_steps: int = 200,
    progress: bool = False,
    problem: FitProblem | None = None,
) -> FitResult:
    """Fit the friction parameters to a dataset.

    Args:
        dataset: a :class:`fitting.Dataset` (``fitting.load_dataset``).
        free: parameters to fit (default α, b, F0, F1; n may be added).
        init: start values (others stay at the paper's values and, if not free, fixed).
        method: "exact" (default) or "smooth" solver.
        optimizer: "lm" (Levenberg–Marquardt on the residual vector, iterated on the host
            around the compiled model), "optimistix-lm" (``optimistix.LevenbergMarquardt``,
            one compiled loop: same minimum, one more model compilation) or "adam-lbfgs"
            (optax Adam, then optax L-BFGS directions with a line search, on ½‖r‖²).
        loss: "l2" or "huber" (threshold ``HUBER_C`` times the robust residual scale).
        starts: number of starts; start 0 is ``init``, the others perturb each free
            parameter by a log-uniform factor in [1/2, 2]; the lowest loss is kept.
        seed: seed of the perturbations.
        max_steps: iteration limit per optimiser run.
        progress: show a tqdm status line on stderr (only when stderr is a terminal).
        problem: a prebuilt :class:`FitProblem` for the same dataset and settings (reuses
            its compiled functions).

    Returns:
        A :class:`FitResult`.

    Example:
        >>> import fitting
        >>> ds = fitting.load_dataset("data/synthetic")      # doctest: +SKIP
        >>> res = fitting.fit(ds)                              # doctest: +SKIP
        >>> round(res.params["alpha"])                         # doctest: +SKIP
        147
    """
    t_begin = time.monotonic()
    if optimizer not in OPTIMIZERS:
        raise ValueError(f"optimizer must be one of {sorted(OPTIMIZERS)}, got {optimizer!r}")
    if loss not in ("l2", "huber"):
        raise ValueError(f"loss must be 'l2' or 'huber', got {loss!r}")
    if starts < 1:
        raise ValueError(f"starts must be >= 1, got {starts}")
    if problem is None:
        problem = FitProblem(dataset, free, init, method=method)
    run = OPTIMIZERS[optimizer]
    bar = _Progress(progress)
    rng = np.random.default_rng(seed)
    nf = problem.n_free

    best = None
    for start in range(starts):
        theta = problem.theta0.copy()
        if start:
            theta[:nf] += rng.uniform(-START_SPREAD, START_SPREAD, nf)
        label = f"start {start + 1}/{starts}"
        theta = problem.init_nuisances(theta)
        scale = math.inf if loss == "l2" else _robust_scale(problem, theta)
        total_steps = 0
        theta, converged, steps, rel_step = run(problem, theta, scale, max_steps, bar, label)
        total_steps += steps
        # Second pass: re-grid the nuisances at the fitted parameters (and, for Huber,
        # re-estimate the scale from the fitted residuals); refit if that helps.
        if loss == "huber":
            scale = _robust_scale(problem, theta)
        regrid = problem.init_nuisances(theta)
        current = _loss(problem, theta, scale)
        if _loss(problem, regrid, scale) < current * (1 - 1e-3) or loss == "huber":
            cand = regrid if _loss(problem, regrid, scale) < current else theta
            cand, c2, s2, r2 = run(problem, cand, scale, max_steps, bar, label + " pass 2")
            total_steps += s2
            if _loss(problem, cand, scale) <= current or loss == "huber":
                theta, converged, rel_step = cand, c2, r2
        value = _loss(problem, theta, scale)
        bar.update(f"{label} done: loss {value:.6g}", force=True)
        if best is None or value < best[0]:
            best = (value, theta, converged, total_steps, rel_step, scale)
    bar.close()
    value, theta, converged, iterations, rel_step, scale = best

    r, J = problem.value_and_jacobian(theta, scale)
    grad_norm = float(np.max(np.abs(J.T @ r)))
    p = problem._params_numpy(theta)
    params = {name: float(getattr(p, name)) for name in PARAM_NAMES}
    sigma_known = loss == "l2" and all(c.sigma is not None for c in problem.curves)
    unc = gauss_newton(
        J, r, problem.free, [params[n] for n in problem.free], nf, sigma_known=sigma_known
    )
    nuis_vals = problem.nuisance_values(theta)
    nuisances = [
        dict(
            file=problem.curves[n.curve].file,
            name=n.name,
            value=float(v),
            unit="m" if n.name == "x_offset" else "s",
        )
        for n, v in zip(problem.nuisances, nuis_vals, strict=True)
    ]
    settings = dict(
        method=problem.method,
        optimizer=optimizer,
        loss=loss,
        huber_scale=None if loss == "l2" else float(scale),
        starts=starts,
        seed=seed,
        init={name: problem.start[name] for name in PARAM_NAMES},
        free=list(problem.free),
        max_steps=max_steps,
    )
    curves = problem.curve_summaries(theta)
    # A fit whose loss, gradient or misfit is not finite has not converged, whatever the
    # optimiser's stopping rule said.
    finite = math.isfinite(value) and math.isfinite(grad_norm)
    finite = finite and all(
        c.get(key) is None or math.isfinite(c[key])
        for c in curves
        for key in ("rms", "rms_weighted")
    )
    converged = bool(converged and finite)
    return FitResult(
        params=params,
        free=tuple(problem.free),
        stderr=unc["stderr"],
        identifiable=unc["identifiable"],
        correlation=unc["correlation"],
        loss=value,
        converged=converged,
        iterations=iterations,
        grad_norm=grad_norm,
        rel_step=rel_step,
        n_points=problem.n_points,
        curves=curves,
        nuisances=nuisances,
        uncertainty=unc,
        settings=settings,
        theta=theta,
        elapsed_s=time.monotonic() - t_begin,
    )
