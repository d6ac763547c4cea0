"""Weighted residuals of a dataset against the Furukawa–Hayakawa model.

Everything a fit needs is one JAX function of one flat vector θ (``FitProblem.residuals``):

    θ = [log p for p in the free friction parameters] + [scaled nuisance parameters]

The model is evaluated with two batched solver calls per residual evaluation, whatever
the number of curves:

1. ``jax.vmap`` of the cycle solver over every apparatus the dataset needs: each point of
   a ``period_vs_V``/``amplitude_vs_V`` curve, and the apparatus of each time-resolved
   curve (its period and slip duration place the model times);
2. ``jax.vmap`` of the trajectory solver over the time-resolved curves (``*_series``,
   ``slip_velocity``, ``friction_velocity``), their model times padded to one length.

Residual definitions, weights and nuisance parameters are documented in docs/fitting.md
(and at each function below). Residuals are weighted, r = (model − data)/σ; a point the
model cannot produce (steady sliding where the data has a period, a failed solve) gets the
finite residual ``PENALTY`` instead of NaN, with zero gradient.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import granfric as gf
from granfric._params import paper_params_dict

from ._dataset import Curve, Dataset

#: Friction parameters a fit may free, in θ order, with their units.
PARAM_NAMES = ("alpha", "b", "F0", "F1", "n")
PARAM_UNITS = {"alpha": "1/s", "b": "kg/s", "F0": "Mg", "F1": "Mg", "n": ""}
DEFAULT_FREE = ("alpha", "b", "F0", "F1")

#: Weighted residual given to a point the model cannot produce (steady sliding where the
#: data has a period; a failed solve): 10⁴ σ, finite, with zero gradient, and far above any
#: real misfit (a poor fit of a real recording is tens of σ off).
PENALTY = 1e4
#: Default σ when a curve states none: this fraction of the curve's y range, or, for the
#: ``*_vs_V`` kinds (whose y spans decades), of each point's |y|.
DEFAULT_SIGMA_FRACTION = 0.01
#: Points of the model loop (slip branch) a friction_velocity residual is measured to.
LOOP_POINTS = 256

SERIES_KINDS = ("deflection_series", "force_series", "position_series", "velocity_series")
TIME_KINDS = SERIES_KINDS + ("slip_velocity", "friction_velocity")
CYCLE_KINDS = ("period_vs_V", "amplitude_vs_V")
_KIND_CODE = {kind: i for i, kind in enumerate(TIME_KINDS)}


def default_sigma(curve: Curve) -> np.ndarray:
    """Per-point σ of a curve (SI, y's unit): its stated sigma, else the documented default.

    The default is ``DEFAULT_SIGMA_FRACTION`` (1 %) of the y range (max − min) of the curve,
    or 1 % of each |y| for ``period_vs_V``/``amplitude_vs_V``. A default σ is a guess: the
    uncertainties are then scaled by the reduced χ² (see ``fitting._uncertainty``).
    """
    n = curve.x.size
    if curve.sigma is not None:
        return np.full(n, float(curve.sigma))
    if curve.kind in CYCLE_KINDS:
        return np.maximum(DEFAULT_SIGMA_FRACTION * np.abs(curve.y), 1e-300)
    span = float(np.ptp(curve.y)) or float(np.max(np.abs(curve.y))) or 1.0
    return np.full(n, DEFAULT_SIGMA_FRACTION * span)


def huber_residual(r, scale):
    """Square-root Huber residual: ½ r̃² equals the Huber loss ρ_c(r) of r, c = ``scale``.

    ρ_c(r) = r²/2 for |r| <= c and c(|r| − c/2) beyond, so r̃ = r inside and
    sign(r) √(c (2|r| − c)) outside: continuous with a continuous derivative, so a
    least-squares solver on r̃ minimises the Huber loss (the fixed point of iteratively
    reweighted least squares, with the weights folded into the residual).
    """
    a = jnp.abs(r)
    outer = jnp.sign(r) * jnp.sqrt(scale * jnp.maximum(2.0 * a - scale, scale))
    return jnp.where(a <= scale, r, outer)


@dataclasses.dataclass(frozen=True)
class Nuisance:
    """One nuisance parameter: value = ``start + unit * θ``."""

    curve: int  # index into the problem's curves
    name: str  # "t_offset" (s), "x_offset" (m) or "tau_offset" (s)
    start: float
    unit: float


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
        self.curves: tuple[Curve, ...] = tuple(dataset.curves)
        if not self.curves:
            raise ValueError("the dataset has no curves to fit")
        self._build_layout()
        self._nuis_start = np.zeros(len(self.nuisances) + 1)
        self._nuis_unit = np.zeros(len(self.nuisances) + 1)
        self._build_functions()
        self._set_nuisance_units()

    # ------------------------------------------------------------------ layout (numpy)
    def _build_layout(self):
        cyc_k, cyc_M, cyc_V = [], [], []
        vs_rows = []  # (curve index, y, sigma, cycle row, is_amplitude)
        for i, c in enumerate(self.curves):
            if c.kind in CYCLE_KINDS:
                sig = default_sigma(c)
                for j in range(c.x.size):
                    vs_rows.append((i, c.y[j], sig[j], len(cyc_k), c.kind == "amplitude_vs_V"))
                    cyc_k.append(c.k), cyc_M.append(c.M), cyc_V.append(c.x[j])
        self.time_curves = [i for i, c in enumerate(self.curves) if c.kind in TIME_KINDS]
        time_cycle_row = []
        for i in self.time_curves:
            c = self.curves[i]
            time_cycle_row.append(len(cyc_k))
            cyc_k.append(c.k), cyc_M.append(c.M), cyc_V.append(c.V)
        self.cyc_app = dict(
            k=np.array(cyc_k, float), M=np.array(cyc_M, float), V=np.array(cyc_V, float)
        )
        self.vs_curve = np.array([r[0] for r in vs_rows], int)
        self.vs_y = np.array([r[1] for r in vs_rows], float)
        self.vs_sigma = np.array([r[2] for r in vs_rows], float)
        self.vs_row = np.array([r[3] for r in vs_rows], int)
        self.vs_amp = np.array([r[4] for r in vs_rows], bool)

        # Time-resolved curves, padded to one length (loops use LOOP_POINTS model points).
        G = len(self.time_curves)
        lengths = [self.curves[i].x.size for i in self.time_curves]
        self.L = max(lengths + [LOOP_POINTS]) if G else 0
        L = self.L
        self.t_x = np.zeros((G, L))
        self.t_y = np.zeros((G, L))
        self.t_sigma = np.ones((G, L))
        self.t_mask = np.zeros((G, L), bool)
        self.t_kind = np.zeros(G, int)
        self.t_cycle_row = np.array(time_cycle_row, int)
        self.t_app = dict(
            k=np.array([self.curves[i].k for i in self.time_curves], float),
            M=np.array([self.curves[i].M for i in self.time_curves], float),
            V=np.array([self.curves[i].V for i in self.time_curves], float),
        )
        self.loop_vscale = np.ones(G)
        for row, i in enumerate(self.time_curves):
            c = self.curves[i]
            n = c.x.size
            self.t_x[row, :n] = c.x
            self.t_x[row, n:] = c.x[-1]
            self.t_y[row, :n] = c.y
            self.t_sigma[row, :n] = default_sigma(c)
            self.t_mask[row, :n] = True
            self.t_kind[row] = _KIND_CODE[c.kind]
            if c.kind == "friction_velocity":
                # v is measured in units that make the data's v range as wide, in σ units,
                # as its F range: σ_v = σ_F · (v range / F range).
                f_span = float(np.ptp(c.y)) or 1.0
                self.loop_vscale[row] = self.t_sigma[row, 0] * (float(np.ptp(c.x)) or 1.0) / f_span
        self.n_points = int(self.vs_y.size + self.t_mask.sum())
        self.n_residuals = int(self.vs_y.size + 2 * G * self.L)

        # Nuisance structure first (units are set below from the start's cycles).
        self.nuisances: list[Nuisance] = []
        self.t_nuis = np.full((G, 2), -1, int)  # θ index of (time offset, x offset) or -1
        for row, i in enumerate(self.time_curves):
            c = self.curves[i]
            if c.kind in SERIES_KINDS:
                self.t_nuis[row, 0] = len(self.nuisances)
                self.nuisances.append(Nuisance(i, "t_offset", float(c.x[0]), 1.0))
                if c.kind == "position_series":
                    self.t_nuis[row, 1] = len(self.nuisances)
                    self.nuisances.append(Nuisance(i, "x_offset", 0.0, float(np.ptp(c.y)) or 1.0))
            elif c.kind == "slip_velocity":
                self.t_nuis[row, 0] = len(self.nuisances)
                self.nuisances.append(Nuisance(i, "tau_offset", 0.0, 1.0))
        self.n_free = len(self.free)
        self.theta0 = np.concatenate(
            [np.log([self.start[n] for n in self.free]), np.zeros(len(self.nuisances))]
        )

    def _set_nuisance_units(self):
        """Time offsets in units of the start's period, τ0 in units of its slip duration."""
        out = self.evaluate(self.theta0)
        for j, n in enumerate(self.nuisances):
            if n.name == "x_offset":
                continue
            row = self.time_curves.index(n.curve)
            period = float(out["period"][row])
            slip = float(out["slip_duration"][row])
            if not (math.isfinite(period) and period > 0):
                period = slip = float(np.ptp(self.curves[n.curve].x)) or 1.0
            unit = period if n.name == "t_offset" else slip
            self.nuisances[j] = dataclasses.replace(n, unit=unit)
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
        method, smoothing, g = self.method, self.smoothing, self.g
        adjoint = diffrax.ForwardMode()
        cyc_app = {key: jnp.asarray(v) for key, v in self.cyc_app.items()}
        t_app = {key: jnp.asarray(v) for key, v in self.t_app.items()}
        t_nuis = jnp.asarray(self.t_nuis)
        t_kind = jnp.asarray(self.t_kind)
        t_cycle_row = jnp.asarray(self.t_cycle_row)
        loop_frac = jnp.linspace(0.0, 1.0, self.L) if self.L else None
        G = len(self.time_curves)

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

        def cycles(p):
            apps = gf.Apparatus(
                k=cyc_app["k"], M=cyc_app["M"], V=cyc_app["V"], g=jnp.full_like(cyc_app["k"], g)
            )
            return jax.vmap(lambda a: cycle_fn(p, a))(apps)

        def model_time_curves(p, cyc, theta, xs, nuis_start, nuis_unit):
            """Model values (G, L) at x (G, L) for each time-resolved curve; loops: (v, F/Mg)."""
            nu = jnp.concatenate([theta[self.n_free :], jnp.zeros(1)])
            nuis = nuis_start + nuis_unit * nu
            shift = nuis[t_nuis[:, 0]]  # time offset (series) or τ0 (slip); 0 where none
            x_off = nuis[t_nuis[:, 1]]
            apps = gf.Apparatus(
                k=t_app["k"], M=t_app["M"], V=t_app["V"], g=jnp.full_like(t_app["k"], g)
            )
            onset = gf.first_slip_onset(p, apps)
            T = cyc.period[t_cycle_row]
            finite = jnp.isfinite(T)
            T_safe = jnp.where(finite, T, 1.0)
            slip = jnp.where(finite, cyc.slip_duration[t_cycle_row], 1.0)
            # One period after the first onset the smooth model is on its limit cycle too.
            base = onset + T_safe
            rel = xs - shift[:, None]
            wrapped = rel - jnp.floor(rel / T_safe[:, None]) * T_safe[:, None]
            is_slip = (t_kind == _KIND_CODE["slip_velocity"])[:, None]
            is_loop = (t_kind == _KIND_CODE["friction_velocity"])[:, None]
            tm = jnp.where(is_slip, base[:, None] + xs + shift[:, None], base[:, None] + wrapped)
            tm = jnp.where(is_loop, base[:, None] + slip[:, None] * loop_frac[None, :], tm)
            tm = jnp.maximum(tm, 0.0)
            traj = jax.vmap(lambda a, ts: traj_fn(p, a, ts))(apps, tm)
            k, M, V = t_app["k"][:, None], t_app["M"][:, None], t_app["V"][:, None]
            position = V * (rel + base[:, None]) - traj.dx + x_off[:, None]
            by_kind = jnp.stack(
                [traj.dx, k * traj.dx / (M * g), position, traj.v, traj.v, traj.v]
            )  # (kinds, G, L), in TIME_KINDS order
            y_model = jnp.take_along_axis(by_kind, t_kind[None, :, None], axis=0)[0]
            loop_F = traj.F / (M * g)
            restick = k[:, 0] * traj.dx[:, -1] / (M[:, 0] * g)
            ok = finite[:, None] & jnp.isfinite(y_model)
            return y_model, loop_F, restick, ok

        def loop_residuals(v_data, F_data, v_model, F_model, F_restick, F_max, sv, sF):
            """(Δv/σ_v, ΔF/σ_F) from each data point to the nearest point of the model loop.

            The loop is the closed polyline of the slip branch (onset to re-stick) and the
            stick branch (v = 0, from the re-stick force up to F_max).
            """
            vx = jnp.concatenate([v_model, jnp.zeros(2)]) / sv
            Fy = jnp.concatenate([F_model, jnp.stack([F_restick, F_max])]) / sF
            ax, ay, bx, by = vx[:-1], Fy[:-1], vx[1:], Fy[1:]
            px, py = v_data / sv, F_data / sF
            dx_, dy_ = bx - ax, by - ay
            seg2 = jnp.maximum(dx_ * dx_ + dy_ * dy_, 1e-300)
            t = jnp.clip(((px[:, None] - ax) * dx_ + (py[:, None] - ay) * dy_) / seg2, 0.0, 1.0)
            qx, qy = ax + t * dx_, ay + t * dy_
            ex, ey = px[:, None] - qx, py[:, None] - qy
            nearest = jnp.argmin(ex * ex + ey * ey, axis=1)
            rx = jnp.take_along_axis(ex, nearest[:, None], axis=1)[:, 0]
            ry = jnp.take_along_axis(ey, nearest[:, None], axis=1)[:, 0]
            return rx, ry

        vs_y = jnp.asarray(self.vs_y)
        vs_sigma = jnp.asarray(self.vs_sigma)
        vs_row = jnp.asarray(self.vs_row)
        vs_amp = jnp.asarray(self.vs_amp)
        t_x, t_y = jnp.asarray(self.t_x), jnp.asarray(self.t_y)
        t_sigma, t_mask = jnp.asarray(self.t_sigma), jnp.asarray(self.t_mask)
        loop_vscale = jnp.asarray(self.loop_vscale)
        loop_rows = [r for r in range(G) if self.t_kind[r] == _KIND_CODE["friction_velocity"]]
        other_rows = np.array(
            [self.t_kind[r] != _KIND_CODE["friction_velocity"] for r in range(G)], bool
        )

        def raw(theta, xs, nuis_start, nuis_unit):
            """Weighted residual blocks and model values.

            Returns r_vs (Nv,), r_t (G, L), r_loop (G, L) (second component of the loop
            distances), y_model (G, L) at ``xs``, loop_F, and period / slip duration per
            time curve. With ``xs`` other than the data x the residuals are meaningless and
            the model values are what is wanted (plots, grids).
            """
            p = self.params_of(theta)
            cyc = cycles(p)
            model = jnp.where(vs_amp, cyc.amplitude[vs_row], cyc.period[vs_row])
            ok = jnp.isfinite(model)
            safe = jnp.where(ok, model, vs_y)
            r_vs = jnp.where(ok, (safe - vs_y) / vs_sigma, PENALTY)
            if G == 0:
                empty = jnp.zeros((0, 0))
                return dict(
                    r_vs=r_vs,
                    r_t=empty,
                    r_loop=empty,
                    y_model=empty,
                    loop_F=empty,
                    period=jnp.zeros(0),
                    slip_duration=jnp.zeros(0),
                )
            y_model, loop_F, restick, ok_t = model_time_curves(
                p, cyc, theta, xs, nuis_start, nuis_unit
            )
            safe_t = jnp.where(ok_t, y_model, t_y)
            r_t = jnp.where(ok_t, (safe_t - t_y) / t_sigma, PENALTY)
            r_t = jnp.where(t_mask & jnp.asarray(other_rows)[:, None], r_t, 0.0)
            r_loop = jnp.zeros_like(r_t)
            for row in loop_rows:
                okr = jnp.all(ok_t[row])
                vm = jnp.where(okr, safe_t[row], 0.0)
                Fm = jnp.where(okr, loop_F[row], 0.0)
                Fmax = p.F0 + p.F1
                rx, ry = loop_residuals(
                    t_x[row],
                    t_y[row],
                    vm,
                    Fm,
                    jnp.where(okr, restick[row], 0.0),
                    Fmax,
                    loop_vscale[row],
                    t_sigma[row, 0],
                )
                rx = jnp.where(okr & t_mask[row], rx, jnp.where(t_mask[row], PENALTY, 0.0))
                ry = jnp.where(okr & t_mask[row], ry, 0.0)
                r_t = r_t.at[row].set(rx)
                r_loop = r_loop.at[row].set(ry)
            return dict(
                r_vs=r_vs,
                r_t=r_t,
                r_loop=r_loop,
                y_model=y_model,
                loop_F=loop_F,
                period=cyc.period[t_cycle_row],
                slip_duration=cyc.slip_duration[t_cycle_row],
            )

        def residuals(theta, huber_scale, nuis_start, nuis_unit):
            out = raw(theta, t_x, nuis_start, nuis_unit)
            r = jnp.concatenate([out["r_vs"], out["r_t"].ravel(), out["r_loop"].ravel()])
            return huber_residual(r, huber_scale)

        def value_and_jac(theta, huber_scale, nuis_start, nuis_unit):
            def f(th):
                r = residuals(th, huber_scale, nuis_start, nuis_unit)
                return r, r

            J, r = jax.jacfwd(f, has_aux=True)(theta)
            return r, J

        self._raw = jax.jit(raw)
        self._value_and_jac = jax.jit(value_and_jac)
        self._residuals_traceable = residuals
        self._t_x = t_x

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, theta, xs=None) -> dict:
        """``raw`` (see ``_build_functions``) at θ, as numpy arrays; xs default: data x."""
        xs = self._t_x if xs is None else jnp.asarray(xs)
        out = self._raw(jnp.asarray(theta), xs, self._nuis_start, self._nuis_unit)
        return {key: np.asarray(v) for key, v in out.items()}

    def residuals(self, theta, huber_scale=None) -> np.ndarray:
        """Weighted residual vector at θ (Huber-transformed when ``huber_scale`` is given);
        padding entries are 0. Computed by the one compiled model evaluation."""
        out = self.evaluate(theta)
        r = np.concatenate([out["r_vs"], out["r_t"].ravel(), out["r_loop"].ravel()])
        if huber_scale is None or not math.isfinite(huber_scale):
            return r
        return np.asarray(huber_residual(jnp.asarray(r), float(huber_scale)))

    def residual_function(self, huber_scale=None):
        """The weighted residual vector as a traceable JAX function θ -> r, for optimisers
        that compile their own loop (optimistix)."""
        scale = jnp.asarray(math.inf if huber_scale is None else float(huber_scale))
        nuis_start, nuis_unit = self._nuis_start, self._nuis_unit
        fn = self._residuals_traceable
        return lambda theta: fn(theta, scale, nuis_start, nuis_unit)

    def value_and_jacobian(self, theta, huber_scale=None):
        """(r, J): weighted residuals and their Jacobian ∂r/∂θ (forward mode), numpy."""
        scale = math.inf if huber_scale is None else float(huber_scale)
        r, J = self._value_and_jac(
            jnp.asarray(theta), jnp.asarray(scale), self._nuis_start, self._nuis_unit
        )
        r, J = np.asarray(r), np.asarray(J)
        # The solvers' derivative checks are off (granfric._checks): a non-finite derivative
        # arrives here as NaN or inf, and is refused with the parameters it occurred at.
        if not np.all(np.isfinite(J)):
            p = self._params_numpy(theta)
            values = ", ".join(f"{n}={float(getattr(p, n)):.6g}" for n in PARAM_NAMES)
            raise FloatingPointError(
                f"the Jacobian of the residuals is not finite at {values} "
                f"({int(np.sum(~np.all(np.isfinite(J), axis=1)))} residuals affected)"
            )
        return r, J

    def _per_curve(self, theta):
        out = self.evaluate(theta)
        return np.sum(out["r_t"] ** 2 + out["r_loop"] ** 2, axis=1), np.sum(out["r_t"], axis=1)

    # ------------------------------------------------------------------ nuisances
    def init_nuisances(self, theta, grid: int = 96, refine: int = 12) -> np.ndarray:
        """Robust start for the nuisance parameters at the friction parameters of θ.

        Each time offset is chosen on a grid over one model period (at θ's parameters,
        ``grid`` points), then on a finer grid (``refine`` points) over the best coarse cell;
        each slip-onset offset τ0 on a grid over ±30 % of the start's slip duration; a
        position curve's x offset is then set to the mean misfit. Curves are independent
        given the friction parameters, so one evaluation scores a grid point for all curves.
        """
        theta = np.array(theta, float)
        nf = self.n_free
        if not self.nuisances:
            return theta
        primary = np.array([n.name != "x_offset" for n in self.nuisances])
        is_slip = np.array([n.name == "tau_offset" for n in self.nuisances])
        row_of_curve = {c: r for r, c in enumerate(self.time_curves)}
        t_row = np.array([row_of_curve[n.curve] for n in self.nuisances])
        period = self.evaluate(theta)["period"]
        unit = np.array([n.unit for n in self.nuisances])
        span = np.where(is_slip, 0.6, np.nan_to_num(period[t_row], nan=1.0) / unit)
        counts = self.t_mask.sum(axis=1)
        is_position = self.t_kind == _KIND_CODE["position_series"]

        def score(u):
            th = theta.copy()
            th[nf:][primary] = u[primary]
            ssq, sr = self._per_curve(th)
            return np.where(is_position, ssq - sr**2 / counts, ssq)[t_row], sr / counts

        base = theta[nf:].copy()
        best_u, best_cost = base.copy(), np.full(base.size, np.inf)

        def scan(offsets):
            nonlocal best_u, best_cost
            for off in offsets:
                u = base + off
                cost, _ = score(u)
                take = primary & (cost < best_cost)
                best_u = np.where(take, u, best_u)
                best_cost = np.where(take, cost, best_cost)

        scan([np.where(is_slip, frac - 0.5, frac) * span for frac in np.arange(grid) / grid])
        base = best_u.copy()
        scan([frac * span / grid for frac in np.linspace(-1.0, 1.0, refine)])
        theta[nf:][primary] = best_u[primary]
        _, mean_r = score(theta[nf:])
        for j in np.flatnonzero(~primary):
            r = t_row[j]
            theta[nf + j] -= mean_r[r] * self.t_sigma[r, 0] / self.nuisances[j].unit
        return theta

    def _params_numpy(self, theta) -> gf.FrictionParams:
        values = dict(self.start)
        for j, name in enumerate(self.free):
            values[name] = float(np.exp(theta[j]))
        return gf.FrictionParams(**values)

    # ------------------------------------------------------------------ summaries
    def curve_summaries(self, theta) -> list[dict]:
        """Per curve: n, rms weighted residual and rms residual in y units (SI)."""
        out = self.evaluate(theta)
        r_vs, r_t, r_loop = out["r_vs"], out["r_t"], out["r_loop"]
        out = []
        for i, c in enumerate(self.curves):
            if c.kind in CYCLE_KINDS:
                sel = self.vs_curve == i
                r = r_vs[sel]
                r_y = r * self.vs_sigma[sel]
            else:
                row = self.time_curves.index(i)
                m = self.t_mask[row]
                if c.kind == "friction_velocity":
                    r = np.hypot(r_t[row][m], r_loop[row][m])
                    r_y = r * self.t_sigma[row][m]  # distance in F/(M g) units
                else:
                    r = r_t[row][m]
                    r_y = r * self.t_sigma[row][m]
            out.append(
                dict(
                    file=c.file,
                    kind=c.kind,
                    n=int(c.x.size),
                    rms_weighted=float(np.sqrt(np.mean(r**2))),
                    rms=float(np.sqrt(np.mean(r_y**2))),
                    y_unit="SI (" + _si_unit(c.kind) + ")",
                )
            )
        return out

    def model_curve(self, theta, index: int):
        """(x, y) of the fitted model for curve ``index``, SI, for plotting: at the data's V
        for the *_vs_V kinds, on L evenly spaced times (or the loop) for the others."""
        c = self.curves[index]
        if c.kind in CYCLE_KINDS:
            r = self.evaluate(theta)["r_vs"][self.vs_curve == index]
            sel = self.vs_curve == index
            model = self.vs_y[sel] + r * self.vs_sigma[sel]
            model[np.abs(r) == PENALTY] = np.nan
            return c.x, model
        row = self.time_curves.index(index)
        xs = self.t_x.copy()
        grid = np.linspace(c.x.min(), c.x.max(), self.L)
        xs[row] = grid
        out = self.evaluate(theta, xs)
        y_model, loop_F = out["y_model"][row], out["loop_F"][row]
        if c.kind == "friction_velocity":
            p = self._params_numpy(theta)
            restick = loop_F[-1]
            return np.r_[y_model, 0.0, 0.0], np.r_[loop_F, restick, float(p.F0 + p.F1)]
        return grid, y_model


def _si_unit(kind: str) -> str:
    from ._units import CURVE_KINDS, SI_UNIT

    return SI_UNIT[CURVE_KINDS[kind].y_dimension]
