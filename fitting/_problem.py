"""Weighted residuals of a dataset against the Furukawa–Hayakawa model.

Everything a fit needs is one JAX function of one flat vector θ (``FitProblem.residuals``):

    θ = [log p for p in the free friction parameters] + [scaled nuisance parameters]

The residuals themselves are defined by the residual families of ``fitting._residuals``
(one per curve family; docs/fitting.md); ``FitProblem`` groups the curves by family through
the registry ``FAMILY_OF_KIND`` and evaluates the model with two solver calls over a batch
per residual evaluation, whatever the number of curves and families:

1. the cycle solver over every apparatus the families ask for (each point of a
   ``period_vs_V``/``amplitude_vs_V`` curve, the apparatus of each time-resolved curve);
2. the trajectory solver over every family's trajectories, at the model times each family
   computes from the cycles and its nuisances, padded to one length.

On CPU each batch is solved one point after another (``jax.lax.map``), elsewhere vmapped
(``FitProblem._one_after_another``).

Residuals are weighted, r = (model − data)/σ; a point the model cannot produce (steady
sliding where the data has a period, a failed solve) gets the finite residual ``PENALTY``
instead of NaN, with zero gradient.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from collections.abc import Mapping, Sequence

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import granfric as gf
from granfric import _compile as gf_compile
from granfric import _exported as gf_exported
from granfric._checks import each_point
from granfric._params import paper_params_dict

from ._data import Dataset
from ._residuals import FAMILIES, FAMILY_OF_KIND, Nuisance, huber_residual
from ._residuals._base import PENALTY, TimeResolvedResidual

#: Fewest points of the dense model grid the nuisance search interpolates (per curve).
MIN_SHIFT_SAMPLES = 256

#: Friction parameters a fit may free, in θ order, with their units.
PARAM_NAMES = ("alpha", "b", "F0", "F1", "n")
PARAM_UNITS = {"alpha": "1/s", "b": "kg/s", "F0": "Mg", "F1": "Mg", "n": ""}
DEFAULT_FREE = ("alpha", "b", "F0", "F1")


def _rows(tree, start, stop):
    return jax.tree.map(lambda a: a[start:stop], tree)


#: |F/(M g)| beyond which a force or deflection series is refused: no friction force is a
#: thousand plate weights (the same bound as the event catalogue and the event fit).
ABSURD_FORCE = 1e3


def _check_values(curve, g):
    """Refuse non-finite values, and force or deflection series with absurd forces, before
    anything is fitted: such data gives non-finite residuals, not a fit."""
    x, y = np.asarray(curve.x, float), np.asarray(curve.y, float)
    if x.size == 0:
        raise ValueError(f"{curve.file}: the curve has no points; expected at least one")
    bad = ~(np.isfinite(x) & np.isfinite(y))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"{curve.file}: point {i} is (x, y) = ({x[i]!r}, {y[i]!r}): expected finite values"
        )
    if curve.kind in ("force_series", "deflection_series"):
        F = y if curve.kind == "force_series" else curve.k * y / (curve.M * g)
        big = ~(np.abs(F) <= ABSURD_FORCE)
        if big.any():
            i = int(np.argmax(big))
            raise ValueError(
                f"{curve.file}: force F/(M g) = {F[i]:.6g} at t = {x[i]:.6g} s is absurd for "
                f"friction (expected |F/(M g)| <= {ABSURD_FORCE:g}); check the units"
            )


class FitProblem:
    """A dataset, a choice of free parameters and a method, as one residual function of θ.

    Args:
        dataset: a loaded :class:`fitting.Dataset` (or any object with ``curves`` and ``g``).
        free: names of the friction parameters to fit (subset of ``PARAM_NAMES``).
        init: starting (and, for the others, fixed) values; default the paper's.
        method: "exact" (event-driven solver) or "smooth" (smoothed ODE).
        smoothing: smoothing scale of the smooth method.

    Attributes:
        residuals(θ): weighted residual vector (padded entries are 0), jitted, forward-mode
            differentiable (the solvers run with ``diffrax.ForwardMode``).
        theta0: the starting θ (nuisances at their initial values, see ``init_nuisances``).
        families: the residual families (``fitting._residuals``) holding the curves.
        nuisances: the nuisance parameters, in θ order (by curve).
    """

    def __init__(
        self,
        dataset: Dataset,
        free: Sequence[str] = DEFAULT_FREE,
        init: Mapping[str, float] | None = None,
        *,
        method: str = "exact",
        smoothing: float = 1e-4,
    ):
        free = tuple(free)
        unknown = [name for name in free if name not in PARAM_NAMES]
        if unknown or not free or len(set(free)) != len(free):
            raise ValueError(
                f"free parameters must be distinct names from {', '.join(PARAM_NAMES)}; "
                f"got {','.join(free) or 'none'}"
            )
        if method not in ("exact", "smooth"):
            raise ValueError(f"method must be 'exact' or 'smooth', got {method!r}")
        values = paper_params_dict()
        for name, value in (init or {}).items():
            if name not in PARAM_NAMES:
                raise ValueError(f"unknown parameter {name!r} in init; known: {PARAM_NAMES}")
            values[name] = float(value)
        gf.FrictionParams(**values)  # checks the start, naming field, value and unit
        for name in free:
            if not values[name] > 0:
                raise ValueError(
                    f"{name} = {values[name]} {PARAM_UNITS[name]} cannot be fitted in log space; "
                    "start it at a value > 0"
                )
        self.free = free
        self.start = dict(values)
        self.method = method
        self.smoothing = smoothing
        self.g = float(dataset.g)
        self.curves = tuple(dataset.curves)
        if not self.curves:
            raise ValueError("the dataset has no curves to fit")
        for c in self.curves:
            _check_values(c, self.g)
        self._build_families()
        self._memo = {}
        self._nuis_start = np.zeros(len(self.nuisances) + 1)
        self._nuis_unit = np.zeros(len(self.nuisances) + 1)
        self._build_functions()
        self._set_nuisance_units()

    # ------------------------------------------------------------------ layout (numpy)
    def _build_families(self):
        unknown = sorted({c.kind for c in self.curves if c.kind not in FAMILY_OF_KIND})
        if unknown:
            raise ValueError(
                f"no residual for curve kind(s) {', '.join(unknown)}; "
                f"known: {', '.join(FAMILY_OF_KIND)}"
            )
        members = {family: [] for family in FAMILIES}
        for i, c in enumerate(self.curves):
            members[FAMILY_OF_KIND[c.kind]].append(i)
        present = [(family, idx) for family, idx in members.items() if idx]
        lengths = [
            self.curves[i].x.size for family, idx in present if family.has_trajectories for i in idx
        ]
        floors = [family.min_length for family, _ in present if family.has_trajectories]
        self.L = max(lengths + floors) if lengths else 0
        self.families = [
            family([self.curves[i] for i in idx], idx, self.L) for family, idx in present
        ]
        # Where each curve lives: (family number, row in the family).
        self._where = {}
        for f, fam in enumerate(self.families):
            for j, i in enumerate(fam.indices):
                self._where[i] = (f, j)
        # Nuisances in θ, ordered by curve; each family's local numbers map to θ slots
        # (−1, an empty slot, maps to the last entry of the nuisance vector, fixed at 0).
        entries = sorted(
            (n.curve, f, local, n)
            for f, fam in enumerate(self.families)
            for local, n in enumerate(fam.nuisances)
        )
        self.nuisances: list[Nuisance] = [e[3] for e in entries]
        self._nuisance_home = [(e[1], e[2]) for e in entries]
        slot = {(f, local): k for k, (f, local) in enumerate(self._nuisance_home)}
        blank = len(self.nuisances)
        self._nuis_index = [
            np.array(
                [
                    [slot[(f, int(n))] if n >= 0 else blank for n in row]
                    for row in fam.nuisance_index
                ],
                int,
            ).reshape(fam.nuisance_index.shape)
            for f, fam in enumerate(self.families)
        ]
        self.n_points = int(sum(c.x.size for c in self.curves))
        self.n_free = len(self.free)
        self.theta0 = np.concatenate(
            [np.log([self.start[n] for n in self.free]), np.zeros(len(self.nuisances))]
        )

    def _set_nuisance_units(self):
        """Units from the start's cycles: ``unit_from`` of each nuisance's curve (time
        offsets in periods, τ0 in slip durations); the curve's x span where the start does
        not stick-slip."""
        out = self.evaluate(self.theta0)
        self.n_residuals = int(sum(np.size(o["r"]) for o in out.values()))
        for k, n in enumerate(self.nuisances):
            if n.unit_from is None:
                continue
            f, j = self._where[n.curve]
            block = out[self.families[f].name]
            period = float(block["period"][j])
            unit = float(block[n.unit_from][j])
            if not (math.isfinite(period) and period > 0):
                unit = float(np.ptp(self.curves[n.curve].x)) or 1.0
            self.nuisances[k] = dataclasses.replace(n, unit=unit)
        self._nuis_start = np.array([n.start for n in self.nuisances] + [0.0])
        self._nuis_unit = np.array([n.unit for n in self.nuisances] + [0.0])

    # ------------------------------------------------------------------ model (JAX)
    def params_of(self, theta) -> gf.FrictionParams:
        """The friction parameters at θ (free ones from exp(θ), the others fixed)."""
        values = dict(self.start)
        for j, name in enumerate(self.free):
            values[name] = jnp.exp(theta[j])
        return gf.FrictionParams(**values)

    def nuisance_values(self, theta) -> np.ndarray:
        """Nuisance parameters at θ in their units (s or m), in ``self.nuisances`` order."""
        th = np.asarray(theta)[self.n_free :]
        return np.array([n.start + n.unit * t for n, t in zip(self.nuisances, th, strict=True)])

    def _build_functions(self):
        method, smoothing, g, families = self.method, self.smoothing, self.g, self.families
        adjoint = diffrax.ForwardMode()

        if method == "exact":

            def cycle_fn(p, app):
                return gf.stick_slip_cycle(p, app, adjoint=adjoint)

            def traj_fn(p, app, ts):
                return gf.simulate_exact(p, app, ts, adjoint=adjoint)

        else:

            def cycle_fn(p, app):
                return gf.smooth_cycle(p, app, smoothing=smoothing, adjoint=adjoint)

            def traj_fn(p, app, ts):
                return gf.simulate_smooth(p, app, ts, smoothing=smoothing, adjoint=adjoint)

        def apparatus(rows):
            a = jnp.asarray(np.concatenate(rows))
            if not a.shape[0]:
                return None
            return gf.Apparatus(k=a[:, 0], M=a[:, 1], V=a[:, 2], g=jnp.full(a.shape[0], g))

        # Each distinct apparatus is solved once: a period and an amplitude curve at the same
        # (k, M, V), or a time-resolved curve at a point of a *_vs_V curve, share one cycle.
        all_cycle_rows = np.concatenate([fam.cycle_apparatus for fam in families])
        unique_rows, cycle_of_row = np.unique(all_cycle_rows, axis=0, return_inverse=True)
        cycle_of_row = jnp.asarray(cycle_of_row.reshape(-1))
        cycle_apps = apparatus([unique_rows])
        self.n_cycles = (len(all_cycle_rows), len(unique_rows))  # (needed, solved)
        traj_apps = apparatus([fam.trajectory_apparatus for fam in families])
        cycle_at = np.cumsum([0] + [len(fam.cycle_apparatus) for fam in families])
        traj_at = np.cumsum([0] + [len(fam.trajectory_apparatus) for fam in families])
        nuis_index = [jnp.asarray(ix) for ix in self._nuis_index]
        n_free = self.n_free
        xs = tuple(jnp.asarray(fam.xs, jnp.float64) for fam in families)
        # On CPU the points of a batch are solved one after another: a vmapped batch runs
        # every solver loop in lockstep (each takes the steps of its slowest point, carrying
        # every point's state), and vmap's batching of the solvers' nested loops is most of
        # the trace (benchmarks/bench_compile.py --batch; docs/architecture.md). Elsewhere
        # (GPU), and with GRANFRIC_FIT_VMAP=1 (the benchmark's comparison), it is vmapped.
        self._one_after_another = gf_compile.on_cpu() and os.environ.get("GRANFRIC_FIT_VMAP") != "1"
        vmapped = not self._one_after_another

        def raw(theta, xs, nuis_start, nuis_unit):
            """Each family's block (its ``evaluate``) at θ, keyed by family name. With ``xs``
            other than the data x the residuals are meaningless and the model values are
            what is wanted (plots, grids)."""
            p = self.params_of(theta)
            cycles = each_point(lambda a: cycle_fn(p, a), cycle_apps, vmapped=vmapped)
            cycles = jax.tree.map(lambda a: a[cycle_of_row], cycles)
            nuis = nuis_start + nuis_unit * jnp.concatenate([theta[n_free:], jnp.zeros(1)])
            cyc = [_rows(cycles, cycle_at[f], cycle_at[f + 1]) for f in range(len(families))]
            nus = [nuis[ix] for ix in nuis_index]
            times = [
                fam.model_times(p, cyc[f], nus[f], xs[f], g)
                for f, fam in enumerate(families)
                if fam.has_trajectories
            ]
            traj = None
            if times:
                traj = each_point(
                    lambda a, ts: traj_fn(p, a, ts),
                    traj_apps,
                    jnp.concatenate(times),
                    vmapped=vmapped,
                )
            return {
                fam.name: fam.evaluate(
                    p,
                    cyc[f],
                    nus[f],
                    xs[f],
                    None if traj is None else _rows(traj, traj_at[f], traj_at[f + 1]),
                    g,
                )
                for f, fam in enumerate(families)
            }

        def flat(out):
            return jnp.concatenate([jnp.ravel(out[fam.name]["r"]) for fam in families])

        def residuals(theta, huber_scale, nuis_start, nuis_unit):
            return huber_residual(flat(raw(theta, xs, nuis_start, nuis_unit)), huber_scale)

        def model(theta, xs, nuis_start, nuis_unit, huber_scale):
            """(r, J, blocks) at ``xs`` (the data x for residuals), J = ∂r/∂θ in forward
            mode. One program for residuals, Jacobians and model values at other x (plots,
            the nuisance search), so a process traces, compiles (and, with the cache on,
            stores) one executable. It always computes J: a program with a value-only branch
            beside it compiled 19 % longer (23.7 s against 19.2 s for data/synthetic), and a
            value with J costs about three values alone (its tangents batched), which an LM
            fit pays only at rejected trial steps: an accepted trial's J is the one the next
            step needs (``_call_model`` remembers it)."""

            def f(th):
                out = raw(th, xs, nuis_start, nuis_unit)
                r = huber_residual(flat(out), huber_scale)
                return r, (r, out)

            J, (r, out) = jax.jacfwd(f, has_aux=True)(theta)
            return r, J, out

        args = (
            jnp.asarray(self.theta0, jnp.float64),
            xs,
            self._nuis_start,
            self._nuis_unit,
            jnp.asarray(math.inf, jnp.float64),
        )
        self._model = gf_exported.exported_jit(model, args, self._program_key(), "fit-model")
        self._residuals_traceable = residuals
        self._model_traceable = model
        self._xs = xs

    def _program_key(self) -> str:
        """Everything the traced model depends on besides the code: the curves (content and
        shapes), g, the free parameters, the fixed values, the method and its settings."""
        digest = hashlib.sha256()
        for c in self.curves:
            fields = (
                [(f.name, getattr(c, f.name)) for f in dataclasses.fields(c)]
                if dataclasses.is_dataclass(c)
                else sorted(vars(c).items())
            )
            for name, value in fields:
                if isinstance(value, np.ndarray):
                    digest.update(f"{name}:{value.dtype}:{value.shape}:".encode())
                    digest.update(np.ascontiguousarray(value).tobytes())
                else:
                    digest.update(f"{name}={value!r};".encode())
        settings = (self.g, self.free, sorted(self.start.items()), self.method, self.smoothing)
        settings += (self._one_after_another,)  # the layout changes the program
        digest.update(repr(settings).encode())
        return digest.hexdigest()

    #: Model calls at the data x remembered (a fit asks for the same θ several times: the
    #: loss before and after the nuisance re-grid, the final Jacobian, the summaries).
    _MEMO_SIZE = 4

    def _call_model(self, theta, huber_scale, xs=None):
        theta = np.asarray(theta, np.float64)
        key = None
        if xs is None:
            key = (
                theta.tobytes(),
                float(huber_scale),
                self._nuis_start.tobytes(),
                self._nuis_unit.tobytes(),
            )
            if key in self._memo:
                return self._memo[key]
        out = self._model(
            jnp.asarray(theta, jnp.float64),
            self._xs if xs is None else tuple(jnp.asarray(x, jnp.float64) for x in xs),
            self._nuis_start,
            self._nuis_unit,
            jnp.asarray(huber_scale, jnp.float64),
        )
        if key is not None:
            if len(self._memo) >= self._MEMO_SIZE:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = out
        return out

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, theta, xs=None) -> dict:
        """Every family's block at θ, as numpy arrays, keyed by family name (its ``"r"``
        residuals, model values, and ``"period"``/``"slip_duration"`` per curve).

        ``xs``: one array per family (its ``xs`` shape), the x at which model values are
        wanted; default the data x.
        """
        out = self._call_model(theta, math.inf, xs)[2]
        return {name: {k: np.asarray(v) for k, v in block.items()} for name, block in out.items()}

    def residuals(self, theta, huber_scale=None) -> np.ndarray:
        """Weighted residual vector at θ (Huber-transformed when ``huber_scale`` is given);
        padding entries are 0. Computed by the one compiled model evaluation, whose
        Jacobian is remembered for :meth:`value_and_jacobian` at the same θ and scale."""
        scale = math.inf if huber_scale is None else float(huber_scale)
        return np.asarray(self._call_model(theta, scale)[0])

    def residual_function(self, huber_scale=None):
        """The weighted residual vector as a traceable JAX function θ -> r, for optimisers
        that compile their own loop (optimistix)."""
        fn, inputs = self._residuals_traceable, self._traceable_inputs(huber_scale)
        return lambda theta: fn(theta, *inputs)

    def _traceable_inputs(self, huber_scale):
        """(Huber scale, nuisance starts, nuisance units): the traceable functions'
        inputs after θ."""
        scale = jnp.asarray(math.inf if huber_scale is None else float(huber_scale))
        return scale, self._nuis_start, self._nuis_unit

    def residual_function_with_jacobian(self, huber_scale=None):
        """:meth:`residual_function` whose derivative is the model's forward Jacobian:
        a ``jax.custom_jvp`` whose rule computes r and J = ∂r/∂θ in one forward-mode pass
        (the fit model's own program) and gives J t. For optimisers that linearize the
        residuals inside their own compiled loop (optimistix): JAX's linearization of the
        plain function partially evaluates the solvers' while loops, which moves the whole
        loop, primal and tangent, into the linear part, so the program carries the model
        twice and materialises the linear map with one more vmapped copy; with this rule it
        carries the model once, and the linear part is a matrix product."""
        scale, nuis_start, nuis_unit = self._traceable_inputs(huber_scale)
        model, xs = self._model_traceable, self._xs
        residual = jax.custom_jvp(self.residual_function(huber_scale))

        @residual.defjvp
        def residual_jvp(primals, tangents):
            r, J, _ = model(primals[0], xs, nuis_start, nuis_unit, scale)
            return r, J @ tangents[0]

        return residual

    def value_and_jacobian(self, theta, huber_scale=None):
        """(r, J): weighted residuals and their Jacobian ∂r/∂θ (forward mode), numpy."""
        scale = math.inf if huber_scale is None else float(huber_scale)
        r, J, _ = self._call_model(theta, scale)
        r, J = np.asarray(r), np.asarray(J)
        # The solvers' derivative checks are off (granfric._checks): a non-finite derivative
        # arrives here as NaN or inf, and is refused with the parameters it occurred at.
        if not np.all(np.isfinite(J)):
            p = self.params_of(theta)
            values = ", ".join(f"{n}={float(getattr(p, n)):.6g}" for n in PARAM_NAMES)
            raise FloatingPointError(
                f"the Jacobian of the residuals is not finite at {values} "
                f"({int(np.sum(~np.all(np.isfinite(J), axis=1)))} residuals affected)"
            )
        return r, J

    def _curve_residuals(self, out, i):
        f, j = self._where[i]
        fam = self.families[f]
        return fam.curve_residuals(out[fam.name], j)

    # ------------------------------------------------------------------ nuisances
    def init_nuisances(self, theta, grid: int = 96, refine: int = 12) -> np.ndarray:
        """Robust start for the nuisance parameters at the friction parameters of θ.

        Each nuisance searched over a period (a time offset) is chosen on a grid over one
        model period (at θ's parameters, ``grid`` points), then on a finer grid (``refine``
        points) over the best coarse cell; each one searched over a window (a slip-onset
        offset τ0) on a grid over ±30 % of the start's slip duration; an additive y offset
        (a position curve's x offset) is then set to the mean misfit.

        The friction parameters are fixed during the search, and a period or window
        nuisance only shifts its curve's x (``Nuisance``), so the model is evaluated once,
        on a dense grid (one period, or the window's span of x; at least
        ``MIN_SHIFT_SAMPLES`` points), and every candidate of every curve is scored from
        that grid by linear interpolation (``_scan_shifts``): three model evaluations in
        all for curves of 256 points or more, whatever the grid. The least-squares fit that
        follows polishes the start.
        """
        theta = np.array(theta, float)
        nf = self.n_free
        if not self.nuisances:
            return theta
        primary = np.array([n.search != "mean" for n in self.nuisances])
        out = self.evaluate(theta)
        best = self._scan_shifts(theta, out, grid, refine)
        theta[nf:][primary] = best[primary]
        out = self.evaluate(theta)
        for k in np.flatnonzero(~primary):
            _, r_y = self._curve_residuals(out, self.nuisances[k].curve)
            theta[nf + k] -= float(np.mean(r_y)) / self.nuisances[k].unit
        return theta

    def _shift_samples(self, theta, out, grid):
        """Model values on a dense grid of each shift nuisance's curve.

        Returns ``(samples, values)``: per nuisance number k (period or window search) the
        grid — model phases 0..T since a slip onset (period) or the model's time since the
        onset, x + τ0 (window) — and the curve's model ``y_model`` there (NaN where the
        model fails), for the curves that stick-slip at θ (the others keep their start).
        Model evaluations at θ with the grid written into each curve's row of ``xs``: one,
        or several interleaved passes where the rows are shorter than the grid."""
        L = self.L
        # Each evaluation gives L model values per curve; short curves take several passes,
        # interleaved, so that every grid has at least MIN_SHIFT_SAMPLES points.
        passes = max(1, -(-MIN_SHIFT_SAMPLES // L)) if L else 1
        P = passes * L
        value = self.nuisance_values(theta)
        samples, rows = {}, {}
        shifted = [n.curve for n in self.nuisances if n.search != "mean"]
        for k, n in enumerate(self.nuisances):
            if n.search == "mean":
                continue
            if shifted.count(n.curve) > 1:
                raise ValueError(
                    f"{self.curves[n.curve].file}: more than one period/window nuisance; the "
                    "nuisance search scores one shift per curve"
                )
            f, j = self._where[n.curve]
            fam = self.families[f]
            if not isinstance(fam, TimeResolvedResidual):
                raise TypeError(
                    f"nuisance {n.name} of {self.curves[n.curve].file}: a {n.search} search "
                    f"needs a time-resolved family, not {type(fam).__name__}"
                )
            block = out[fam.name]
            T = float(block["period"][j])
            S = float(block["slip_duration"][j])
            if not (math.isfinite(T) and T > 0):
                continue
            if n.search == "period":
                # Dense over the slip (a short part of the period), coarser over the stick.
                S = S if math.isfinite(S) and 0 < S < T else T / 8
                edge = min(1.25 * S, 0.5 * T)
                half = P // 2
                grid_ = np.r_[
                    np.linspace(0.0, edge, half, endpoint=False), np.linspace(edge, T, P - half)
                ]
                row = value[k] + grid_
            else:
                # Every candidate τ0 is within ±0.3 unit (coarse) + one cell (refined).
                x = fam.x[j][fam.mask[j]]
                reach = 1.01 * n.unit * (0.3 + 0.6 / grid)
                grid_ = np.linspace(x.min() + value[k] - reach, x.max() + value[k] + reach, P)
                row = grid_ - value[k]
            samples[k] = (grid_, T)
            rows[k] = row
        values = {k: np.full(P, np.nan) for k in samples}
        for p in range(passes if samples else 0):
            xs = [np.array(x, float) for x in self._xs]
            for k in samples:
                f, j = self._where[self.nuisances[k].curve]
                xs[f][j] = rows[k][p::passes]
            model = self.evaluate(theta, xs)
            for k in samples:
                f, j = self._where[self.nuisances[k].curve]
                y = np.array(model[self.families[f].name]["y_model"][j], float)
                values[k][p::passes] = np.where(np.isfinite(y), y, np.nan)
        return samples, values

    def _scan_shifts(self, theta, out, grid, refine) -> np.ndarray:
        """Best θ entries of the period and window nuisances (others unchanged): the
        coarse grid, then the refined one around its best cell, each candidate scored by
        the curve's sum of squared weighted residuals (their variance × n where the curve
        also has a y offset), its model interpolated from ``_shift_samples``."""
        nf = self.n_free
        base = np.array(theta[nf:], float)
        samples, values = self._shift_samples(theta, out, grid)
        centred = {n.curve for n in self.nuisances if n.search == "mean"}
        for k, (grid_, T) in samples.items():
            n = self.nuisances[k]
            f, j = self._where[n.curve]
            fam = self.families[f]
            m = fam.mask[j]
            x, y, sigma = fam.x[j][m], fam.y[j][m], fam.sigma[j][m]
            window = n.search == "window"
            span = 0.6 if window else T / n.unit
            model_at = (grid_, T, values[k], window)

            def cost(u, n=n, x=x, y=y, sigma=sigma, model_at=model_at):
                v = n.start + n.unit * np.asarray(u)[:, None]  # candidates × points
                r = (_shifted_model(x, v, *model_at) - y) / sigma
                r = np.where(np.isfinite(r), r, PENALTY)
                ssq = np.sum(r**2, axis=1)
                if n.curve in centred:
                    ssq = ssq - np.sum(r, axis=1) ** 2 / r.shape[1]
                return ssq

            frac = np.arange(grid) / grid
            coarse = base[k] + (frac - 0.5 if window else frac) * span
            c = cost(coarse)
            best = int(np.argmin(c))
            fine = coarse[best] + np.linspace(-1.0, 1.0, refine) * span / grid
            cf = cost(fine)
            base[k] = fine[int(np.argmin(cf))] if cf.min() < c[best] else coarse[best]
        return base

    def _params_numpy(self, theta) -> gf.FrictionParams:
        values = dict(self.start)
        for j, name in enumerate(self.free):
            values[name] = float(np.exp(theta[j]))
        return gf.FrictionParams(**values)

    # ------------------------------------------------------------------ summaries
    def curve_summaries(self, theta) -> list[dict]:
        """Per curve: n, rms weighted residual and rms residual in y units (SI)."""
        out = self.evaluate(theta)
        summaries = []
        for i, c in enumerate(self.curves):
            r, r_y = self._curve_residuals(out, i)
            summaries.append(
                dict(
                    file=c.file,
                    kind=c.kind,
                    n=int(c.x.size),
                    rms_weighted=float(np.sqrt(np.mean(r**2))),
                    rms=float(np.sqrt(np.mean(r_y**2))),
                    y_unit="SI (" + _si_unit(c.kind) + ")",
                )
            )
        return summaries

    def model_curve(self, theta, index: int):
        """(x, y) of the fitted model for curve ``index``, SI, for plotting: at the data's V
        for the *_vs_V kinds, on L evenly spaced times (or the loop) for the others."""
        f, j = self._where[index]
        fam = self.families[f]
        xs = list(self._xs)
        xs[f] = fam.plot_xs(j)
        out = self.evaluate(theta, xs)
        return fam.model_curve(out[fam.name], j, self._params_numpy(theta))


def _shifted_model(x, value, grid, period, y_grid, window):
    """A curve's model at data x for candidate shift nuisance values ``value`` (column),
    linearly interpolated from its model ``y_grid`` on ``grid`` (``_shift_samples``).

    Window (τ0): the model at x is the grid's at x + τ0 (NaN outside the grid). Period
    (time offset c): the model at x is the grid's at the phase (x − c) mod T, plus one
    per-period increment (the grid's last value minus its first: V T for a position, 0 for
    the periodic kinds) for each whole period in x − c.
    """
    if window:
        return np.interp(x + value, grid, y_grid, left=np.nan, right=np.nan)
    rel = x - value
    cycles = np.floor(rel / period)
    drift = y_grid[-1] - y_grid[0]
    return np.interp(rel - cycles * period, grid, y_grid) + cycles * drift


def _si_unit(kind: str) -> str:
    from ._data import CURVE_KINDS, SI_UNIT

    return SI_UNIT[CURVE_KINDS[kind].y_dimension]
